"""The held-out ("out of distribution") suite file: which datasets, what each holds out, how to make it.

A suite file (YAML; the default is config/ood_suite.yaml beside this package) lists sets::

    root: ../../../..            # folder the relative paths below are taken from (relative to this file)
    sets:
      - name: test_terraces      # [a-z0-9_], unique
        role: test               # val: designs are chosen on it; test: never used for design
        varies: family           # what it holds out: family | obstacles | sensor | none (today's world)
        world_config: ros2_ws/src/ctramp_sim/config/worlds/test_terraces.yaml   # null: today's world
        dataset: data/ood/test_terraces/dataset
        seeds: 1103000:1103030   # the environments that make it (no two sets share one)
        bags: data/ood/test_terraces/bags     # optional, default: 'bags' beside the dataset
        sim_seconds: 60          # optional (60); cells: 128 optional; split: test optional

Anything else (an unknown key, a role other than val/test, a world config that is not there, two
sets with one name or overlapping seeds) is a SuiteError naming the set and the key. Plain YAML and
paths only: reading a suite never loads the simulator or the models. Its sets' outcomes (SetOutcome)
and the targets each held-out set is held to (OOD_TARGETS, ood_targets) are here too, so the runner
(ood.py) and the report (ood_report.py) share them.
"""
from __future__ import annotations

import math
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from ctramp_common.paths import shown_path
from ctramp_inference.benchmark.analysis import same_cells_name

ROLES = ("val", "test")
AXES = ("family", "obstacles", "sensor", "none")
AXIS_LABELS = {"family": "terrain family", "obstacles": "obstacles", "sensor": "sensor",
               "none": "none (today's world)"}
TOP_KEYS = ("root", "sets")
REQUIRED_KEYS = ("name", "role", "varies", "world_config", "dataset", "seeds")
OPTIONAL_KEYS = {"bags": None, "sim_seconds": 60.0, "cells": 128, "split": "test"}
DEFAULT_SUITE = Path(__file__).resolve().parents[2] / "config" / "ood_suite.yaml"


class SuiteError(ValueError):
    """A suite file that cannot be used; the message names the file, the set and the key."""


@dataclass(frozen=True)
class SuiteSet:
    name: str
    role: str                      # "val" | "test"
    varies: str                    # one of AXES
    world_config: Optional[Path]   # None: today's world
    dataset: Path
    bags: Path
    seeds: tuple[int, int]         # half-open [first, end)
    sim_seconds: float = 60.0
    cells: int = 128
    split: str = "test"

    @property
    def seeds_text(self) -> str:
        return f"{self.seeds[0]}:{self.seeds[1]}"

    def make_commands(self) -> list[str]:
        """The two commands that generate this set's environments and build its dataset."""
        gen = ["ctramp-generate-dataset", "--out", shown_path(self.bags), "--seeds", self.seeds_text,
               "--sim-seconds", f"{self.sim_seconds:g}", "--workers", "2"]
        if self.world_config is not None:
            gen += ["--world-config", shown_path(self.world_config)]
        build = ["ctramp-build-dataset", "--bags", shown_path(self.bags), "--out", shown_path(self.dataset),
                 "--cells", str(self.cells), "--rotations", "0"]
        if self.split == "test":   # explicit, whatever the default test rule of the builder is
            build += ["--test-seeds", self.seeds_text]
        elif self.split == "val":  # these seeds as val; the test rule names the test environments' seeds only
            build += ["--val-seeds", self.seeds_text, "--test-seeds", "1000000:1000200"]
        return [shlex.join(gen), shlex.join(build)]


@dataclass(frozen=True)
class Suite:
    path: Path
    sets: tuple[SuiteSet, ...]


def parse_seeds(text: Any, where: str) -> tuple[int, int]:
    """'A:B' (half-open, A < B) -> (A, B)."""
    m = re.fullmatch(r"\s*(\d+)\s*:\s*(\d+)\s*", str(text))
    if not m or int(m.group(1)) >= int(m.group(2)):
        raise SuiteError(f"{where}: seeds must be 'A:B' with A < B (half-open), got {text!r}")
    return int(m.group(1)), int(m.group(2))


def _set_from(entry: Any, index: int, root: Path, where: str) -> SuiteSet:
    if not isinstance(entry, dict):
        raise SuiteError(f"{where}: sets[{index}] must be a mapping of keys to values, got {entry!r}")
    label = f"{where}: set {entry.get('name', index)!r}"
    unknown = sorted(set(entry) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise SuiteError(f"{label}: unknown key {unknown[0]!r} "
                         f"(a set takes {', '.join(REQUIRED_KEYS + tuple(OPTIONAL_KEYS))})")
    absent = [k for k in REQUIRED_KEYS if k not in entry]
    if absent:
        raise SuiteError(f"{label}: missing key {absent[0]!r}")
    name = str(entry["name"])
    if not re.fullmatch(r"[a-z0-9_]+", name):
        raise SuiteError(f"{label}: name must be lower-case letters, digits and '_' (it names a folder)")
    if entry["role"] not in ROLES:
        raise SuiteError(f"{label}: role must be val or test, got {entry['role']!r}")
    if entry["varies"] not in AXES:
        raise SuiteError(f"{label}: varies must be one of {', '.join(AXES)}, got {entry['varies']!r}")
    world = entry["world_config"]
    world_path = None if world in (None, "") else root / str(world)
    if world_path is not None and not world_path.is_file():
        raise SuiteError(f"{label}: world_config {world_path} does not exist")
    if world_path is None and entry["varies"] != "none":
        raise SuiteError(f"{label}: world_config is empty (today's world) but varies is {entry['varies']!r}")
    opts = {k: entry.get(k, v) for k, v in OPTIONAL_KEYS.items()}
    try:
        sim_seconds, cells = float(opts["sim_seconds"]), int(opts["cells"])
    except (TypeError, ValueError):
        raise SuiteError(f"{label}: sim_seconds and cells must be numbers") from None
    if sim_seconds <= 0 or cells <= 0:
        raise SuiteError(f"{label}: sim_seconds and cells must be > 0")
    dataset = root / str(entry["dataset"])
    bags = root / str(opts["bags"]) if opts["bags"] else dataset.parent / "bags"
    return SuiteSet(name=name, role=entry["role"], varies=entry["varies"], world_config=world_path,
                    dataset=dataset, bags=bags, seeds=parse_seeds(entry["seeds"], label),
                    sim_seconds=sim_seconds, cells=cells, split=str(opts["split"]))


def load_suite(path: Path | str) -> Suite:
    """Read and check a suite file (SuiteError on any problem, naming it)."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SuiteError(f"suite file {path}: cannot read ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise SuiteError(f"suite file {path}: not YAML ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("sets"), list) or not data["sets"]:
        raise SuiteError(f"{path}: needs a non-empty list 'sets' (see {DEFAULT_SUITE.name})")
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise SuiteError(f"{path}: unknown key {unknown[0]!r} (a suite file takes {', '.join(TOP_KEYS)})")
    root = (path.parent / str(data.get("root", "."))).resolve()
    sets = tuple(_set_from(e, k, root, str(path)) for k, e in enumerate(data["sets"]))
    for k, a in enumerate(sets):
        for b in sets[:k]:
            if a.name == b.name:
                raise SuiteError(f"{path}: two sets are named {a.name!r}")
            if a.seeds[0] < b.seeds[1] and b.seeds[0] < a.seeds[1]:
                raise SuiteError(f"{path}: sets {b.name!r} ({b.seeds_text}) and {a.name!r} ({a.seeds_text}) "
                                 "share seeds, so they would share environments")
    return Suite(path, sets)


def _counts(values: list[Any]) -> str:
    tally: dict[Any, int] = {}
    for v in values:
        tally[v] = tally.get(v, 0) + 1
    return ", ".join(f"{k} ({n})" for k, n in sorted(tally.items(), key=lambda kv: (-kv[1], str(kv[0]))))


def _span(values: list[float], unit: str) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.2f} {unit}" if lo == hi else f"{lo:.2f}-{hi:.2f} {unit}"


def world_draw_summary(manifest: dict[str, Any], seeds: list[int]) -> dict[str, Any]:
    """What the manifest's world_draws hold for ``seeds``: families, obstacle kinds, rings, mounts."""
    draws = manifest.get("world_draws") or {}
    found = [draws[str(s)] for s in seeds if str(s) in draws]
    if not found:
        return {"n_draws": 0, "text": "no world_draws in the manifest: today's world (diamond_square, "
                                      "blobs, 16 rings at 0.29 m)"}
    fams = [d.get("terrain_family") for d in found]
    kinds = [k for d in found for k in d.get("obstacle_kinds", [])]
    rings = [int(d.get("lidar_rings", 0)) for d in found]
    mounts = [float(d.get("lidar_mount_height_m", float("nan"))) for d in found]
    pitch = [float(d.get("lidar_mount_pitch_deg", 0.0)) for d in found]
    relief = [float(d.get("relief_m", float("nan"))) for d in found]
    text = (f"{len(found)} draws: families {_counts(fams)}; obstacle kinds {_counts(kinds)}; "
            f"rings {_counts(rings)}; mount height {_span(mounts, 'm')}, pitch {_span(pitch, 'deg')}; "
            f"relief {_span(relief, 'm')}")
    return {"n_draws": len(found), "families": sorted(set(fams)), "obstacle_kinds": sorted(set(kinds)),
            "rings": sorted(set(rings)), "mount_height_m": [min(mounts), max(mounts)],
            "mount_pitch_deg": [min(pitch), max(pitch)], "text": text}


def draw_mismatch(world_config: Optional[Path], summary: dict[str, Any]) -> str:
    """'' when the draws are what the set's world config allows, else what differs (wrong dataset?)."""
    if world_config is None:
        return "" if summary["n_draws"] == 0 else "world_draws found, but the set is today's world"
    if summary["n_draws"] == 0:
        return f"no world_draws in the manifest, but the set draws from {world_config.name}"
    import yaml

    spec = yaml.safe_load(world_config.read_text()) or {}
    allowed = {"families": (spec.get("terrain") or {}).get("families"),
               "obstacle_kinds": (spec.get("obstacles") or {}).get("kinds"),
               "rings": (spec.get("lidar") or {}).get("rings")}
    out = []
    for key, want in allowed.items():
        if want is None:
            continue
        want = set(want if isinstance(want, list) else [want])
        extra = sorted(set(summary[key]) - want, key=str)
        if extra:
            out.append(f"{key} {extra} not in {world_config.name}'s {sorted(want, key=str)}")
    return "; ".join(out)


OOD_TARGETS = {   # per held-out set, on the cells the default predicts (docs/ood.md)
    "obstacle_iou_margin": 0.05,     # default's obstacle IoU >= its nearest_same_cells' + this
    "region_precision_min": 0.85,
}


@dataclass
class SetOutcome:
    """One set of the suite: whether it ran, and its numbers."""

    set: SuiteSet
    status: str                                    # "ok" | "not generated" | "error"
    detail: str = ""
    env_seeds: list[int] = field(default_factory=list)
    draws: dict[str, Any] = field(default_factory=dict)
    mismatch: str = ""                             # draws that its world config does not allow
    methods: dict[str, Any] = field(default_factory=dict)
    references: dict[str, str] = field(default_factory=dict)   # nearest_same_cells[M] -> M
    summary: dict[str, Any] = field(default_factory=dict)
    paired: dict[str, Any] = field(default_factory=dict)       # method -> metric -> paired diff vs its ref
    targets: dict[str, Any] = field(default_factory=dict)
    report: str = ""


def ood_targets(summary: dict[str, Any], paired: dict[str, Any], default: str) -> dict[str, Any]:
    """The held-out targets of one set: both-ground terrain MAE <= the same-cells nearest's, obstacle
    IoU >= the nearest's + margin, region precision >= the floor; means over environments."""
    ref = same_cells_name(default)

    def mean(method: str, metric: str) -> float:
        return float(summary.get(method, {}).get(metric, {}).get("mean", float("nan")))

    ok = math.isfinite
    mae_a, mae_b = mean(default, "terrain_mae_both_ground_m"), mean(ref, "terrain_mae_both_ground_m")
    iou_a, iou_b = mean(default, "obstacle_iou"), mean(ref, "obstacle_iou")
    prec = mean(default, "region_precision")
    need_iou = iou_b + OOD_TARGETS["obstacle_iou_margin"]
    crit = {
        "terrain_mae_both_ground_vs_nearest": {
            "method": mae_a, "reference": mae_b, "passed": ok(mae_a) and ok(mae_b) and mae_a <= mae_b,
            "paired_diff": paired.get(default, {}).get("terrain_mae_both_ground_m"),
            "summary": f"terrain MAE on cells both call ground {mae_a:.4f} m <= same-cells nearest {mae_b:.4f} m"},
        "obstacle_iou_vs_nearest": {
            "method": iou_a, "reference": iou_b, "required": need_iou, "passed": ok(iou_a) and ok(iou_b)
            and iou_a >= need_iou, "paired_diff": paired.get(default, {}).get("obstacle_iou"),
            "summary": f"obstacle IoU {iou_a:.3f} >= same-cells nearest {iou_b:.3f} + "
                       f"{OOD_TARGETS['obstacle_iou_margin']:.2f}"},
        "region_precision_min": {
            "value": prec, "required": OOD_TARGETS["region_precision_min"],
            "passed": ok(prec) and prec >= OOD_TARGETS["region_precision_min"],
            "summary": f"region precision {prec:.3f} >= {OOD_TARGETS['region_precision_min']:.2f}"},
    }
    for c in crit.values():
        c["passed"] = bool(c["passed"])
    failed = [k for k, c in crit.items() if not c["passed"]]
    return {"default_method": default, "reference": ref, "targets": dict(OOD_TARGETS), "criteria": crit,
            "passed": not failed, "reason": "all met" if not failed else "failed: " + ", ".join(failed)}
