"""ctramp-benchmark's nearest_same_cells reference, best-per-column marking and acceptance targets."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from ctramp_inference import metrics as M
from ctramp_inference.baselines import NearestFillPredictor, Prediction, nearest_known_fill
from ctramp_inference.benchmark import analysis, report
from ctramp_inference.benchmark import cli as benchmark
from ctramp_inference.models.ensemble import METHODS

C, SIZE_M = 16, 16.0   # 1 m cells


def _sample(seed: int) -> benchmark.Sample:
    """Known left third; gt a ramp with one 2x2 obstacle in the unknown part; peer saw the middle."""
    y, x = np.mgrid[0:C, 0:C].astype(np.float32)
    gt = (0.02 * x + 0.01 * y + 0.001 * seed).astype(np.float32)
    obst = np.zeros((C, C), bool)
    obst[6:8, 8:10] = True
    gt[obst] += 0.8
    inp = np.where(x < 5, gt, np.nan).astype(np.float32)
    target = np.where(x < 11, gt, np.nan).astype(np.float32)
    return benchmark.Sample(inp, target, gt, obst, np.array([[8.0, 2.0], [8.0, 14.0]], np.float32),
                            env_seed=seed, rotation=0, t_s=1.0, shard="s", row=seed)


class SubsetFill:
    """Stand-in learned method: nearest fill + 0.1 m on the unknown cells of columns 5..7 only."""

    def predict(self, height: np.ndarray, peer_traj_xy: np.ndarray) -> Prediction:
        filled, _ = nearest_known_fill(height)
        mask = ~np.isfinite(height)
        mask[:, 8:] = False
        out = np.where(np.isfinite(height), height, np.where(mask, filled + 0.1, np.nan)).astype(np.float32)
        conf = np.where(np.isfinite(height), 1.0, np.where(mask, 0.7, 0.0)).astype(np.float32)
        return Prediction(out, np.zeros((C, C), np.float32), conf, mask)


def _ok(predictor, name: str = "") -> benchmark.Method:
    return benchmark.Method(name, "ok", "stand-in", predictor)


def test_nearest_same_cells_is_scored_only_on_the_methods_cells(tmp_path):
    samples = [_sample(1), _sample(2)]
    methods = {"vae": _ok(SubsetFill(), "vae"), "nearest": _ok(NearestFillPredictor(), "nearest")}
    result = benchmark.run(samples, methods, SIZE_M)
    ref = "nearest_same_cells[vae]"
    assert result.references == {ref: "vae"}
    assert "nearest_same_cells[nearest]" not in result.curves   # only learned methods get one
    rows = {(r["method"], r["env_seed"]): r for r in result.rows}
    for s in samples:
        subset = ~np.isfinite(s.input_height)
        subset[:, 8:] = False
        filled, _ = nearest_known_fill(s.input_height)
        terrain = subset & ~s.gt_obstacle
        want = float(np.mean(np.abs(filled[terrain] - s.gt_height[terrain])))
        r = rows[(ref, s.env_seed)]
        assert r["terrain_mae_m"] == pytest.approx(want, rel=1e-5)
        assert r["n_predicted"] == rows[("vae", s.env_seed)]["n_predicted"] == int(subset.sum())
        assert r["region_precision"] == rows[("vae", s.env_seed)]["region_precision"]
        # the full nearest fill is scored on every unknown cell, farther from the known ones
        assert rows[("nearest", s.env_seed)]["terrain_mae_m"] > want
        assert rows[("vae", s.env_seed)]["terrain_mae_m"] > want   # +0.1 m on the same cells
        # a pair is scored on the cells both call ground (here: every cell, no obstacle calls); rows without
        # a pair have no such cells
        both = subset & ~M.height_obstacle_mask(filled, 1.0)
        assert r["terrain_mae_both_ground_m"] == pytest.approx(
            float(np.mean(np.abs(filled[both] - s.gt_height[both]))), rel=1e-5)
        assert rows[("vae", s.env_seed)]["terrain_mae_both_ground_m"] == pytest.approx(   # the same cells
            float(np.mean(np.abs(filled[both] + 0.1 - s.gt_height[both]))), rel=1e-5)
        assert np.isnan(rows[("nearest", s.env_seed)]["terrain_mae_both_ground_m"])
        assert rows[("vae", s.env_seed)]["obstacle_bleed"] == 0.0
    summary = benchmark.summarize(result)
    assert ref in summary and summary[ref]["information_gain"]["mean"] == summary["vae"]["information_gain"]["mean"]
    comp = analysis.same_cells_comparison(result)
    assert comp["vae"]["terrain_mae_m"]["mean"] > 0

    check = benchmark.target_check(result, summary, "vae")
    report.write_offline_report(tmp_path, result, summary, benchmark.mean_curves(result), check,
                                command="ctramp-benchmark --test", dataset="d", split="test",
                                split_seeds=[1, 2], manifest={}, size_m=SIZE_M)
    md = (tmp_path / "benchmark.md").read_text().splitlines()
    table = [ln for ln in md if ln.startswith("| ")]
    names = [ln.split("|")[1].strip() for ln in table]
    assert names[names.index("vae") + 1] == ref                    # each method beside its reference
    assert any(ln.startswith("Best per column") for ln in md)
    header = next(ln for ln in md if ln.startswith("| method | status"))
    for label in ("terrain MAE, truly-ground pred. cells [m]", "terrain MAE, cells both call ground [m]",
                  "obst. bleed", "height MAE, all pred. cells [m]"):
        assert label in header
    payload = json.loads((tmp_path / "metrics.json").read_text())
    assert payload["same_cells_references"][ref]["method"] == "vae"
    assert ref in payload["summary"] and ref in payload["curves"] and "vae" in payload["vs_nearest_same_cells"]
    assert set(payload["methods"]) == {"vae", "nearest"}            # the reference is not a method
    csv_methods = [ln.split(",")[0] for ln in (tmp_path / "metrics.csv").read_text().splitlines()[1:]]
    assert csv_methods.count(ref) == 2


def test_best_per_column_skips_the_oracle_and_repeated_columns():
    def stats(v):
        return {c: {"mean": v, "lo": float("nan"), "hi": float("nan"), "n_envs": 3} for c in report.TABLE_COLUMNS}
    summary = {"vae": stats(0.5), "nearest_same_cells[vae]": stats(0.6), "oracle": stats(1.0),
               "nearest": stats(0.4)}
    refs = {"nearest_same_cells[vae]": "vae"}
    best = report.best_per_column(summary, list(summary), refs)
    assert best["accuracy_predicted"] == ["nearest_same_cells[vae]"]   # oracle not ranked
    assert best["information_gain"] == ["vae"]                          # the reference only repeats it
    assert best["terrain_mae_m"] == ["nearest"]                         # lower is better
    methods = {n: SimpleNamespace(status="ok") for n in ("vae", "nearest", "oracle")}
    table = report.summary_table(summary, methods, 3, refs)
    assert "| nearest_same_cells[vae] | ok | 0.600 | **0.600** | **0.600** |" in table
    assert "| oracle | ok | 1.000 | 1.000 |" in table


# ---- target check on hand-made per-environment values --------------------------------------------

PASSING = {
    "fill_residual": {"terrain_mae_m": 0.02, "obstacle_iou": 0.50, "region_precision": 0.90,
                      "region_recall": 0.70, "information_gain": 0.12},
    "nearest_same_cells[fill_residual]": {"terrain_mae_m": 0.03, "obstacle_iou": 0.30},
    "vae": {"information_gain": 0.05},
    "vae_cl": {"region_precision": 0.86, "obstacle_iou": 0.40},
    "vae_traj_raster": {"region_precision": 0.80, "obstacle_iou": 0.30},
}


def _curve(ig_max: float, acc: float) -> M.Curve:
    t = np.linspace(0, 1, 5)
    return M.Curve(t, np.linspace(ig_max, 0, 5), np.full(5, acc), np.full(5, acc))


def _fake_result(values, curve_acc=None):
    curve_acc = {"fill_residual": (0.12, 0.99), "vae": (0.05, 0.98), **(curve_acc or {})}
    rows, curves = [], {}
    for method, mv in values.items():
        for env in (1, 2, 3):
            rows.append({"method": method, "env_seed": env, "predict_ms": 1.0,
                         **{m: mv.get(m, 0.5) + 0.001 * (env - 2) for m in M.METRIC_NAMES}})
        curves[method] = [_curve(*curve_acc.get(method, (0.1, 0.5)))]
    methods = {m: SimpleNamespace(status="ok") for m in values if not m.startswith("nearest_same")}
    refs = {m: m[len("nearest_same_cells["):-1] for m in values if m.startswith("nearest_same")}
    result = SimpleNamespace(methods=methods, rows=rows, curves=curves, references=refs)
    return result, analysis.summarize(result)


def test_target_check_passes_when_every_target_is_met():
    result, summary = _fake_result(PASSING)
    check = analysis.target_check(result, summary)
    assert check["default_method"] == "fill_residual"                # preferred when it ran
    assert check["passed"], check["reason"]
    c = check["criteria"]["terrain_mae_vs_same_cells"]
    assert c["method"] == pytest.approx(0.02) and c["reference"] == pytest.approx(0.03)
    assert check["criteria"]["information_gain_ratio"]["value"] == pytest.approx(2.4)
    assert "at least as good" in check["ctramp_vs_raster"]
    md = report.target_section(check)
    assert "default model `fill_residual`: PASS" in md and md.count("- PASS: ") == 9


@pytest.mark.parametrize("method, metric, value, failed", [
    ("nearest_same_cells[fill_residual]", "terrain_mae_m", 0.015, "terrain_mae_vs_same_cells"),
    ("nearest_same_cells[fill_residual]", "obstacle_iou", 0.45, "obstacle_iou_vs_same_cells"),
    ("fill_residual", "region_precision", 0.84, "region_precision_min"),
    ("fill_residual", "region_recall", 0.64, "region_recall_min"),
    ("vae", "information_gain", 0.09, "information_gain_ratio"),
    ("vae_traj_raster", "region_precision", 0.87, "vae_cl_region_precision_vs_raster"),
    ("vae_traj_raster", "obstacle_iou", 0.41, "vae_cl_obstacle_iou_vs_raster"),
])
def test_target_check_fails_exactly_the_missed_target(method, metric, value, failed):
    values = {k: dict(v) for k, v in PASSING.items()}
    values[method][metric] = value
    check = analysis.target_check(*_fake_result(values))
    assert not check["passed"]
    assert [k for k, c in check["criteria"].items() if not c["passed"]] == [failed]
    if failed.startswith("vae_cl_"):
        assert "does NOT beat" in check["ctramp_vs_raster"]
        assert "does NOT beat" in report.target_section(check)


def test_target_check_obstacle_floor_and_curve():
    values = {k: dict(v) for k, v in PASSING.items()}
    values["fill_residual"]["obstacle_iou"] = 0.39
    values["nearest_same_cells[fill_residual]"]["obstacle_iou"] = 0.20
    check = analysis.target_check(*_fake_result(values))
    assert [k for k, c in check["criteria"].items() if not c["passed"]] == ["obstacle_iou_min"]
    # below vae's accuracy somewhere in vae's information-gain range
    check = analysis.target_check(*_fake_result(PASSING, {"fill_residual": (0.12, 0.97)}))
    c = check["criteria"]["curve_on_or_above_vae"]
    assert not c["passed"] and c["margin"] == pytest.approx(-0.01)
    # the curve does not reach vae's largest information gain
    check = analysis.target_check(*_fake_result(PASSING, {"fill_residual": (0.04, 0.99)}))
    assert not check["criteria"]["curve_on_or_above_vae"]["passed"]
    assert analysis.target_check(*_fake_result(PASSING, {"fill_residual": (0.12, 0.97)}),
                                 curve_tol=0.02)["passed"]


def test_target_check_default_method_and_missing_methods():
    values = {k: v for k, v in PASSING.items() if k != "vae_traj_raster"}
    values["nearest_same_cells[vae_cl]"] = {}
    result, summary = _fake_result(values)
    result.methods["fill_residual"].status = "missing"
    assert analysis.choose_default_method(result.methods) == "vae_cl"
    del result.methods["fill_residual"]
    assert analysis.choose_default_method(result.methods) == "vae_cl"
    check = analysis.target_check(result, summary, "vae_cl")
    c = check["criteria"]["vae_cl_region_precision_vs_raster"]
    assert c["evaluable"] is False and c["missing"] == ["vae_traj_raster"] and not check["passed"]
    assert check["ctramp_vs_raster"] == ""
    assert "not evaluable" in report.target_section(check)


def test_documented_command_and_default_out():
    doc = benchmark.__doc__
    assert "--data data/dataset_test --split test" in doc and "--data data/dataset --split test" not in doc
    args = benchmark._parser().parse_args(["--data", "d"])
    assert args.out.as_posix() == "runs/benchmark" and args.default_method is None
    assert benchmark.LEARNED_METHODS == tuple(METHODS)             # a new model appears by itself


def test_missing_test_split_names_the_splits_and_the_dataset_that_has_it(tmp_path, capsys):
    def write(root, splits):
        root.mkdir()
        (root / "manifest.json").write_text(json.dumps({"size_m": SIZE_M, "splits": splits}))
    shard = {"seeds": [1], "triplet_shards": ["t.npz"]}
    write(tmp_path / "dataset", {"train": shard, "val": {"seeds": [2], "triplet_shards": ["v.npz"]}})
    write(tmp_path / "dataset_test", {"test": {"seeds": [10], "triplet_shards": ["x.npz"]}})
    out = tmp_path / "out"
    rc = benchmark.main(["--data", str(tmp_path / "dataset"), "--split", "test", "--methods", "nearest",
                         "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and not out.exists()
    assert "train, val" in err[0] and f"--data {tmp_path / 'dataset_test'}" in err[0]
