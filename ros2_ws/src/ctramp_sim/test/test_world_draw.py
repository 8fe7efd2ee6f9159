"""The world draw: seeded, within its ranges, today's world where a group is not randomised."""
import json

import numpy as np
import pytest

from ctramp_sim.jackal import JackalSpec
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.terrain import TerrainConfig, generate_terrain
from ctramp_sim.world_draw import DEFAULT_RANGES, GROUPS, RandomizationSpec, WorldDraw, draw_world
from ctramp_sim.world_options import LIMITS, OptionError, check_range


def test_no_randomisation_is_todays_world():
    draw = draw_world(5, RandomizationSpec())
    assert draw == WorldDraw(seed=5)
    assert draw.terrain_config(TerrainConfig()) == TerrainConfig() and TerrainConfig().is_thesis_world
    assert draw.lidar_config(rate_hz=2.0) == LidarConfig(rate_hz=2.0)
    assert draw.jackal_spec() == JackalSpec()


def test_draws_are_deterministic_per_seed_and_groups_independent():
    spec = RandomizationSpec.from_groups("all")
    assert draw_world(3, spec) == draw_world(3, spec)
    assert draw_world(3, spec) != draw_world(4, spec)
    only_lidar = draw_world(3, RandomizationSpec.from_groups(["lidar"]))
    everything = draw_world(3, spec)
    assert only_lidar.lidar_rings == everything.lidar_rings
    assert only_lidar.lidar_mount_height_m == everything.lidar_mount_height_m
    assert only_lidar.terrain_family == "diamond_square" and only_lidar.speed_mps == 1.0   # not randomised
    assert only_lidar.randomized == ("lidar",)


def test_draws_cover_and_respect_the_default_ranges():
    spec = RandomizationSpec.from_groups("all")
    draws = [draw_world(s, spec) for s in range(200)]
    d = DEFAULT_RANGES
    assert {w.terrain_family for w in draws} == set(d["terrain"]["families"])
    assert {w.lidar_rings for w in draws} == {16, 32, 64, 128}
    assert set().union(*(w.obstacle_kinds for w in draws)) == set(d["obstacles"]["kinds"])
    assert all(1 <= len(w.obstacle_kinds) <= 3 for w in draws)
    for field, (group, key) in {"relief_m": ("terrain", "relief_m"), "obstacle_density": ("obstacles", "density"),
                                "obstacle_height_min_m": ("obstacles", "height_m"),
                                "obstacle_height_max_m": ("obstacles", "height_m"),
                                "lidar_vertical_fov_deg": ("lidar", "vertical_fov_deg"),
                                "lidar_mount_height_m": ("lidar", "mount_height_m"),
                                "lidar_mount_pitch_deg": ("lidar", "mount_pitch_deg"),
                                "lidar_range_m": ("lidar", "range_m"), "lidar_noise_sigma_m": ("lidar", "noise_sigma_m"),
                                "lidar_dropout": ("lidar", "dropout"), "speed_mps": ("speed", "speed_mps")}.items():
        lo, hi = d[group][key]
        values = np.array([getattr(w, field) for w in draws])
        assert values.min() >= lo and values.max() <= hi, field
        assert values.max() - values.min() > 0.5 * (hi - lo), field      # the range is used
    assert all(w.obstacle_height_min_m <= w.obstacle_height_max_m for w in draws)
    # every default range lies inside the limits the sim and the generator accept
    assert 0.05 <= min(w.obstacle_density for w in draws) and max(w.obstacle_density for w in draws) <= 0.25
    for w in draws[:5]:
        check_range("mount", w.lidar_mount_height_m, "lidar_mount_height_m")


def test_a_draw_makes_its_world_and_round_trips_through_json():
    draw = draw_world(11, RandomizationSpec.from_groups("all"))
    back = WorldDraw.from_json(json.loads(draw.to_json_text()))
    assert back == draw
    cfg = draw.terrain_config(TerrainConfig(size_m=15.0, cells=128))
    t = generate_terrain(cfg, 11)
    assert cfg.family == draw.terrain_family and float(np.ptp(t.ground)) == pytest.approx(draw.relief_m, rel=1e-4)
    lidar = draw.lidar_config(rate_hz=2.0, horizontal_steps=90)
    assert (lidar.channels, lidar.dropout_prob, lidar.mount_pitch_deg) == (
        draw.lidar_rings, draw.lidar_dropout, draw.lidar_mount_pitch_deg)
    spec = draw.jackal_spec()
    assert spec.height_m + spec.lidar_mount_height_m == pytest.approx(draw.lidar_mount_height_m)


def test_yaml_ranges_fixed_values_and_dem_files(tmp_path):
    path = tmp_path / "world.yaml"
    path.write_text("randomize:\n  terrain: {families: [hills], relief_m: 0.2, dem_files: [survey.npy]}\n"
                    "  lidar: {rings: [32, 64], mount_pitch_deg: [5, 5]}\n")
    spec = RandomizationSpec.from_yaml(path)
    assert set(spec.groups) == {"terrain", "lidar"}
    assert spec.groups["terrain"]["families"] == ("hills", "dem")       # a dem file adds the family
    draws = [draw_world(s, spec) for s in range(40)]
    assert {w.terrain_family for w in draws} == {"hills", "dem"}
    assert all(w.dem_file == ("survey.npy" if w.terrain_family == "dem" else "") for w in draws)
    assert {w.relief_m for w in draws} == {0.2} and {w.lidar_mount_pitch_deg for w in draws} == {5.0}
    assert {w.lidar_rings for w in draws} == {32, 64}
    assert spec.groups["lidar"]["range_m"] == DEFAULT_RANGES["lidar"]["range_m"]   # not given: the default


@pytest.mark.parametrize("text, message", [
    ("lidar: {mount_height_m: [0.3, 3.0]}", r"lidar\.mount_height_m: must be in \[0\.25, 2\] m, got 3\.0"),
    ("lidar: {rings: [16, 256]}", r"lidar\.rings: must be in \[1, 128\], got 256"),
    ("obstacles: {density: [0.2, 0.1]}", r"obstacles\.density: low 0\.2 is above high 0\.1"),
    ("obstacles: {colour: red}", r"obstacles\.colour: unknown key; obstacles takes kinds"),
    ("terrain: {families: [moon]}", r"terrain\.families: unknown 'moon'"),
    ("terrain: {families: [dem]}", r"terrain\.families: 'dem' needs terrain\.dem_files"),
    ("weather: {}", r"weather: unknown group"),
    ("- a list", "must map groups"),
])
def test_bad_specs_name_the_key_and_its_range(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(OptionError, match=message) as exc:
        RandomizationSpec.from_yaml(path)
    assert str(path) in str(exc.value)
    with pytest.raises(OptionError, match="--randomize: unknown 'weather'"):
        RandomizationSpec.from_groups("terrain,weather")


def test_limits_cover_every_default_range():
    from ctramp_sim.world_draw import _OPTION

    for group in GROUPS:
        for key, value in DEFAULT_RANGES[group].items():
            if key in _OPTION:
                lo, hi, _ = LIMITS[_OPTION[key]]
                assert lo <= value[0] <= value[1] <= hi, (group, key)
