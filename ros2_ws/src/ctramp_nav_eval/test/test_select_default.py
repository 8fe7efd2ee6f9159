"""ctramp-select-default: validation seeds only, the candidates file's errors, validation data only,
and one tiny run end to end (1 environment, short time limits) writing selection.md."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from ctramp_nav_eval import select_default
from ctramp_nav_eval.candidates import CandidateError, load_candidates, parse_candidates
from ctramp_nav_eval.selection_offline import OfflineDataError, resolve_sets
from ctramp_nav_eval.validation_seeds import validation_seeds_problem

ROOT = Path(__file__).resolve().parents[4]
MODELS = ROOT / "models"
TINY = """candidates:
  - {name: own_map_only, prediction: none}
  - {name: nearest_fill, prediction: nearest, navigator: {unknown_cost: {goals: 1.0}}}
"""
C, SIZE_M = 32, 30.0


def exit_code_and_stderr(argv: list[str], capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exc:
        select_default.main(argv)
    return exc.value.code, capsys.readouterr().err


@pytest.fixture()
def tiny_candidates(tmp_path: Path) -> Path:
    path = tmp_path / "candidates.yaml"
    path.write_text(TINY)
    return path


@pytest.mark.parametrize("seed0, envs, named", [
    (1_000_000, 10, "test environments"),
    (1_999_995, 10, "test environments"),
    (0, 10, "training and validation environments of the models"),
    (2_000_030, 5, "calibration set"),
    (3_000_000, 100, "randomised training worlds"),
    (4_999_990, 20, "leave the validation block"),
    (5_999_990, 20, "leave the validation block"),
])
def test_test_and_training_seeds_are_refused(tiny_candidates: Path, tmp_path: Path, capsys, seed0, envs, named):
    code, err = exit_code_and_stderr(["--candidates", str(tiny_candidates), "--val-seed0", str(seed0),
                                      "--envs", str(envs), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and named in err, err
    assert not (tmp_path / "out").exists()       # refused before anything ran


def test_the_validation_block_is_accepted():
    assert validation_seeds_problem(5_000_000, 100) == "" and validation_seeds_problem(5_999_999, 1) == ""


def _problems(text: str) -> str:
    import yaml
    with pytest.raises(CandidateError) as exc:
        parse_candidates(yaml.safe_load(text), "c.yaml")
    return str(exc.value)


@pytest.mark.parametrize("entry, named", [
    ("{name: a, prediction: nearest, fil: {}}", "unknown key 'fil'"),
    ("{name: a, prediction: telepathy}", "unknown prediction 'telepathy' (choose none, nearest, vae"),
    ("{name: a, prediction: fill_residual, model_dir: /nonexistent}",
     "model files missing in /nonexistent: fill_residual/ensemble.json, fill_residual/network.safetensors"),
    ("{name: a, prediction: fill_residual, fill: {region_threshold: 1.5}}", "fill.region_threshold must be a number"),
    ("{name: a, prediction: fill_residual, fill: {region: 0.5}}", "unknown fill key 'region'"),
    ("{name: a, prediction: fill_residual, fill: {obstacle_fill_prob: 0}}", "fill.obstacle_fill_prob"),
    ("{name: a, prediction: nearest, fill: {region_threshold: 0.5}}", "prediction 'nearest' has none"),
    ("{name: a, prediction: none, navigator: {lethal_probability: 0}}", "lethal_probability in (0, 1]"),
    ("{name: a, prediction: none, navigator: {unknown_cost: 20}}", "unknown_cost must be a number in [0, 10]"),
    ("{name: a, prediction: none, navigator: {unknown_cost: {goal: 1}}}", "got 'goal'"),
    ("{name: a, prediction: none, navigator: {obstacle_cost: true}}", "obstacle_cost must be a finite number"),
    ("{name: a, prediction: none, navigator: {speed: 2}}", "unknown navigator key 'speed'"),
    ("{name: nearest, prediction: nearest}", "'nearest' is a built-in variant"),
    ("{name: A b, prediction: none}", "name must be lower-case"),
])
def test_a_bad_candidate_is_named(entry: str, named: str):
    assert named in _problems(f"candidates:\n  - {entry}\n"), _problems(f"candidates:\n  - {entry}\n")


def test_every_problem_of_the_file_is_named_and_exits_2(tmp_path: Path, capsys):
    assert "used more than once" in _problems("candidates:\n  - {name: a, prediction: none}\n"
                                              "  - {name: a, prediction: nearest}\n")
    assert "unknown top-level key 'model'" in _problems("model: x\ncandidates:\n  - {name: a, prediction: none}\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text("candidates:\n  - {name: a, prediction: telepathy}\n  - {name: b, prediction: none, colour: red}\n")
    code, err = exit_code_and_stderr(["--candidates", str(bad), "--envs", "1", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "'telepathy'" in err and "unknown key 'colour'" in err
    code, err = exit_code_and_stderr(["--candidates", str(tmp_path / "none.yaml"), "--out", str(tmp_path)], capsys)
    assert code == 2 and "cannot be read" in err


def test_the_shipped_candidates_file_loads():
    cands = load_candidates(ROOT / "ros2_ws/src/ctramp_nav_eval/config/default_candidates.yaml")
    assert "fill_residual" in {c.name for c in cands} and any(not c.learned for c in cands)
    assert len({c.digest for c in cands}) == len(cands)


def write_dataset(root: Path, splits: dict[str, list[int]]) -> Path:
    """A tiny dataset in the dataset_format.md layout: one shard per split, 2 triplets per environment."""
    rng = np.random.default_rng(0)
    root.mkdir(parents=True)
    res = SIZE_M / C
    y, x = (np.mgrid[0:C, 0:C] + 0.5) * res
    manifest = {"format_version": 1, "generator_version": "test", "map_cells": C, "size_m": SIZE_M,
                "resolution_m": res, "rotations": [0], "masking": False, "splits": {}}
    for split, seeds in splits.items():
        cols: dict[str, list] = {}
        for seed in seeds:
            gt = (0.15 + 0.1 * np.sin(x / 5.0 + seed)).astype(np.float32)
            obst = np.zeros((C, C), bool)
            obst[10:13, 14:17] = True
            gt[obst] += 0.7
            traj = np.stack([np.linspace(3, 27, 40), np.full(40, 15.0)], axis=1).astype(np.float32)
            for k in range(2):
                inp = np.full((C, C), np.nan, np.float32)
                seen = np.hypot(x - rng.uniform(8, 22), y - 15.0) < 6.0
                inp[seen] = gt[seen]
                target = inp.copy()
                near = np.abs(y - 15.0) < 3.0
                target[near] = gt[near]
                for key, v in (("input_height", inp), ("target_height", target), ("gt_height", gt),
                               ("gt_obstacle", obst), ("peer_traj", traj), ("peer_traj_len", 40), ("env_seed", seed),
                               ("rotation", 0), ("t_s", 5.0 * (k + 1)), ("observer", 0), ("peer", 1)):
                    cols.setdefault(key, []).append(v)
        shard = f"triplets_{split}_0000.npz"
        np.savez(root / shard, **{k: np.asarray(v) for k, v in cols.items()})
        manifest["splits"][split] = {"seeds": seeds, "triplet_shards": [shard], "pair_shards": [],
                                     "n_triplets": len(cols["env_seed"]), "n_pairs": 0}
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def test_offline_data_is_validation_data_only(tmp_path: Path):
    val = write_dataset(tmp_path / "trainval", {"train": [1, 2], "val": [9, 19]})
    ridged = write_dataset(tmp_path / "ridged", {"test": [1_100_000, 1_100_001]})   # the suite's val_ridged seeds
    (s1, s2) = resolve_sets([val, ridged])
    assert (s1.split, s1.seeds, s2.name, s2.split) == ("val", (9, 19), "val_ridged", "test")
    cases = [(write_dataset(tmp_path / "today_test", {"test": [1_000_000, 1_000_001]}), "test set 'today'"),
             (write_dataset(tmp_path / "other_test", {"test": [1_500_000]}), "no val split"),
             (write_dataset(tmp_path / "terraces", {"test": [1_103_000]}), "test set 'test_terraces'"),
             (write_dataset(tmp_path / "leaky_val", {"val": [1_000_005]}), "its val split holds test seeds"),
             (tmp_path / "missing", "no manifest.json")]
    for path, named in cases:
        with pytest.raises(OfflineDataError, match=named):
            resolve_sets([path])


def _model_files_digest() -> str:
    h = hashlib.sha256()
    for f in sorted(MODELS.rglob("*")):
        if f.is_file():
            h.update(str(f.relative_to(MODELS)).encode() + f.read_bytes())
    return h.hexdigest()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_tiny_selection_end_to_end(tmp_path: Path, capsys):
    """Two references and one model candidate with a fill override, 1 environment, short limits: every
    experiment runs, the offline guards run on a val split, selection.md and selection.json are
    written, models/ is untouched and a rerun runs nothing again."""
    cands = tmp_path / "candidates.yaml"
    cands.write_text(TINY + "  - name: fill_residual_r07\n    prediction: fill_residual\n"
                            f"    model_dir: {MODELS}\n    fill: {{region_threshold: 0.7}}\n")
    val = write_dataset(tmp_path / "val_data", {"train": [1], "val": [9, 19]})
    before = _model_files_digest()
    out = tmp_path / "sel"
    argv = ["--candidates", str(cands), "--val-seed0", "5000000", "--envs", "1", "--out", str(out),
            "--goal-timeout", "3", "--explore-seconds", "4", "--offline-data", str(val)]
    assert select_default.main(argv) == 0
    printed = capsys.readouterr().out
    runs = (out / "closed_loop" / "runs.jsonl").read_text().splitlines()
    units = [json.loads(line) for line in runs]
    assert not [u["error"] for u in units if u["error"]]
    keys = [u["key"] for u in units]
    assert any(k.startswith("goals/default/5000000/candidates-") for k in keys)
    assert any(k.startswith("goals/dense/5000000/candidates-") for k in keys)
    rows = [r for u in units for r in u["rows"]]
    variants = {(r["experiment"], r["variant"]) for r in rows}
    names = ("own_map_only", "nearest_fill", "fill_residual_r07")
    assert {("explore", v) for v in ("nearest_frontier", "map_share") + names} <= variants
    assert {("goals", v) for v in ("own", "map_share") + names} <= variants   # this seed has a goal in each density
    assert {r["setting"] for r in rows if r["experiment"] == "goals"} == {"default", "dense"}
    assert {r["unknown_cost"] for r in rows if r["variant"] == "nearest_fill" and r["experiment"] == "goals"} == {1.0}
    md = (out / "selection.md").read_text()
    assert "## Rule" in md and "Closed-loop score" in md and "5,000,000-5,000,000" in md
    for name in names:
        assert f"| {name} |" in md
    record = json.loads((out / "selection.json").read_text())
    assert {c["name"] for c in record["candidates"]} == set(names)
    by = {c["name"]: c for c in record["candidates"]}
    assert set(by["fill_residual_r07"]["offline"]) == {f"{val}:val"}
    assert by["nearest_fill"]["guards"]["status"] == "not applied"
    assert record["winner"] in (None, "fill_residual_r07")     # references never win
    assert ("winner: " in printed) == (record["winner"] is not None)
    assert _model_files_digest() == before                     # the fill override never touched the files
    assert select_default.main(argv) == 0                      # a rerun skips every unit
    assert (out / "closed_loop" / "runs.jsonl").read_text().splitlines() == runs
