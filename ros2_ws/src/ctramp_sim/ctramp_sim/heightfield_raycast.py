"""A vectorised numpy ray caster for the terrain heightfield plus oriented boxes.

An alternative to pybullet's rayTestBatch for the LiDAR (SimWorld(ray_caster="heightfield")):
same surface, per ray, single-threaded, but on this project's 2-core Xeon no cheaper than
pybullet per 5,760-ray scan (docs/performance.md); horizon_raycast (one ground track per
azimuth) is the fast one, and uses this module's triangles and box test.

Surface: exactly the triangles of SimWorld's ray mesh and of Bullet's heightfield: vertex
(i, j) at ((i + 0.5) * res, (j + 0.5) * res, heights[j, i]), each quad split along the
(i+1, j)-(i, j+1) diagonal. Outside the vertex grid there is no ground.

Terrain hits, in two levels. Coarse: each ray is cut into segments of ``tile_cells`` cells;
a segment is skipped when the ray over it stays above the highest ground within one tile of
its start (a max map of tiles, dilated by one tile), which clears most of the sky and of the
open ground at the cost of one lookup. Fine: the remaining segments, in order and only until
a hit, are sampled every ``step_m`` on the exact surface; the crossing is refined by
false-position iterations on the bracketing samples. A ray that grazes a feature narrower than
``step_m`` between two samples can miss it (pybullet's exact mesh test would not):
tests/test_heightfield_raycast.py bounds how often that happens on terrain with obstacles.

Boxes (static obstacles, and the other robots' chassis) are intersected exactly (slab test).
"""
from __future__ import annotations

import numpy as np

NO_HIT = -1
TERRAIN = 0  # hit kind; boxes are 1 + their index in the list given to cast()


class HeightfieldRayCaster:
    def __init__(self, heights: np.ndarray, resolution_m: float, step_m: float | None = None,
                 tile_cells: int = 4, segments_per_round: int = 3, refine_iterations: int = 3) -> None:
        h = np.asarray(heights, np.float32)
        if h.ndim != 2 or min(h.shape) < 2:
            raise ValueError(f"heights must be a 2-D grid of at least 2 x 2, got shape {h.shape}")
        if not resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        if tile_cells < 1:
            raise ValueError(f"tile_cells must be >= 1, got {tile_cells}")
        self.heights, self.res = h, float(resolution_m)
        self.step_m = float(step_m) if step_m is not None else 0.8 * self.res
        self.tile_cells, self.segments_per_round = int(tile_cells), int(segments_per_round)
        self.refine_iterations = int(refine_iterations)
        ny, nx = h.shape
        self._nx, self._ny = nx, ny
        h00, h10, h01, h11 = h[:-1, :-1], h[:-1, 1:], h[1:, :-1], h[1:, 1:]
        # One plane z = c0 + u c1 + v c2 per triangle, (u, v) in [0, 1) within the quad:
        # triangle 2q is the lower one (u + v <= 1), 2q + 1 the upper one. Quads are indexed
        # j * nx + i (the last column and row are padding, never looked up).
        planes = np.zeros((ny, nx, 2, 3), np.float32)
        planes[:-1, :-1, 0] = np.stack([h00, h10 - h00, h01 - h00], axis=-1)
        planes[:-1, :-1, 1] = np.stack([h10 + h01 - h11, h11 - h01, h11 - h10], axis=-1)
        self._planes = planes.reshape(-1, 3)
        # Tile max map: highest vertex of any quad in the tile, then the max over the 3 x 3
        # tiles around each tile (a point moving <= tile_cells cells stays within those).
        t = self.tile_cells
        quad_max = np.maximum(np.maximum(h00, h10), np.maximum(h01, h11))
        nty, ntx = -(-(ny - 1) // t), -(-(nx - 1) // t)
        padded = np.full((nty * t, ntx * t), -np.inf, np.float32)
        padded[:ny - 1, :nx - 1] = quad_max
        tiles = np.pad(padded.reshape(nty, t, ntx, t).max(axis=(1, 3)), 1, constant_values=-np.inf)
        dilated = np.max([tiles[1 + dj:nty + 1 + dj, 1 + di:ntx + 1 + di]
                          for dj in (-1, 0, 1) for di in (-1, 0, 1)], axis=0)
        self._tile_max, self._ntx, self._nty = np.ascontiguousarray(dilated.ravel()), ntx, nty

    # --------------------------------------------------------------- terrain
    def surface_z(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground height at map points (x, y); -inf outside the vertex grid."""
        gx = np.asarray(x, np.float32) * np.float32(1 / self.res) - np.float32(0.5)
        gy = np.asarray(y, np.float32) * np.float32(1 / self.res) - np.float32(0.5)
        outside = (gx < 0) | (gy < 0) | (gx >= self._nx - 1) | (gy >= self._ny - 1)
        fi, fj = np.floor(gx), np.floor(gy)               # float32: gx - int32 would be float64
        u, v = gx - fi, gy - fj
        tri = (fj.astype(np.int32) * self._nx + fi.astype(np.int32)) * 2 + (u + v > 1)
        c = np.take(self._planes, tri, axis=0, mode="clip")                 # (..., 3)
        z = c[..., 0] + u * c[..., 1] + v * c[..., 2]
        z[outside] = -np.inf
        return z

    def _height_bounds(self, starts: np.ndarray, ends: np.ndarray) -> tuple[float, float]:
        """Lowest and highest ground under the rays' bounding rectangle."""
        lo = np.minimum(starts[:, :2].min(0), ends[:, :2].min(0))
        hi = np.maximum(starts[:, :2].max(0), ends[:, :2].max(0))
        i0, j0 = np.clip(np.floor(lo / self.res - 0.5).astype(int), 0, [self._nx - 1, self._ny - 1])
        i1, j1 = np.clip(np.ceil(hi / self.res - 0.5).astype(int) + 1, 1, [self._nx, self._ny])
        block = self.heights[j0:j1, i0:i1]
        if block.size == 0:
            return 0.0, 0.0
        return float(block.min()), float(block.max())

    def _tile_max_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        inv = np.float32(1 / (self.res * self.tile_cells))
        half = np.float32(0.5 / self.tile_cells)
        ti = np.clip((x * inv - half).astype(np.int32), 0, self._ntx - 1)   # clipped: conservative
        tj = np.clip((y * inv - half).astype(np.int32), 0, self._nty - 1)
        return self._tile_max[tj * self._ntx + ti]

    def cast_terrain(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(N,) fraction along start->end of the first ground hit; NaN where none."""
        starts, ends = np.asarray(starts, np.float32), np.asarray(ends, np.float32)
        n = len(starts)
        out = np.full(n, np.nan, np.float32)
        if n == 0:
            return out
        delta = ends - starts
        length = np.maximum(np.linalg.norm(delta, axis=1), 1e-9)
        sx, sy, sz = (np.ascontiguousarray(starts[:, a]) for a in range(3))
        dx, dy, dz = (np.ascontiguousarray(delta[:, a]) for a in range(3))
        zmin, zmax = self._height_bounds(starts, ends)
        # Each ray's fraction range that can meet the ground: clip to zmin <= z <= zmax.
        with np.errstate(divide="ignore", invalid="ignore"):
            f_top = np.where(dz > 0, (zmax - sz) / dz, np.inf)
            f_bottom = np.where(dz < 0, (zmin - sz) / dz, np.inf)
        f_end = np.minimum(1.0, np.minimum(f_top, f_bottom) + 1e-6).astype(np.float32)
        d0 = sz - self.surface_z(sx, sy)
        out[(d0 <= 0) & np.isfinite(d0)] = 0.0                   # starts under ground: hit at once
        # Coarse level: segment c spans fractions [c, c + 1] * dfc (<= tile_cells cells long).
        dfc = (0.999 * self.tile_cells * self.res / length).astype(np.float32)
        n_seg = np.where((f_end > 0) & ~(d0 <= 0), np.ceil(f_end / dfc), 0).astype(np.int32)
        n_c = int(n_seg.max(initial=0))
        if n_c == 0:
            return out
        fc = np.minimum(dfc[:, None] * np.arange(n_c + 1, dtype=np.float32), f_end[:, None])   # (N, C+1)
        zc = sz[:, None] + dz[:, None] * fc
        ground = self._tile_max_at(sx[:, None] + dx[:, None] * fc[:, :-1], sy[:, None] + dy[:, None] * fc[:, :-1])
        unsafe = (np.minimum(zc[:, :-1], zc[:, 1:]) <= ground) & (np.arange(n_c) < n_seg[:, None])   # (N, C)
        # Fine level: each ray's unsafe segments in order, a few per round, until it hits.
        count = np.count_nonzero(unsafe, axis=1)
        rows, cols = np.nonzero(unsafe)
        order = np.zeros((n, max(int(count.max()), 1)), np.int32) - 1
        order[rows, (np.cumsum(unsafe, axis=1, dtype=np.int16) - 1)[rows, cols]] = cols
        dff = (self.step_m / length).astype(np.float32)
        m = int(np.ceil(0.999 * self.tile_cells * self.res / self.step_m))
        ks = np.arange(m + 1, dtype=np.float32)
        active = np.flatnonzero(count > 0)
        g = self.segments_per_round
        for r0 in range(0, order.shape[1], g):
            if active.size == 0:
                break
            seg = order[active, r0:r0 + g]                                           # (A, G)
            lo = seg.astype(np.float32) * dfc[active, None]
            hi = np.minimum(lo + dfc[active, None], f_end[active, None])
            f = np.minimum(lo[..., None] + dff[active, None, None] * ks, hi[..., None])  # (A, G, m+1)
            ax, ay = sx[active, None, None], sy[active, None, None]
            d = ((sz[active, None, None] + dz[active, None, None] * f)
                 - self.surface_z(ax + dx[active, None, None] * f, ay + dy[active, None, None] * f))
            d[seg < 0] = np.inf
            f, d = f.reshape(len(active), -1), d.reshape(len(active), -1)
            below = d <= 0
            hit = below.any(axis=1)
            if hit.any():
                rws = np.flatnonzero(hit)
                col = below[rws].argmax(axis=1)
                ray = active[rws]
                at_start = col % (m + 1) == 0                 # only where the ray entered the grid
                prev = np.maximum(col - 1, 0)
                fa, da = np.where(at_start, f[rws, col], f[rws, prev]), np.where(at_start, np.inf, d[rws, prev])
                refined = self._refine(starts[ray], delta[ray], fa, da, f[rws, col], d[rws, col])
                out[ray] = np.where(at_start, f[rws, col], refined)
            active = active[~hit & (count[active] > r0 + g)]
        return out

    def _refine(self, s: np.ndarray, dv: np.ndarray, fa: np.ndarray, da: np.ndarray,
                fb: np.ndarray, db: np.ndarray) -> np.ndarray:
        """False position on brackets [fa (above, da > 0), fb (below, db <= 0)]."""
        for _ in range(self.refine_iterations):
            with np.errstate(divide="ignore", invalid="ignore"):
                fm = np.where(np.isfinite(da) & (da - db > 0), fa + (fb - fa) * da / (da - db), 0.5 * (fa + fb))
            fm = np.clip(fm, np.minimum(fa, fb), np.maximum(fa, fb))
            p = s + dv * fm[:, None]
            dm = p[:, 2] - self.surface_z(p[:, 0], p[:, 1])
            up = dm > 0
            fa, da = np.where(up, fm, fa), np.where(up, dm, da)
            fb, db = np.where(up, fb, fm), np.where(up, db, dm)
        with np.errstate(divide="ignore", invalid="ignore"):
            fm = np.where(np.isfinite(da) & (da - db > 0), fa + (fb - fa) * da / (da - db), fb)
        return fm.astype(np.float32)

    # --------------------------------------------------------------- rays
    def cast(self, starts: np.ndarray, ends: np.ndarray,
             boxes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = ()) -> tuple[np.ndarray, np.ndarray]:
        """(kind (N,) int: NO_HIT, TERRAIN or 1 + box index; fraction (N,)) of each ray's first hit.

        boxes: (centre (3,), rotation box -> map (3, 3), half extents (3,)) each.
        """
        starts, ends = np.asarray(starts, np.float64), np.asarray(ends, np.float64)
        fraction = self.cast_terrain(starts, ends).astype(np.float64)
        kind = np.where(np.isnan(fraction), NO_HIT, TERRAIN)
        fraction = np.where(np.isnan(fraction), np.inf, fraction)
        for b, (centre, rotation, half) in enumerate(boxes):
            fb = box_hits(starts, ends, centre, rotation, half)
            closer = fb < fraction
            kind[closer], fraction[closer] = 1 + b, fb[closer]
        fraction[kind == NO_HIT] = 1.0
        return kind, fraction


def box_hits(starts: np.ndarray, ends: np.ndarray, centre: np.ndarray, rotation: np.ndarray,
             half: np.ndarray) -> np.ndarray:
    """(N,) fraction of the entry point of each ray into an oriented box; inf where it misses
    (a ray starting inside the box hits at 0)."""
    rot = np.asarray(rotation, np.float64)
    o = (starts - centre) @ rot                       # (N, 3) in the box frame
    d = (ends - starts) @ rot
    half = np.asarray(half, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    t_near = np.where(d == 0, np.where(np.abs(o) <= half, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=1)
    t_far = np.where(d == 0, np.where(np.abs(o) <= half, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=1)
    t_entry = np.maximum(t_near, 0.0)
    return np.where((t_near <= t_far) & (t_far >= 0) & (t_entry <= 1.0), t_entry, np.inf)
