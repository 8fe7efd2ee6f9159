"""One directed radio link source -> destination: what to send, acks, faults, accounting.

Every point of the source trajectory has a state on this link:
PENDING (destination lacks it), IN_FLIGHT (sent, not dropped, not yet arrived),
DELIVERED (arrived: acknowledged) or ABANDONED (dropout: never sent). The drop
is simulated here, so the link behaves like an acknowledged radio whose ack
timeout is one tick: a dropped message leaves its points PENDING and they go
again on the next tick; a message still in flight when the link closes is lost
the same way. ``resync`` is for a destination that lost what it held (its receiver
restarted): every DELIVERED point becomes PENDING again and is resent under the same
range rules, counted in ``points_resent``. Nothing here reads a clock: ``step`` takes ``now_s``.
"""
from __future__ import annotations

import zlib
from collections import deque
from dataclasses import dataclass

import numpy as np

from .config import RadioConfig
from .trajectory_store import TrajectoryStore
from .wire import heightmap_bytes, peer_update_bytes

PENDING, IN_FLIGHT, DELIVERED, ABANDONED = 0, 1, 2, 3


def stable_hash(text: str) -> int:
    """Process-independent hash (Python's hash() of str is salted per process)."""
    return zlib.crc32(text.encode("utf-8"))


@dataclass(frozen=True)
class Transmission:
    """One PeerTrajectoryUpdate as the radio carries it (arrays are copies)."""

    source_robot_id: str
    destination_robot_id: str
    sequence: int
    total_points: int
    full: bool
    first_index: int
    stamps: np.ndarray  # (n,) float64, empty when the source has no stamps
    x: np.ndarray  # (n,) float32
    y: np.ndarray  # (n,) float32
    z: np.ndarray  # (n,) float32, empty for planar trajectories
    send_time_s: float
    deliver_at_s: float
    wire_bytes: int
    generation: int

    @property
    def n_points(self) -> int:
        return int(self.x.size)


@dataclass
class LinkStats:
    contacts: int = 0  # times the link opened
    messages_sent: int = 0  # transmissions, dropped ones included
    messages_dropped: int = 0
    messages_lost_out_of_range: int = 0  # in flight when the link closed
    messages_delivered: int = 0
    points_sent: int = 0  # resends counted again
    points_delivered: int = 0
    bytes_sent: int = 0  # estimated wire bytes of every transmission
    bytes_delivered: int = 0
    send_events: int = 0  # ticks on which the link transmitted anything
    heightmap_equivalent_bytes: int = 0  # one heightmap per send event
    resyncs: int = 0  # times the destination asked for everything again
    points_resent: int = 0  # points sent again after a resync (also in points_sent)


class RadioLink:
    """State of the directed link source_id -> destination_id."""

    def __init__(self, source_id: str, destination_id: str, config: RadioConfig, first_sequence: int = 0) -> None:
        self.source_id = source_id
        self.destination_id = destination_id
        self.config = config
        self.stats = LinkStats()
        self.sequence = int(first_sequence)   # next message's sequence (see RadioNetwork: sequence_base)
        self.is_open = False
        self._state = np.empty(0, dtype=np.int8)
        self._resend = np.empty(0, dtype=bool)  # delivered before a resync, not yet resent
        self._generation = 0
        self._frac_dropout_done = False
        self._dropped_blocks: dict[int, bool] = {}
        self._queue: deque[Transmission] = deque()
        self._rng = np.random.default_rng([config.seed, stable_hash(source_id), stable_hash(destination_id)])
        self._burst_bytes = config.bandwidth_bytes_per_s * config.bandwidth_burst_s
        self._tokens = self._burst_bytes
        self._last_refill_s: float | None = None
        self._heightmap_bytes = heightmap_bytes(config.heightmap_width_cells, config.heightmap_height_cells,
                                                config.heightmap_layers, config.frame_id)

    def reconfigure(self, config: RadioConfig) -> None:
        """Use config from the next step on (RadioNetwork.reconfigure checks which fields may change);
        a smaller bandwidth bucket keeps at most its new depth of tokens."""
        self.config = config
        self._burst_bytes = config.bandwidth_bytes_per_s * config.bandwidth_burst_s
        self._tokens = min(self._tokens, self._burst_bytes)

    # --- queries -------------------------------------------------------------
    def count(self, state: int) -> int:
        return int(np.count_nonzero(self._state == state))

    @property
    def points_pending(self) -> int:
        return self.count(PENDING)

    @property
    def points_delivered_now(self) -> int:
        """Distinct points of the current source trajectory the destination holds."""
        return self.count(DELIVERED)

    @property
    def points_abandoned(self) -> int:
        return self.count(ABANDONED)

    @property
    def in_flight(self) -> int:
        return len(self._queue)

    def resync(self) -> int:
        """The destination lost its copy: every delivered point is pending again (returns how many).

        Points in flight stay in flight (they still arrive); abandoned points stay abandoned."""
        delivered = self._state == DELIVERED
        self._state[delivered] = PENDING
        self._resend |= delivered
        self.stats.resyncs += 1
        return int(np.count_nonzero(delivered))

    # --- one tick ------------------------------------------------------------
    def step(self, now_s: float, store: TrajectoryStore, is_open: bool) -> list[Transmission]:
        """Advance the link to now_s; returns the transmissions that arrive now."""
        self._sync(store)
        if is_open and not self.is_open:
            self.stats.contacts += 1
        self.is_open = is_open
        self._refill(now_s)
        if is_open:
            self._transmit(now_s, store)
        return self._deliver_due(now_s)

    def _sync(self, store: TrajectoryStore) -> None:
        if store.generation != self._generation:  # source restarted its recording
            self._generation = store.generation
            self._state = np.empty(0, dtype=np.int8)
            self._resend = np.empty(0, dtype=bool)
            self._frac_dropout_done = False
            self._dropped_blocks.clear()
        old = self._state.size
        if store.length > old:
            grown = np.zeros(store.length, dtype=np.int8)
            grown[:old] = self._state
            if self.config.dropout_probability > 0.0:
                self._apply_block_dropout(grown, old, store.length)
            self._state = grown
            self._resend = np.concatenate([self._resend, np.zeros(store.length - old, dtype=bool)])
        elif store.length < old:  # cannot happen without a generation change; stay safe
            self._state = self._state[: store.length].copy()
            self._resend = self._resend[: store.length].copy()

    def _block_dropped(self, block: int) -> bool:
        if block not in self._dropped_blocks:
            rng = np.random.default_rng([self.config.seed, stable_hash(self.source_id), block, self._generation])
            self._dropped_blocks[block] = bool(rng.random() < self.config.dropout_probability)
        return self._dropped_blocks[block]

    def _apply_block_dropout(self, state: np.ndarray, start: int, end: int) -> None:
        size = self.config.dropout_block_points
        for block in range(start // size, (end - 1) // size + 1):
            if self._block_dropped(block):
                lo, hi = max(start, block * size), min(end, (block + 1) * size)
                state[lo:hi] = ABANDONED

    def _apply_fraction_dropout(self) -> None:
        n = self._state.size
        for start_frac, end_frac in self.config.dropout_segments_frac:
            lo, hi = int(np.floor(start_frac * n)), int(np.ceil(end_frac * n))
            seg = self._state[lo:hi]
            seg[seg == PENDING] = ABANDONED
        self._frac_dropout_done = True

    def _refill(self, now_s: float) -> None:
        if self.config.bandwidth_bytes_per_s <= 0.0:
            return
        if self._last_refill_s is not None and now_s > self._last_refill_s:
            self._tokens = min(self._burst_bytes,
                               self._tokens + (now_s - self._last_refill_s) * self.config.bandwidth_bytes_per_s)
        self._last_refill_s = now_s

    def _pending_runs(self) -> list[tuple[int, int]]:
        idx = np.flatnonzero(self._state == PENDING)
        if idx.size == 0:
            return []
        breaks = np.flatnonzero(np.diff(idx) != 1)
        starts = np.concatenate(([idx[0]], idx[breaks + 1]))
        ends = np.concatenate((idx[breaks], [idx[-1]])) + 1
        return list(zip(starts.tolist(), ends.tolist()))

    def _transmit(self, now_s: float, store: TrajectoryStore) -> None:
        if not self._frac_dropout_done and self._state.size > 0 and self.config.dropout_segments_frac:
            self._apply_fraction_dropout()
        limited = self.config.bandwidth_bytes_per_s > 0.0
        sent_any = False
        for run_start, run_end in self._pending_runs():
            for lo in range(run_start, run_end, self.config.max_points_per_msg):
                if limited and self._tokens <= 0.0:
                    break
                hi = min(run_end, lo + self.config.max_points_per_msg)
                tx = self._make_transmission(now_s, store, lo, hi)
                sent_any = True
                self._tokens -= tx.wire_bytes
                self.stats.messages_sent += 1
                self.stats.points_sent += tx.n_points
                self.stats.bytes_sent += tx.wire_bytes
                self.stats.points_resent += int(np.count_nonzero(self._resend[lo:hi]))
                if self.config.drop_probability > 0.0 and self._rng.random() < self.config.drop_probability:
                    self.stats.messages_dropped += 1
                    continue
                self._state[lo:hi] = IN_FLIGHT
                self._queue.append(tx)
        if sent_any:
            self.stats.send_events += 1
            self.stats.heightmap_equivalent_bytes += self._heightmap_bytes

    def _make_transmission(self, now_s: float, store: TrajectoryStore, lo: int, hi: int) -> Transmission:
        xyz = store.xyz[lo:hi]
        seq = self.sequence
        self.sequence += 1
        return Transmission(
            source_robot_id=self.source_id,
            destination_robot_id=self.destination_id,
            sequence=seq,
            total_points=store.length,
            full=(lo == 0 and hi == store.length),
            first_index=lo,
            stamps=store.stamps[lo:hi].copy() if store.has_stamps else np.empty(0, dtype=np.float64),
            x=xyz[:, 0].copy(),
            y=xyz[:, 1].copy(),
            z=xyz[:, 2].copy() if store.has_z else np.empty(0, dtype=np.float32),
            send_time_s=now_s,
            deliver_at_s=now_s + self.config.latency_s,
            wire_bytes=peer_update_bytes(hi - lo, store.has_z, self.source_id, self.destination_id,
                                         self.config.frame_id, store.has_stamps),
            generation=self._generation,
        )

    def _deliver_due(self, now_s: float) -> list[Transmission]:
        arrived: list[Transmission] = []
        while self._queue and self._queue[0].deliver_at_s <= now_s:
            tx = self._queue.popleft()
            if tx.generation != self._generation:
                self.stats.messages_lost_out_of_range += 1  # stale: source restarted meanwhile
                continue
            span = self._state[tx.first_index: tx.first_index + tx.n_points]
            if not self.is_open:
                self.stats.messages_lost_out_of_range += 1
                span[span == IN_FLIGHT] = PENDING
                continue
            span[span == IN_FLIGHT] = DELIVERED
            self._resend[tx.first_index: tx.first_index + tx.n_points] = False
            self.stats.messages_delivered += 1
            self.stats.points_delivered += tx.n_points
            self.stats.bytes_delivered += tx.wire_bytes
            arrived.append(tx)
        return arrived
