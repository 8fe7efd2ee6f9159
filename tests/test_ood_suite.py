"""ctramp-benchmark --suite ood on a tiny held-out set made by the real tools.

Two terraces environments (test_terraces.yaml) and two of today's world, 20 simulated seconds each
at 64 cells, through ctramp-generate-dataset and ctramp-build-dataset; a tiny untrained fill_residual
that fills every unknown cell and calls no obstacle, so every column has a number. The suite runs on
them, writes both role tables with the held-out columns, marks a set without a dataset "not
generated" with the commands that make it, stops on it with --require-all, and refuses bad suite
files naming the problem. The regression-fixture tool writes a held-out fixture from the same set.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from ctramp_datasets.cli import main as generate
from ctramp_inference.benchmark import cli as benchmark
from ctramp_inference.benchmark.suite import DEFAULT_SUITE, draw_mismatch, load_suite, world_draw_summary
from ctramp_inference.data.build_dataset import main as build
from ctramp_inference.models.bundle import save_ensemble
from ctramp_inference.models.ensemble import EnsembleConfig, MapCompletionEnsemble

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ROOT / "ros2_ws" / "src" / "ctramp_sim" / "config" / "worlds"
QUICK = ["--workers", "1", "--sim-seconds", "20", "--cells", "64", "--lidar-steps", "90", "--no-progress"]
TERRACES, TODAY = "4400000:4400002", "1000000:1000002"


def _dataset(root: Path, seeds: str, world: Path | None) -> Path:
    extra = ["--world-config", str(world)] if world else []
    assert generate(["--out", str(root / "bags"), "--seeds", seeds, *QUICK, *extra]) == 0
    assert build(["--bags", str(root / "bags"), "--out", str(root / "dataset"), "--cells", "64",
                  "--rotations", "0", "--test-seeds", seeds, "--no-progress"]) == 0
    return root / "dataset"


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("ood")
    terraces = _dataset(tmp / "terraces", TERRACES, WORLDS / "test_terraces.yaml")
    today = _dataset(tmp / "today", TODAY, None)
    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    save_ensemble(MapCompletionEnsemble(EnsembleConfig(   # fills every unknown cell, calls no obstacle
        method="fill_residual", map_cells=64, widths=[8, 8, 8], latent_channels=8, region_threshold=0.0,
        obstacle_logit_offset=-20.0)), tmp / "models")
    suite = {"root": str(tmp), "sets": [
        {"name": "today", "role": "test", "varies": "none", "world_config": None,
         "dataset": str(today), "seeds": TODAY},
        {"name": "val_ridged", "role": "val", "varies": "family", "world_config": str(WORLDS / "val_ridged.yaml"),
         "dataset": "missing/val_ridged/dataset", "seeds": "4100000:4100030"},
        {"name": "test_terraces", "role": "test", "varies": "family",
         "world_config": str(WORLDS / "test_terraces.yaml"), "dataset": str(terraces), "seeds": TERRACES}]}
    (tmp / "suite.yaml").write_text(yaml.safe_dump(suite))
    return {"tmp": tmp, "suite": tmp / "suite.yaml", "models": tmp / "models", "terraces": terraces,
            "data": suite}


def _suite_args(world: dict, out: Path, *extra: str) -> list[str]:
    return ["--suite", "ood", "--suite-config", str(world["suite"]), "--model-dir", str(world["models"]),
            "--out", str(out), *extra]


def test_suite_writes_both_role_tables_with_the_held_out_columns(world, tmp_path):
    out = tmp_path / "ood"
    assert benchmark.main(_suite_args(world, out, "--methods", "nearest")) == 0
    md = (out / "ood.md").read_text()
    assert "## Validation sets (designs are chosen on these): terrain family" in md
    assert "## Test sets (never used for a design choice): terrain family" in md
    for header in ("terrain MAE, cells both call ground [m]: default / same-cells nearest",
                   "obstacle IoU, pred. cells: default / same-cells nearest", "region precision", "region recall",
                   "obstacle bleed", "height MAE, all pred. cells [m]", "| envs |",
                   "target: terrain MAE both ground <= nearest", "target: IoU >= nearest + 0.05",
                   "target: region precision >= 0.85"):
        assert md.count(header) >= 2, header            # in the val table and the test table
    assert md.count("| today (in distribution, test) |") == 2   # the reference row in each table
    report = json.loads((out / "ood.json").read_text())
    sets = {s["name"]: s for s in report["sets"]}
    assert [sets[n]["status"] for n in ("today", "val_ridged", "test_terraces")] == ["ok", "not generated", "ok"]
    terraces = sets["test_terraces"]
    assert terraces["n_envs"] == 2 and terraces["env_seeds"] == [4400000, 4400001]
    assert terraces["world_draws"]["families"] == ["terraces"] and terraces["draw_mismatch"] == ""
    assert sets["today"]["world_draws"]["n_draws"] == 0 and sets["today"]["draw_mismatch"] == ""
    # the row shows the numbers of ood.json, and each target's verdict follows from them
    s = terraces["summary"]
    ref = "nearest_same_cells[fill_residual]"
    mae, mae_ref = (s[m]["terrain_mae_both_ground_m"]["mean"] for m in ("fill_residual", ref))
    row = next(line for line in md.splitlines() if line.startswith("| test_terraces |"))
    assert f"{mae:.3f} [" in row and f"/ {mae_ref:.3f} [" in row and "| 2 |" in row
    crit = terraces["targets"]["criteria"]
    assert crit["terrain_mae_both_ground_vs_nearest"]["passed"] == (mae <= mae_ref)
    iou, iou_ref = (s[m]["obstacle_iou"]["mean"] for m in ("fill_residual", ref))
    assert crit["obstacle_iou_vs_nearest"]["passed"] == (iou >= iou_ref + 0.05)
    assert crit["region_precision_min"]["passed"] == (s["fill_residual"]["region_precision"]["mean"] >= 0.85)
    assert row.split("|")[-4:-1] == [" PASS " if crit[k]["passed"] else " FAIL " for k in
                                     ("terrain_mae_both_ground_vs_nearest", "obstacle_iou_vs_nearest",
                                      "region_precision_min")]
    assert "families terraces (2)" in md and "rings 16 (2)" in md
    # the missing set: "not generated", with the commands that make it
    assert "| val_ridged | terrain family | **not generated** |" in md
    line = next(x for x in md.splitlines() if x.startswith("- `val_ridged`"))
    assert "ctramp-generate-dataset --out" in line and "--seeds 4100000:4100030" in line
    assert "val_ridged.yaml" in line and "ctramp-build-dataset --bags" in line
    # --methods: beside the default, in a table of their own; each set's full benchmark report
    assert "## Other methods" in md and "| test_terraces | test | nearest |" in md
    assert (out / "sets" / "test_terraces" / "benchmark.md").is_file()
    assert f"**{int(terraces['targets']['passed'])} of 1 held-out test sets meet every target" in md


def test_roles_val_runs_the_validation_sets_only(world, tmp_path, capsys):
    out = tmp_path / "ood"
    assert benchmark.main(_suite_args(world, out, "--roles", "val")) == 0
    names = {s["name"] for s in json.loads((out / "ood.json").read_text())["sets"]}
    assert names == {"val_ridged"}            # the tiny suite's one val set; no test set was run
    assert benchmark.main(_suite_args(world, tmp_path / "o2", "--roles", "val,train")) == 2
    assert "--roles must be a comma list of val, test" in capsys.readouterr().err


def test_require_all_stops_on_the_set_that_is_not_generated(world, tmp_path, capsys):
    assert benchmark.main(_suite_args(world, tmp_path / "ood", "--require-all")) == 2
    err = capsys.readouterr().err
    assert "set 'val_ridged' is not generated" in err and "ctramp-generate-dataset --out" in err
    assert not (tmp_path / "ood" / "ood.md").exists()


def test_a_dataset_that_is_not_the_sets_is_not_evaluated(world, tmp_path, capsys):
    data = {"root": world["data"]["root"], "sets": [dict(world["data"]["sets"][2], seeds="1:3")]}
    suite = tmp_path / "suite.yaml"
    suite.write_text(yaml.safe_dump(data))
    argv = ["--suite", "ood", "--suite-config", str(suite), "--model-dir", str(world["models"]),
            "--out", str(tmp_path / "ood")]
    assert benchmark.main(argv) == 1
    assert "outside the set's seeds 1:3" in capsys.readouterr().err
    assert "**not evaluated**" in (tmp_path / "ood" / "ood.md").read_text()


def _bad(tmp_path: Path, change) -> Path:
    data = {"root": str(ROOT), "sets": [
        {"name": "test_terraces", "role": "test", "varies": "family",
         "world_config": "ros2_ws/src/ctramp_sim/config/worlds/test_terraces.yaml",
         "dataset": "data/nowhere/dataset", "seeds": "4400000:4400030"}]}
    change(data)
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("change, message", [
    (lambda d: d["sets"][0].update(colour="red"), "unknown key 'colour'"),
    (lambda d: d.update(extra=1), "unknown key 'extra'"),
    (lambda d: d["sets"][0].update(role="train"), "role must be val or test, got 'train'"),
    (lambda d: d["sets"][0].update(world_config="worlds/none.yaml"), "worlds/none.yaml does not exist"),
    (lambda d: d["sets"][0].pop("seeds"), "missing key 'seeds'"),
    (lambda d: d["sets"][0].update(varies="weather"), "varies must be one of"),
    (lambda d: d["sets"].append(dict(d["sets"][0], name="again")), "share seeds"),
], ids=["unknown-set-key", "unknown-top-key", "role", "world-config", "missing-key", "varies", "overlap"])
def test_a_bad_suite_file_exits_2_naming_the_problem(tmp_path, capsys, change, message):
    path = _bad(tmp_path, change)
    assert benchmark.main(["--suite", "ood", "--suite-config", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err


def test_the_default_suite_holds_out_each_axis_for_val_and_test():
    suite = load_suite(DEFAULT_SUITE)
    held = {(s.role, s.varies) for s in suite.sets}
    assert {(r, a) for r in ("val", "test") for a in ("family", "obstacles", "sensor")} <= held
    today = next(s for s in suite.sets if s.name == "today")
    assert today.dataset == ROOT / "data" / "dataset_test" and today.world_config is None and today.role == "test"
    today_val = next(s for s in suite.sets if s.name == "today_val")   # today's world, the calibration seeds
    assert (today_val.role, today_val.split, today_val.seeds) == ("val", "val", (2_000_000, 2_000_040))
    assert "--val-seeds 2000000:2000040" in today_val.make_commands()[1]
    for s in suite.sets:
        assert s.world_config is None or s.world_config.parent == WORLDS
        assert s.seeds[0] >= 1_000_000                  # the builder's test split by default, too


def test_world_draw_summary_and_mismatch():
    manifest = {"world_draws": {"7": {"terrain_family": "ridged", "obstacle_kinds": ["blobs"], "lidar_rings": 64,
                                      "lidar_mount_height_m": 0.5, "relief_m": 0.2},
                                "8": {"terrain_family": "hills", "obstacle_kinds": ["walls"], "lidar_rings": 64,
                                      "lidar_mount_height_m": 0.7, "relief_m": 0.4}}}
    both = world_draw_summary(manifest, [7, 8])
    assert both["families"] == ["hills", "ridged"] and both["mount_height_m"] == [0.5, 0.7]
    assert "mount height 0.50-0.70 m" in both["text"]
    assert draw_mismatch(WORLDS / "val_ridged.yaml", world_draw_summary(manifest, [7])) == ""
    assert "families ['hills'] not in val_ridged.yaml's ['ridged']" in draw_mismatch(WORLDS / "val_ridged.yaml", both)
    assert "rings [64] not in" in draw_mismatch(WORLDS / "test_lidar128_high.yaml", both)
    assert "no world_draws" in draw_mismatch(WORLDS / "val_ridged.yaml", world_draw_summary({}, [7]))


def test_make_regression_set_writes_a_held_out_fixture(world, tmp_path):
    spec = importlib.util.spec_from_file_location("make_regression_set", ROOT / "tools" / "make_regression_set.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out = tmp_path / "regression_set_test_terraces.npz"
    assert tool.main(["--data", str(world["terraces"]), "--name", "test_terraces", "--out", str(out)]) == 0
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
        assert sorted(z["env_seed"].tolist()) == [4400000, 4400001] and z["input_height"].dtype == np.float16
    assert meta["name"] == "test_terraces" and meta["world_draws"]["families"] == ["terraces"]
    assert tool.main(["--data", str(world["terraces"]), "--split", "val", "--out", str(out)]) == 2


def test_suite_and_a_single_dataset_are_one_or_the_other(capsys):
    assert benchmark.main(["--suite", "ood", "--data", "data/dataset_test"]) == 2
    assert "leave out --data" in capsys.readouterr().err
