"""When to predict a peer again: the inference node's per-peer prediction cache (no rclpy).

A prediction for one peer costs tens of milliseconds of CPU, and its inputs change all the time:
the observer's map at its publish rate (2 Hz), the peer's trajectory at every relay delivery
(5 Hz) while the two are in range. Predicting every peer again on every change costs, with five
peers in range, more CPU than the simulated LiDAR of the whole team (docs/performance.md). Yet a
prediction made a second ago, with the map it was made from, is almost the same: the fused output
puts the current observed cells over it anyway (ctramp_inference.fusion).

So a peer's prediction is reused until ``refresh_period_s`` (node clock: sim time under
use_sim_time) has passed since it was made, and only then made again if its inputs changed. A
peer seen for the first time, a map of another geometry, or a peer trajectory that shrank (the
peer restarted its recording) is predicted at once. ``refresh_period_s`` 0 predicts on every
change (the old behaviour).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Hashable


@dataclass
class _Entry:
    inputs: Hashable       # (map version, peer trajectory version) the prediction was made from
    geometry: Hashable     # map geometry it was made in
    n_points: int          # peer points it used
    made_s: float
    prediction: Any


class PeerPredictionCache:
    def __init__(self, refresh_period_s: float) -> None:
        if not (math.isfinite(refresh_period_s) and refresh_period_s >= 0):
            raise ValueError(f"refresh_period_s must be finite and >= 0, got {refresh_period_s}")
        self.refresh_period_s = float(refresh_period_s)
        self._entries: dict[str, _Entry] = {}
        self.reused = 0        # lookups answered from the cache with outdated inputs (held back)

    def lookup(self, peer: str, inputs: Hashable, geometry: Hashable, n_points: int, now_s: float) -> Any | None:
        """The cached prediction to use now, or None when the peer must be predicted."""
        e = self._entries.get(peer)
        if e is None or e.geometry != geometry or n_points < e.n_points:
            return None
        if e.inputs == inputs:
            return e.prediction
        if now_s - e.made_s < self.refresh_period_s and now_s >= e.made_s:   # a clock jumped back: predict
            self.reused += 1
            return e.prediction
        return None

    def store(self, peer: str, inputs: Hashable, geometry: Hashable, n_points: int, now_s: float,
              prediction: Any) -> None:
        self._entries[peer] = _Entry(inputs, geometry, int(n_points), float(now_s), prediction)

    def forget(self, peer: str) -> None:
        self._entries.pop(peer, None)

    def next_refresh_s(self, current_inputs: dict[str, Hashable]) -> float | None:
        """Earliest time at which a held-back peer (its inputs changed since it was predicted) is
        due again; None when every peer's prediction is current."""
        due = [e.made_s + self.refresh_period_s for peer, e in self._entries.items()
               if peer in current_inputs and e.inputs != current_inputs[peer]]
        return min(due) if due else None
