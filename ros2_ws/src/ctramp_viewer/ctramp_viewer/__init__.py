"""ctramp_viewer: live web viewer and CTrAMP retrieval page (see cli.py)."""
