"""ctramp-build-dataset on synthetic environment bags (written with ctramp_sim's BagWriter)."""
from __future__ import annotations

import errno
import json
from pathlib import Path

import numpy as np
import pytest

from ctramp_inference.data import build_dataset, shards
from ctramp_inference.data.augment import rotate_grid, rotate_xy, subtrajectory_windows
from ctramp_inference.data.samples import block_reduce, fuse_maps

SRC_CELLS, OUT_CELLS, SIZE_M = 64, 32, 30.0
RES = SIZE_M / SRC_CELLS


def _gt(seed: int) -> np.ndarray:
    """Block-constant heights, every 2x2 block distinct and exact in float16 after the 2x2 mean."""
    jb, ib = np.mgrid[0:OUT_CELLS, 0:OUT_CELLS]
    small = (ib + OUT_CELLS * jb + seed % 7).astype(np.float32)
    return np.kron(small, np.ones((2, 2), np.float32))


def _obstacles() -> np.ndarray:
    m = np.zeros((SRC_CELLS, SRC_CELLS), np.int8)
    m[10:14, 40:50] = 100
    return m


def write_env(root: Path, seed: int, n_robots: int = 2, snapshots: int = 4, done: bool = True) -> Path:
    from ctramp_datasets.bag_writer import BagWriter

    path = root / f"env_{seed:06d}"
    gt = _gt(seed)
    rng = np.random.default_rng(seed)
    with BagWriter(path) as bag:
        bag.write_heightmap("/world/ground_truth", gt, RES, 0.0)
        bag.write_occupancy_grid("/world/obstacles", _obstacles(), RES, 0.0)
        starts = rng.uniform(5, 25, (n_robots, 2))
        heading = rng.uniform(-np.pi, np.pi, n_robots)
        for s in range(1, snapshots + 1):
            t = 5.0 * s
            for k in range(n_robots):
                n = 30 * s
                d = np.linspace(0, 0.8 * t / 5.0, n)[:, None]
                xy = np.clip(starts[k] + d * [np.cos(heading[k]), np.sin(heading[k])], 0.1, 29.9)
                known = np.zeros_like(gt, bool)
                jj, ii = np.mgrid[0:SRC_CELLS, 0:SRC_CELLS]
                for x, y in xy[::10]:
                    known |= ((ii + 0.5) * RES - x) ** 2 + ((jj + 0.5) * RES - y) ** 2 < 4.0 ** 2
                hmap = np.where(known, gt, np.nan).astype(np.float32)
                bag.write_heightmap(f"/robot{k + 1}/elevation_map", hmap, RES, t)
                bag.write_trajectory(f"/robot{k + 1}/trajectory", f"robot{k + 1}", np.linspace(0, t, n), xy, t)
                bag.write_odometry(f"/robot{k + 1}/odom", f"robot{k + 1}", t, (*xy[-1], 0.0), (0, 0, 0, 1))
    if done:
        (path / "DONE").write_text(json.dumps({"seed": seed, "n_robots": n_robots, "generator_version": "test-gen"}))
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("bags")
    for seed in (0, 1, 2, 9, 1_000_000):
        write_env(root, seed, n_robots=3 if seed == 2 else 2)
    return root


def build(bags: Path, out: Path, *extra: str) -> int:
    return build_dataset.main(["--bags", str(bags), "--out", str(out), "--cells", str(OUT_CELLS),
                               "--min-time", "5", "--no-progress", *extra])


def load_split(out: Path, split: str, kind: str) -> dict[str, np.ndarray]:
    manifest = json.loads((out / "manifest.json").read_text())
    files = manifest["splits"][split]["triplet_shards" if kind == "triplets" else "pair_shards"]
    parts = [dict(np.load(out / f)) for f in files]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}


def test_rotation_point_transform_matches_rot90() -> None:
    rng = np.random.default_rng(0)
    n = 16
    size = 8.0
    res = size / n
    a = rng.normal(size=(n, n))
    pts = rng.uniform(0, size, (200, 2)).astype(np.float32)
    for k in range(4):
        b, q = rotate_grid(a, k), rotate_xy(pts, k, size)
        i0, j0 = np.floor(pts[:, 0] / res).astype(int), np.floor(pts[:, 1] / res).astype(int)
        i1, j1 = np.floor(q[:, 0] / res).astype(int), np.floor(q[:, 1] / res).astype(int)
        np.testing.assert_array_equal(a[j0, i0], b[j1, i1])
        np.testing.assert_allclose(rotate_xy(q, 4 - k, size), pts, atol=1e-5)
    # np.rot90 on [j, i] with row 0 at y = 0 takes +y towards +x: the point (x, y) goes to (y, size - x)
    np.testing.assert_allclose(rotate_xy(np.array([[1.0, 2.0]]), 1, size), [[2.0, size - 1.0]])


def test_block_reduce_and_fusion() -> None:
    a = np.array([[1, np.nan, 5, 5], [3, np.nan, 5, 5], [np.nan] * 4, [np.nan, np.nan, 1, 2]], np.float32)
    np.testing.assert_array_equal(block_reduce(a, 2), np.array([[2, 5], [np.nan, 1.5]], np.float32))
    mask = np.zeros((4, 4), np.uint8)
    mask[3, 0] = 1
    np.testing.assert_array_equal(block_reduce(mask, 2, "max"), [[0, 0], [1, 0]])
    own, peer = np.array([1.0, np.nan, np.nan]), np.array([7.0, 2.0, np.nan])
    np.testing.assert_array_equal(fuse_maps(own, peer), [1.0, 2.0, np.nan])


def test_subtrajectory_windows() -> None:
    rng = np.random.default_rng(1)
    wins = subtrajectory_windows(100, 3, rng, min_points=20)
    assert wins[0] == (50, 100) and len(wins) == 3
    assert all(0 <= a < b <= 100 and b - a >= 50 and b - a < 100 for a, b in wins[1:])
    assert subtrajectory_windows(30, 3, rng, min_points=20) == []


def test_build_shapes_alignment_and_splits(bags: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    assert build(bags, out) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format_version"] == 1 and manifest["map_cells"] == OUT_CELLS
    assert manifest["resolution_m"] == SIZE_M / OUT_CELLS and manifest["generator_version"] == "test-gen"
    assert manifest["splits"]["test"]["seeds"] == [1_000_000]
    assert manifest["splits"]["val"]["seeds"] == [9]
    assert manifest["splits"]["train"]["seeds"] == [0, 1, 2]
    seen: dict[int, str] = {}
    for split in ("train", "val", "test"):
        for kind in ("triplets", "pairs"):
            data = load_split(out, split, kind)
            for seed in np.unique(data["env_seed"]):
                assert seen.setdefault(int(seed), split) == split  # no environment in two splits
    tri = load_split(out, "train", "triplets")
    n = len(tri["env_seed"])
    # 2 + 2 + 6 ordered robot pairs, 4 snapshots, 4 rotations
    assert n == (2 + 2 + 6) * 4 * 4 == manifest["splits"]["train"]["n_triplets"]
    C = OUT_CELLS
    for key, shape, dtype in [("input_height", (n, C, C), np.float16), ("target_height", (n, C, C), np.float16),
                              ("gt_height", (n, C, C), np.float16), ("gt_obstacle", (n, C, C), np.uint8),
                              ("peer_traj", (n, 512, 2), np.float32), ("peer_traj_len", (n,), np.int32),
                              ("env_seed", (n,), np.int64), ("rotation", (n,), np.int8), ("t_s", (n,), np.float32),
                              ("observer", (n,), np.int8), ("peer", (n,), np.int8)]:
        assert tri[key].shape == shape and tri[key].dtype == dtype, key
    res = SIZE_M / C
    base = {}
    for s in range(n):
        L = tri["peer_traj_len"][s]
        xy = tri["peer_traj"][s]
        assert np.isfinite(xy[:L]).all() and np.isnan(xy[L:]).all()
        i, j = np.floor(xy[:L, 0] / res).astype(int), np.floor(xy[:L, 1] / res).astype(int)
        values = tri["gt_height"][s][j, i].astype(np.float64)
        key = (tri["env_seed"][s], tri["t_s"][s], tri["observer"][s], tri["peer"][s])
        # the same trajectory cells carry the same ground-truth values under every rotation
        if tri["rotation"][s] == 0:
            base[key] = values
        else:
            np.testing.assert_array_equal(values, base[key])
        inp, tgt = tri["input_height"][s], tri["target_height"][s]
        known = np.isfinite(inp)
        assert np.isfinite(tgt[known]).all() and np.isfinite(tgt).sum() >= known.sum()
        np.testing.assert_array_equal(inp[known], tgt[known])
        # maps hold ground-truth values where known (synthetic maps are masked ground truth)
        np.testing.assert_array_equal(tgt[np.isfinite(tgt)], tri["gt_height"][s][np.isfinite(tgt)])
    assert {int(k) for k in tri["rotation"]} == {0, 1, 2, 3}
    # GT obstacle: max-pool of the 64-grid mask, rotated like the maps
    ob = tri["gt_obstacle"][tri["rotation"] == 0][0]
    np.testing.assert_array_equal(ob, block_reduce((_obstacles() > 0).astype(np.uint8), C, "max"))
    pairs = load_split(out, "train", "pairs")
    m = len(pairs["env_seed"])
    assert pairs["traj"].shape == (m, 512, 2) and pairs["height"].shape == (m, C, C)
    assert pairs["height"].dtype == np.float16 and pairs["is_subtrajectory"].dtype == bool
    assert pairs["is_subtrajectory"].any() and (~pairs["is_subtrajectory"]).any()
    assert m == manifest["splits"]["train"]["n_pairs"]


def test_corrupt_and_unfinished_bags_are_skipped(bags: Path, tmp_path: Path, capsys) -> None:
    root = tmp_path / "bags"
    root.mkdir()
    write_env(root, 3)
    bad = write_env(root, 4)
    mcap = next(bad.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])  # truncated
    write_env(root, 5, done=False)
    out = tmp_path / "ds"
    assert build(root, out) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    skipped = {s["bag"]: s["reason"] for s in manifest["skipped"]}
    assert set(skipped) == {"env_000004", "env_000005"}
    assert "env_000004" in capsys.readouterr().err
    assert manifest["splits"]["train"]["seeds"] == [3]


def test_masking_variant(bags: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    assert build(bags, out, "--masking", "--rotations", "0", "--test-seeds", "1000000:1000001") == 0
    tri = load_split(out, "train", "triplets")
    inp, tgt = tri["input_height"], tri["target_height"]
    assert (np.isfinite(inp) <= np.isfinite(tgt)).all()
    assert np.isfinite(inp).sum() < np.isfinite(tgt).sum()
    assert set(tri["rotation"].tolist()) == {0}


def test_interrupted_build_resumes_to_the_same_dataset(bags: Path, tmp_path: Path, monkeypatch) -> None:
    ref = tmp_path / "ref"
    assert build(bags, ref, "--max-shard-mb", "0.05") == 0
    out = tmp_path / "ds"
    real = build_dataset.make_pairs
    calls = {"n": 0}

    def interrupt_on_third(env, cfg):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(env, cfg)

    monkeypatch.setattr(build_dataset, "make_pairs", interrupt_on_third)
    assert build(bags, out, "--max-shard-mb", "0.05") == 130
    assert not (out / "manifest.json").exists() and (out / "progress.json").exists()
    monkeypatch.setattr(build_dataset, "make_pairs", real)
    assert build(bags, out, "--max-shard-mb", "0.05") == 0
    for split in ("train", "val", "test"):
        for kind in ("triplets", "pairs"):
            a, b = load_split(ref, split, kind), load_split(out, split, kind)
            order_a = np.lexsort((a["rotation"], a["t_s"], a["env_seed"]))
            order_b = np.lexsort((b["rotation"], b["t_s"], b["env_seed"]))
            for key in a:
                np.testing.assert_array_equal(np.sort(a[key][order_a], axis=0), np.sort(b[key][order_b], axis=0))
    # a rerun of a finished build changes nothing
    before = sorted(p.name for p in out.glob("*.npz"))
    assert build(bags, out, "--max-shard-mb", "0.05") == 0
    assert sorted(p.name for p in out.glob("*.npz")) == before


def test_disk_full_is_reported_and_keeps_finished_shards(bags: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    out = tmp_path / "ds"
    real = np.savez
    calls = {"n": 0}

    def savez_then_full(fh, **arrays):
        calls["n"] += 1
        if calls["n"] > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fh, **arrays)

    monkeypatch.setattr(shards.np, "savez", savez_then_full)
    assert build(bags, out, "--max-shard-mb", "0.05") == 3
    assert "no space left" in capsys.readouterr().err.lower()
    written = sorted(out.glob("*.npz"))
    assert len(written) == 2 and not list(out.glob("*.tmp"))
    for f in written:
        assert len(np.load(f)["env_seed"]) > 0
    monkeypatch.setattr(shards.np, "savez", real)
    assert build(bags, out, "--max-shard-mb", "0.05") == 0  # resumes once there is space


def test_val_rule_gives_a_val_split_at_any_scale() -> None:
    choose = build_dataset.choose_val_seeds
    assert choose(list(range(400)), None, 0.1) == {s for s in range(400) if s % 10 == 9}
    assert choose([0, 1, 2, 3], None, 0.1) == {3}
    assert choose([5, 7], None, 0.1) == {7}          # >= 2 environments: one for val
    assert choose([5], None, 0.1) == set()           # never the only environment
    assert choose(list(range(20)), "ends-in-9", 0.1) == {9, 19}
    assert choose(list(range(20)), "3:5,11", 0.1) == {3, 4, 11}


def test_test_split_from_the_same_bags_and_rule_in_manifest(bags: Path, tmp_path: Path) -> None:
    """Seeds 0,1,2,9,1e6: --test-seeds takes the test split from the same directory."""
    out = tmp_path / "ds"
    assert build(bags, out, "--test-seeds", "2:3", "--val-fraction", "0.25") == 0
    manifest = json.loads((out / "manifest.json").read_text())
    seeds = {s: manifest["splits"][s]["seeds"] for s in ("train", "val", "test")}
    assert seeds == {"train": [0, 1, 9], "val": [1_000_000], "test": [2]}
    assert manifest["split_rule"]["test"] == "seeds 2:3"
    assert manifest["split_rule"]["val"].startswith("fraction 0.25")


def test_empty_bags_dir_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    (tmp_path / "bags").mkdir()
    assert build(tmp_path / "bags", tmp_path / "ds") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path / "bags") in err[0] and "ctramp-generate-dataset" in err[0]


def _relabel(bag: Path, **fields) -> None:
    done = json.loads((bag / "DONE").read_text())
    (bag / "DONE").write_text(json.dumps({**done, **fields}))


def test_world_draws_go_into_the_manifest(tmp_path: Path) -> None:
    """Randomised environments carry their draw in DONE; the manifest keeps it per seed."""
    draws = {}
    for seed in (3, 4):
        bag = write_env(tmp_path / "bags", seed)
        draws[str(seed)] = {"seed": seed, "terrain_family": "hills", "lidar_rings": 32 * seed}
        _relabel(bag, generator_version="gen-3", world_draw=draws[str(seed)])
    assert build(tmp_path / "bags", tmp_path / "ds") == 0
    manifest = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert manifest["world_draws"] == draws and manifest["generator_version"] == "gen-3"


def test_mixed_generator_versions_are_refused_by_name(tmp_path: Path, capsys) -> None:
    for seed in (0, 1, 2):
        write_env(tmp_path / "bags", seed)
    _relabel(tmp_path / "bags" / "env_000002", generator_version="gen-3")
    assert build(tmp_path / "bags", tmp_path / "ds") == 2
    err = capsys.readouterr().err
    assert "mix generator versions" in err and "gen-3: 1 bags (env_000002)" in err
    assert "test-gen: 2 bags (env_000000, env_000001)" in err and "--allow-mixed-versions" in err
    assert not (tmp_path / "ds" / "manifest.json").exists()
    assert build(tmp_path / "bags", tmp_path / "ds", "--allow-mixed-versions") == 0
    manifest = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert manifest["generator_version"] == "gen-3,test-gen" and "world_draws" not in manifest
