"""Communication range gate with hysteresis for one robot pair."""
from __future__ import annotations

import math


class RangeGate:
    """Open at distance <= comm_range_m, closed again only at > comm_range_m + hysteresis_m.

    The hysteresis keeps a pair that hovers at the range edge from flapping
    open/closed on odometry noise. An unknown (None or NaN) distance closes it.
    """

    def __init__(self, comm_range_m: float, hysteresis_m: float) -> None:
        self.comm_range_m = comm_range_m
        self.hysteresis_m = hysteresis_m
        self.is_open = False
        self.openings = 0

    def update(self, distance_m: float | None) -> bool:
        """Feed the current distance; returns whether the link is open now."""
        if distance_m is None or not math.isfinite(distance_m):
            self.is_open = False
        elif self.is_open:
            self.is_open = distance_m <= self.comm_range_m + self.hysteresis_m
        elif distance_m <= self.comm_range_m:
            self.is_open = True
            self.openings += 1
        return self.is_open
