"""CTrAMP contrastive trajectory-map pretraining, VAE map completion, metrics, evaluation and the inference node."""
