"""The relay's per-link figures, read from its /relay/diagnostics statuses (no rclpy).

The relay publishes one diagnostic_msgs/DiagnosticStatus per directed link with
``hardware_id = "<src>-><dst>"`` and string key/values (``in_range``, ``distance_m``,
``bytes_sent_estimated``, ``bytes_delivered_serialized``, ``messages_delivered``, ...;
see ctramp_relay's ``link_report``). Anything unparsable becomes None, never an error.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class LinkInfo:
    """One directed radio link as the page shows it."""

    src: str
    dst: str
    in_range: bool
    distance_m: float | None
    bytes_sent: int | None
    bytes_delivered: int | None
    messages_delivered: int | None
    points_delivered: int | None

    def to_json(self) -> dict:
        return asdict(self)


def _int(value: str | None) -> int | None:
    try:
        return int(float(value)) if value is not None else None
    except ValueError:
        return None


def _float(value: str | None) -> float | None:
    try:
        out = float(value) if value is not None else None
    except ValueError:
        return None
    return out if out is not None and math.isfinite(out) else None


def link_from_status(hardware_id: str, values: dict[str, str]) -> LinkInfo | None:
    """A LinkInfo from one status, or None when it is not a relay link status."""
    src, sep, dst = hardware_id.partition("->")
    if not sep or not src or not dst:
        return None
    return LinkInfo(
        src=src, dst=dst,
        in_range=str(values.get("in_range", "")).strip().lower() == "true",
        distance_m=_float(values.get("distance_m")),
        bytes_sent=_int(values.get("bytes_sent_estimated")),
        bytes_delivered=_int(values.get("bytes_delivered_serialized", values.get("bytes_delivered_estimated"))),
        messages_delivered=_int(values.get("messages_delivered")),
        points_delivered=_int(values.get("points_delivered_distinct")),
    )


def links_from_statuses(statuses: list[tuple[str, dict[str, str]]]) -> list[LinkInfo]:
    """[(hardware_id, {key: value})] -> the relay links among them, sorted by (src, dst)."""
    links = [link_from_status(hw, values) for hw, values in statuses]
    return sorted((l for l in links if l is not None), key=lambda l: (l.src, l.dst))
