"""Terrain generator: determinism, statistics, file round trips."""
import cv2
import numpy as np
import pytest

from ctramp_sim.terrain import (OBSTACLE_MIN_HEIGHT_M, Terrain, TerrainConfig, generate_terrain, load_terrain,
                                save_npy, save_png)


def test_same_seed_same_terrain_other_seed_differs():
    a, b = generate_terrain(TerrainConfig(), 5), generate_terrain(TerrainConfig(), 5)
    c = generate_terrain(TerrainConfig(), 6)
    np.testing.assert_array_equal(a.heights, b.heights)
    np.testing.assert_array_equal(a.obstacle_mask, b.obstacle_mask)
    assert not np.array_equal(a.heights, c.heights)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_statistics(seed):
    cfg = TerrainConfig()
    t = generate_terrain(cfg, seed)
    assert t.heights.shape == (256, 256) and t.heights.dtype == np.float32
    assert t.resolution_m == pytest.approx(30.0 / 256)
    assert t.ground.min() >= 0.0 and t.ground.max() <= 0.3 + 1e-6
    assert t.ground.max() - t.ground.min() > 0.25  # uses the range
    lift = (t.heights - t.ground)[t.obstacle_mask]
    np.testing.assert_allclose(lift, 0.7, atol=1e-5)
    assert np.all((t.heights - t.ground)[~t.obstacle_mask] == 0)
    assert lift.min() > OBSTACLE_MIN_HEIGHT_M
    assert abs(t.obstacle_mask.mean() - cfg.obstacle_density) < 0.01
    # Irregular, scattered obstacles rather than one blob.
    count, _ = cv2.connectedComponents(t.obstacle_mask.astype(np.uint8), connectivity=4)
    assert count - 1 >= 10


def test_configurable_size_density_threshold():
    t = generate_terrain(TerrainConfig(size_m=20.0, cells=100, obstacle_density=0.05), 1)
    assert t.heights.shape == (100, 100) and t.size_m == pytest.approx(20.0)
    assert abs(t.obstacle_mask.mean() - 0.05) < 0.01
    none = generate_terrain(TerrainConfig(obstacle_threshold=1.01), 1)
    assert not none.obstacle_mask.any()
    with pytest.raises(ValueError):
        TerrainConfig(size_m=-1.0)


@pytest.mark.parametrize("fmt", ["png", "npy"])
def test_file_round_trip(tmp_path, fmt):
    t = generate_terrain(TerrainConfig(), 3)
    path = tmp_path / f"terrain.{fmt}"
    meta = (save_png if fmt == "png" else save_npy)(t, path)
    assert meta.is_file() and meta.suffix == ".json"
    back = load_terrain(path)
    tol = 1.1 * t.heights.max() / 65535 / 2 if fmt == "png" else 0.0
    np.testing.assert_allclose(back.heights, t.heights, atol=tol + 1e-7)
    assert back.resolution_m == pytest.approx(t.resolution_m)
    # Obstacles are re-detected from heights alone.
    assert (back.obstacle_mask != t.obstacle_mask).mean() < 0.002
    assert back.config == t.config and back.seed == 3


def test_png_is_16_bit_proportional_and_y_up(tmp_path):
    h = np.zeros((8, 8), np.float32)
    h[0, 7] = 0.5  # row 0 = y = 0 edge, x max
    save_png(Terrain.from_heights(h, 0.5), tmp_path / "t.png")
    img = cv2.imread(str(tmp_path / "t.png"), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint16 and img[7, 7] == 65535 and img.sum() == 65535  # bottom-right in the image


def test_load_errors(tmp_path):
    with pytest.raises(OSError):
        load_terrain(tmp_path / "missing.png")
    (tmp_path / "bad.png").write_bytes(b"not a png")
    (tmp_path / "bad.json").write_text('{"resolution_m": 0.1, "height_scale_m": 0.001}')
    with pytest.raises(OSError):
        load_terrain(tmp_path / "bad.png")
