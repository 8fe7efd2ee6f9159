"""Training for CTrAMP and the map-completion VAEs (imports the model library, never the reverse)."""
