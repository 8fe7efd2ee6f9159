"""Node parameter set: defaults, coercion and validation (no rclpy)."""
from __future__ import annotations

import pytest

from ctramp_mapping.mapping_config import DESCRIPTIONS, configs_from_parameters, parameter_defaults


def test_every_parameter_has_a_description_and_defaults_validate() -> None:
    defaults = parameter_defaults()
    assert set(defaults) == set(DESCRIPTIONS)
    node_cfg, map_cfg = configs_from_parameters(defaults)
    assert node_cfg.expected_cloud_frame == "robot1/lidar" and map_cfg.cells == 256


def test_values_are_coerced_and_bad_ones_named() -> None:
    node_cfg, map_cfg = configs_from_parameters({"size_m": 15, "cells": 128, "robot_id": "robot3",
                                                 "lidar_offset_xyz": [0, 0, 1]})
    assert map_cfg.size_m == 15.0 and isinstance(map_cfg.size_m, float)
    assert node_cfg.lidar_offset_xyz == (0.0, 0.0, 1.0) and node_cfg.expected_cloud_frame == "robot3/lidar"
    assert node_cfg.obstacle_config().obstacle_height_m == 0.6
    for bad, name in [({"publish_rate_hz": -1.0}, "publish_rate_hz"), ({"robot_id": ""}, "robot_id"),
                      ({"lidar_offset_xyz": [0.0, 1.0]}, "lidar_offset_xyz"), ({"cells": 2.5}, "cells"),
                      ({"mahalanobis_gate": 0.0}, "mahalanobis_gate"), ({"size_m": "big"}, "size_m"),
                      ({"no_such_thing": 1}, "no_such_thing")]:
        with pytest.raises(ValueError, match=name):
            configs_from_parameters(bad)
