"""ctramp-nav-eval's inputs and engines: terrain files (--terrain-dir), world draws (--world-config),
variant lists, and Ray (--ray) giving the process pool's rows. Runs are one short exploration unit
(nearest frontier needs no model) on small worlds."""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ctramp_nav_eval import cli, units
from ctramp_nav_eval.environments import EnvironmentSource, environment
from ctramp_nav_eval.nav_sim import SimRobot, SimSettings, make_environment
from ctramp_nav_eval.variants import EXPLORE_VARIANTS, GOAL_VARIANTS
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.terrain import TerrainConfig, generate_terrain, load_terrain, save_npy, save_png
from ctramp_sim.world_draw import RandomizationSpec, draw_world

SEED0 = 1_000_000
QUICK = ["--experiment", "explore", "--explore-variants", "nearest_frontier", "--explore-seconds", "1",
         "--workers", "1"]
TERRACES = "terrain: {families: [terraces], relief_m: [0.1, 0.5]}\n"


def exit_code_and_stderr(argv: list[str], capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    return exc.value.code, capsys.readouterr().err


def unit_rows(out: Path) -> dict[str, list[dict]]:
    units = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert all(not u["error"] for u in units), [u["error"] for u in units]
    return {u["key"]: u["rows"] for u in units}


@pytest.fixture()
def terrain_dir(tmp_path: Path) -> Path:
    """Two small worlds as the sim's terrain files: a.npy and b.png, each with its sidecar."""
    d = tmp_path / "terrains"
    d.mkdir()
    cfg = TerrainConfig(cells=96)
    save_npy(generate_terrain(cfg, 5), d / "a.npy")
    save_png(generate_terrain(cfg, 6), d / "b.png")
    (d / "notes.txt").write_text("not a terrain file")
    return d


def test_terrain_dir_runs_the_kth_file_and_records_it(terrain_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert cli.main([*QUICK, "--envs", "2", "--terrain-dir", str(terrain_dir), "--out", str(out)]) == 0
    rows = unit_rows(out)
    for k, name in enumerate(("a.npy", "b.png")):
        (row,) = rows[f"explore/default/{SEED0 + k}/nearest_frontier"]
        assert row["terrain_file"] == name and "world_draw" not in row
        file_terrain = load_terrain(terrain_dir / name)
        assert row["density"] == round(float(file_terrain.obstacle_mask.mean()), 4)
        settings = EnvironmentSource.from_terrain_dir(terrain_dir, SEED0, 2).settings_for(
            SEED0 + k, SimSettings(), False)
        terrain, _ = make_environment(SEED0 + k, settings)   # what the unit ran on is the file
        np.testing.assert_array_equal(terrain.heights, file_terrain.heights)
    report = (out / "report.md").read_text()
    assert "Terrain: 2 terrain files (a.npy, b.png" in report


def _write_npy(path: Path, array: np.ndarray, resolution_m: float | None = 0.1) -> None:
    np.save(path, array)
    if resolution_m is not None:
        path.with_suffix(".json").write_text(json.dumps({"resolution_m": resolution_m}))


@pytest.mark.parametrize("make_bad, problem", [
    (lambda p: (p.write_bytes(b"this is no array"), p.with_suffix(".json").write_text('{"resolution_m": 0.1}')),
     "not a readable .npy array"),
    (lambda p: _write_npy(p, np.zeros((4, 96, 96), np.float32)), "wrong shape (4, 96, 96)"),
    (lambda p: _write_npy(p, np.zeros((96, 64), np.float32)), "wrong shape (96, 64): the experiments need a square"),
    (lambda p: _write_npy(p, np.zeros((96, 96), np.float32), resolution_m=None), "resolution unknown"),
    (lambda p: _write_npy(p, np.full((96, 96), np.nan, np.float32)), "NaN or infinite"),
    (lambda p: _write_npy(p, (np.indices((96, 96)).sum(0) % 2 * 2.0).astype(np.float32)),
     "largest traversable region has"),
])
def test_a_bad_terrain_file_exits_2_naming_it_before_any_run(terrain_dir: Path, tmp_path: Path, capsys,
                                                             make_bad, problem: str) -> None:
    make_bad(terrain_dir / "c_bad.npy")
    out = tmp_path / "out"
    code, err = exit_code_and_stderr([*QUICK, "--envs", "1", "--terrain-dir", str(terrain_dir),
                                      "--out", str(out)], capsys)
    assert code == 2 and "c_bad" in err and problem in err, err
    assert not out.exists()


def test_more_envs_than_terrain_files_exits_2_saying_how_many(terrain_dir: Path, tmp_path: Path, capsys) -> None:
    code, err = exit_code_and_stderr([*QUICK, "--envs", "3", "--terrain-dir", str(terrain_dir),
                                      "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and f"{terrain_dir} has 2" in err and "--envs 3" in err


def test_terrain_dir_refuses_the_dense_setting(terrain_dir: Path, capsys) -> None:
    code, err = exit_code_and_stderr(["--terrain-dir", str(terrain_dir), "--settings", "default,dense"], capsys)
    assert code == 2 and "--settings default" in err


def test_world_config_draws_each_seed_and_records_the_draw(tmp_path: Path) -> None:
    config = tmp_path / "terraces.yaml"
    config.write_text(TERRACES)
    out = tmp_path / "out"
    assert cli.main([*QUICK, "--envs", "2", "--world-config", str(config), "--out", str(out)]) == 0
    rows = unit_rows(out)
    spec = RandomizationSpec.from_yaml(config)
    draws = []
    for seed in (SEED0, SEED0 + 1):
        (row,) = rows[f"explore/default/{seed}/nearest_frontier"]
        assert row["world_draw"] == draw_world(seed, spec).to_json() and "terrain_file" not in row
        assert row["world_draw"]["terrain_family"] == "terraces"
        draws.append(row["world_draw"])
    assert draws[0]["relief_m"] != draws[1]["relief_m"]
    settings = EnvironmentSource.from_world_config(config, SEED0).settings_for(SEED0, SimSettings(), False)
    terrain, _, draw = environment(SEED0, settings.terrain_config(), draw=settings.world_draw)
    assert terrain.config.family == "terraces" and terrain.config.terrain_max_m == draw.relief_m
    assert "drawn per seed by --world-config (randomised: terrain; terrain families: terraces" in \
        (out / "report.md").read_text()


def test_world_config_lidar_speed_and_density_reach_the_robot(tmp_path: Path) -> None:
    config = tmp_path / "world.yaml"
    config.write_text("lidar: {rings: 32, mount_height_m: [0.8, 1.0]}\nspeed: {speed_mps: [0.5, 0.7]}\n"
                      "obstacles: {kinds: [rocks], density: [0.05, 0.08]}\n")
    source = EnvironmentSource.from_world_config(config, SEED0)
    default = source.settings_for(SEED0, SimSettings(), setting_density=False)
    draw = default.world_draw
    assert 0.8 <= draw.lidar_mount_height_m <= 1.0
    # the Jackal the nav sim's worlds are built with carries the LiDAR at the drawn height
    assert default.jackal_spec() == draw.jackal_spec() != SimSettings().jackal_spec()
    lidar = default.lidar(SEED0)
    assert (lidar.channels, lidar.max_range_m, lidar.range_noise_sigma_m) == \
        (32, draw.lidar_range_m, draw.lidar_noise_sigma_m)
    assert 0.05 <= default.obstacle_density == draw.obstacle_density <= 0.08
    terrain, _ = make_environment(SEED0, default)
    robot = SimRobot(0, terrain, default, lidar, np.ones(terrain.shape, np.float32))
    assert robot.nav.cfg.follower.cruise_speed_mps == draw.speed_mps != 1.0
    dense = source.settings_for(SEED0, SimSettings(obstacle_density=0.2), setting_density=True)
    assert dense.obstacle_density == dense.world_draw.obstacle_density == 0.2   # the dense setting's density wins
    assert make_environment(SEED0, dense)[0].config.obstacle_kinds == ("rocks",)


@pytest.mark.parametrize("text, named", [
    ("terrain: {famlies: [terraces]}\n", "terrain.famlies"),
    ("terrain: {relief_m: [0.1, 50]}\n", "terrain.relief_m"),
    ("weather: {rain: 1}\n", "weather"),
])
def test_a_bad_world_config_exits_2_naming_the_key(tmp_path: Path, capsys, text: str, named: str) -> None:
    config = tmp_path / "world.yaml"
    config.write_text(text)
    code, err = exit_code_and_stderr(["--world-config", str(config), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and named in err, err


@pytest.mark.parametrize("option, known", [("--variants", GOAL_VARIANTS), ("--dense-variants", GOAL_VARIANTS),
                                           ("--explore-variants", EXPLORE_VARIANTS)])
def test_an_unknown_variant_exits_2_listing_the_known_ones(capsys, option: str, known: tuple[str, ...]) -> None:
    code, err = exit_code_and_stderr([option, f"{known[0]},telepathy"], capsys)
    assert code == 2 and "'telepathy'" in err and ", ".join(known) in err


def test_variant_lists_choose_the_units() -> None:
    a = cli.parse_args(["--variants", "map_share,own", "--dense-variants", "own,default",
                        "--explore-variants", "predicted", "--envs", "1"])
    assert a.variants == ("own", "map_share") and a.dense_variants == ("own", "default")
    assert [u[0] for u in units.make_units(a)] == [f"goals/default/{SEED0}", f"explore/default/{SEED0}/predicted",
                                             f"goals/dense/{SEED0}"]


def _fingerprint(seed: int, settings: SimSettings) -> str:
    terrain, region = make_environment(seed, settings)
    h = hashlib.sha256()
    for array in (terrain.heights, terrain.obstacle_mask, terrain.ground, region):
        h.update(np.ascontiguousarray(array).tobytes())
    h.update(repr((terrain.resolution_m, terrain.seed)).encode())
    return h.hexdigest()[:16]


def test_without_options_the_environments_and_rows_are_as_before(monkeypatch) -> None:
    """Fingerprints of make_environment taken before terrain files and world draws existed."""
    seed = 1_000_003
    assert _fingerprint(seed, SimSettings()) == "2296de0d3a20d456"
    assert _fingerprint(seed, SimSettings(obstacle_density=0.2)) == "d4413160de614f38"
    assert SimSettings().lidar(seed) == LidarConfig(rate_hz=1.0, horizontal_steps=180, num_threads=1, seed=seed)
    assert SimSettings().cruise_speed_mps == 1.0
    monkeypatch.setattr(units, "run_explore", lambda seed, variant, cfg: {"seed": seed})
    a = cli.parse_args(["--experiment", "explore", "--envs", "1"])
    _, rows, _, error = units.run_unit(units.make_units(a)[0] + (a,))
    assert not error and rows == [{"seed": SEED0, "setting": "default"}]   # no terrain_file / world_draw


def test_missing_ray_says_how_to_install_it_and_exits_2(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)   # import ray -> ImportError
    assert cli.main([*QUICK, "--envs", "1", "--ray", "--out", str(tmp_path)]) == 2
    assert "pip install -r requirements-ray.txt" in capsys.readouterr().err
    assert not (tmp_path / "runs.jsonl").exists()


@pytest.mark.slow  # Ray's start-up, ~10-20 s
@pytest.mark.timeout(300)
def test_ray_gives_the_process_pool_rows(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    pool, on_ray = tmp_path / "pool", tmp_path / "ray"
    assert cli.main([*QUICK, "--envs", "1", "--out", str(pool)]) == 0
    assert cli.main([*QUICK, "--envs", "1", "--ray", "local", "--out", str(on_ray)]) == 0
    assert unit_rows(on_ray) == unit_rows(pool) != {}


def test_ctrl_c_keeps_what_finished_and_says_how_to_go_on(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) mid-run: exit 130, no
    traceback from the command or its pool's workers, the finished units stay in runs.jsonl."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "nav"
    argv = [sys.executable, "-m", "ctramp_nav_eval.cli", "--experiment", "explore", "--explore-variants",
            "nearest_frontier", "--explore-seconds", "60", "--workers", "2", "--envs", "4", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "runs.jsonl").exists():
        time.sleep(0.2)   # the pool is up and the units are running (the file is opened before the first)
    time.sleep(2.0)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert "interrupted" in stderr and "rerun the same command" in stderr
    assert "Traceback" not in stderr + stdout, stderr[-2000:]
    assert not (out / "report.md").exists()
