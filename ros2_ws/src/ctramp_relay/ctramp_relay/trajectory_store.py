"""The relay's copy of each robot's own trajectory (what the radio can send)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class StoreResult:
    accepted: bool
    new_points: int = 0
    reason: str = ""
    reset: bool = False


def _as_array(values: Sequence[float] | np.ndarray | None, dtype: type) -> np.ndarray:
    if values is None:
        return np.empty(0, dtype=dtype)
    return np.asarray(values, dtype=dtype).reshape(-1)


def check_points(
    stamps: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray, max_points: int, first_index: int = 0
) -> str:
    """Reason the point arrays are malformed, or "" when they are fine.

    stamps and z may be empty (absent); otherwise every array has len(x) values. Reasons read
    "<category>: <detail>", so callers can count rejections by the text before the colon.
    Shared by the relay's TrajectoryStore and the receivers' PeerTrajectoryReceiver.
    """
    n = x.size
    if n == 0:
        return "empty segment: 0 points"
    if y.size != n:
        return f"length mismatch: x has {n} values, y {y.size}"
    if z.size not in (0, n):
        return f"length mismatch: z has {z.size} values for {n} points"
    if stamps.size not in (0, n):
        return f"length mismatch: stamps has {stamps.size} values for {n} points"
    if first_index < 0:
        return f"negative first_index: {first_index}"
    if first_index + n > max_points:
        return f"absurd length: points up to index {first_index + n} exceed the limit of {max_points}"
    for name, arr in (("x", x), ("y", y), ("z", z), ("stamps", stamps)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            return (f"non-finite point: {name}[{first_index + int(bad[0])}] is {arr[bad[0]]} "
                    f"({bad.size} bad values)")
    return ""


class TrajectoryStore:
    """Append-only trajectory of one robot, fed by its /robotN/trajectory topic.

    A message with first_index 0 replaces the held trajectory; a shorter one (or
    one that switches between planar and 3D) means the robot restarted its
    recording: ``generation`` increments and links start over with a full send.
    A message with first_index > 0 must continue or overlap the held points.
    Rejected messages leave the held trajectory untouched.
    """

    def __init__(self, robot_id: str, max_points: int) -> None:
        self.robot_id = robot_id
        self.max_points = max_points
        self.generation = 0
        self.length = 0
        self.has_z = False
        self.has_stamps = True
        self._stamps = np.empty(0, dtype=np.float64)
        self._xyz = np.empty((0, 3), dtype=np.float32)

    @property
    def stamps(self) -> np.ndarray:
        return self._stamps[: self.length]

    @property
    def xyz(self) -> np.ndarray:
        return self._xyz[: self.length]

    def _reserve(self, n: int) -> None:
        if n <= self._xyz.shape[0]:
            return
        cap = max(n, 2 * self._xyz.shape[0], 256)
        xyz = np.zeros((cap, 3), dtype=np.float32)
        stamps = np.zeros(cap, dtype=np.float64)
        xyz[: self.length] = self._xyz[: self.length]
        stamps[: self.length] = self._stamps[: self.length]
        self._xyz, self._stamps = xyz, stamps

    def update(
        self,
        first_index: int,
        stamps: Sequence[float] | np.ndarray | None,
        x: Sequence[float] | np.ndarray,
        y: Sequence[float] | np.ndarray,
        z: Sequence[float] | np.ndarray | None = None,
    ) -> StoreResult:
        s, xa, ya, za = (_as_array(stamps, np.float64), _as_array(x, np.float32),
                         _as_array(y, np.float32), _as_array(z, np.float32))
        reason = check_points(s, xa, ya, za, self.max_points, int(first_index))
        if reason:
            return StoreResult(False, reason=reason)
        n = xa.size
        has_z, has_stamps = za.size == n, s.size == n
        reset = False
        if first_index == 0:
            reset = self.length > 0 and (n < self.length or has_z != self.has_z or has_stamps != self.has_stamps)
            old_length = 0 if reset else self.length
            if reset:
                self.generation += 1
            self.length = 0
        else:
            if first_index > self.length:
                return StoreResult(False, reason=f"gap: segment starts at index {first_index} "
                                               f"but only {self.length} points are held")
            if has_z != self.has_z or has_stamps != self.has_stamps:
                return StoreResult(False, reason="segment's z/stamps presence differs from the held trajectory")
            old_length = self.length
        end = first_index + n
        self._reserve(end)
        self._xyz[first_index:end, 0] = xa
        self._xyz[first_index:end, 1] = ya
        self._xyz[first_index:end, 2] = za if has_z else 0.0
        self._stamps[first_index:end] = s if has_stamps else np.nan
        self.length = max(end, old_length)
        self.has_z, self.has_stamps = has_z, has_stamps
        return StoreResult(True, new_points=max(0, self.length - old_length), reset=reset)
