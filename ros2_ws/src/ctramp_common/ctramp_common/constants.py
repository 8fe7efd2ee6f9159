"""Physical constants shared by the sim, the navigator and dataset building."""
from __future__ import annotations

# Thesis: move_base's minimum obstacle height. A cell whose height above the local ground
# exceeds it is an obstacle, in the terrain generator, the costmap and the dataset labels.
OBSTACLE_MIN_HEIGHT_M = 0.6
