"""Configuration of the simulated inter-robot radio (one config for every link)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class RadioConfig:
    """Range gate, fault model and accounting settings of every link.

    Fault model (deterministic for a given ``seed``):
    - ``drop_probability``: each transmitted message is lost with this probability;
      its points stay pending and are resent on the next tick (acknowledged link).
    - ``latency_s``: a message that is not dropped reaches the destination this long
      after it was sent; it is lost (and its points resent) if the link has closed
      by then.
    - ``bandwidth_bytes_per_s``: token bucket per directed link, 0 = unlimited.
      A message may be sent while the bucket holds any tokens, so a large chunk
      never blocks the link; the bucket then goes into debt.
    - ``max_points_per_msg``: trajectories are chunked into updates of at most
      this many points.
    - ``dropout_segments_frac``: (start_frac, end_frac) pairs of the source
      trajectory, as long as it was when the link first had points to send, that
      are never sent on that link (a robot that could not transmit part of its
      path). The relay gives those points up instead of resending forever.
    - ``dropout_probability``: each block of ``dropout_block_points`` consecutive
      points of a source trajectory is never recorded with this probability; the
      decision depends only on (seed, source, block), so every destination sees
      the same permanent gaps.
    """

    comm_range_m: float = 10.0
    hysteresis_m: float = 0.5
    drop_probability: float = 0.0
    latency_s: float = 0.0
    bandwidth_bytes_per_s: float = 0.0
    bandwidth_burst_s: float = 1.0
    max_points_per_msg: int = 2000
    dropout_segments_frac: tuple[tuple[float, float], ...] = field(default_factory=tuple)
    dropout_probability: float = 0.0
    dropout_block_points: int = 50
    max_trajectory_points: int = 100_000
    heightmap_width_cells: int = 256
    heightmap_height_cells: int = 256
    heightmap_layers: int = 1
    frame_id: str = "map"
    seed: int = 0

    def __post_init__(self) -> None:
        validate_config(self)


def _finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def validate_config(cfg: RadioConfig) -> None:
    """Raise ValueError naming the first invalid field."""
    # duplicate-code: one range check per field, alike in shape by design (each names its field)
    for name in ("comm_range_m", "hysteresis_m", "drop_probability", "latency_s",
                 "bandwidth_bytes_per_s", "bandwidth_burst_s", "dropout_probability"):
        _finite(name, getattr(cfg, name))
    if cfg.comm_range_m <= 0.0:
        raise ValueError(f"comm_range_m must be > 0, got {cfg.comm_range_m}")
    if cfg.hysteresis_m < 0.0:
        raise ValueError(f"hysteresis_m must be >= 0, got {cfg.hysteresis_m}")
    if not 0.0 <= cfg.drop_probability <= 1.0:
        raise ValueError(f"drop_probability must be in [0, 1], got {cfg.drop_probability}")
    if cfg.latency_s < 0.0:
        raise ValueError(f"latency_s must be >= 0, got {cfg.latency_s}")
    if cfg.bandwidth_bytes_per_s < 0.0:
        raise ValueError(f"bandwidth_bytes_per_s must be >= 0 (0 = unlimited), got {cfg.bandwidth_bytes_per_s}")
    if cfg.bandwidth_burst_s <= 0.0:
        raise ValueError(f"bandwidth_burst_s must be > 0, got {cfg.bandwidth_burst_s}")
    if cfg.max_points_per_msg < 1:
        raise ValueError(f"max_points_per_msg must be >= 1, got {cfg.max_points_per_msg}")
    for k, seg in enumerate(cfg.dropout_segments_frac):
        if len(seg) != 2:
            raise ValueError(f"dropout_segments_frac[{k}] must be a (start_frac, end_frac) pair, got {seg!r}")
        start, end = seg
        _finite(f"dropout_segments_frac[{k}]", start)
        _finite(f"dropout_segments_frac[{k}]", end)
        if not 0.0 <= start < end <= 1.0:
            raise ValueError(f"dropout_segments_frac[{k}] needs 0 <= start_frac < end_frac <= 1, got {seg!r}")
    if not 0.0 <= cfg.dropout_probability <= 1.0:
        raise ValueError(f"dropout_probability must be in [0, 1], got {cfg.dropout_probability}")
    if cfg.dropout_block_points < 1:
        raise ValueError(f"dropout_block_points must be >= 1, got {cfg.dropout_block_points}")
    if cfg.max_trajectory_points < 1:
        raise ValueError(f"max_trajectory_points must be >= 1, got {cfg.max_trajectory_points}")
    if cfg.heightmap_width_cells < 1 or cfg.heightmap_height_cells < 1:
        raise ValueError("heightmap_width_cells and heightmap_height_cells must be >= 1")
    if not 1 <= cfg.heightmap_layers <= 3:
        raise ValueError(f"heightmap_layers must be 1..3, got {cfg.heightmap_layers}")
