"""What each robot of a team has heard from each peer, through the relay's radio model.

``PeerRadio`` wraps ctramp_relay.RadioNetwork (the live relay's code: a range gate with
hysteresis per pair, an acknowledged link per direction whose messages are lost with
``drop_probability`` and resent on the next tick) and keeps, per (destination, source), the
trajectory points that arrived, when they last arrived, and the source's elevation map as of
the last map delivery. Maps go only over an open link; each delivery is lost with the same
``link_loss`` (no resend: the next share is the retry). Plain numpy, no ROS.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ctramp_mapping.trajectory_recorder import TrajectoryRecorder
from ctramp_relay.config import RadioConfig
from ctramp_relay.network import RadioNetwork

DEFAULT_COMM_RANGE_M = RadioConfig.comm_range_m


def check_link(comm_range_m: float, link_loss: float) -> None:
    """ValueError naming the radio setting that is out of range."""
    if not (math.isfinite(comm_range_m) and comm_range_m > 0.0):
        raise ValueError(f"comm range must be a finite number of metres > 0, got {comm_range_m}")
    if not (math.isfinite(link_loss) and 0.0 <= link_loss <= 1.0):
        raise ValueError(f"link loss must be in [0, 1], got {link_loss}")


class PeerRadio:
    def __init__(self, robot_ids: Sequence[str], comm_range_m: float = DEFAULT_COMM_RANGE_M,
                 link_loss: float = 0.0, seed: int = 0) -> None:
        check_link(comm_range_m, link_loss)
        self.ids = list(robot_ids)
        self.comm_range_m, self.link_loss = float(comm_range_m), float(link_loss)
        self.net = RadioNetwork(self.ids, RadioConfig(comm_range_m=comm_range_m, drop_probability=link_loss,
                                                      seed=int(seed) % (2 ** 31)))
        pairs = [(d, s) for d in self.ids for s in self.ids if d != s]
        self.points: dict[tuple[str, str], np.ndarray] = {p: np.zeros((0, 2)) for p in pairs}
        self.maps: dict[tuple[str, str], np.ndarray | None] = {p: None for p in pairs}
        self.heard_at_s: dict[tuple[str, str], float] = {p: -math.inf for p in pairs}
        self.bytes_delivered = {d: 0 for d in self.ids}   # trajectory wire bytes that reached each robot
        self._map_rng = np.random.default_rng([int(seed) % (2 ** 31), 0x3A9])

    def tick(self, t_s: float, positions_xy: Sequence[Sequence[float]],
             trajectories: Sequence[TrajectoryRecorder] | None) -> int:
        """Positions (and, unless None, every robot's whole trajectory) in, deliveries stored;
        returns the trajectory wire bytes delivered on this tick."""
        for rid, xy in zip(self.ids, positions_xy):
            self.net.update_position(rid, float(xy[0]), float(xy[1]))
        if trajectories is None:
            self.net.tick(t_s)  # range gates only
            return 0
        for rid, traj in zip(self.ids, trajectories):
            xyz = traj.xyz
            self.net.update_trajectory(rid, 0, traj.stamps, xyz[:, 0], xyz[:, 1])
        sent = 0
        for tx in self.net.tick(t_s):
            pair = (tx.destination_robot_id, tx.source_robot_id)
            sent += tx.wire_bytes
            self.bytes_delivered[pair[0]] += tx.wire_bytes
            held = self.points[pair]
            pts = np.column_stack([tx.x, tx.y]).astype(np.float64)
            end = tx.first_index + len(pts)
            if end > len(held):
                grown = np.full((end, 2), np.nan)
                grown[:len(held)] = held
                held = grown
            held[tx.first_index:end] = pts
            self.points[pair] = held  # NaN rows (gaps) are ignored by the predictors
            self.heard_at_s[pair] = t_s
        return sent

    def share_maps(self, t_s: float, elevations: Sequence[np.ndarray], map_bytes: int) -> int:
        """Every open link sends its source's map now; returns the bytes sent (lost ones included)."""
        sent = 0
        by_id = dict(zip(self.ids, elevations))
        for (dst, src) in self.maps:
            if not self.net.in_range(dst, src):
                continue
            sent += map_bytes
            if self.link_loss > 0.0 and self._map_rng.random() < self.link_loss:
                continue
            self.maps[(dst, src)] = by_id[src].copy()
            self.heard_at_s[(dst, src)] = t_s
        return sent

    def sources(self, dst: str) -> list[str]:
        """dst's peers, the most recently heard first (it wins ties in the fusion rule, as the
        inference node orders peers by when they last grew); never heard ones last."""
        peers = [s for s in self.ids if s != dst]
        return sorted(peers, key=lambda s: -self.heard_at_s[(dst, s)])

    def heard_trajectories(self, dst: str) -> list[np.ndarray]:
        return [self.points[(dst, s)] for s in self.sources(dst)]

    def heard_maps(self, dst: str) -> list[np.ndarray | None]:
        return [self.maps[(dst, s)] for s in self.sources(dst)]

    def points_heard(self, dst: str) -> int:
        return sum(int(np.isfinite(p[:, 0]).sum()) for p in self.heard_trajectories(dst))

    def peers_heard(self, dst: str) -> int:
        """Peers from which dst holds at least one trajectory point."""
        return sum(int(np.isfinite(p[:, 0]).any()) for p in self.heard_trajectories(dst))

    def maps_heard(self, dst: str) -> int:
        return sum(m is not None for m in self.heard_maps(dst))
