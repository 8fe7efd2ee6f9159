"""Rendering: fusion of observed and predicted cells, colours, alpha, orientation, PNG."""
from __future__ import annotations

import cv2
import numpy as np

from ctramp_viewer import render


def decode(png: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


def test_working_map_keeps_observed_and_fills_with_confidence() -> None:
    elevation = np.array([[0.1, np.nan], [np.nan, np.nan]], np.float32)
    predicted = np.array([[0.9, 0.2], [np.nan, 0.3]], np.float32)
    confidence = np.array([[1.0, 0.4], [0.0, 0.0]], np.float32)
    wm = render.working_map(elevation, predicted, confidence)
    assert wm.height[0, 0] == np.float32(0.1)           # observed wins over the prediction
    assert wm.height[0, 1] == np.float32(0.2) and wm.confidence[0, 1] == np.float32(0.4)
    assert np.isnan(wm.height[1, 1])                     # confidence 0: not filled
    assert wm.observed.tolist() == [[True, False], [False, False]]


def test_working_map_ignores_prediction_of_another_shape_and_handles_nothing() -> None:
    elevation = np.full((4, 4), 0.2, np.float32)
    wm = render.working_map(elevation, np.zeros((8, 8), np.float32), None)
    assert wm.height.shape == (4, 4) and wm.confidence.min() == 1.0
    assert render.working_map(None, None) is None
    only_pred = render.working_map(None, np.zeros((3, 3), np.float32))
    assert not only_pred.observed.any() and np.all(only_pred.height == 0)


def test_height_rgba_flips_rows_and_sets_alpha() -> None:
    h = np.array([[0.0, np.nan], [1.0, 0.5]], np.float32)  # row 0 = y origin = bottom of the image
    conf = np.array([[1.0, 0.0], [0.5, 1.0]], np.float32)
    rgba = render.height_rgba(h, conf)
    assert rgba.shape == (2, 2, 4) and rgba.dtype == np.uint8
    assert rgba[1, 0, 3] == 255 and rgba[1, 1, 3] == 0     # bottom row of the image = grid row 0
    assert rgba[0, 0, 3] == 128                            # confidence 0.5
    assert tuple(rgba[1, 0, :3]) != tuple(rgba[0, 0, :3])  # 0 m and 1 m differ in colour
    assert np.all(render.height_rgba(np.full((2, 2), 5.0))[..., :3] == render.height_rgba(np.ones((2, 2)))[..., :3])


def test_obstacle_rgba_and_png_round_trip() -> None:
    grid = np.array([[100, 0], [-1, 100]], np.int8)
    rgba = render.obstacle_rgba(grid)
    assert tuple(rgba[1, 0]) == render.OBSTACLE_RGBA["obstacle"]
    assert rgba[0, 0, 3] == 0 and tuple(rgba[1, 1]) == render.OBSTACLE_RGBA["free"]
    back = decode(render.encode_png(rgba))
    assert back.shape == (2, 2, 4) and back[1, 0, 2] == 200  # BGRA: red channel last of three
    assert render.png_data_url(b"x").startswith("data:image/png;base64,")


def test_colorbar_and_thumbnail() -> None:
    bar = decode(render.colorbar_png(64, 8))
    assert bar.shape == (64, 8, 4)
    assert not np.array_equal(bar[0], bar[-1])
    h = np.full((32, 32), 0.2, np.float32)
    png = render.thumbnail_png(h, 30.0, 64, ((np.array([[1.0, 1.0], [29.0, 29.0]]), (255, 0, 0)),))
    img = decode(png)
    assert img.shape == (64, 64, 4)
    assert img[32, 32, 2] > 200 and img[32, 32, 0] < 100   # the red diagonal crosses the centre
