"""ctramp-select-default's candidates file: what each candidate default predicts with and plans with.

    candidates:
      - name: fill_residual_r055        # [a-z0-9_], unique, not a built-in variant's name
        prediction: fill_residual       # none | nearest | a model method (vae, vae_cl, vae_traj_raster, fill_residual)
        model_dir: models               # a model prediction's weights (default models; from the working directory)
        fill: {region_threshold: 0.55}  # optional: the model's fill rule, overridden at load time
        navigator:                      # optional: what the navigator plans with
          unknown_cost: {goals: 2.0, explore: 0.0}   # or one number for both; absent: the task default
          min_confidence: 0.05          # PredictionCostConfig's fields (ctramp_navigation.prediction_costmap)
          lethal_probability: 0.5
          obstacle_cost: 4.0

``fill`` takes region_threshold, obstacle_fill_prob, obstacle_region_threshold and
obstacle_logit_offset (ctramp_inference.training.calibration; the values stored in the model's
ensemble.json, which is never written). ``unknown_cost`` absent is the live navigator's task
default (ctramp_navigation.navigator_params.TASK_UNKNOWN_COST: 2 for goals, 0 for exploration).

Every problem of the file (an unknown key, an unknown prediction, missing model files, a value out
of range, a duplicate name) is collected and raised as one CandidateError naming each.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import fields
from pathlib import Path
from typing import Any

from ctramp_nav_eval.variants import (EXPLORE_VARIANTS, FILL_RULE_KEYS, GOAL_VARIANTS, NON_MODEL_PREDICTIONS,
                                      Candidate)
from ctramp_navigation.prediction_costmap import PredictionCostConfig

CANDIDATE_KEYS = ("name", "prediction", "model_dir", "fill", "navigator")
COST_KEYS = tuple(f.name for f in fields(PredictionCostConfig))
NAVIGATOR_KEYS = ("unknown_cost",) + COST_KEYS
EXPERIMENTS = ("goals", "explore")
UNKNOWN_COST_MAX = 10.0     # the navigator parameter's upper bound (navigator_params.RULES)
LOGIT_OFFSET_MAX = 10.0
FILL_RANGES = {   # key -> (low, high, low is allowed)
    "region_threshold": (0.0, 1.0, True),
    "obstacle_fill_prob": (0.0, 1.0, False),
    "obstacle_region_threshold": (0.0, 1.0, True),
    "obstacle_logit_offset": (-LOGIT_OFFSET_MAX, LOGIT_OFFSET_MAX, True),
}


class CandidateError(ValueError):
    """A candidates file that cannot be used; the message names every problem."""


def model_methods() -> tuple[str, ...]:
    from ctramp_inference.models.ensemble import METHODS
    return tuple(METHODS)


def _number(value: Any) -> float | None:
    """value as a finite float, None when it is not one (booleans are not numbers here)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def _in_range(label: str, value: Any, low: float, high: float, low_ok: bool, problems: list[str]) -> float | None:
    x = _number(value)
    if x is None or x > high or x < low or (x == low and not low_ok):
        problems.append(f"{label} must be a number in {'[' if low_ok else '('}{low:g}, {high:g}], got {value!r}")
        return None
    return x


def _fill(label: str, entry: Any, prediction: str, model_dir: Path, problems: list[str]) -> tuple:
    if entry is None:
        return ()
    if prediction in NON_MODEL_PREDICTIONS:
        problems.append(f"{label}: fill applies to a model's fill rule; prediction {prediction!r} has none")
        return ()
    if not isinstance(entry, dict):
        problems.append(f"{label}: fill must be a mapping of {', '.join(FILL_RULE_KEYS)} to numbers")
        return ()
    out = {}
    for key, value in entry.items():
        if key not in FILL_RULE_KEYS:
            problems.append(f"{label}: unknown fill key {key!r} (fill takes {', '.join(FILL_RULE_KEYS)})")
            continue
        x = _in_range(f"{label}: fill.{key}", value, *FILL_RANGES[key], problems)
        if x is not None:
            out[key] = x
    stored = model_dir / prediction / "ensemble.json"
    if out and stored.is_file():   # the whole rule, overrides applied, as the predictor will check it
        from ctramp_inference.models.ensemble import EnsembleConfig
        try:
            EnsembleConfig(**{**json.loads(stored.read_text())["config"], **out})
        except (KeyError, TypeError, ValueError) as exc:
            problems.append(f"{label}: fill: {exc}")
    return tuple(sorted(out.items()))


def _unknown_cost(label: str, value: Any, problems: list[str]) -> tuple:
    costs = value if isinstance(value, dict) else {e: value for e in EXPERIMENTS}
    out = {}
    for experiment, cost in costs.items():
        if experiment not in EXPERIMENTS:
            problems.append(f"{label}: unknown_cost takes a number or {', '.join(EXPERIMENTS)}, got {experiment!r}")
            continue
        x = _in_range(f"{label}: unknown_cost" + (f".{experiment}" if isinstance(value, dict) else ""), cost,
                      0.0, UNKNOWN_COST_MAX, True, problems)
        if x is not None:
            out[experiment] = x
    return tuple(sorted(out.items()))


def _navigator(label: str, entry: Any, problems: list[str]) -> tuple[tuple, PredictionCostConfig]:
    if entry is None:
        return (), PredictionCostConfig()
    if not isinstance(entry, dict):
        problems.append(f"{label}: navigator must be a mapping of {', '.join(NAVIGATOR_KEYS)}")
        return (), PredictionCostConfig()
    unknown = [k for k in entry if k not in NAVIGATOR_KEYS]
    for k in unknown:
        problems.append(f"{label}: unknown navigator key {k!r} (navigator takes {', '.join(NAVIGATOR_KEYS)})")
    costs = _unknown_cost(f"{label}: navigator", entry["unknown_cost"], problems) if "unknown_cost" in entry else ()
    values = {}
    for key in COST_KEYS:
        if key in entry:
            x = _number(entry[key])
            if x is None:
                problems.append(f"{label}: navigator.{key} must be a finite number, got {entry[key]!r}")
            else:
                values[key] = x
    cost_cfg = PredictionCostConfig(**values)
    try:
        cost_cfg.validate()
    except ValueError as exc:
        problems.append(f"{label}: navigator: {exc} (got {values})")
        cost_cfg = PredictionCostConfig()
    return costs, cost_cfg


def _candidate(entry: Any, index: int, where: str, methods: tuple[str, ...], problems: list[str]) -> Candidate | None:
    if not isinstance(entry, dict):
        problems.append(f"{where}: candidates[{index}] must be a mapping of {', '.join(CANDIDATE_KEYS)}")
        return None
    label = f"{where}: candidate {entry.get('name', index)!r}"
    before = len(problems)
    for key in entry:
        if key not in CANDIDATE_KEYS:
            problems.append(f"{label}: unknown key {key!r} (a candidate takes {', '.join(CANDIDATE_KEYS)})")
    name, prediction = str(entry.get("name", "")), entry.get("prediction")
    if not re.fullmatch(r"[a-z0-9_]+", name):
        problems.append(f"{label}: name must be lower-case letters, digits and '_', got {entry.get('name')!r}")
    elif name in GOAL_VARIANTS + EXPLORE_VARIANTS:
        problems.append(f"{label}: {name!r} is a built-in variant of ctramp-nav-eval; give the candidate another name")
    choices = NON_MODEL_PREDICTIONS + methods
    if prediction not in choices:
        problems.append(f"{label}: unknown prediction {prediction!r} (choose {', '.join(choices)})")
        return None
    model_dir = Path(str(entry.get("model_dir", "models")))
    if prediction in methods:
        from ctramp_inference.models.bundle import required_files
        missing = [f for f in required_files(prediction) if not (model_dir / f).is_file()]
        if missing:
            problems.append(f"{label}: model files missing in {model_dir}: {', '.join(missing)}")
    elif "model_dir" in entry:
        problems.append(f"{label}: model_dir is for a model prediction; {prediction!r} reads no weights")
    fill = _fill(label, entry.get("fill"), prediction, model_dir, problems)
    costs, cost_cfg = _navigator(label, entry.get("navigator"), problems)
    if len(problems) > before:
        return None
    return Candidate(name=name, prediction=prediction, model_dir=str(model_dir), fill=fill, unknown_cost=costs,
                     prediction_cost=cost_cfg)


def parse_candidates(doc: Any, where: str = "candidates") -> tuple[Candidate, ...]:
    """The candidates of a loaded YAML document (CandidateError naming every problem)."""
    problems: list[str] = []
    if not isinstance(doc, dict) or not isinstance(doc.get("candidates"), list) or not doc["candidates"]:
        raise CandidateError(f"{where}: needs 'candidates:', a non-empty list of candidates")
    problems += [f"{where}: unknown top-level key {k!r} (the file holds 'candidates')"
                 for k in doc if k != "candidates"]
    methods = model_methods()
    found = [_candidate(e, k, where, methods, problems) for k, e in enumerate(doc["candidates"])]
    names = [c.name for c in found if c is not None]
    problems += [f"{where}: candidate name {n!r} is used more than once" for n in sorted({n for n in names
                                                                                         if names.count(n) > 1})]
    if problems:
        raise CandidateError("; ".join(problems))
    return tuple(c for c in found if c is not None)


def load_candidates(path: Path | str) -> tuple[Candidate, ...]:
    """Read and check a candidates file (CandidateError on any problem, naming it)."""
    import yaml
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise CandidateError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise CandidateError(f"{path}: not valid YAML ({exc})") from None
    return parse_candidates(doc, str(path))
