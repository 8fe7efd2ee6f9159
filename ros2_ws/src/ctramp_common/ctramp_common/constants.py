"""Constants shared across packages: physics (sim, navigator, dataset building) and the default model."""
from __future__ import annotations

# Thesis: move_base's minimum obstacle height. A cell whose height above the local ground
# exceeds it is an obstacle, in the terrain generator, the costmap and the dataset labels.
OBSTACLE_MIN_HEIGHT_M = 0.6

# The map-completion method the inference node, run_stack.py and the evaluations load unless told
# otherwise (ctramp_inference.models.ensemble.METHODS); models/README.md says why it is the default.
DEFAULT_PREDICTION_METHOD = "fill_residual"

# Which rclpy executor every CTrAMP node process spins (ctramp_common.node_runtime): rclpy's
# EventsExecutor (C++, rclpy.experimental) or its SingleThreadedExecutor. Read from the environment
# so that run_stack.py --executor reaches every child and a node started alone can be switched too.
EXECUTOR_ENV = "CTRAMP_EXECUTOR"
EXECUTORS = ("events", "single")
DEFAULT_EXECUTOR = "events"
