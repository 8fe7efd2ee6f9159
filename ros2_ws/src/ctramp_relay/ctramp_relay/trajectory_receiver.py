"""Reassembles each peer's trajectory from ctramp_msgs/PeerTrajectoryUpdate deliveries.

Plain numpy, no rclpy: ``add`` takes the message's fields; ``add_msg`` takes any
object shaped like a PeerTrajectoryUpdate. Points are keyed by their index in the
peer's full trajectory (segment.first_index + k), so duplicates, reordering, late
arrivals and gaps are harmless and no point is counted twice. A peer's points
live in one array with a ``known`` mask: the longest contiguous prefix is what
the predictor normally uses; everything known (with the mask) is there for
models trained on segmented trajectories.

An update with a newer sequence than any seen from that peer whose total_points
is below the highest index held means the peer restarted its recording: its
trajectory is replaced (reason "reset"); this works when the restarted
trajectory arrives in several chunks too. Rejections are counted in
``rejections`` by reason (the text before the first colon).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from ctramp_relay.trajectory_store import check_points

DEFAULT_MAX_POINTS = 100_000


@dataclass(frozen=True)
class AddResult:
    accepted: bool
    new_points: int = 0  # indices that became known with this update
    reason: str = ""  # why it was rejected, or a note ("duplicate", "reset") when accepted


@dataclass
class _Peer:
    has_z: bool
    xyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.float32))
    stamps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float64))
    known: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    extent: int = 0  # 1 + highest known index
    prefix: int = 0  # length of the contiguous known prefix
    known_count: int = 0
    total_points: int = 0  # largest total the source advertised
    version: int = 0
    last_sequence: int = -1
    duplicates: int = 0

    def reserve(self, n: int) -> None:
        if n <= self.known.size:
            return
        cap = max(n, 2 * self.known.size, 256)
        xyz = np.full((cap, 3), np.nan, dtype=np.float32)
        stamps = np.full(cap, np.nan, dtype=np.float64)
        known = np.zeros(cap, dtype=bool)
        xyz[: self.extent], stamps[: self.extent], known[: self.extent] = (
            self.xyz[: self.extent], self.stamps[: self.extent], self.known[: self.extent])
        self.xyz, self.stamps, self.known = xyz, stamps, known


def _array(values: Sequence[float] | np.ndarray | None, dtype: type) -> np.ndarray:
    if values is None:
        return np.empty(0, dtype=dtype)
    return np.asarray(values, dtype=dtype).reshape(-1)


class PeerTrajectoryReceiver:
    """Per-peer trajectory reassembly with input validation.

    allowed_peers: whitelist of source robot ids (None = anyone but self_id).
    self_id: this robot; updates from it, or addressed to another robot, are rejected.
    """

    def __init__(
        self,
        allowed_peers: Iterable[str] | None = None,
        self_id: str | None = None,
        max_points: int = DEFAULT_MAX_POINTS,
    ) -> None:
        self.allowed_peers = None if allowed_peers is None else frozenset(allowed_peers)
        self.self_id = self_id
        self.max_points = int(max_points)
        self.rejections: dict[str, int] = {}
        self._peers: dict[str, _Peer] = {}

    # --- input ------------------------------------------------------------------
    def add(
        self,
        source_robot_id: str,
        first_index: int,
        x: Sequence[float] | np.ndarray,
        y: Sequence[float] | np.ndarray,
        z: Sequence[float] | np.ndarray | None = None,
        stamps: Sequence[float] | np.ndarray | None = None,
        total_points: int | None = None,
        full: bool = False,
        sequence: int | None = None,
        destination_robot_id: str | None = None,
    ) -> AddResult:
        """Merge one update; never raises on bad input, returns the reason instead."""
        xa, ya, za, sa = (_array(x, np.float32), _array(y, np.float32),
                          _array(z, np.float32), _array(stamps, np.float64))
        reason = self._check(source_robot_id, int(first_index), xa, ya, za, sa, total_points, destination_robot_id)
        if reason:
            return self._reject(reason)
        n, first = xa.size, int(first_index)
        has_z = za.size == n
        peer = self._peers.get(source_robot_id)
        note = ""
        # Trajectories only grow, so a newer update advertising fewer points than are
        # held means the source restarted its recording. Without a sequence a short
        # update may just be late: keep what is held.
        newer = sequence is not None and peer is not None and sequence > peer.last_sequence
        shrunk = total_points is not None and peer is not None and total_points < peer.extent
        if newer and (shrunk or (full and has_z != peer.has_z)):
            peer = None
            note = "reset"
        elif peer is not None and has_z != peer.has_z:
            return self._reject(f"z mismatch: peer {source_robot_id}'s trajectory is "
                                f"{'3D' if peer.has_z else 'planar'} but this segment is not")
        if peer is None:
            old_version = self._peers[source_robot_id].version if source_robot_id in self._peers else 0
            peer = _Peer(has_z=has_z, version=old_version + (1 if note else 0))
            self._peers[source_robot_id] = peer
        if sequence is not None:
            peer.last_sequence = max(peer.last_sequence, int(sequence))
        if total_points is not None:
            peer.total_points = max(peer.total_points, int(total_points))
        end = first + n
        peer.reserve(end)
        fresh = ~peer.known[first:end]
        new_points = int(np.count_nonzero(fresh))
        if new_points == 0:
            peer.duplicates += 1
            return AddResult(True, 0, note or "duplicate")
        idx = np.flatnonzero(fresh) + first
        peer.xyz[idx, 0] = xa[fresh]
        peer.xyz[idx, 1] = ya[fresh]
        if has_z:
            peer.xyz[idx, 2] = za[fresh]
        if sa.size == n:
            peer.stamps[idx] = sa[fresh]
        peer.known[idx] = True
        peer.known_count += new_points
        peer.extent = max(peer.extent, end)
        peer.total_points = max(peer.total_points, peer.extent)
        if first <= peer.prefix < end:
            unknown = np.flatnonzero(~peer.known[peer.prefix: peer.extent])
            peer.prefix = peer.prefix + int(unknown[0]) if unknown.size else peer.extent
        peer.version += 1
        return AddResult(True, new_points, note)

    def add_msg(self, msg: Any) -> AddResult:
        """Merge a ctramp_msgs/PeerTrajectoryUpdate (or anything with its attributes)."""
        try:
            seg = msg.segment
            fields = dict(source_robot_id=msg.source_robot_id, first_index=int(seg.first_index),
                          x=seg.x, y=seg.y, z=seg.z, stamps=seg.stamps, total_points=int(msg.total_points),
                          full=bool(msg.full), sequence=int(msg.sequence),
                          destination_robot_id=msg.destination_robot_id)
        except (AttributeError, TypeError, ValueError) as exc:
            return self._reject(f"malformed message: {exc}")
        if seg.robot_id and seg.robot_id != msg.source_robot_id:
            return self._reject(f"segment robot_id mismatch: {seg.robot_id!r} vs source_robot_id "
                                f"{msg.source_robot_id!r}")
        return self.add(**fields)

    def _reject(self, reason: str) -> AddResult:
        key = reason.split(":")[0]
        self.rejections[key] = self.rejections.get(key, 0) + 1
        return AddResult(False, 0, reason)

    def _check(self, source: str, first: int, x: np.ndarray, y: np.ndarray, z: np.ndarray,
               stamps: np.ndarray, total_points: int | None, destination: str | None) -> str:
        if not source:
            return "empty source_robot_id"
        if self.self_id is not None and source == self.self_id:
            return f"update from self: source_robot_id is this robot ({source!r})"
        if self.allowed_peers is not None and source not in self.allowed_peers:
            return f"unknown robot id: {source!r} is not in {sorted(self.allowed_peers)}"
        if destination and self.self_id is not None and destination != self.self_id:
            return f"wrong destination: addressed to {destination!r}, this is {self.self_id!r}"
        n = x.size
        if total_points is not None and total_points > self.max_points:
            return f"absurd length: total_points {total_points} exceeds {self.max_points}"
        if total_points is not None and n and first >= 0 and total_points < first + n:
            return f"inconsistent total_points: {total_points} < segment end {first + n}"
        return check_points(stamps, x, y, z, self.max_points, first)

    # --- queries ------------------------------------------------------------------
    def peers(self) -> list[str]:
        return sorted(self._peers)

    def _peer(self, peer: str) -> _Peer | None:
        return self._peers.get(peer)

    def trajectory(self, peer: str) -> np.ndarray:
        """The longest contiguous known prefix, (N, 2) or (N, 3) float32 (a copy)."""
        p = self._peer(peer)
        if p is None:
            return np.zeros((0, 2), dtype=np.float32)
        return p.xyz[: p.prefix, : 3 if p.has_z else 2].copy()

    def stamps(self, peer: str) -> np.ndarray:
        """Stamps of the contiguous prefix (NaN where the source sent none)."""
        p = self._peer(peer)
        return np.zeros(0) if p is None else p.stamps[: p.prefix].copy()

    def all_points(self, peer: str) -> tuple[np.ndarray, np.ndarray]:
        """(points (M, 2|3) with NaN at unknown indices, known mask (M,)), M = 1 + highest known index."""
        p = self._peer(peer)
        if p is None:
            return np.zeros((0, 2), dtype=np.float32), np.zeros(0, dtype=bool)
        return p.xyz[: p.extent, : 3 if p.has_z else 2].copy(), p.known[: p.extent].copy()

    def gaps(self, peer: str) -> list[tuple[int, int]]:
        """Missing [start, end) index ranges below the highest known index."""
        p = self._peer(peer)
        if p is None:
            return []
        missing = np.flatnonzero(~p.known[: p.extent])
        if missing.size == 0:
            return []
        breaks = np.flatnonzero(np.diff(missing) != 1)
        starts = np.concatenate(([missing[0]], missing[breaks + 1]))
        ends = np.concatenate((missing[breaks], [missing[-1]])) + 1
        return list(zip(starts.tolist(), ends.tolist()))

    def version(self, peer: str) -> int:
        """Increments whenever the peer's trajectory gains points (or is reset); 0 = nothing yet."""
        p = self._peer(peer)
        return 0 if p is None else p.version

    def contiguous_length(self, peer: str) -> int:
        p = self._peer(peer)
        return 0 if p is None else p.prefix

    def known_count(self, peer: str) -> int:
        p = self._peer(peer)
        return 0 if p is None else p.known_count

    def total_points(self, peer: str) -> int:
        """Length of the peer's full trajectory as last advertised (>= known extent)."""
        p = self._peer(peer)
        return 0 if p is None else p.total_points

    def is_complete(self, peer: str) -> bool:
        p = self._peer(peer)
        return p is not None and p.prefix > 0 and p.prefix == p.total_points

    def reset(self, peer: str) -> None:
        self._peers.pop(peer, None)
