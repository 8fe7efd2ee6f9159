"""Elevation map fused from LiDAR scans (thesis 4.1.4: H_t = H_{t-1} + L_t), plain numpy.

Grid conventions (docs/architecture.md): arrays are ``A[j, i]`` (j along y, i along x), row 0
at the map's y = origin edge, cell (i, j) centred at origin + ((i + 0.5) * res, (j + 0.5) * res).

Per scan, every cell that receives points gets ONE measurement: a high quantile (default the
max) of the z of its points. A LiDAR mounted ~0.4 m above the ground never sees an obstacle's
top, only its side, and on terrain the highest return of a cell is the one on the surface at
the cell's top rather than a grazing return behind a bump; the max makes side returns raise a
cell instead of being averaged away. Measurement variance grows with range,
``sigma^2 = k * range^2 + floor`` (as elevation_mapping does).

Fusion per cell, against the prior (h, v):
- unknown cell: take the measurement;
- Mahalanobis distance ``|m - h| / sqrt(v + sigma^2) <= gate``: 1-D Kalman update;
- higher beyond the gate: overwrite (a new surface is higher, e.g. a wall seen higher up);
- lower beyond the gate: ignored while the sensor is below the prior height (a ray from below
  can hit a standing wall lower down without contradicting it); when the sensor is above the
  prior height the lower measurement contradicts it and counts a strike; after
  ``reset_after_strikes`` consecutive strikes the cell is overwritten (a truly changed cell,
  e.g. a robot that has driven away). A fused/overwritten measurement clears the strikes.

No Python loop over points: points are sorted by (cell, z) with one argsort and each cell's
quantile is picked by index from the sorted run.

Rolling (robot-centric) map, opt-in (``rolling``), as elevation_mapping's ``move_to``: before a
scan is fused, a sensor more than ``rolling_threshold_m`` (x or y) from the square's centre moves
the square by whole cells to centre it again; every layer keeps the cells that overlap and drops
those that fall off (ctramp_common.grid_shift). The origin stays on the configured one's lattice.
Why a 3 m threshold and what a move costs: docs/interfaces.md, "Rolling maps".

ElevationMapConfig and FuseStats live in ctramp_mapping.elevation_map_config (imported here too).
"""
from __future__ import annotations

import numpy as np

from ctramp_common.grid_shift import shift_in_place
from ctramp_mapping.elevation_map_config import ElevationMapConfig, FuseStats
from ctramp_mapping.layers import ObstacleConfig, obstacle_grid
from ctramp_common.transforms import is_rotation


# What a never-observed cell holds, per state layer (a rolling map fills cells that come in with it).
UNKNOWN_CELL: dict[str, float] = {"elevation": np.nan, "variance": np.nan, "observation_count": 0,
                                  "point_count": 0, "last_update_s": np.nan, "strikes": 0}


class ElevationMap:
    """Elevation map in the map frame, fixed or rolling; layers are public arrays ``[j, i]``.

    elevation (float32, NaN unknown), variance (float32, NaN unknown), known (bool),
    observation_count (uint32 scans), point_count (uint32 points), last_update_s (float64, NaN never).
    """

    def __init__(self, config: ElevationMapConfig | None = None) -> None:
        self.config = config or ElevationMapConfig()
        self.config.validate()
        n = self.config.cells
        self.resolution_m = self.config.resolution_m
        self.elevation = np.full((n, n), np.nan, np.float32)
        self.variance = np.full((n, n), np.nan, np.float32)
        self.observation_count = np.zeros((n, n), np.uint32)
        self.point_count = np.zeros((n, n), np.uint32)
        self.last_update_s = np.full((n, n), np.nan, np.float64)
        self._strikes = np.zeros((n, n), np.uint8)
        self._offset_ij = (0, 0)   # whole cells the origin has moved from the configured one
        self.shifts = 0
        self.last_stamp_s = float("-inf")
        self.revision = 0          # +1 per fused scan, so consumers can skip unchanged maps
        self.scans_fused = 0
        self.scans_rejected = 0

    @property
    def known(self) -> np.ndarray:
        return ~np.isnan(self.elevation)

    @property
    def origin_xy_m(self) -> tuple[float, float]:
        """Map-frame corner of cell (0, 0) now (the configured one until a rolling map moves)."""
        res = self.resolution_m
        return (self.config.origin_x_m + self._offset_ij[0] * res,
                self.config.origin_y_m + self._offset_ij[1] * res)

    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation.shape  # type: ignore[return-value]

    def state_layers(self) -> dict[str, np.ndarray]:
        """Every per-cell array of the map's state, by name (views): what a checkpoint stores."""
        return {"elevation": self.elevation, "variance": self.variance, "known": self.known,
                "observation_count": self.observation_count, "point_count": self.point_count,
                "last_update_s": self.last_update_s, "strikes": self._strikes}

    def restore_layers(self, layers: dict[str, np.ndarray], scans_fused: int = 0,
                       offset_ij: tuple[int, int] = (0, 0)) -> None:
        """Take a checkpoint's layers (as state_layers names them; ``known`` follows elevation)
        and its origin, ``offset_ij`` whole cells from the configured one.

        The newest fused stamp is not restored: after a restart the clock may have begun again
        (a resumed run restarts the sim at t = 0), and the out-of-order test would reject every scan.
        """
        for name, arr in self.state_layers().items():
            if name != "known":
                arr[...] = layers[name]
        self.scans_fused = int(scans_fused)
        self._offset_ij = (int(offset_ij[0]), int(offset_ij[1]))
        self.last_stamp_s = float("-inf")
        self.revision += 1

    def obstacle_layer(self, cfg: ObstacleConfig | None = None) -> np.ndarray:
        """int8 [j, i]: 100 obstacle, 0 free, -1 unknown (see layers.obstacle_grid)."""
        return obstacle_grid(self.elevation, self.resolution_m, cfg or ObstacleConfig())

    def fuse(self, points_sensor: np.ndarray, rotation: np.ndarray, translation: np.ndarray,
             stamp_s: float) -> FuseStats:
        """Fuse one scan: points (N, 3) in the sensor frame, sensor pose (R, t) in the map frame.

        Bad content (empty, non-finite pose, out-of-order stamp) is rejected in the returned
        stats and leaves the map untouched; a wrong array shape is a ValueError.
        """
        pts = np.asarray(points_sensor)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_sensor must have shape (N, 3), got {pts.shape}")
        rot = np.asarray(rotation, dtype=np.float64)
        trans = np.asarray(translation, dtype=np.float64).reshape(-1)
        stats = FuseStats(stamp_s=float(stamp_s), n_input=int(pts.shape[0]))
        reason = self._check_scan(pts, rot, trans, float(stamp_s))
        if reason:
            stats.rejected = reason
            self.scans_rejected += 1
            return stats
        cfg = self.config
        res = self.resolution_m
        n = cfg.cells
        if cfg.rolling:
            stats.shift_ij = self.move_to(float(trans[0]), float(trans[1]))
        origin_x, origin_y = self.origin_xy_m

        # no return: NaN/inf (velodyne_pointcloud) or exactly (0, 0, 0) (ouster-ros), whatever min_range_m is
        finite = np.isfinite(pts).all(axis=1)
        returned = finite & pts.any(axis=1)
        stats.n_nonfinite = int(pts.shape[0] - np.count_nonzero(finite))
        stats.n_no_return = int(pts.shape[0] - np.count_nonzero(returned))
        pts = pts[returned].astype(np.float32, copy=False)
        r2 = np.einsum("ij,ij->i", pts, pts)
        ok = (r2 >= cfg.min_range_m ** 2) & (r2 <= cfg.max_range_m ** 2)
        stats.n_out_of_range = int(pts.shape[0] - np.count_nonzero(ok))
        pts, r2 = pts[ok], r2[ok]
        world = pts @ rot.T.astype(np.float32) + trans.astype(np.float32)
        z = world[:, 2]
        ok = (z >= cfg.min_point_z_m) & (z <= trans[2] + cfg.max_height_above_sensor_m)
        stats.n_height_rejected = int(z.shape[0] - np.count_nonzero(ok))
        world, r2 = world[ok], r2[ok]
        fi = np.floor((world[:, 0] - origin_x) / res)
        fj = np.floor((world[:, 1] - origin_y) / res)
        ok = (fi >= 0) & (fi < n) & (fj >= 0) & (fj < n)
        stats.n_outside_map = int(fi.shape[0] - np.count_nonzero(ok))
        flat = fj[ok].astype(np.int64) * n + fi[ok].astype(np.int64)
        z, r2 = world[ok, 2], r2[ok]
        stats.n_used = int(flat.shape[0])
        if stats.n_used == 0:
            stats.rejected = "no usable points"
            self.scans_rejected += 1
            return stats

        cells, counts, meas, meas_var = self._cell_measurements(flat, z, r2)
        self._update_cells(cells, counts, meas, meas_var, float(trans[2]), float(stamp_s), stats)
        self.last_stamp_s = max(self.last_stamp_s, float(stamp_s))
        self.revision += 1
        self.scans_fused += 1
        ci, cj = cells % n, cells // n
        stats.dirty_ij = (int(ci.min()), int(cj.min()), int(ci.max()), int(cj.max()))
        return stats

    def _check_scan(self, pts: np.ndarray, rot: np.ndarray, trans: np.ndarray, stamp_s: float) -> str:
        if pts.shape[0] == 0:
            return "empty cloud"
        if not np.isfinite(stamp_s):
            return "non-finite stamp"
        if stamp_s < self.last_stamp_s - self.config.stamp_tolerance_s:
            return f"out-of-order stamp {stamp_s:.3f} s < newest fused {self.last_stamp_s:.3f} s"
        if not is_rotation(rot):
            return "sensor rotation is not a finite rotation matrix"
        if trans.shape != (3,) or not np.isfinite(trans).all():
            return "sensor translation is not a finite 3-vector"
        return ""

    def _cell_measurements(self, flat: np.ndarray, z: np.ndarray, r2: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per touched cell: (flat index, point count, quantile z, its measurement variance)."""
        cfg = self.config
        zmin = float(z.min())
        span = float(z.max()) - zmin
        # One float64 key sorts by cell, then by z inside a cell (z scaled into [0, 0.5)).
        key = flat + (z - zmin) * (0.5 / (span + 1e-6))
        order = np.argsort(key, kind="stable")
        fs = flat[order]
        edge = np.empty(fs.shape[0], bool)
        edge[0] = True
        np.not_equal(fs[1:], fs[:-1], out=edge[1:])
        starts = np.flatnonzero(edge)
        counts = np.diff(np.append(starts, fs.shape[0]))
        pick = order[starts + np.floor(cfg.cell_height_quantile * (counts - 1)).astype(np.int64)]
        meas_var = cfg.sensor_noise_k * r2[pick] + cfg.sensor_noise_floor_m2
        return fs[starts], counts, z[pick].astype(np.float64), meas_var.astype(np.float64)

    def _update_cells(self, cells: np.ndarray, counts: np.ndarray, meas: np.ndarray,
                      meas_var: np.ndarray, sensor_z: float, stamp_s: float, stats: FuseStats) -> None:
        cfg = self.config
        elev = self.elevation.reshape(-1)
        var = self.variance.reshape(-1)
        strikes = self._strikes.reshape(-1)
        h = elev[cells].astype(np.float64)
        v = var[cells].astype(np.float64)
        new = np.isnan(h)
        d = meas - h
        s = v + meas_var
        within = ~new & (d * d <= cfg.mahalanobis_gate ** 2 * s)
        raised = ~new & ~within & (d > 0)
        lower = ~new & ~within & (d < 0)
        contradicts = lower & (sensor_z > h)
        strike = strikes[cells].astype(np.int64) + contradicts
        reset = contradicts & (strike >= cfg.reset_after_strikes)
        overwrite = new | raised | reset

        gain = np.where(within, v / np.where(within, s, 1.0), 0.0)
        h_new = np.where(within, h + gain * d, h)
        v_new = np.where(within, np.maximum(v * (1.0 - gain), cfg.min_variance_m2), v)
        h_new = np.where(overwrite, meas, h_new)
        v_new = np.where(overwrite, meas_var, v_new)
        strike = np.where(within | overwrite, 0, np.minimum(strike, 255))
        updated = within | overwrite

        elev[cells] = h_new
        var[cells] = v_new
        strikes[cells] = strike
        up = cells[updated]
        self.observation_count.reshape(-1)[up] += 1
        self.last_update_s.reshape(-1)[up] = stamp_s
        self.point_count.reshape(-1)[cells] += counts.astype(np.uint32)

        stats.n_cells = int(cells.shape[0])
        stats.n_cells_new = int(np.count_nonzero(new))
        stats.n_cells_fused = int(np.count_nonzero(within))
        stats.n_cells_raised = int(np.count_nonzero(raised))
        stats.n_cells_gated = int(np.count_nonzero(lower & ~reset))
        stats.n_cells_reset = int(np.count_nonzero(reset))

    def cell_of(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map-frame xy -> integer (i, j); may be outside [0, cells)."""
        res = self.resolution_m
        ox, oy = self.origin_xy_m
        i = np.floor((np.asarray(x_m) - ox) / res).astype(np.int64)
        j = np.floor((np.asarray(y_m) - oy) / res).astype(np.int64)
        return i, j

    def move_to(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Re-centre the square on (x, y) when it is more than rolling_threshold_m from the centre
        in x or y; returns the whole cells (di, dj) the origin moved by ((0, 0): it stayed)."""
        res, half = self.resolution_m, 0.5 * self.config.size_m
        ox, oy = self.origin_xy_m
        dx, dy = x_m - (ox + half), y_m - (oy + half)
        if not (np.isfinite(dx) and np.isfinite(dy)) or max(abs(dx), abs(dy)) <= self.config.rolling_threshold_m:
            return 0, 0
        di, dj = int(round(dx / res)), int(round(dy / res))
        self.shift(di, dj)
        return di, dj

    def shift(self, di: int, dj: int) -> None:
        """Move the origin by (di, dj) whole cells: cells that overlap keep their state in every
        layer, cells that fall off are dropped, cells that come in are unknown."""
        if di == 0 and dj == 0:
            return
        for name, arr in self.state_layers().items():
            if name != "known":   # derived from elevation
                shift_in_place(arr, di, dj, UNKNOWN_CELL[name])
        self._offset_ij = (self._offset_ij[0] + int(di), self._offset_ij[1] + int(dj))
        self.shifts += 1
        self.revision += 1
