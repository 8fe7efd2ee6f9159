"""Benchmark statistics: per-environment means, bootstrap summaries, the nearest_same_cells
comparison and the check of the acceptance targets (docs/targets.md).

Shared by benchmark.py (which runs the methods) and report.py (which renders them); neither
imports the other, so the benchmark package has no import cycle.
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

from ctramp_inference import metrics as M

NON_LEARNED_REFERENCES = ("corridor", "nearest", "telea")   # oracle is an upper bound, not a rival
SAME_CELLS = "nearest_same_cells"
SAME_CELLS_METRICS = ("terrain_mae_both_ground_m", "terrain_mae_m", "height_mae_m", "obstacle_bleed",
                      "obstacle_iou", "accuracy_predicted")
DEFAULT_PREFERENCE = ("fill_residual", "vae_cl")   # --default-method when not given
TARGETS = {   # the acceptance targets, docs/targets.md
    "obstacle_iou_margin": 0.10,          # default's obstacle IoU >= its nearest_same_cells' + this
    "obstacle_iou_min": 0.40,
    "region_precision_min": 0.85,
    "region_recall_min": 0.65,
    "information_gain_ratio_min": 1.5,    # default's information gain / the baseline vae's
}


def same_cells_name(method: str) -> str:
    """Row name of the nearest fill kept on ``method``'s predicted cells."""
    return f"{SAME_CELLS}[{method}]"


def per_env(rows: Sequence[dict[str, Any]], method: str, metric: str) -> dict[int, float]:
    """Per-environment mean of one metric (NaN samples ignored; NaN if all are NaN)."""
    acc: dict[int, list[float]] = {}
    for r in rows:
        if r["method"] == method:
            acc.setdefault(r["env_seed"], []).append(r[metric])
    out = {}
    for env, vals in acc.items():
        v = np.asarray(vals, dtype=np.float64)
        out[env] = float(v[np.isfinite(v)].mean()) if np.isfinite(v).any() else float("nan")
    return out


def summarize(result: Any, seed: int = 0) -> dict[str, dict[str, dict[str, float]]]:
    """method -> metric -> {mean, lo, hi, n_envs} over environments (plus predict_ms median)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in result.curves:
        out[name] = {}
        for metric in M.METRIC_NAMES:
            mean, lo, hi, n = M.mean_ci(list(per_env(result.rows, name, metric).values()), seed=seed)
            out[name][metric] = {"mean": mean, "lo": lo, "hi": hi, "n_envs": n}
        ms = [r["predict_ms"] for r in result.rows if r["method"] == name]
        out[name]["predict_ms"] = {"mean": float(np.median(ms)) if ms else float("nan"),
                                   "lo": float("nan"), "hi": float("nan"), "n_envs": len(ms)}
    return out


def mean_curves(result: Any) -> dict[str, M.Curve]:
    return {name: M.mean_curve(c) for name, c in result.curves.items() if c}


def _paired(result: Any, a: str, b: str, metric: str, seed: int) -> dict[str, float]:
    ea, eb = per_env(result.rows, a, metric), per_env(result.rows, b, metric)
    diff = [ea[e] - eb[e] for e in ea if e in eb]
    mean, lo, hi, n = M.mean_ci(diff, seed=seed)
    return {"mean": mean, "lo": lo, "hi": hi, "n_envs": n}


def same_cells_comparison(result: Any, seed: int = 0) -> dict[str, dict[str, dict[str, float]]]:
    """Learned method -> metric -> paired (method - its nearest_same_cells) difference over envs."""
    return {method: {metric: _paired(result, method, ref, metric, seed) for metric in SAME_CELLS_METRICS}
            for ref, method in result.references.items()}


def choose_default_method(methods: dict[str, Any]) -> str:
    """The first of DEFAULT_PREFERENCE that ran, else the first one requested, else vae_cl."""
    for name in DEFAULT_PREFERENCE:
        if name in methods and methods[name].status == "ok":
            return name
    return next((n for n in DEFAULT_PREFERENCE if n in methods), DEFAULT_PREFERENCE[-1])


def _mean(summary: dict[str, Any], method: str, metric: str) -> float:
    return float(summary.get(method, {}).get(metric, {}).get("mean", float("nan")))


def _at_least(value: float, required: float) -> bool:
    return bool(np.isfinite(value) and np.isfinite(required) and value >= required)


def target_check(result: Any, summary: dict[str, Any], default_method: Optional[str] = None,
                 curve_tol: float = 0.0, seed: int = 0,
                 targets: Optional[dict[str, float]] = None) -> dict[str, Any]:
    """The acceptance targets for the default model on the cells it predicts (see TARGETS).

    Each criterion holds the numbers it was decided on, a one-line ``summary`` and ``passed``;
    one whose methods did not run is ``evaluable: False`` and fails. Decisions use the means over
    environments; paired differences with 95% intervals are kept beside them.
    """
    t = {**TARGETS, **(targets or {})}
    d = default_method or choose_default_method(result.methods)
    ref = same_cells_name(d)
    crit: dict[str, dict[str, Any]] = {}

    def add(key: str, need: Sequence[str], decide: Any) -> None:
        absent = [n for n in need if n not in summary]
        if absent:
            crit[key] = {"evaluable": False, "passed": False, "missing": absent,
                         "summary": f"{key}: not evaluable ({', '.join(absent)} did not run)"}
        else:
            crit[key] = {"evaluable": True, **decide()}

    def mae() -> dict[str, Any]:
        a, b = _mean(summary, d, "terrain_mae_m"), _mean(summary, ref, "terrain_mae_m")
        return {"method": a, "reference": b, "paired_diff": _paired(result, d, ref, "terrain_mae_m", seed),
                "passed": bool(np.isfinite(a) and np.isfinite(b) and a <= b),
                "summary": f"terrain MAE {d} {a:.4f} m <= {ref} {b:.4f} m"}

    def iou_margin() -> dict[str, Any]:
        a, b = _mean(summary, d, "obstacle_iou"), _mean(summary, ref, "obstacle_iou")
        need = b + t["obstacle_iou_margin"]
        return {"method": a, "reference": b, "required": need, "passed": _at_least(a, need),
                "paired_diff": _paired(result, d, ref, "obstacle_iou", seed),
                "summary": f"obstacle IoU {d} {a:.3f} >= {ref} {b:.3f} + {t['obstacle_iou_margin']:.2f}"}

    def floor(metric: str, key: str, label: str) -> Any:
        def decide() -> dict[str, Any]:
            a = _mean(summary, d, metric)
            return {"value": a, "required": t[key], "passed": _at_least(a, t[key]),
                    "summary": f"{label} {d} {a:.3f} >= {t[key]:.2f}"}
        return decide

    def ig_ratio() -> dict[str, Any]:
        a, b = _mean(summary, d, "information_gain"), _mean(summary, "vae", "information_gain")
        ratio = a / b if b > 0 else (float("inf") if a > 0 else float("nan"))
        return {"method": a, "vae": b, "value": ratio, "required": t["information_gain_ratio_min"],
                "passed": _at_least(ratio, t["information_gain_ratio_min"]),
                "summary": f"information gain {d} {a:.4f} / vae {b:.4f} = {ratio:.2f} "
                           f">= {t['information_gain_ratio_min']:.1f}"}

    def curve() -> dict[str, Any]:
        curves = mean_curves(result)
        margin = (M.curve_margin(curves[d], curves["vae"]) if d in curves and "vae" in curves
                  else float("nan"))
        return {"margin": margin, "tol": curve_tol, "passed": bool(margin >= -curve_tol),
                "summary": f"accuracy-over-predicted-cells curve of {d} minus vae's, worst over vae's "
                           f"information-gain range: {margin:+.4f} (needs >= {-curve_tol if curve_tol else 0.0:g})"}

    def cl_vs_raster(metric: str, label: str) -> Any:
        def decide() -> dict[str, Any]:
            a, b = _mean(summary, "vae_cl", metric), _mean(summary, "vae_traj_raster", metric)
            return {"vae_cl": a, "vae_traj_raster": b, "passed": bool(np.isfinite(a) and np.isfinite(b) and a >= b),
                    "paired_diff": _paired(result, "vae_cl", "vae_traj_raster", metric, seed),
                    "summary": f"{label} vae_cl {a:.3f} >= vae_traj_raster {b:.3f}"}
        return decide

    add("terrain_mae_vs_same_cells", (d, ref), mae)
    add("obstacle_iou_vs_same_cells", (d, ref), iou_margin)
    add("obstacle_iou_min", (d,), floor("obstacle_iou", "obstacle_iou_min", "obstacle IoU"))
    add("region_precision_min", (d,), floor("region_precision", "region_precision_min", "region precision"))
    add("region_recall_min", (d,), floor("region_recall", "region_recall_min", "region recall"))
    add("information_gain_ratio", (d, "vae"), ig_ratio)
    add("curve_on_or_above_vae", (d, "vae"), curve)
    add("vae_cl_region_precision_vs_raster", ("vae_cl", "vae_traj_raster"),
        cl_vs_raster("region_precision", "region precision"))
    add("vae_cl_obstacle_iou_vs_raster", ("vae_cl", "vae_traj_raster"),
        cl_vs_raster("obstacle_iou", "obstacle IoU"))
    passed = all(c["passed"] for c in crit.values())
    failed = [k for k, c in crit.items() if not c["passed"]]
    return {"default_method": d, "reference": ref, "targets": t, "curve_tol": curve_tol,
            "criteria": crit, "passed": passed,
            "reason": "all criteria met" if passed else "failed: " + ", ".join(failed),
            "ctramp_vs_raster": _ctramp_vs_raster(crit)}


def _ctramp_vs_raster(crit: dict[str, dict[str, Any]]) -> str:
    """A plain sentence on whether CTrAMP conditioning beats the trajectory raster ('' if not run)."""
    keys = [("vae_cl_region_precision_vs_raster", "region precision"),
            ("vae_cl_obstacle_iou_vs_raster", "obstacle IoU")]
    ran = [(crit[k], label) for k, label in keys if crit.get(k, {}).get("evaluable")]
    if not ran:
        return ""
    lost = [f"{label} ({c['vae_cl']:.3f} vs {c['vae_traj_raster']:.3f})" for c, label in ran if not c["passed"]]
    if not lost:
        return "VAE+CL (CTrAMP conditioning) is at least as good as the trajectory raster on " \
               + " and ".join(label for _, label in ran) + "."
    return ("VAE+CL (CTrAMP conditioning) does NOT beat simply rasterising the trajectory as an input "
            "channel: it is worse on " + " and ".join(lost) + ".")
