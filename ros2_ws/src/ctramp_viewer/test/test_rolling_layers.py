"""A rolling map moves its origin between messages: the viewer draws every layer of a robot on
its elevation map's current grid, so a prediction or obstacle layer made when the map stood
elsewhere shows at its place in the map frame."""
from __future__ import annotations

import cv2
import numpy as np

from ctramp_viewer.state import ViewerState

N, RES = 16, 0.5


def shown_cells(png: bytes) -> set[tuple[int, int]]:
    """(i, j) grid cells the image draws (alpha > 0); images are flipped (row 0 = top)."""
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    rows, cols = np.nonzero(img[::-1, :, 3] > 0)
    return set(zip(cols.tolist(), rows.tolist()))


def test_layers_made_before_the_map_moved_are_drawn_at_their_place() -> None:
    st = ViewerState()
    st.set_elevation("robot1", np.full((N, N), np.nan, np.float32), RES, (0.0, 0.0), 1.0)
    pred = np.full((N, N), np.nan, np.float32)
    pred[5, 8] = 0.3                               # cell (8, 5) at origin (0, 0): x 4.0-4.5, y 2.5-3.0
    st.set_prediction("robot1", pred, np.ones((N, N), np.float32), 1.5, RES, (0.0, 0.0))
    obstacles = np.full((N, N), -1, np.int8)
    obstacles[5, 8] = 100
    st.set_obstacles("robot1", obstacles, "mapping", RES, (0.0, 0.0))
    before = {layer: st.layer_image("robot1", layer)[0] for layer in ("predicted", "obstacles", "working")}
    for layer in ("predicted", "obstacles", "working"):
        assert shown_cells(st.layer_image("robot1", layer)[1]) == {(8, 5)}, layer

    st.set_elevation("robot1", np.full((N, N), np.nan, np.float32), RES, (2.0, -1.0), 2.0)  # 4 east, 2 south
    for layer in ("predicted", "obstacles", "working"):
        version, png, _ = st.layer_image("robot1", layer)
        assert version > before[layer], layer      # redrawn on the moved grid
        assert shown_cells(png) == {(4, 7)}, layer  # the same map-frame cell
    assert st.snapshot()["robots"]["robot1"]["grid"]["origin"] == [2.0, -1.0]


def test_layers_without_geometry_are_drawn_as_given() -> None:
    st = ViewerState()
    st.set_elevation("robot1", np.full((N, N), np.nan, np.float32), RES, (3.0, 0.0), 1.0)
    pred = np.full((N, N), np.nan, np.float32)
    pred[1, 2] = 0.3
    st.set_prediction("robot1", pred, None, 1.5)   # no geometry given: the map's grid is assumed
    assert shown_cells(st.layer_image("robot1", "predicted")[1]) == {(2, 1)}
