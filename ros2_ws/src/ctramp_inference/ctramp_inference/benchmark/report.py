"""Benchmark report: markdown tables, JSON/CSV metrics and PNG plots (matplotlib Agg)."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ctramp_inference import metrics as M  # noqa: E402
from ctramp_inference.benchmark.analysis import SAME_CELLS_METRICS, per_env, same_cells_comparison  # noqa: E402

REPORT_NAME = "benchmark.md"
LIVE_BEGIN, LIVE_END = "<!-- live:begin -->", "<!-- live:end -->"
METRIC_LABELS = {
    "information_gain": "info gain I", "accuracy": "accuracy A", "accuracy_predicted": "A (pred. cells)",
    "obstacle_iou": "obst. IoU", "obstacle_precision": "obst. prec.", "obstacle_recall": "obst. rec.",
    "terrain_mae_m": "terrain MAE, truly-ground pred. cells [m]", "region_precision": "region prec.",
    "terrain_mae_both_ground_m": "terrain MAE, cells both call ground [m]",
    "obstacle_bleed": "obst. bleed (ground called obst. / pred.)", "height_mae_m": "height MAE, all pred. cells [m]",
    "region_recall": "region rec.", "obstacle_iou_region": "obst. IoU (peer region)",
    "predict_ms": "predict [ms] (median)",
}
LOWER_IS_BETTER = ("terrain_mae_m", "terrain_mae_both_ground_m", "obstacle_bleed", "height_mae_m", "predict_ms")
UPPER_BOUNDS = ("oracle",)   # not ranked: it is handed the ground truth
# a nearest_same_cells row fills its method's cells, so these columns only repeat the method's
# (predict_ms leaves out the network call that chose the cells): it is ranked on the others
SAME_AS_METHOD = ("information_gain", "region_precision", "region_recall", "predict_ms")
DEFINITIONS = """\
Definitions (ctramp_inference.metrics): H_N = cells known in the observer's input, predicted cells =
input unknown and filled by the method, P_N = H_N + predicted, E_N = all cells.
Information gain I = (P_N - H_N) / E_N. Accuracy A = 1 - sum over the P_N known cells of
clip(|P_i - E_i| / R, 0, 1) / P_N, R = the ground truth's height range (max - min), so A is in
[0, 1]; "A (pred. cells)" is the same over predicted cells only. Obstacles: obstacle_prob >= 0.5
(or > 0.6 m above the local ground for methods without one) vs the dataset's gt_obstacle, over
predicted cells; "obst. IoU (peer region)" is the same over the whole peer-observed region, where a
cell the method did not fill counts as no obstacle (a denominator no fill rule can shrink). "terrain MAE,
truly-ground pred. cells" is over predicted cells that are not GT obstacles, including cells the method
calls obstacle (a plain fill pays there for copying obstacle tops onto the ground beside them, a method
never pays for its own obstacle calls); "terrain MAE, cells both call ground" is over the predicted
cells that a learned method M and nearest_same_cells[M] both call ground, the same cells for both rows
(n/a for the other rows); "obst. bleed" = truly-ground predicted cells called obstacle / predicted
cells; "height MAE, all pred. cells" = mean |P_i - E_i| over every predicted cell, obstacles included.
Region precision =
share of predicted cells inside what the peer observed (target known & input unknown); region
recall = share of that region predicted. The thesis's I and A reward filling everything: a nearest
fill of every unknown cell gains more information than the oracle (peer-observed cells filled with
ground truth) at high A, because most cells are gentle terrain; read all columns together.
nearest_same_cells[M] = the nearest fill kept on M's predicted cells, curve thresholds on M's
confidence, so each of its points covers the same cells as M's point at that threshold.
Curves: predicted cells kept only where confidence >= tau, tau in 0..1 (21 steps), averaged over
samples; "curve above" = the best accuracy at information gain >= g is at least the reference's
(minus the tolerance) for every g the reference reaches."""


def _fmt(v: float, digits: int = 3) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _cell(stat: dict[str, float], n_envs: int = 0) -> str:
    """``mean [lo, hi]``; ``(n=k)`` when only k < n_envs environments had the metric defined."""
    if not math.isfinite(stat["mean"]):
        return "n/a"
    note = f" (n={stat['n_envs']})" if 0 < stat["n_envs"] < n_envs else ""
    if not (math.isfinite(stat["lo"]) and math.isfinite(stat["hi"])):
        return _fmt(stat["mean"]) + note
    return f"{_fmt(stat['mean'])} [{_fmt(stat['lo'])}, {_fmt(stat['hi'])}]{note}"


TABLE_COLUMNS = list(M.METRIC_NAMES) + ["predict_ms"]


def table_rows(methods: dict[str, Any], references: dict[str, str]) -> list[tuple[str, str]]:
    """(row name, status) in table order: each learned method followed by its nearest_same_cells."""
    by_method = {m: ref for ref, m in references.items()}
    rows = []
    for name, m in methods.items():
        rows.append((name, m.status))
        if name in by_method:
            rows.append((by_method[name], "ok"))
    return rows


def best_per_column(summary: dict[str, Any], rows: Sequence[str],
                    references: dict[str, str]) -> dict[str, list[str]]:
    """Column -> the rows with the best mean (ties at 3 decimals all named); the oracle is not
    ranked, a nearest_same_cells row only on the columns where it can differ from its method."""
    best: dict[str, list[str]] = {}
    for col in TABLE_COLUMNS:
        vals = {}
        for name in rows:
            if name in UPPER_BOUNDS or name not in summary or (name in references and col in SAME_AS_METHOD):
                continue
            v = summary[name][col]["mean"]
            if v is not None and math.isfinite(v):
                vals[name] = round(-v if col in LOWER_IS_BETTER else v, 3)
        if vals:
            top = max(vals.values())
            best[col] = [n for n, v in vals.items() if v == top]
    return best


def summary_table(summary: dict[str, Any], methods: dict[str, Any], n_envs: int = 0,
                  references: Optional[dict[str, str]] = None) -> str:
    """Markdown table, best mean of each column in bold, then a line naming the best per column."""
    references = references or {}
    rows = table_rows(methods, references)
    best = best_per_column(summary, [r for r, _ in rows], references)
    lines = ["| method | status | " + " | ".join(METRIC_LABELS[c] for c in TABLE_COLUMNS) + " |",
             "|---|---|" + "---|" * len(TABLE_COLUMNS)]
    for name, status in rows:
        if status == "ok" and name in summary:
            vals = [_cell(summary[name][c], n_envs if c != "predict_ms" else 0) for c in TABLE_COLUMNS]
            vals = [f"**{v}**" if name in best.get(c, ()) else v for v, c in zip(vals, TABLE_COLUMNS)]
        else:
            vals = ["-"] * len(TABLE_COLUMNS)
        lines.append(f"| {name} | {status} | " + " | ".join(vals) + " |")
    lines += ["", "Best per column (bold; means; the oracle is an upper bound and not ranked; a "
              "nearest_same_cells row is ranked only where it can differ from its method): "
              + "; ".join(f"{METRIC_LABELS[c]}: {', '.join(best[c])}" for c in TABLE_COLUMNS if c in best)]
    return "\n".join(lines)


def same_cells_table(result: Any, summary: dict[str, Any], seed: int = 0) -> str:
    """Each learned method against the nearest fill of its own predicted cells (paired over envs)."""
    comp = same_cells_comparison(result, seed)
    if not comp:
        return "No learned method ran, so there is no nearest_same_cells reference."
    head = " | ".join(f"{METRIC_LABELS[m]}: method / nearest / paired diff" for m in SAME_CELLS_METRICS)
    lines = [f"| method | {head} |", "|---|" + "---|" * len(SAME_CELLS_METRICS)]
    for ref, method in result.references.items():
        cells = []
        for metric in SAME_CELLS_METRICS:
            d = comp[method][metric]
            cells.append(f"{_fmt(summary[method][metric]['mean'])} / {_fmt(summary[ref][metric]['mean'])} / "
                         f"{_fmt(d['mean'], 4)} [{_fmt(d['lo'], 4)}, {_fmt(d['hi'], 4)}]")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def target_section(check: dict[str, Any]) -> str:
    """The acceptance targets for the default model, one PASS/FAIL line with its numbers each."""
    verdict = "PASS" if check["passed"] else "FAIL"
    d, ref = check["default_method"], check["reference"]
    out = [f"**Acceptance targets, default model `{d}`: {verdict}** ({check['reason']})", "",
           f"On the cells `{d}` predicts, against `{ref}` (the nearest fill of exactly those cells) "
           "and the baseline `vae`; decided on the means over environments, paired differences "
           "(method - other) with 95% intervals in brackets.", ""]
    for c in check["criteria"].values():
        line = f"- {'PASS' if c['passed'] else 'FAIL'}: {c['summary']}"
        d_ = c.get("paired_diff")
        if d_ and c.get("evaluable"):
            line += (f" (paired diff {_fmt(d_['mean'], 4)} [{_fmt(d_['lo'], 4)}, {_fmt(d_['hi'], 4)}], "
                     f"{d_['n_envs']} envs)")
        out.append(line)
    if check.get("ctramp_vs_raster"):
        out += ["", check["ctramp_vs_raster"]]
    return "\n".join(out)


def plot_per_env(path: Path, rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> None:
    """Figure 5.3 style: per-environment information gain (top) and accuracy (bottom)."""
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for name in methods:
        for ax, metric in zip(axes, ("information_gain", "accuracy")):
            env = per_env(rows, name, metric)
            seeds = sorted(env)
            ax.plot(range(len(seeds)), [env[s] for s in seeds], lw=1, label=name)
    axes[0].set_ylabel("information gain")
    axes[1].set_ylabel("accuracy")
    axes[1].set_xlabel("test environment (sorted seed)")
    axes[0].legend(ncol=4, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curves(path: Path, curves: dict[str, M.Curve], references: Optional[dict[str, str]] = None) -> None:
    """One line per method; a nearest_same_cells curve dashed in its method's colour."""
    references = references or {}
    fig, ax = plt.subplots(figsize=(6.5, 5))
    colours: dict[str, Any] = {}
    for name, c in curves.items():
        if name in references:
            continue
        (line,) = ax.plot(c.information_gain, c.accuracy_predicted, marker=".", label=name)
        colours[name] = line.get_color()
    for ref, method in references.items():
        if ref in curves:
            c = curves[ref]
            ax.plot(c.information_gain, c.accuracy_predicted, ls="--", lw=1, color=colours.get(method),
                    label=ref)
    ax.set_xlabel("information gain (cells kept with confidence >= tau)")
    ax.set_ylabel("accuracy over predicted cells")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_panels(path: Path, samples: Sequence[Any], predictions: dict[str, list[Any]],
                size_m: float) -> None:
    """Per sample: input with the peer trajectory, target, ground truth, each method's height."""
    n = min([len(samples)] + [len(v) for v in predictions.values()])
    if n == 0:
        return
    cols = 3 + len(predictions)
    fig, axes = plt.subplots(n, cols, figsize=(2.3 * cols, 2.4 * n), squeeze=False)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.75")
    ext = (0.0, size_m, 0.0, size_m)
    for r in range(n):
        s = samples[r]
        lo, hi = float(np.nanmin(s.gt_height)), float(np.nanmax(s.gt_height))
        images = [("input + peer traj", s.input_height), ("target", s.target_height),
                  ("ground truth", s.gt_height)] + [(k, v[r].height) for k, v in predictions.items()]
        for c, (title, img) in enumerate(images):
            ax = axes[r, c]
            ax.imshow(img, origin="lower", extent=ext, cmap=cmap, vmin=lo, vmax=hi,
                      interpolation="nearest")
            if c == 0 and len(s.peer_traj):
                ax.plot(s.peer_traj[:, 0], s.peer_traj[:, 1], "r-", lw=1)
            ax.set_title(f"{title}" + (f"\nenv {s.env_seed}" if c == 0 else ""), fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return _jsonable(v.item())
    return v


def write_offline_report(out: Path, result: Any, summary: dict[str, Any],
                         curves: dict[str, M.Curve], check: dict[str, Any], *, command: str,
                         dataset: str, split: str, split_seeds: Sequence[int],
                         manifest: dict[str, Any], size_m: float, seed: int = 0) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ok = [n for n, m in result.methods.items() if m.status == "ok"]
    envs = sorted({s.env_seed for s in result.samples})
    plot_per_env(out / "per_env_info_gain_accuracy.png", result.rows, ok)
    plot_curves(out / "accuracy_vs_information_gain.png", curves, result.references)
    plot_panels(out / "sample_panels.png", result.samples, result.predictions, size_m)
    i_max = max([float(np.nanmax(c.information_gain, initial=0.0)) for c in curves.values()] + [0.0])
    aucs = {n: M.curve_auc(c, i_max) for n, c in curves.items()}

    with open(out / "metrics.csv", "w", newline="") as f:
        if result.rows:
            w = csv.DictWriter(f, fieldnames=list(result.rows[0]))
            w.writeheader()
            w.writerows(result.rows)
    payload = {
        "command": command, "dataset": dataset, "split": split,
        "generator_version": manifest.get("generator_version"),
        "n_envs": len(envs), "n_samples": len(result.samples), "env_seeds": envs,
        "methods": {n: {"status": m.status, "detail": m.detail} for n, m in result.methods.items()},
        "same_cells_references": {ref: {"method": m, "status": "ok",
                                        "detail": f"nearest fill kept on the cells {m} predicted"}
                                  for ref, m in result.references.items()},
        "vs_nearest_same_cells": same_cells_comparison(result, seed),
        "summary": summary, "target_check": check, "curve_auc": aucs,
        "curves": {n: {"thresholds": c.thresholds, "information_gain": c.information_gain,
                       "accuracy": c.accuracy, "accuracy_predicted": c.accuracy_predicted}
                   for n, c in curves.items()},
        "rows": result.rows,
    }
    (out / "metrics.json").write_text(json.dumps(_jsonable(payload), indent=1))

    seeds_note = (f"{len(envs)} environments (seeds {envs[0]}..{envs[-1]}) of the {len(split_seeds)} "
                  f"{split}-split seeds in the manifest, none shared with another split"
                  if envs else "no environments")
    missing = [f"{n} ({m.status}: {m.detail})" for n, m in result.methods.items() if m.status != "ok"]
    md = [
        "# CTrAMP map-completion benchmark", "",
        f"Reproduce: `{command}`", "",
        f"Dataset `{dataset}`, split `{split}`: {seeds_note}; {len(result.samples)} samples "
        f"(triplets); intervals are 95% bootstrap over environments (per-environment means first).",
        "",
        target_section(check), "",
        "## Results", "",
        summary_table(summary, result.methods, len(envs), result.references), "",
        "## Against a nearest fill of the same cells", "",
        "Each learned method M against `nearest_same_cells[M]`: the nearest-known-height fill kept "
        "only on the cells M predicted in the same sample (obstacles by the nearest reference's "
        "height rule), means over environments and the paired difference M - nearest [95% CI].", "",
        same_cells_table(result, summary, seed), "",
    ]
    if missing:
        md += ["Not evaluated (reported, not skipped): " + "; ".join(missing), ""]
    md += ["Area under the accuracy-information-gain envelope over I in [0, "
           f"{_fmt(i_max)}]: " + ", ".join(f"{n} {_fmt(a)}" for n, a in aucs.items()), "",
           "## Plots", "",
           "Per-environment information gain and accuracy (cf. thesis Figure 5.3):", "",
           "![per environment](per_env_info_gain_accuracy.png)", "",
           "Accuracy vs information gain over the confidence threshold:", "",
           "![curves](accuracy_vs_information_gain.png)", "",
           "Sample panels (grey = unknown; red = peer trajectory):", "",
           "![samples](sample_panels.png)", "",
           "## Definitions", "", DEFINITIONS, "",
           "Files: metrics.json (summary, curves, per-sample rows), metrics.csv (per-sample rows).", ""]
    path = out / REPORT_NAME
    old = path.read_text() if path.is_file() else ""
    live = old[old.index(LIVE_BEGIN):] if LIVE_BEGIN in old else ""
    path.write_text("\n".join(md) + ("\n" + live if live else ""))
    return path


def upsert_live_section(out: Path, section_md: str) -> Path:
    """Put ``section_md`` between the live markers of benchmark.md (replacing an older one)."""
    path = Path(out) / REPORT_NAME
    text = path.read_text() if path.is_file() else "# CTrAMP map-completion benchmark\n"
    block = f"{LIVE_BEGIN}\n{section_md.rstrip()}\n{LIVE_END}\n"
    if LIVE_BEGIN in text and LIVE_END in text:
        a, b = text.index(LIVE_BEGIN), text.index(LIVE_END) + len(LIVE_END)
        text = text[:a] + block.rstrip("\n") + text[b:]
    else:
        text = text.rstrip("\n") + "\n\n" + block
    path.write_text(text)
    return path
