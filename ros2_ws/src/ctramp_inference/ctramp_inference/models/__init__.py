"""CTrAMP model library: encoders, the CLIP-style model and loss, VAEs and the VAE ensemble.

Plain torch (no rclpy, torchvision or transformers). Training code lives in
``ctramp_inference.training`` and imports this package, never the reverse.
"""
