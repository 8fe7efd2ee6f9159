"""The held-out suite's report: ood.md (one table per role and axis) and ood.json (every number)."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

from ctramp_inference.benchmark.analysis import same_cells_name
from ctramp_inference.benchmark.suite import AXES, AXIS_LABELS, OOD_TARGETS, ROLES, SetOutcome

REPORT_MD, REPORT_JSON = "ood.md", "ood.json"
ROLE_LABELS = {"val": "Validation sets (designs are chosen on these)",
               "test": "Test sets (never used for a design choice)"}
# (metric, column header, shown against the same-cells nearest too)
COLUMNS = (
    ("terrain_mae_both_ground_m", "terrain MAE, cells both call ground [m]: default / same-cells nearest", True),
    ("obstacle_iou", "obstacle IoU, pred. cells: default / same-cells nearest", True),
    ("region_precision", "region precision (pred. cells the peer saw)", False),
    ("region_recall", "region recall (peer-seen cells predicted)", False),
    ("obstacle_bleed", "obstacle bleed (truly-ground cells called obstacle / pred. cells)", False),
    ("height_mae_m", "height MAE, all pred. cells [m]", False),
)
TARGET_COLUMNS = (
    ("terrain_mae_both_ground_vs_nearest", "target: terrain MAE both ground <= nearest"),
    ("obstacle_iou_vs_nearest", f"target: IoU >= nearest + {OOD_TARGETS['obstacle_iou_margin']:.2f}"),
    ("region_precision_min", f"target: region precision >= {OOD_TARGETS['region_precision_min']:.2f}"),
)


def _stat(stat: dict[str, Any] | None, n_envs: int) -> str:
    """``mean [lo, hi]`` (95% bootstrap over environments), ``(n=k)`` when only k envs had it."""
    if not stat or stat.get("mean") is None or not math.isfinite(stat["mean"]):
        return "n/a"
    text = f"{stat['mean']:.3f}"
    if math.isfinite(stat.get("lo", math.nan)) and math.isfinite(stat.get("hi", math.nan)):
        text += f" [{stat['lo']:.3f}, {stat['hi']:.3f}]"
    return text + (f" (n={stat['n_envs']})" if 0 < stat.get("n_envs", 0) < n_envs else "")


def metric_cells(o: SetOutcome, method: str) -> list[str]:
    """The COLUMNS of one method on one set ('-' where the method did not run)."""
    if o.status != "ok" or method not in o.summary:
        return ["-"] * len(COLUMNS)
    ref = same_cells_name(method)
    n = len(o.env_seeds)
    cells = []
    for metric, _, paired in COLUMNS:
        text = _stat(o.summary[method][metric], n)
        if paired:
            text += " / " + (_stat(o.summary[ref][metric], n) if ref in o.summary else "-")
        cells.append(text)
    return cells


def _target_cells(o: SetOutcome) -> list[str]:
    if not o.targets:
        return ["-"] * len(TARGET_COLUMNS)
    return ["PASS" if o.targets["criteria"][k]["passed"] else "FAIL" for k, _ in TARGET_COLUMNS]


def _status(o: SetOutcome) -> str:
    return "ok" if o.status == "ok" else f"**{o.status}**"


def set_table(rows: Sequence[SetOutcome], default: str, references: Sequence[SetOutcome]) -> str:
    head = ["set", "what it varies", "status"] + [c[1] for c in COLUMNS] + ["envs"] + [t[1] for t in TARGET_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for o in list(references) + list(rows):
        name = f"{o.set.name} (in distribution, {o.set.role})" if o in references else o.set.name
        lines.append("| " + " | ".join([name, AXIS_LABELS[o.set.varies], _status(o)] + metric_cells(o, default)
                                       + [str(len(o.env_seeds)) if o.status == "ok" else "-"] + _target_cells(o))
                     + " |")
    return "\n".join(lines)


def set_line(o: SetOutcome) -> str:
    """One line per set: its world draws (or how to make it), its dataset and its full report."""
    s = o.set
    world = s.world_config.name if s.world_config else "today's world"
    if o.status == "not generated":
        cmds = " then ".join(f"`{c}`" for c in s.make_commands())
        return f"- `{s.name}` ({world}): not generated; make it with {cmds}"
    if o.status == "error":
        return f"- `{s.name}` ({world}): **not evaluated**: {o.detail}"
    envs = o.env_seeds
    line = (f"- `{s.name}` ({world}; dataset `{s.dataset}`, {len(envs)} environments, seeds {envs[0]}..{envs[-1]}): "
            f"{o.draws['text']}")
    if o.mismatch:
        line += f". **Draws do not match the world config**: {o.mismatch}"
    return line + f". Full report: `{o.report}`"


def verdict(outcomes: Sequence[SetOutcome]) -> str:
    """The held-out test sets' targets in one line."""
    tests = [o for o in outcomes if o.set.role == "test" and o.set.varies != "none"]
    ran = [o for o in tests if o.status == "ok"]
    parts = [f"{o.set.name} {'PASS' if o.targets['passed'] else 'FAIL'}"
             + ("" if o.targets["passed"] else f" ({o.targets['reason']})") for o in ran]
    parts += [f"{o.set.name} {o.status}" for o in tests if o.status != "ok"]
    n_pass = sum(o.targets["passed"] for o in ran)
    return f"{n_pass} of {len(tests)} held-out test sets meet every target: " + "; ".join(parts)


def other_methods_table(outcomes: Sequence[SetOutcome], names: Sequence[str]) -> str:
    head = ["set", "role", "method"] + [c[1].replace("default", "method") for c in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for o in outcomes:
        for name in names:
            status = o.methods[name].status if name in o.methods else o.status
            cells = metric_cells(o, name) if status == "ok" else [status] + ["-"] * (len(COLUMNS) - 1)
            lines.append("| " + " | ".join([o.set.name, o.set.role, name] + cells) + " |")
    return "\n".join(lines)


def _jsonable(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, Path):
        return str(v)
    if hasattr(v, "item"):   # numpy scalars
        return _jsonable(v.item())
    return v


def _set_json(o: SetOutcome) -> dict[str, Any]:
    s = o.set
    return {"name": s.name, "role": s.role, "varies": s.varies, "world_config": s.world_config,
            "dataset": s.dataset, "bags": s.bags, "seeds": s.seeds_text, "split": s.split, "status": o.status,
            "detail": o.detail, "make_commands": s.make_commands(), "n_envs": len(o.env_seeds),
            "env_seeds": o.env_seeds, "world_draws": o.draws, "draw_mismatch": o.mismatch,
            "methods": {n: {"status": m.status, "detail": m.detail} for n, m in o.methods.items()},
            "same_cells_references": o.references, "summary": o.summary, "vs_nearest_same_cells": o.paired,
            "targets": o.targets, "report": o.report}


def write_ood_report(out: Path, outcomes: Sequence[SetOutcome], *, command: str, suite_path: Path,
                     model_dir: Path, default: str, names: Sequence[str]) -> tuple[Path, Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"command": command, "suite_config": suite_path, "model_dir": model_dir, "default_method": default,
               "reference": same_cells_name(default), "targets": OOD_TARGETS, "verdict": verdict(outcomes),
               "sets": [_set_json(o) for o in outcomes]}
    (out / REPORT_JSON).write_text(json.dumps(_jsonable(payload), indent=1))
    refs = [o for o in outcomes if o.set.varies == "none"]
    md = ["# Held-out worlds and sensors: the default map predictor out of distribution", "",
          f"Reproduce: `{command}` (suite `{suite_path}`, models `{model_dir}`).", "",
          f"Default method `{default}` against `{same_cells_name(default)}`, the nearest-known-height fill of "
          "exactly the cells it predicts, on each held-out set (protocol: docs/ood.md). Means over environments "
          "with 95% bootstrap intervals; one sample per environment unless the command says otherwise. "
          "Designs are chosen on the validation sets only; the test sets are reported, never tuned on.", "",
          f"**{verdict(outcomes)}**", "",
          "Targets per set: terrain MAE on the cells both call ground <= the same-cells nearest's; obstacle IoU "
          f">= the same-cells nearest's + {OOD_TARGETS['obstacle_iou_margin']:.2f}; region precision >= "
          f"{OOD_TARGETS['region_precision_min']:.2f}. The in-distribution rows (today's world) repeat in every "
          "table for comparison.", ""]
    if refs:
        md += ["In distribution:", ""] + [set_line(o) for o in refs] + [""]
    for role in ROLES:
        for axis in AXES[:-1]:
            rows = [o for o in outcomes if o.set.role == role and o.set.varies == axis]
            if not rows:
                continue
            md += [f"## {ROLE_LABELS[role]}: {AXIS_LABELS[axis]}", "", set_table(rows, default, refs), ""]
            md += [set_line(o) for o in rows] + [""]
    extra = [n for n in names if n != default]
    if extra:
        md += ["## Other methods", "", "Each method M against the nearest fill of its own cells "
               "(`nearest_same_cells[M]`) where M is learned.", "", other_methods_table(outcomes, extra), ""]
    md += ["Column definitions: results/benchmark.md, \"Definitions\" (ctramp_inference.metrics). "
           "ood.json has every metric of every method per set; `sets/<name>/` has each set's full report.", ""]
    (out / REPORT_MD).write_text("\n".join(md))
    return out / REPORT_MD, out / REPORT_JSON
