"""A robot's own trajectory from odometry, downsampled by travelled distance, plain numpy."""
from __future__ import annotations

import numpy as np


class TrajectoryRecorder:
    """Keeps the first pose and then every pose at least min_distance_m (in xy) from the last kept.

    Poses with non-finite values or stamps not newer than the last kept one are ignored and counted.
    """

    def __init__(self, min_distance_m: float = 0.1, initial_capacity: int = 1024) -> None:
        if not min_distance_m >= 0:
            raise ValueError(f"min_distance_m must be >= 0, got {min_distance_m!r}")
        self.min_distance_m = float(min_distance_m)
        self._stamps = np.empty(initial_capacity, np.float64)
        self._xyz = np.empty((initial_capacity, 3), np.float64)
        self._n = 0
        self.rejected = 0
        self.revision = 0   # +1 per kept point

    def __len__(self) -> int:
        return self._n

    def add(self, stamp_s: float, x_m: float, y_m: float, z_m: float = 0.0) -> bool:
        """Offer a pose; True when it was kept as a new trajectory point."""
        if not np.isfinite([stamp_s, x_m, y_m, z_m]).all():
            self.rejected += 1
            return False
        if self._n:
            if stamp_s <= self._stamps[self._n - 1]:
                self.rejected += 1
                return False
            dx = x_m - self._xyz[self._n - 1, 0]
            dy = y_m - self._xyz[self._n - 1, 1]
            if dx * dx + dy * dy < self.min_distance_m ** 2:
                return False
        if self._n == self._stamps.shape[0]:
            self._stamps = np.concatenate([self._stamps, np.empty_like(self._stamps)])
            self._xyz = np.concatenate([self._xyz, np.empty_like(self._xyz)])
        self._stamps[self._n] = stamp_s
        self._xyz[self._n] = (x_m, y_m, z_m)
        self._n += 1
        self.revision += 1
        return True

    def restore(self, stamps: np.ndarray, xyz: np.ndarray) -> None:
        """Replace the kept points (a checkpoint's, increasing stamps, (n, 3) points)."""
        n = int(np.asarray(stamps).shape[0])
        cap = max(n, 1024)
        self._stamps = np.empty(cap, np.float64)
        self._xyz = np.empty((cap, 3), np.float64)
        self._stamps[:n] = stamps
        self._xyz[:n] = xyz
        self._n = n
        self.revision += max(n, 1)

    def drop_after(self, stamp_s: float) -> int:
        """Forget the kept points stamped after stamp_s (see OdometryBuffer.drop_after); returns how many."""
        n = int((self.stamps > stamp_s).sum())
        if n:
            self._n -= n
            self.revision += 1
        return n

    def continue_at(self, stamp_s: float) -> float:
        """Shift every kept stamp so the trajectory ends before ``stamp_s``; returns the shift [s].

        After a restore the clock may have started again (a resumed run restarts the sim at 0 s):
        without the shift every new pose would be rejected as older than the restored ones.
        Order and spacing of the kept points stay as they were; 0.0 when no shift was needed."""
        if self._n == 0 or not np.isfinite(stamp_s) or stamp_s > self._stamps[self._n - 1]:
            return 0.0
        shift = float(stamp_s - self._stamps[self._n - 1] - 1e-3)
        self._stamps[: self._n] += shift
        self.revision += 1
        return shift

    @property
    def stamps(self) -> np.ndarray:
        return self._stamps[: self._n]

    @property
    def xyz(self) -> np.ndarray:
        """(n, 3) kept points, oldest first (a view: copy before keeping it)."""
        return self._xyz[: self._n]
