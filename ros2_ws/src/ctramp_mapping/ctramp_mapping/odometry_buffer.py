"""Time-indexed buffer of poses (from odometry) with interpolation by stamp, plain numpy."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctramp_common.transforms import slerp


@dataclass(frozen=True)
class OdometryBufferConfig:
    capacity: int = 2000          # poses kept (about 40 s at 50 Hz)
    max_gap_s: float = 0.5        # never interpolate across a gap in odometry longer than this
    tolerance_s: float = 0.1      # how far outside [oldest, newest] a stamp may use the end pose

    def validate(self) -> None:
        if int(self.capacity) != self.capacity or self.capacity < 2:
            raise ValueError(f"OdometryBufferConfig.capacity must be an integer >= 2, got {self.capacity!r}")
        if not self.max_gap_s > 0:
            raise ValueError(f"OdometryBufferConfig.max_gap_s must be > 0, got {self.max_gap_s!r}")
        if not self.tolerance_s >= 0:
            raise ValueError(f"OdometryBufferConfig.tolerance_s must be >= 0, got {self.tolerance_s!r}")


def implausible_pose(stamp_s: float, now_s: float, max_ahead_s: float, position: np.ndarray,
                     map_min_xy: tuple[float, float], map_size_m: float) -> str:
    """Why an odometry pose must not enter the buffer, or ''.

    One pose stamped far in the future would make every later (true) pose "out of order", and one
    absurd position would stay in the trajectory for good, so both are refused up front: stamps
    more than max_ahead_s ahead of now_s (skipped while the clock reads 0 or max_ahead_s is 0) and
    positions more than one map edge outside the map."""
    if max_ahead_s > 0 and now_s > 0 and np.isfinite(stamp_s) and stamp_s - now_s > max_ahead_s:
        return f"stamp {stamp_s:.3f} s is {stamp_s - now_s:.1f} s ahead of the clock ({now_s:.3f} s)"
    x, y = float(position[0]), float(position[1])
    lo_x, lo_y = map_min_xy[0] - map_size_m, map_min_xy[1] - map_size_m
    hi_x, hi_y = map_min_xy[0] + 2 * map_size_m, map_min_xy[1] + 2 * map_size_m
    if np.isfinite([x, y]).all() and not (lo_x <= x <= hi_x and lo_y <= y <= hi_y):
        return f"position ({x:.4g}, {y:.4g}) m is more than a map edge ({map_size_m:g} m) outside the map"
    return ""


@dataclass(frozen=True)
class PoseLookup:
    """Result of a lookup: position (3,) and quaternion (x, y, z, w) or a reason it failed."""
    position: np.ndarray | None
    quaternion: np.ndarray | None
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.position is not None


class OdometryBuffer:
    """Ring of (stamp, position, quaternion); stamps strictly increase (older ones are refused)."""

    def __init__(self, config: OdometryBufferConfig | None = None) -> None:
        self.config = config or OdometryBufferConfig()
        self.config.validate()
        cap = self.config.capacity
        self._stamps = np.empty(cap, np.float64)
        self._pos = np.empty((cap, 3), np.float64)
        self._quat = np.empty((cap, 4), np.float64)
        self._start = 0      # index of the oldest sample
        self._size = 0
        self.rejected = 0

    def __len__(self) -> int:
        return self._size

    @property
    def newest_stamp_s(self) -> float:
        return float(self._stamps[(self._start + self._size - 1) % self.config.capacity]) if self._size else float("-inf")

    def add(self, stamp_s: float, position: np.ndarray, quaternion_xyzw: np.ndarray) -> str:
        """Append a pose; returns '' or why it was refused (non-finite, not newer than the newest)."""
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        q = np.asarray(quaternion_xyzw, dtype=np.float64).reshape(-1)
        reason = ""
        if p.shape != (3,) or q.shape != (4,) or not (np.isfinite(p).all() and np.isfinite(q).all()):
            reason = "non-finite or malformed pose"
        elif not np.isfinite(stamp_s):
            reason = "non-finite stamp"
        elif not np.linalg.norm(q) > 1e-6:
            reason = "zero quaternion"
        elif stamp_s <= self.newest_stamp_s:
            reason = f"out-of-order stamp {stamp_s:.3f} s <= newest {self.newest_stamp_s:.3f} s"
        if reason:
            self.rejected += 1
            return reason
        cap = self.config.capacity
        k = (self._start + self._size) % cap
        if self._size == cap:
            self._start = (self._start + 1) % cap
        else:
            self._size += 1
        self._stamps[k] = stamp_s
        self._pos[k] = p
        self._quat[k] = q / np.linalg.norm(q)
        return ""

    def drop_after(self, stamp_s: float) -> int:
        """Forget the poses stamped after stamp_s; returns how many. A pose accepted before the
        clock was known (nothing to judge its stamp against) may turn out far in the future once it
        runs: without this, every true pose after it would be refused as out of order."""
        n = int((self._ordered(self._stamps) > stamp_s).sum())
        self._size -= n
        return n

    def _ordered(self, arr: np.ndarray) -> np.ndarray:
        return np.roll(arr, -self._start, axis=0)[: self._size]

    def lookup(self, stamp_s: float) -> PoseLookup:
        """Pose at stamp_s: interpolated between neighbours no more than max_gap_s apart."""
        if self._size == 0:
            return PoseLookup(None, None, "no odometry received yet")
        if not np.isfinite(stamp_s):
            return PoseLookup(None, None, "non-finite stamp")
        stamps = self._ordered(self._stamps)
        tol = self.config.tolerance_s
        if stamp_s <= stamps[0] or stamp_s >= stamps[-1]:
            end = 0 if stamp_s <= stamps[0] else self._size - 1
            if abs(stamp_s - stamps[end]) > tol:
                where = "before the oldest" if end == 0 else "after the newest"
                return PoseLookup(None, None, f"stamp {stamp_s:.3f} s is {where} odometry "
                                  f"({stamps[end]:.3f} s) by more than {tol} s")
            k = (self._start + end) % self.config.capacity
            return PoseLookup(self._pos[k].copy(), self._quat[k].copy())
        hi = int(np.searchsorted(stamps, stamp_s, side="right"))
        lo = hi - 1
        gap = stamps[hi] - stamps[lo]
        if gap > self.config.max_gap_s:
            return PoseLookup(None, None, f"odometry gap of {gap:.3f} s around stamp {stamp_s:.3f} s")
        a = (stamp_s - stamps[lo]) / gap
        cap = self.config.capacity
        klo, khi = (self._start + lo) % cap, (self._start + hi) % cap
        pos = (1 - a) * self._pos[klo] + a * self._pos[khi]
        return PoseLookup(pos, slerp(self._quat[klo], self._quat[khi], a))
