"""ctramp-benchmark and ctramp-target-ceilings end to end on a tiny synthetic dataset in the
dataset_format.md shard layout."""
import json
import math

import numpy as np
import pytest

from ctramp_inference.benchmark import ceilings, live
from ctramp_inference.benchmark import cli as benchmark
from ctramp_inference.models.bundle import save_ensemble
from ctramp_inference.models.ensemble import EnsembleConfig, MapCompletionEnsemble

C, SIZE_M, L = 32, 30.0, 40


def _env(seed: int, rng: np.random.Generator):
    res = SIZE_M / C
    y, x = (np.mgrid[0:C, 0:C] + 0.5) * res
    gt = (0.15 + 0.15 * np.sin(x / 6.0 + seed) * np.cos(y / 7.0)).astype(np.float32)
    obst = np.zeros((C, C), bool)
    for _ in range(3):
        j, i = rng.integers(4, C - 6, 2)
        obst[j:j + 3, i:i + 3] = True
    gt[obst] += 0.7
    traj = np.stack([np.linspace(3, 27, L), np.full(L, rng.uniform(8, 22))], axis=1).astype(np.float32)
    return gt, obst, traj, x, y


def _triplet(gt, traj, x, y, rng, n_pts):
    inp = np.full((C, C), np.nan, np.float32)
    cx, cy = rng.uniform(5, 25, 2)
    seen = np.hypot(x - cx, y - cy) < 6.0
    inp[seen] = gt[seen]
    d = np.min(np.hypot(x[..., None] - traj[None, None, :n_pts, 0],
                        y[..., None] - traj[None, None, :n_pts, 1]), axis=-1)
    target = inp.copy()
    target[d < 3.0] = gt[d < 3.0]
    return inp, target


def write_dataset(root, test_seeds=(101, 102, 103), train_seeds=(1, 2), per_env=2):
    rng = np.random.default_rng(0)
    cols = {k: [] for k in ("input_height", "target_height", "gt_height", "gt_obstacle", "peer_traj",
                            "peer_traj_len", "env_seed", "rotation", "t_s", "observer", "peer")}
    for seed in test_seeds:
        gt, obst, traj, x, y = _env(seed, rng)
        for k in range(per_env):
            n = 20 + 10 * k
            inp, target = _triplet(gt, traj, x, y, rng, n)
            padded = np.full((L, 2), np.nan, np.float32)
            padded[:n] = traj[:n]
            for key, v in (("input_height", inp), ("target_height", target), ("gt_height", gt),
                           ("gt_obstacle", obst), ("peer_traj", padded), ("peer_traj_len", n),
                           ("env_seed", seed), ("rotation", 0), ("t_s", 5.0 * (k + 1)),
                           ("observer", 0), ("peer", 1)):
                cols[key].append(v)
    dtypes = {"input_height": np.float16, "target_height": np.float16, "gt_height": np.float16,
              "gt_obstacle": np.uint8, "peer_traj": np.float32, "peer_traj_len": np.int32,
              "env_seed": np.int64, "rotation": np.int8, "t_s": np.float32, "observer": np.int8,
              "peer": np.int8}
    np.savez(root / "triplets_test_0000.npz", **{k: np.asarray(v, dtypes[k]) for k, v in cols.items()})
    manifest = {"format_version": 1, "generator_version": "test", "map_cells": C, "size_m": SIZE_M,
                "resolution_m": SIZE_M / C, "rotations": [0], "masking": False,
                "splits": {"train": {"seeds": list(train_seeds), "triplet_shards": [], "pair_shards": [],
                                     "n_triplets": 0, "n_pairs": 0},
                           "test": {"seeds": list(test_seeds), "triplet_shards": ["triplets_test_0000.npz"],
                                    "pair_shards": [], "n_triplets": len(cols["env_seed"]), "n_pairs": 0}}}
    (root / "manifest.json").write_text(json.dumps(manifest))


def test_benchmark_end_to_end(tmp_path):
    data, out = tmp_path / "dataset", tmp_path / "results"
    data.mkdir()
    write_dataset(data)
    argv = ["--data", str(data), "--split", "test", "--model-dir", str(tmp_path / "no_models"),
            "--n-envs", "200", "--samples-per-env", "2", "--out", str(out), "--methods",
            "vae", "vae_cl", "corridor", "nearest", "telea", "oracle", "--allow-missing"]
    assert benchmark.main(argv) == 0
    for f in ("benchmark.md", "metrics.json", "metrics.csv", "per_env_info_gain_accuracy.png",
              "accuracy_vs_information_gain.png", "sample_panels.png"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    res = json.loads((out / "metrics.json").read_text())
    assert res["n_envs"] == 3 and res["n_samples"] == 6 and res["env_seeds"] == [101, 102, 103]
    assert res["methods"]["vae"]["status"] == "missing"
    assert res["methods"]["vae_cl"]["status"] == "missing"
    assert res["target_check"]["passed"] is False
    s = res["summary"]
    # nearest fills every unknown cell: information gain = unknown share; oracle is exact on its region
    assert s["nearest"]["information_gain"]["mean"] > s["oracle"]["information_gain"]["mean"] > 0
    assert s["oracle"]["region_precision"]["mean"] == 1.0
    assert s["oracle"]["region_recall"]["mean"] == 1.0
    assert s["oracle"]["terrain_mae_m"]["mean"] < 1e-3
    assert s["corridor"]["region_precision"]["mean"] > s["nearest"]["region_precision"]["mean"]
    assert len([r for r in res["rows"] if r["method"] == "telea"]) == 6
    md = (out / "benchmark.md").read_text()
    assert "Acceptance targets, default model `vae_cl`: FAIL" in md and "ctramp-benchmark --data" in md
    assert "not evaluable (vae_cl, nearest_same_cells[vae_cl] did not run)" in md
    assert f"{s['nearest']['information_gain']['mean']:.3f}" in md
    assert f"{s['corridor']['accuracy']['mean']:.3f}" in md
    assert "| vae | missing |" in md
    csv_lines = (out / "metrics.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 1 + 4 * 6


def test_missing_models_or_split_are_one_line_errors(tmp_path, capsys):
    data, out = tmp_path / "dataset", tmp_path / "r"
    data.mkdir()
    write_dataset(data)
    no_models = tmp_path / "no_models"
    cases = [
        (["--model-dir", str(no_models)], str(no_models)),                        # learned methods missing
        (["--model-dir", str(no_models), "--methods", "nearest"], str(no_models)),  # given dir is missing
        (["--methods", "vae"], "vae"),                                              # no --model-dir at all
        (["--split", "val", "--methods", "nearest"], "--val-fraction"),            # split absent
    ]
    for extra, named in cases:
        assert benchmark.main(["--data", str(data), "--out", str(out), *extra]) == 2, extra
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and named in err[0], (extra, err)
        assert not out.exists()  # nothing written
    assert benchmark.main(["--data", str(tmp_path / "nope"), "--out", str(out)]) == 2


def test_benchmark_refuses_seeds_seen_in_training(tmp_path, capsys):
    data = tmp_path / "dataset"
    data.mkdir()
    write_dataset(data, train_seeds=(1, 102))
    rc = benchmark.main(["--data", str(data), "--methods", "nearest", "--out", str(tmp_path / "r")])
    assert rc == 1 and "also in train" in capsys.readouterr().err


def test_target_check_pass_and_fail_logic(tmp_path):
    data = tmp_path / "dataset"
    data.mkdir()
    write_dataset(data)
    man = benchmark.load_manifest(data)
    samples = benchmark.select_samples(data, man, "test", 3, 1, seed=0)
    methods = benchmark.build_methods(["corridor", "nearest", "telea", "oracle"], None)
    # stand-ins: "vae" = corridor (narrow), "vae_cl" = oracle (perfect on the peer region)
    methods["vae"] = benchmark.Method("vae", "ok", "stand-in", methods["corridor"].predictor)
    methods["vae_cl"] = benchmark.Method("vae_cl", "ok", "stand-in", methods["oracle"].predictor)
    result = benchmark.run(samples, methods, SIZE_M)
    summary = benchmark.summarize(result)
    assert set(result.references) == {"nearest_same_cells[vae]", "nearest_same_cells[vae_cl]"}
    check = benchmark.target_check(result, summary)
    assert check["default_method"] == "vae_cl"
    crit = check["criteria"]
    ratio = crit["information_gain_ratio"]["value"]
    assert math.isfinite(ratio) and ratio > 0
    # the oracle is exact and keeps the peer region only: no worse than a nearest fill of its cells
    assert crit["terrain_mae_vs_same_cells"]["passed"] and crit["region_precision_min"]["passed"]
    assert crit["curve_on_or_above_vae"]["evaluable"]
    assert not crit["vae_cl_obstacle_iou_vs_raster"]["evaluable"]   # no raster stand-in
    assert check["passed"] is False


def test_live_bag_metrics(tmp_path):
    bw = pytest.importorskip("ctramp_datasets.bag_writer")
    gt = np.zeros((8, 8), np.float32)
    gt[:, 4:] = 1.0                                          # range 1 m
    elev = np.full((8, 8), np.nan, np.float32)
    elev[:, :2] = 0.0                                        # 16 observed cells
    pred = elev.copy()
    pred[:, 2:4] = 0.0                                       # 16 predicted, exact
    pred[0, 4] = 0.5                                         # 1 predicted, error 0.5
    bag = tmp_path / "live_bag"
    with bw.BagWriter(bag) as w:
        w.write_heightmap("/world/ground_truth", gt, 1.0, 0.0)
        w.write_heightmap("/robot1/elevation_map", elev, 1.0, 1.0)
        w.write_heightmap("/robot1/predicted_heightmap", pred, 1.0, 2.0,
                          confidence=np.where(np.isfinite(pred), 1.0, 0.0))
        w.write_heightmap("/robot1/elevation_map", elev, 1.0, 2.5)
        w.write_heightmap("/robot1/predicted_heightmap", elev, 1.0, 3.0)
        w.write_heightmap("/robot1/elevation_map", elev, 1.0, 3.5)
    series = live.live_metrics(live.read_live_bag(bag))
    s = series["robot1"]
    # one row per elevation snapshot: before any prediction, with the first, with the second
    np.testing.assert_allclose(s.t_s, [1.0, 2.5, 3.5])
    np.testing.assert_allclose(s.information_gain, [0.0, 17 / 64, 0.0])
    np.testing.assert_allclose(s.accuracy, [1.0, 1 - 0.5 / 33, 1.0])
    np.testing.assert_allclose(s.coverage, [0.25, 0.25, 0.25])
    out = tmp_path / "results"
    assert benchmark.main(["--live-bag", str(bag), "--out", str(out)]) == 0
    md = (out / "benchmark.md").read_text()
    assert "## Live experiment" in md and "| robot1 | never | 1.000 | 0 | 0.000 | 1.000 |" in md
    assert (out / "live_metrics.png").stat().st_size > 0
    assert benchmark.main(["--live-bag", str(bag), "--out", str(out)]) == 0
    assert (out / "benchmark.md").read_text().count("## Live experiment") == 1

# ----------------------------------------------------------------------------- ctramp-target-ceilings


def test_ceilings_frontier_best_at_floor_and_env_means():
    region = np.zeros((1, 8, 8), bool)
    region[0, :, :4] = True
    unknown = np.ones((1, 8, 8), bool)
    score = np.tile(np.linspace(1.0, 0.0, 8), (8, 1))[None]     # high on the left, where the region is
    rows = ceilings.region_frontier(list(score), list(unknown), list(region), np.array([7]),
                                    thresholds=np.array([0.3, 0.5, 0.9]))
    by_t = {t: (p, r, g) for t, p, r, g in rows}
    assert by_t[0.5] == (1.0, 1.0, 0.5)                           # columns 0-3 exactly
    assert by_t[0.3][0] < 0.85 and by_t[0.9][1] == 0.25            # too wide / too narrow
    assert ceilings.best_at_floor(rows)[0] == 0.5
    assert ceilings.best_at_floor([(0.5, 0.2, 1.0, 0.1)]) is None
    # per-environment means first: env 1's two samples weigh as much as env 2's one
    assert ceilings.env_mean(np.array([0.0, 1.0, 1.0]), np.array([1, 1, 2])) == 0.75
    dens = ceilings.density_oracle(region[0], 1.0)
    assert dens[0, 0] > 0.9 and dens[0, 7] < 0.01 and 0.3 < dens[0, 3] < 0.7


def _models(model_dir):
    for method in ("vae", "fill_residual"):
        save_ensemble(MapCompletionEnsemble(EnsembleConfig(method=method, map_cells=32, widths=[8, 8, 8],
                                                           latent_channels=8)), model_dir)


def test_ceilings_cli_writes_the_report_and_refuses_bad_input(tmp_path, capsys):
    data = tmp_path / "dataset"
    data.mkdir()
    write_dataset(data)
    _models(tmp_path / "models")
    out = tmp_path / "ceilings.md"
    argv = ["--data", str(data), "--split", "test", "--model-dir", str(tmp_path / "models"),
            "--samples-per-env", "2", "--out", str(out)]
    assert ceilings.main(argv) == 0
    md = out.read_text()
    assert "6 samples from 3 environments" in md and "| model region head |" in md
    assert md.count("| true region, local density at sigma") == len(ceilings.SIGMAS_CELLS)
    assert "1.5x that" in md and "ranked by their true error" in md
    assert ceilings.main(argv[:2] + ["--split", "val"] + argv[4:]) == 2
    assert "no 'val' triplets" in capsys.readouterr().err
    assert ceilings.main(argv[:5] + [str(tmp_path / "nowhere")] + argv[6:]) == 2
