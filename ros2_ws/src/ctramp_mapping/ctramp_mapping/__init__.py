"""Elevation mapping: fuses LiDAR point clouds into per-robot heightmaps and records each robot's own trajectory."""
