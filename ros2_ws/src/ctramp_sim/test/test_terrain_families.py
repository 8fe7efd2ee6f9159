"""Terrain families and obstacle kinds: the thesis's world unchanged, the others measurably different."""
import hashlib
import json

import cv2
import numpy as np
import pytest

from ctramp_sim.terrain import OBSTACLE_MIN_HEIGHT_M, TerrainConfig, generate_terrain
from ctramp_sim.terrain_files import TerrainFileError
from ctramp_sim.world_options import OBSTACLE_KINDS

PROCEDURAL = ("diamond_square", "hills", "ridged", "terraces")
SMALL = dict(size_m=15.0, cells=128)   # 0.117 m cells, as the default world


def test_thesis_world_is_generated_exactly_as_before():
    """Digests of heights + mask from the generator before the other families existed."""
    for cfg, digest in ((TerrainConfig(), "cbf4878056e6cb32"),
                        (TerrainConfig(cells=128, obstacle_density=0.2), "3eb406e4a8dbb873")):
        t = generate_terrain(cfg, 7)
        assert hashlib.sha256(t.heights.tobytes() + t.obstacle_mask.tobytes()).hexdigest()[:16] == digest
    assert TerrainConfig().is_thesis_world and TerrainConfig(obstacle_height_max_m=0.7).is_thesis_world
    assert not TerrainConfig(family="hills").is_thesis_world


def ground_statistics(ground: np.ndarray, res: float, relief: float) -> dict[str, float]:
    """Relief-normalised slope (rms), share of nearly flat cells, fine-scale roughness (|Laplacian| per slope)."""
    gy, gx = np.gradient(ground.astype(np.float64), res)
    slope = np.hypot(gx, gy) / relief
    lap = np.abs(cv2.Laplacian(ground.astype(np.float64), cv2.CV_64F)) / relief
    return {"slope": float(np.sqrt((slope ** 2).mean())), "flat": float((slope < 0.1 * slope.mean()).mean()),
            "rough": float(lap.mean() / slope.mean())}


@pytest.fixture(scope="module")
def family_stats():
    out = {}
    for family in PROCEDURAL:
        rows = []
        for seed in range(3):
            t = generate_terrain(TerrainConfig(family=family, terrain_max_m=0.4, **SMALL), seed)
            assert t.ground.min() == pytest.approx(0.0, abs=1e-6)
            assert t.ground.max() == pytest.approx(0.4, abs=1e-5)        # spans exactly the relief
            rows.append(ground_statistics(t.ground, t.resolution_m, 0.4))
        out[family] = {k: (min(r[k] for r in rows), max(r[k] for r in rows)) for k in rows[0]}
    return out


def test_families_have_different_statistics(family_stats):
    """Every pair of families is told apart by some statistic whose ranges over three seeds do not
    overlap (by 20% of the larger value)."""
    for a in PROCEDURAL:
        for b in PROCEDURAL:
            if a >= b:
                continue
            apart = [k for k in family_stats[a]
                     if family_stats[a][k][0] > 1.2 * family_stats[b][k][1]
                     or family_stats[b][k][0] > 1.2 * family_stats[a][k][1]]
            assert apart, (a, b, family_stats[a], family_stats[b])
    s = family_stats
    assert s["terraces"]["flat"][0] > 0.4 > s["hills"]["flat"][1]          # treads
    assert s["diamond_square"]["rough"][0] > 2 * s["hills"]["rough"][1]    # fractal detail
    assert s["ridged"]["slope"][0] > s["hills"]["slope"][1]                # sharp crests


@pytest.mark.parametrize("relief", [0.1, 0.6])
def test_relief_range_and_drivable_slopes(relief):
    from ctramp_navigation.traversability import slope_deg

    for family in PROCEDURAL:
        t = generate_terrain(TerrainConfig(family=family, terrain_max_m=relief, **SMALL), 4)
        assert float(np.ptp(t.ground)) == pytest.approx(relief, rel=1e-4)
        assert np.percentile(slope_deg(t.ground, t.resolution_m), 99) < 25.0   # the traversability limit


@pytest.mark.parametrize("kind", [k for k in OBSTACLE_KINDS])
@pytest.mark.parametrize("density", [0.05, 0.25])
def test_obstacle_kinds_density_and_heights(kind, density):
    cfg = TerrainConfig(family="hills", obstacle_kinds=(kind,), obstacle_density=density,
                        obstacle_height_m=0.4, obstacle_height_max_m=1.5, **SMALL)
    t = generate_terrain(cfg, 3)
    lift = t.heights - t.ground
    assert abs((lift > 0).mean() - density) < 0.02                          # footprint share
    assert lift.min() >= 0.0 and 0.4 - 1e-6 <= lift[lift > 0].max() <= 1.5 + 1e-6
    np.testing.assert_array_equal(t.obstacle_mask, lift > OBSTACLE_MIN_HEIGHT_M)   # the project's rule
    if kind not in ("rocks", "clusters"):   # flat tops: every raised cell at its object's drawn height
        assert lift[lift > 0].min() >= 0.4 - 1e-6


def test_obstacle_kinds_have_their_shapes():
    def make(kind):
        t = generate_terrain(TerrainConfig(family="hills", obstacle_kinds=(kind,), obstacle_density=0.1,
                                           obstacle_height_m=1.0, **SMALL), 2)
        return t.heights - t.ground
    walls, crates, rocks = make("walls"), make("crates"), make("rocks")
    thin = lambda lift: cv2.erode((lift > 0).astype(np.uint8), np.ones((5, 5), np.uint8)).sum() / (lift > 0).sum()  # noqa: E731
    assert thin(walls) < 0.2 < thin(crates)                    # walls are < 0.4 m thick, crates >= 0.5 m
    assert np.allclose(crates[crates > 0], 1.0)                # flat tops
    assert np.mean(rocks[rocks > 0] < 0.8) > 0.2               # rounded: the rims are lower than the top
    clusters = make("clusters")
    count, _ = cv2.connectedComponents((clusters > 0).astype(np.uint8))
    assert count - 1 > 20                                      # many small members


def test_mixed_kinds_deterministic_and_independent_of_the_ground():
    cfg = TerrainConfig(family="terraces", obstacle_kinds=("blobs", "walls", "rocks"), obstacle_density=0.2,
                        obstacle_height_m=0.5, obstacle_height_max_m=1.2, **SMALL)
    a, b = generate_terrain(cfg, 9), generate_terrain(cfg, 9)
    np.testing.assert_array_equal(a.heights, b.heights)
    other_ground = generate_terrain(TerrainConfig(**{**cfg.__dict__, "family": "hills"}), 9)
    np.testing.assert_allclose(a.heights - a.ground, other_ground.heights - other_ground.ground, atol=1e-5)
    assert abs(((a.heights - a.ground) > 0).mean() - 0.2) < 0.02


def write_dem(tmp_path, heights: np.ndarray, res: float, name: str = "dem"):
    path = tmp_path / f"{name}.npy"
    np.save(path, heights.astype(np.float32))
    (tmp_path / f"{name}.json").write_text(json.dumps({"resolution_m": res}))
    return path


def test_dem_family_crops_rescales_and_refuses_small_models(tmp_path):
    y, x = np.mgrid[0:400, 0:400] * 0.25                     # 100 m x 100 m at 0.25 m, 1200 m above sea
    survey = 1200.0 + 3.0 * np.sin(x / 7.0) + 2.0 * np.cos(y / 5.0) + 0.02 * x
    path = write_dem(tmp_path, survey, 0.25)
    cfg = TerrainConfig(family="dem", dem_file=str(path), terrain_max_m=0.3, obstacle_kinds=("rocks",),
                        obstacle_density=0.1, **SMALL)
    a, b = generate_terrain(cfg, 1), generate_terrain(cfg, 2)
    for t in (a, b):
        assert t.ground.shape == (128, 128)
        assert float(t.ground.min()) == pytest.approx(0.0, abs=1e-6)
        assert float(t.ground.max()) == pytest.approx(0.3, abs=1e-5)
    assert not np.allclose(a.ground, b.ground)               # another crop
    np.testing.assert_array_equal(generate_terrain(cfg, 1).heights, a.heights)
    small = write_dem(tmp_path, 1200.0 + 0.05 * x[:40, :40], 0.25, "small")    # 10 m: less than the 15 m world
    with pytest.raises(TerrainFileError, match=r"small\.npy: covers 10 x 10 m, less than the 15 m world"):
        generate_terrain(TerrainConfig(family="dem", dem_file=str(small), **SMALL), 0)
    with pytest.raises(ValueError, match="dem_file"):
        TerrainConfig(family="dem")
    with pytest.raises(ValueError, match="obstacle_kinds"):
        TerrainConfig(obstacle_kinds=("tanks",))
