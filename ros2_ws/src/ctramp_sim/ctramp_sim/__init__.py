"""PyBullet world of Jackal robots on diamond-square terrain: terrain generator, LiDAR, odometry, waypoint navigation, the range-gated trajectory relay and dataset generation."""
