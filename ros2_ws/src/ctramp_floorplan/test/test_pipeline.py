"""generate -> train -> benchmark on a tiny configuration, through the command-line mains."""
import json

import pytest
import yaml
from ctramp_floorplan import benchmark, generate, train
from ctramp_floorplan.configs import tiny_config
from ctramp_floorplan.dataset import load_split


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("fp")
    cfg = d / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_config().to_dict()))
    assert generate.main(["--config", str(cfg), "--out", str(d / "data")]) == 0
    assert train.main(["--config", str(cfg), "--data", str(d / "data"), "--out", str(d / "run")]) == 0
    return d, cfg


def test_data_set_is_split_by_plan(run):
    d, _ = run
    manifest = json.loads((d / "data" / "manifest.json").read_text())
    seeds = {s: manifest["splits"][s]["plan_seeds"] for s in ("train", "val", "test")}
    assert seeds == {"train": [0, 4], "val": [10, 11], "test": [20, 22]}
    train_split = load_split(d / "data", "train")
    assert train_split["codes"].shape[1:] == (64, 64) and 0 < len(train_split["codes"]) <= 24
    assert set(train_split["plan"].tolist()) <= {0, 1, 2, 3}
    assert manifest["statistics_all"]["plans"] == 7


def test_training_logs_and_exports(run):
    d, _ = run
    rows = json.loads((d / "run" / "metrics.json").read_text())
    assert len(rows) == 1 and {"train_loss", "val_loss", "val_accuracy"} <= set(rows[0])
    assert (d / "run" / "loss.png").is_file() and (d / "run" / "metrics.csv").is_file()
    assert (d / "run" / "model" / "baseline_2d.safetensors").is_file()
    assert train.main(["--config", str(run[1]), "--data", str(d / "data"), "--out", str(d / "run"), "--resume"]) == 0


def test_benchmark_writes_report_and_plots(run):
    d, _ = run
    out = d / "bench"
    assert benchmark.main(["--data", str(d / "data"), "--model", str(d / "run" / "model"), "--out", str(out),
                           "--samples", "2", "--bootstrap", "50"]) == 0
    report = (out / "report.md").read_text()
    for text in ("92.5%", "77.0%", "70.6%", "nearest fill", "OpenCV Telea fill", "Leakage check: ok"):
        assert text in report
    metrics = json.loads((out / "metrics.json").read_text())
    base = {"model", "model_calibrated", "nearest", "telea"}
    assert base <= set(metrics["methods"]) <= base | {"model_eq_nearest", "model_eq_telea"}
    assert 0.0 < metrics["calibration"]["threshold"] < 1.0 and metrics["thresholds"]["model"] == 0.5
    assert set(metrics["calibration"]["equal_precision"]) == {"nearest", "telea"}
    assert set(metrics["equal_precision_verdict"]) == {"nearest", "telea"} and "at equal precision" in report
    for scoring in ("target", "unknown"):
        curve = metrics["pr_curve"][scoring]
        assert len(curve["precision"]) == len(curve["recall"]) == len(curve["thresholds"])
        assert set(curve["at_fill_precision"]) == {"nearest", "telea"}
    assert (out / "pr_curve.png").stat().st_size > 0
    for m in metrics["methods"].values():  # observed cells are kept, so they can only add right cells
        assert 0.0 <= m["unknown"]["accuracy"] <= m["target"]["accuracy"] <= 1.0
    assert (out / "sample_crops.png").stat().st_size > 0 and (out / "confusion_matrix.png").stat().st_size > 0


def test_benchmark_refuses_training_plans(run):
    d, _ = run
    with pytest.raises(SystemExit, match="--calibrate-split must differ"):
        benchmark.main(["--data", str(d / "data"), "--model", str(d / "run" / "model"), "--out", str(d / "b2"),
                        "--calibrate-split", "test"])
    with pytest.raises(SystemExit, match="in both the train split and the training data"):
        benchmark.main(["--data", str(d / "data"), "--model", str(d / "run" / "model"), "--out", str(d / "b2"),
                        "--split", "train"])
