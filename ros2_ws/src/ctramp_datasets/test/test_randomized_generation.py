"""ctramp-generate-dataset with randomised worlds and sensors: the draw in the bag, its DONE file and
its generator version; the same seed gives the same bag; bad options and files exit 2 naming them."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from ctramp_datasets import GENERATOR_VERSION, RANDOMIZED_GENERATOR_VERSION
from ctramp_datasets.cli import main
from ctramp_sim.world_draw import RandomizationSpec, WorldDraw, draw_world

QUICK = ["--workers", "1", "--sim-seconds", "4", "--cells", "128", "--lidar-steps", "90", "--costmap",
         "ground_truth", "--no-progress"]


def read_bag(path: Path) -> list[tuple[str, int, bytes]]:
    with AnyReader([path]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def recorded_draw(bag: Path) -> tuple[dict, dict]:
    """(/world/config JSON, metadata.yaml's custom_data ctramp.world_draw JSON) of a bag."""
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/world/config"]
        assert conns and conns[0].msgtype == "std_msgs/msg/String"
        (conn, t, raw), = list(reader.messages(connections=conns))
        assert t == 0
        topic = json.loads(reader.deserialize(raw, conn.msgtype).data)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    custom = json.loads(info["custom_data"]["ctramp.world_draw"])
    return topic, custom


def test_randomised_environment_records_its_draw(tmp_path: Path) -> None:
    out = tmp_path / "bags"
    assert main(["--out", str(out), "--seeds", "6", "--randomize", "terrain,obstacles,lidar,speed", *QUICK]) == 0
    bag = out / "env_000006"
    expected = draw_world(6, RandomizationSpec.from_groups("all"))
    topic, custom = recorded_draw(bag)
    assert WorldDraw.from_json(topic) == expected and custom == topic
    done = json.loads((bag / "DONE").read_text())
    assert done["generator_version"] == RANDOMIZED_GENERATOR_VERSION != GENERATOR_VERSION
    assert WorldDraw.from_json(done["world_draw"]) == expected
    with AnyReader([bag]) as reader:          # the world in the bag is the drawn one
        conn = next(c for c in reader.connections if c.topic == "/world/ground_truth")
        _, _, raw = next(reader.messages(connections=[conn]))
        truth = np.asarray(reader.deserialize(raw, conn.msgtype).data)
    from ctramp_sim.terrain import TerrainConfig, generate_terrain
    world = generate_terrain(expected.terrain_config(TerrainConfig(cells=128)), 6)
    np.testing.assert_array_equal(truth, world.heights.ravel())
    # the same seed and options: the same bag
    assert main(["--out", str(tmp_path / "again"), "--seeds", "6", "--randomize", "all", *QUICK]) == 0
    assert read_bag(tmp_path / "again" / "env_000006") == read_bag(bag)


def test_default_generation_records_no_draw(tmp_path: Path) -> None:
    assert main(["--out", str(tmp_path), "--seeds", "2", *QUICK]) == 0
    done = json.loads((tmp_path / "env_000002" / "DONE").read_text())
    assert done["generator_version"] == GENERATOR_VERSION and "world_draw" not in done
    with AnyReader([tmp_path / "env_000002"]) as reader:
        assert "/world/config" not in {c.topic for c in reader.connections}


def test_world_config_file_and_a_dem(tmp_path: Path) -> None:
    y, x = np.mgrid[0:160, 0:160] * 0.25                     # 40 m x 40 m survey at 0.25 m
    np.save(tmp_path / "survey.npy", (500.0 + np.sin(x / 4.0) + 0.5 * np.cos(y / 3.0)).astype(np.float32))
    (tmp_path / "survey.json").write_text('{"resolution_m": 0.25}')
    config = tmp_path / "world.yaml"
    config.write_text(f"terrain: {{families: [dem], dem_files: [{tmp_path / 'survey.npy'}], relief_m: 0.4}}\n"
                      "lidar: {rings: 32, mount_height_m: 0.6, mount_pitch_deg: 5}\n")
    out = tmp_path / "bags"
    assert main(["--out", str(out), "--seeds", "1", "--world-config", str(config), *QUICK]) == 0
    draw = WorldDraw.from_json(json.loads((out / "env_000001" / "DONE").read_text())["world_draw"])
    assert (draw.terrain_family, draw.relief_m, draw.lidar_rings, draw.lidar_mount_height_m) == ("dem", 0.4, 32, 0.6)
    assert draw.randomized == ("terrain", "lidar") and draw.obstacle_kinds == ("blobs",)   # today's obstacles


@pytest.mark.parametrize("write, args, message", [
    (lambda d: (d / "w.yaml").write_text("lidar: {mount_height_m: [0.3, 1.5], range_m: [5, 500]}"),
     ["--world-config", "{d}/w.yaml"], r"w\.yaml: lidar\.range_m: must be in \[1, 200\] m, got 500"),
    (lambda d: (d / "w.yaml").write_text("obstacles: {density: 0.9}"),
     ["--world-config", "{d}/w.yaml"], r"obstacles\.density: must be in \[0, 0\.6\], got 0\.9"),
    (lambda d: None, ["--randomize", "terrain,weather"], "--randomize: unknown 'weather'"),
    (lambda d: np.save(d / "cube.npy", np.zeros((2, 8, 8), np.float32)) or (d / "cube.json").write_text(
        '{"resolution_m": 0.5}'), ["--dem-file", "{d}/cube.npy"], r"cube\.npy: wrong shape \(2, 8, 8\)"),
    (lambda d: np.save(d / "tiny.npy", np.zeros((20, 20), np.float32)) or (d / "tiny.json").write_text(
        '{"resolution_m": 0.5}'), ["--dem-file", "{d}/tiny.npy"], r"tiny\.npy: covers 10 x 10 m, less than the 30 m"),
    (lambda d: None, ["--dem-file", "{d}/absent.npy"], r"absent\.npy: no such file"),
])
def test_bad_options_and_files_exit_2_naming_them(tmp_path: Path, capsys, write, args, message) -> None:
    write(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path / "bags"), "--seeds", "0", *[a.format(d=tmp_path) for a in args], *QUICK])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert __import__("re").search(message, err), err
    assert not (tmp_path / "bags").exists()      # refused before any environment started
