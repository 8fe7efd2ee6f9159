"""Obstacles raised on a ground: blobs, walls, crates, rocks and clusters (plain numpy + cv2).

obstacle_raise(cfg, rng) returns how far each cell is raised above its ground [m] (0 = none).
cfg.obstacle_density is the share of cells under an obstacle's footprint. Blobs take their share
of it exactly (the thesis's thresholded diamond-square field, one height per blob); then objects
of the other kinds, picked at random, are placed uniformly until the footprint reaches the
density (the last one may overshoot by its own area). Each object's top is drawn in
[obstacle_height_m, obstacle_height_max_m]:

- walls: 2-8 m long, 0.15-0.4 m thick, a third of them with a perpendicular second leg (an L);
- crates: boxes 0.5-1.6 m a side, any yaw;
- rocks: rounded, half-ellipsoids 0.5-1.8 m across (their rims are lower than the top);
- clusters: 4-10 small rocks and crates within 1-3 m of a centre.
"""
from __future__ import annotations

import cv2
import numpy as np

from ctramp_sim.fractal import field

MAX_OBJECTS = 20000   # placement gives up here (a density the kinds cannot reach)


def _tops(cfg, rng: np.random.Generator, n: int) -> np.ndarray:
    """n obstacle tops [m], uniform in [obstacle_height_m, obstacle_height_max_m]."""
    lo = cfg.obstacle_height_m
    hi = lo if cfg.obstacle_height_max_m is None else cfg.obstacle_height_max_m
    return rng.uniform(lo, hi, n) if hi > lo else np.full(n, lo)


def blobs(cfg, rng: np.random.Generator, share: float) -> np.ndarray:
    """The thesis's blobs over ``share`` of the cells, one drawn height per 8-connected blob."""
    values = field(cfg.cells, cfg.obstacle_roughness, rng, cfg.obstacle_feature_m / cfg.resolution_m)
    if cfg.obstacle_threshold is not None:
        mask = values > cfg.obstacle_threshold
    elif share > 0:
        mask = values > np.quantile(values, 1.0 - share)
    else:
        return np.zeros(values.shape, np.float32)
    count, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    tops = np.concatenate([[0.0], _tops(cfg, rng, count - 1)])
    return tops[labels].astype(np.float32)


class _Canvas:
    """The raise field and its footprint count; objects are stamped with a max."""

    def __init__(self, base: np.ndarray, res: float) -> None:
        self.a, self.res = base, res
        self.covered = int(np.count_nonzero(base))

    def stamp(self, x_m: float, y_m: float, patch: np.ndarray) -> None:
        """patch (h, w) [m] centred at map (x_m, y_m), clipped to the grid."""
        n = self.a.shape[0]
        ph, pw = patch.shape
        i0, j0 = int(round(x_m / self.res)) - pw // 2, int(round(y_m / self.res)) - ph // 2
        a0, b0 = max(0, -j0), max(0, -i0)
        j1, i1 = min(n, j0 + ph), min(n, i0 + pw)
        if j1 <= max(j0, 0) or i1 <= max(i0, 0):
            return
        view = self.a[max(j0, 0):j1, max(i0, 0):i1]
        p = patch[a0:a0 + view.shape[0], b0:b0 + view.shape[1]]
        self.covered += int(np.count_nonzero((view == 0) & (p > 0)))
        np.maximum(view, p, out=view)


def _polygon_patch(corners_m: np.ndarray, height: float, res: float, thickness_m: float = 0.0) -> np.ndarray:
    """A square patch centred on (0, 0) with the polygon through corners_m (k, 2) [m] raised to height,
    or with thickness_m > 0 the polyline through them drawn that thick."""
    r = int(np.ceil(np.abs(corners_m).max() / res + thickness_m / res)) + 2
    patch = np.zeros((2 * r + 1, 2 * r + 1), np.float32)
    pts = np.round((corners_m / res + r) * 16).astype(np.int32).reshape(-1, 1, 2)   # 4 fractional bits
    if thickness_m > 0:
        cv2.polylines(patch, [pts], False, float(height), max(1, int(round(thickness_m / res))),
                      cv2.LINE_8, shift=4)
    else:
        cv2.fillPoly(patch, [pts], float(height), cv2.LINE_8, shift=4)
    return patch


def _rotated(half_x: float, half_y: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[-half_x, -half_y], [half_x, -half_y], [half_x, half_y], [-half_x, half_y]])
    return local @ np.array([[c, s], [-s, c]])


def crate(rng: np.random.Generator, height: float, res: float, scale: float = 1.0) -> np.ndarray:
    sx, sy = rng.uniform(0.5, 1.6, 2) * scale
    return _polygon_patch(_rotated(sx / 2, sy / 2, rng.uniform(0, np.pi / 2)), height, res)


def wall(rng: np.random.Generator, height: float, res: float) -> np.ndarray:
    length, yaw = rng.uniform(2.0, 8.0), rng.uniform(0, np.pi)
    d = np.array([np.cos(yaw), np.sin(yaw)])
    points = [-d * length / 2, d * length / 2]
    if rng.random() < 1 / 3:     # an L: a second leg from one end
        points.append(points[-1] + np.array([-d[1], d[0]]) * rng.uniform(1.5, 4.0) * rng.choice([-1, 1]))
    return _polygon_patch(np.array(points), height, res, thickness_m=rng.uniform(0.15, 0.4))


def rock(rng: np.random.Generator, height: float, res: float, scale: float = 1.0) -> np.ndarray:
    """A half-ellipsoid: top ``height``, semi-axes a, b in the ground plane."""
    a = rng.uniform(0.25, 0.9) * scale
    b, yaw = a * rng.uniform(0.6, 1.0), rng.uniform(0, np.pi)
    r = int(np.ceil(a / res)) + 1
    v = (np.arange(-r, r + 1)) * res
    x, y = np.meshgrid(v, v)
    u, w = x * np.cos(yaw) + y * np.sin(yaw), -x * np.sin(yaw) + y * np.cos(yaw)
    q = 1.0 - (u / a) ** 2 - (w / b) ** 2
    return (height * np.sqrt(np.clip(q, 0.0, None))).astype(np.float32)


def _place_cluster(canvas: _Canvas, x: float, y: float, cfg, rng: np.random.Generator) -> None:
    members = int(rng.integers(4, 11))
    spread = rng.uniform(1.0, 3.0)
    heights = _tops(cfg, rng, members)
    for k in range(members):
        dx, dy = rng.normal(0.0, spread / 2, 2)
        maker = rock if rng.random() < 0.6 else crate
        canvas.stamp(x + dx, y + dy, maker(rng, float(heights[k]), canvas.res, scale=0.5))


def obstacle_raise(cfg, rng: np.random.Generator) -> np.ndarray:
    """(cells, cells) float32 height of the obstacles above the ground [m] (see the module docstring)."""
    kinds = cfg.obstacle_kinds
    share = cfg.obstacle_density / len(kinds)
    base = blobs(cfg, rng, share) if "blobs" in kinds else np.zeros((cfg.cells, cfg.cells), np.float32)
    canvas = _Canvas(base, cfg.resolution_m)
    others = [k for k in kinds if k != "blobs"]
    target = cfg.obstacle_density * cfg.cells * cfg.cells
    for _ in range(MAX_OBJECTS if others else 0):
        if canvas.covered >= target:
            break
        kind = others[int(rng.integers(len(others)))]
        x, y = rng.uniform(0.0, cfg.size_m, 2)
        if kind == "clusters":
            _place_cluster(canvas, x, y, cfg, rng)
            continue
        height = float(_tops(cfg, rng, 1)[0])
        maker = {"walls": wall, "crates": crate, "rocks": rock}[kind]
        canvas.stamp(x, y, maker(rng, height, cfg.resolution_m))
    return canvas.a
