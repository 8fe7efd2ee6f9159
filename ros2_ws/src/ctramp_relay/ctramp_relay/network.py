"""The team's radio: positions, trajectories, range gates and every directed link."""
from __future__ import annotations

import itertools
import math
from typing import Iterable, Sequence

import numpy as np

from .config import RadioConfig
from .link import ABANDONED, DELIVERED, PENDING, RadioLink, Transmission
from .range_gate import RangeGate
from .trajectory_store import StoreResult, TrajectoryStore


def incarnation_sequence_base(wall_time_s: float) -> int:
    """First sequence of a relay started at wall_time_s (seconds since the Unix epoch): its
    start time in microseconds.

    A link's sequence is then start_us + messages sent. A restarted relay numbers from above
    anything its previous run sent as long as that run sent less than one message per
    microsecond of its life (a relay ticks at a few Hz), so sequences keep increasing across
    restarts and receivers can still tell a source restart from a late message."""
    if not (math.isfinite(wall_time_s) and wall_time_s >= 0):
        raise ValueError(f"wall_time_s must be finite and >= 0, got {wall_time_s}")
    return int(wall_time_s * 1e6)


class RadioNetwork:
    """Relays trajectories between every pair of robots while they are in range.

    Distances are planar (x, y), like the thesis's 2D trajectories. A robot whose
    position is unknown is out of range of everyone.
    """

    def __init__(self, robot_ids: Iterable[str], config: RadioConfig | None = None, sequence_base: int = 0) -> None:
        """sequence_base: every link numbers its messages from here. The relay node passes
        ``incarnation_sequence_base()``, so that a restarted relay's messages still carry higher
        sequences than everything its previous run sent, and receivers keep telling a source
        restart (a newer message with fewer points) from a late one."""
        if not 0 <= int(sequence_base) < 2 ** 63:
            raise ValueError(f"sequence_base must be in [0, 2**63), got {sequence_base}")
        self.robot_ids = list(robot_ids)
        if len(self.robot_ids) < 2:
            raise ValueError(f"robot_ids needs at least two robots, got {self.robot_ids}")
        if len(set(self.robot_ids)) != len(self.robot_ids) or any(not r for r in self.robot_ids):
            raise ValueError(f"robot_ids must be unique and non-empty, got {self.robot_ids}")
        self.config = config or RadioConfig()
        self.stores = {r: TrajectoryStore(r, self.config.max_trajectory_points) for r in self.robot_ids}
        self.positions: dict[str, tuple[float, float]] = {}
        self.gates = {pair: RangeGate(self.config.comm_range_m, self.config.hysteresis_m)
                      for pair in itertools.combinations(self.robot_ids, 2)}
        self.links = {(s, d): RadioLink(s, d, self.config, int(sequence_base))
                      for s, d in itertools.permutations(self.robot_ids, 2)}

    def reconfigure(self, config: RadioConfig) -> None:
        """Take a new config at once (a live parameter change): range gates, fault model, chunking.

        ValueError when a field that shapes the stored state changes (trajectory capacity,
        dropout, seed, accounting geometry, frame): those are fixed for the network's life."""
        fixed = ("max_trajectory_points", "dropout_segments_frac", "dropout_probability", "dropout_block_points",
                 "heightmap_width_cells", "heightmap_height_cells", "heightmap_layers", "frame_id", "seed")
        changed = [f for f in fixed if getattr(config, f) != getattr(self.config, f)]
        if changed:
            raise ValueError(f"{', '.join(changed)} cannot change while the relay runs")
        self.config = config
        for gate in self.gates.values():
            gate.comm_range_m, gate.hysteresis_m = config.comm_range_m, config.hysteresis_m
        for link in self.links.values():
            link.reconfigure(config)

    # --- inputs ---------------------------------------------------------------
    def update_position(self, robot_id: str, x: float, y: float) -> str:
        """Record a robot's position; returns a rejection reason or ""."""
        if robot_id not in self.stores:
            return f"unknown robot id {robot_id!r}"
        if not (math.isfinite(x) and math.isfinite(y)):
            return f"non-finite position ({x}, {y}) for {robot_id}"
        self.positions[robot_id] = (float(x), float(y))
        return ""

    def update_trajectory(
        self,
        robot_id: str,
        first_index: int,
        stamps: Sequence[float] | np.ndarray | None,
        x: Sequence[float] | np.ndarray,
        y: Sequence[float] | np.ndarray,
        z: Sequence[float] | np.ndarray | None = None,
        claimed_robot_id: str = "",
    ) -> StoreResult:
        """Take a robot's own trajectory (from its topic); claimed_robot_id is the
        message's robot_id field, which must be empty or match the topic's robot."""
        if robot_id not in self.stores:
            return StoreResult(False, reason=f"unknown robot id {robot_id!r}")
        if claimed_robot_id and claimed_robot_id != robot_id:
            return StoreResult(False, reason=f"robot_id {claimed_robot_id!r} in a message on {robot_id}'s topic")
        return self.stores[robot_id].update(first_index, stamps, x, y, z)

    def resync(self, destination: str) -> int:
        """destination's receiver restarted: resend it every peer's whole trajectory (within the
        range rules, on the next ticks). Returns the number of points that will go again."""
        if destination not in self.stores:
            raise KeyError(f"unknown robot id {destination!r}")
        return sum(link.resync() for (_, dst), link in self.links.items() if dst == destination)

    # --- the radio ----------------------------------------------------------
    def distance_m(self, a: str, b: str) -> float | None:
        pa, pb = self.positions.get(a), self.positions.get(b)
        if pa is None or pb is None:
            return None
        return math.hypot(pa[0] - pb[0], pa[1] - pb[1])

    def in_range(self, a: str, b: str) -> bool:
        pair = (a, b) if (a, b) in self.gates else (b, a)
        return self.gates[pair].is_open

    def tick(self, now_s: float, listening: Iterable[str] | None = None) -> list[Transmission]:
        """Update the range gates and every link at time now_s; returns the
        transmissions that reach their destination now (publish each on
        /<destination_robot_id>/peer_trajectories).

        ``listening``: the robots whose receiver is up (None = all). A link to a robot that
        is not listening behaves as out of range, so nothing is counted as delivered to a
        receiver that has not started yet (it gets everything at its first contact)."""
        for (a, b), gate in self.gates.items():
            gate.update(self.distance_m(a, b))
        up = None if listening is None else set(listening)
        arrived: list[Transmission] = []
        for (src, dst), link in self.links.items():
            is_open = self.in_range(src, dst) and (up is None or dst in up)
            arrived.extend(link.step(now_s, self.stores[src], is_open))
        return arrived

    # --- accounting -----------------------------------------------------------
    def link_report(self, src: str, dst: str) -> dict[str, float | int | bool | str]:
        """Flat per-link figures for logging and diagnostics."""
        link = self.links[(src, dst)]
        s = link.stats
        d = self.distance_m(src, dst)
        ratio = s.heightmap_equivalent_bytes / s.bytes_sent if s.bytes_sent else 0.0
        return {
            "in_range": self.in_range(src, dst),
            "distance_m": round(d, 3) if d is not None else float("nan"),
            "source_points": self.stores[src].length,
            "points_delivered_distinct": link.count(DELIVERED),
            "points_pending": link.count(PENDING),
            "points_abandoned": link.count(ABANDONED),
            "messages_in_flight": link.in_flight,
            "contacts": s.contacts,
            "messages_sent": s.messages_sent,
            "messages_dropped": s.messages_dropped,
            "messages_lost_out_of_range": s.messages_lost_out_of_range,
            "messages_delivered": s.messages_delivered,
            "points_sent": s.points_sent,
            "points_delivered": s.points_delivered,
            "bytes_sent_estimated": s.bytes_sent,
            "bytes_delivered_estimated": s.bytes_delivered,
            "send_events": s.send_events,
            "heightmap_equivalent_bytes": s.heightmap_equivalent_bytes,
            "heightmap_to_trajectory_ratio": round(ratio, 2),
            "resyncs": s.resyncs,
            "points_resent": s.points_resent,
        }
