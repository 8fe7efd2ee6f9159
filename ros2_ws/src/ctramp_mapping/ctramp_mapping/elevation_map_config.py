"""Configuration and per-scan statistics of ctramp_mapping.elevation_map, plain dataclasses.

ElevationMapConfig: the map's square, the sensor noise model, the point filters, the fusion gate
and the rolling (robot-centric) option; validate() names the first bad field. FuseStats: what
happened to one scan (counts per filter and per fusion case, the rolling shift, the dirty box).
Both are imported from ctramp_mapping.elevation_map as well; its module doc says what they mean.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ElevationMapConfig:
    size_m: float = 30.0                     # edge length of the square environment
    cells: int = 256                         # cells per edge (resolution = size_m / cells)
    origin_x_m: float = 0.0                  # map-frame position of the outer corner of cell (0, 0)
    origin_y_m: float = 0.0
    sensor_noise_k: float = 2.5e-5           # [1] sigma^2 = k * range^2 + floor (range in m)
    sensor_noise_floor_m2: float = 4.0e-4    # [m^2] (2 cm sigma)
    min_variance_m2: float = 1.0e-6          # [m^2] fused variance never drops below this
    min_range_m: float = 0.4                 # returns closer than this (the robot itself) are dropped
    max_range_m: float = 30.0
    min_point_z_m: float = -1.0              # [m, map z] ground tolerance: lower points are dropped
    max_height_above_sensor_m: float = 2.0   # robot's reach: points higher above the sensor are dropped
    cell_height_quantile: float = 1.0        # per-cell per-scan measurement quantile (1.0 = max)
    mahalanobis_gate: float = 3.0            # [sigma] fuse when within, else overwrite / strike
    reset_after_strikes: int = 3             # consecutive contradicting scans that reset a cell
    stamp_tolerance_s: float = 0.0           # a scan older than newest - this is out of order
    rolling: bool = False                    # robot-centric: the square follows the sensor (elevation_map doc)
    rolling_threshold_m: float = 3.0         # [m] re-centre once the sensor is this far from the centre

    @property
    def resolution_m(self) -> float:
        return self.size_m / self.cells

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        checks = [
            ("size_m", self.size_m > 0 and np.isfinite(self.size_m)),
            ("cells", int(self.cells) == self.cells and 1 <= self.cells <= 8192),
            ("sensor_noise_k", self.sensor_noise_k >= 0),
            ("sensor_noise_floor_m2", self.sensor_noise_floor_m2 > 0),
            ("min_variance_m2", self.min_variance_m2 > 0),
            ("min_range_m", self.min_range_m >= 0),
            ("max_range_m", self.max_range_m > self.min_range_m),
            ("max_height_above_sensor_m", self.max_height_above_sensor_m > 0),
            ("cell_height_quantile", 0.0 <= self.cell_height_quantile <= 1.0),
            ("mahalanobis_gate", self.mahalanobis_gate > 0),
            ("reset_after_strikes", int(self.reset_after_strikes) == self.reset_after_strikes
             and self.reset_after_strikes >= 1),
            ("stamp_tolerance_s", self.stamp_tolerance_s >= 0),
            ("rolling_threshold_m", self.rolling_threshold_m >= 0
             and (not self.rolling or self.rolling_threshold_m < self.size_m / 2)),
        ]
        for name, ok in checks:
            if not ok:
                raise ValueError(f"ElevationMapConfig.{name} is invalid: {getattr(self, name)!r}")


@dataclass
class FuseStats:
    """What happened to one scan. ``rejected`` is '' when the scan was fused."""
    stamp_s: float = float("nan")
    rejected: str = ""
    n_input: int = 0
    n_nonfinite: int = 0
    n_no_return: int = 0       # non-finite or all-zero points (a LiDAR's "no return"), n_nonfinite included
    n_out_of_range: int = 0       # closer than min_range_m or farther than max_range_m
    n_height_rejected: int = 0    # below min_point_z_m or above the robot's reach
    n_outside_map: int = 0
    n_used: int = 0
    n_cells: int = 0              # cells that received a measurement
    n_cells_new: int = 0
    n_cells_fused: int = 0
    n_cells_raised: int = 0
    n_cells_gated: int = 0        # lower measurement not fused (occlusion-compatible or striking)
    n_cells_reset: int = 0
    shift_ij: tuple[int, int] = (0, 0)   # cells the rolling map moved its origin by before this scan
    dirty_ij: tuple[int, int, int, int] | None = field(default=None)  # i0, j0, i1, j1 inclusive
