"""Benchmark statistics: per-environment means, bootstrap summaries and the target check.

Shared by benchmark.py (which runs the methods) and report.py (which renders them); neither
imports the other, so the evaluation package has no import cycle.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ctramp_inference import metrics as M

NON_LEARNED_REFERENCES = ("corridor", "nearest", "telea")   # oracle is an upper bound, not a rival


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


def target_check(result: Any, summary: dict[str, Any], no_worse_tol: float = 0.005,
                 ig_ratio_required: float = 1.5, seed: int = 0) -> dict[str, Any]:
    """The issue's target: VAE+CL information gain >= 1.5x the VAE's, accuracy and region precision
    no worse (paired mean difference >= -tol), and its mean accuracy-information-gain curve on or
    above every non-learned reference's at every information-gain level the reference reaches."""
    check: dict[str, Any] = {"criteria": {}, "passed": False, "reason": ""}
    missing = [m for m in ("vae", "vae_cl") if result.methods.get(m) is None
               or result.methods[m].status != "ok"]
    if missing:
        check["reason"] = "not evaluable: " + ", ".join(
            f"{m} {result.methods[m].status if m in result.methods else 'not run'}"
            + (f" ({result.methods[m].detail})" if m in result.methods else "") for m in missing)
        return check
    ig_cl, ig_b = summary["vae_cl"]["information_gain"]["mean"], summary["vae"]["information_gain"]["mean"]
    ratio = ig_cl / ig_b if ig_b > 0 else (float("inf") if ig_cl > 0 else float("nan"))
    crit = check["criteria"]
    crit["information_gain_ratio"] = {"value": ratio, "required": ig_ratio_required,
                                      "passed": bool(ratio >= ig_ratio_required)}
    for metric in ("accuracy", "region_precision"):
        d = _paired(result, "vae_cl", "vae", metric, seed)
        crit[f"{metric}_no_worse"] = {"diff": d, "tol": no_worse_tol,
                                      "passed": bool(np.isfinite(d["mean"]) and d["mean"] >= -no_worse_tol)}
    curves = mean_curves(result)
    dom = {}
    for ref in NON_LEARNED_REFERENCES:
        if ref in curves:
            dom[ref] = M.curve_dominates(curves["vae_cl"], curves[ref], tol=no_worse_tol)
    crit["curve_above_references"] = {"per_reference": dom,
                                      "passed": bool(dom) and all(dom.values())}
    check["passed"] = all(c["passed"] for c in crit.values())
    failed = [k for k, c in crit.items() if not c["passed"]]
    check["reason"] = "all criteria met" if check["passed"] else "failed: " + ", ".join(failed)
    return check
