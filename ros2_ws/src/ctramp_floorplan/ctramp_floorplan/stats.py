"""Floor-plan statistics (room count and size, corridor width, free fraction) and KTH's figures.

The same functions run on generated plans and on KTH plans read by ``kth.load_kth_xml``, so a
user with the KTH data can put both side by side (``ctramp-generate-2d --stats-only --kth-dir``).

- room area: free cells carrying the room's label x resolution^2 (walls excluded);
- corridor width: twice the median of the distance transform's ridge (local maxima) inside the
  corridor, i.e. the inscribed width, robust to junctions;
- free fraction: free cells / building cells (free + obstacle; the void outside excluded).
"""
from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np

from ctramp_floorplan.grid import FREE, VOID, FloorPlan

# What our references publish about the KTH floor plans (anchors.md, Shrestha et al. data
# section). Room sizes, corridor widths and free fraction are not given there.
KTH_REFERENCE = {
    "source": "anchors.md (Shrestha et al., ICRA 2019: KTH floor plans)",
    "plans": 165,
    "rooms": 6248,
    "rooms_per_plan": round(6248 / 165, 1),
    "room_area_m2": None,
    "corridor_width_m": None,
    "free_fraction": None,
}


def corridor_width_m(mask: np.ndarray, resolution_m: float) -> float:
    """Inscribed width of a corridor region (bool mask of its free cells), in metres."""
    if not mask.any():
        return float("nan")
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    ridge = (dist > 0) & (dist >= cv2.dilate(dist, np.ones((3, 3), np.uint8)))
    return float(2.0 * np.median(dist[ridge]) * resolution_m)


def plan_statistics(plan: FloorPlan) -> dict:
    """Statistics of one plan (see the module docstring)."""
    free = plan.grid == FREE
    building = plan.grid != VOID
    cell_m2 = plan.resolution_m ** 2
    counts = np.bincount(plan.labels[free].ravel(), minlength=len(plan.space_kinds) + 1)
    room_areas, widths = [], []
    for k, kind in enumerate(plan.space_kinds, start=1):
        if counts[k] == 0:
            continue
        if kind == "corridor":
            widths.append(corridor_width_m(free & (plan.labels == k), plan.resolution_m))
        else:
            room_areas.append(float(counts[k] * cell_m2))
    rows, cols = np.nonzero(building)
    extent = ((rows.max() - rows.min() + 1) * plan.resolution_m,
              (cols.max() - cols.min() + 1) * plan.resolution_m) if rows.size else (0.0, 0.0)
    return {
        "name": plan.name,
        "rooms": len(room_areas),
        "corridors": len(widths),
        "room_area_m2_mean": float(np.mean(room_areas)) if room_areas else float("nan"),
        "room_area_m2_median": float(np.median(room_areas)) if room_areas else float("nan"),
        "corridor_width_m_mean": float(np.nanmean(widths)) if widths else float("nan"),
        "free_fraction": float(free.sum() / max(int(building.sum()), 1)),
        "building_area_m2": float(building.sum() * cell_m2),
        "extent_m": [float(extent[0]), float(extent[1])],
        "_room_areas": room_areas,
        "_corridor_widths": widths,
    }


def _summary(values: list[float]) -> dict:
    v = np.asarray([x for x in values if np.isfinite(x)], np.float64)
    if v.size == 0:
        return {"mean": None, "sd": None, "median": None, "min": None, "max": None}
    return {"mean": float(v.mean()), "sd": float(v.std()), "median": float(np.median(v)),
            "min": float(v.min()), "max": float(v.max())}


def aggregate_statistics(per_plan: Iterable[dict]) -> dict:
    """Summaries over plans; room areas and corridor widths pooled over all spaces."""
    per_plan = list(per_plan)
    return {
        "plans": len(per_plan),
        "rooms": int(sum(p["rooms"] for p in per_plan)),
        "rooms_per_plan": _summary([p["rooms"] for p in per_plan]),
        "room_area_m2": _summary([a for p in per_plan for a in p["_room_areas"]]),
        "corridor_width_m": _summary([w for p in per_plan for w in p["_corridor_widths"]]),
        "free_fraction": _summary([p["free_fraction"] for p in per_plan]),
        "building_area_m2": _summary([p["building_area_m2"] for p in per_plan]),
    }


def statistics_table(ours: dict, label: str = "generated") -> str:
    """Markdown table: our aggregate beside KTH's published figures."""
    def fmt(s: dict | None, nd: int = 1) -> str:
        if not s or s.get("mean") is None:
            return "n/a"
        return f"{s['mean']:.{nd}f} (sd {s['sd']:.{nd}f}, median {s['median']:.{nd}f})"

    k = KTH_REFERENCE
    rows = [
        ("plans", str(ours["plans"]), str(k["plans"])),
        ("rooms (all plans)", str(ours["rooms"]), str(k["rooms"])),
        ("rooms per plan", fmt(ours["rooms_per_plan"]), f"{k['rooms_per_plan']} (mean)"),
        ("room area [m^2]", fmt(ours["room_area_m2"]), "not published in our references"),
        ("corridor width [m]", fmt(ours["corridor_width_m"], 2), "not published in our references"),
        ("free fraction of the building", fmt(ours["free_fraction"], 3), "not published in our references"),
        ("building area [m^2]", fmt(ours["building_area_m2"], 0), "not published in our references"),
    ]
    lines = [f"| statistic | {label} | KTH ({k['source']}) |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)
