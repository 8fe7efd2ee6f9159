"""The horizon ray caster's per-scan loops, compiled with numba when it is installed.

``cast_tracks`` is HorizonRayCaster.cast_terrain for a sensor on the grid, one track after the
other: the track's crossings of the three line families (grid columns, grid rows, quad
diagonals) are walked in order, the running maximum of the slope key gives each beam its first
crossing, the range is solved on the triangle before it, and a ray not found there (a tilted
sensor) is solved on the neighbouring triangles or walked on its own track, as the numpy path
does. ``hit_boxes`` puts the boxes over the terrain hits (exact slab test).

The loops repeat the numpy path's arithmetic, operation for operation and in the same float
types (float32 crossings, float64 slope keys, float32 triangle solve), so both casters give the
same kinds and ranges (test_horizon_kernels.py). What the loops add is stopping early: a family's
walk ends once every beam has its crossing, none can do better than what another family found,
or none can reach the highest ground along the track; none of that changes a result.

About 5x less CPU per scan than the numpy path (docs/performance.md, "The horizon caster compiled").
Without numba ``COMPILED`` is False and HorizonRayCaster keeps its numpy path. The compiled
functions are cached on disk (``cache=True``); ``make setup`` calls warm_up() once.
"""
from __future__ import annotations

import math

import numpy as np

SLOPE_LIMIT = 4.0          # slopes are clipped to +-this; steeper beams (> 76 deg) are marched
KEY_SCALE = 2.0 ** 15      # slope quantum of the integer keys: 3e-5, 0.4 mm of height at 12 m
KEY_LOW = np.float32(SLOPE_LIMIT * KEY_SCALE)
KEY_TOP = np.float32(2 * SLOPE_LIMIT * KEY_SCALE - 1)
OWN_TRACKS_AT_ONCE = 128   # up to this many rays on their own track: one pass to max range
_INV_SCALE = np.float32(1.0 / KEY_SCALE)
_Z_MARGIN_M = 0.01         # above the highest vertex: float rounding of the crossings' heights


def _query_key(slope):
    return int(min(max(slope * np.float32(KEY_SCALE) + KEY_LOW, np.float32(0.0)), KEY_TOP))


def _threshold(q):
    """The unclipped slope key at which the clipped integer key reaches q (any, where q is 0)."""
    return float(q) if q > 0 else -np.inf


def _stop_at(q, suffix_best, z_above, r_end):
    """Distance beyond which a family's walk improves no pending beam: each already has a crossing
    <= suffix_best, or (q being the lowest pending key) the slope of the highest ground along the
    track, z_above / r for r <= r_end, stays below every pending beam's (2 keys of margin)."""
    above_level = q - 2.0 - float(KEY_LOW)
    if above_level <= 0.0:
        if q > 0 and z_above < 0.0 and z_above / r_end * KEY_SCALE < above_level:
            return -1.0
        return suffix_best
    if z_above <= 0.0:
        return -1.0
    return min(suffix_best, z_above * KEY_SCALE / above_level)


def _walk(vertices, nx, family, g0, a, other0, a_other, r_min, r_end, z0, z_above, q, best, suffix):
    """Lower best[k] (keys q ascending) to the first crossing of g0 + a r with the family's lines,
    r_min <= r <= r_end, where the running maximum of the slope key reaches q[k], i.e. the first
    crossing whose key reaches it. Crossing n is at r = (frac0 + n) / |a|: the numpy path's
    HorizonRayCaster._family and the gather that follows (the family's rise: vertices[4 v + 1 + family])."""
    absa = abs(a)
    if not absa > 1e-9:
        return
    inv_a = 1.0 / absa
    if a > 0:
        step, first = 1.0, math.floor(g0) + 1.0
    else:
        step, first = -1.0, math.ceil(g0) - 1.0
    frac0 = abs(first - g0)
    n0 = max(math.ceil(r_min * absa - frac0), 0.0)
    count = int(max(math.floor(r_end * absa - frac0) + 1.0 - n0, 0.0))
    r0, dr = np.float32((frac0 + n0) * inv_a), np.float32(inv_a)
    line0, line_step = int(first + step * n0), int(step)
    o0, do = np.float32(other0), np.float32(a_other)
    if family == 0:       # column `line`, between rows k and k + 1
        k_mul, line_mul, k_max = nx, 1, 1 << 40
    elif family == 1:     # row `line`, between columns k and k + 1
        k_mul, line_mul, k_max = 1, nx, 1 << 40
    else:                 # diagonal of quad (k, line - 1 - k), from (k, line - k) to (k + 1, line - 1 - k)
        k_mul, line_mul, k_max = 1 - nx, nx, nx - 2
    n_q, last = q.shape[0], vertices.shape[0] // 4 - 1
    suffix[n_q - 1] = best[n_q - 1]
    for k in range(n_q - 2, -1, -1):
        suffix[k] = max(suffix[k + 1], best[k])
    ptr, low = 0, float(KEY_LOW)
    reach, stop = _threshold(q[0]), _stop_at(q[0], suffix[0], z_above, r_end)
    for n in range(count):
        r = r0 + dr * np.float32(n)
        if r > stop:
            return
        other = o0 + do * r
        k = min(int(other), k_max)
        idx = 4 * min(max(k * k_mul + (line0 + line_step * n) * line_mul, 0), last)
        z = np.float64(vertices[idx]) + np.float64(vertices[idx + 1 + family]) * (np.float64(other) - k)
        key = (z - z0) / np.float64(r * _INV_SCALE) + low     # before clipping to [0, KEY_TOP] and flooring
        if key >= reach:
            while ptr < n_q and key >= _threshold(q[ptr]):
                best[ptr] = min(best[ptr], r)
                ptr += 1
            if ptr == n_q:
                return
            reach, stop = _threshold(q[ptr]), _stop_at(q[ptr], suffix[ptr], z_above, r_end)


def _track(grid, gx0, gy0, ux, uy, r_min, r_max, z0, q, best, suffix):
    """best[k]: HorizonRayCaster._first_crossings of one track (unit (ux, uy)) for keys q ascending."""
    vertices, nx, ny, res, tile_max, ntx, nty, tile = grid
    inv = 1.0 / res
    ax, ay = np.float64(ux) * inv, np.float64(uy) * inv
    exit_x = (nx - 1 - gx0) / ax if ax > 0 else (-gx0 / ax if ax < 0 else np.inf)
    exit_y = (ny - 1 - gy0) / ay if ay > 0 else (-gy0 / ay if ay < 0 else np.inf)
    r_end = min(min(exit_x, exit_y), r_max)
    # The highest ground along the track: HeightfieldRayCaster's tile map (dilated by a tile) at
    # points less than a tile apart holds every vertex a crossing reads.
    step, z_top = 0.999 * tile * res, -np.inf
    for j in range(int(r_end / step) + 1):
        ti = min(max(int((gx0 + ax * j * step) / tile), 0), ntx - 1)
        tj = min(max(int((gy0 + ay * j * step) / tile), 0), nty - 1)
        z_top = max(z_top, tile_max[tj * ntx + ti])
    z_above = z_top + _Z_MARGIN_M - z0
    best[:] = np.inf
    _walk(vertices, nx, 0, gx0, ax, gy0, ay, r_min, r_end, z0, z_above, q, best, suffix)
    _walk(vertices, nx, 1, gy0, ay, gx0, ax, r_min, r_end, z0, z_above, q, best, suffix)
    _walk(vertices, nx, 2, gx0 + gy0, ax + ay, gx0, ax, r_min, r_end, z0, z_above, q, best, suffix)


def _own_track(grid, gx0, gy0, ux, uy, r_min, r_max, z0, slope):
    q = np.full(1, _query_key(slope), np.int64)
    best, suffix = np.empty(1, np.float32), np.empty(1, np.float32)
    _track(grid, gx0, gy0, ux, uy, r_min, r_max, z0, q, best, suffix)
    return best[0]


def _solve(view, d, at):
    """(range, valid): HorizonRayCaster._solve_on_triangle for one ray (direction d) at range `at`;
    valid where it enters that triangle from above, inside it, in range. view: (triangle planes, nx,
    ny, the sensor in grid units (x, y) and z, 1 / resolution, min and max range), float32."""
    vertices, nx, ny, gxo, gyo, zo, inv, min_r, max_r = view
    dx, dy, dz = d
    ddx, ddy = dx * inv, dy * inv
    gx, gy = gxo + ddx * at, gyo + ddy * at
    fi, fj = np.float32(np.floor(gx)), np.float32(np.floor(gy))
    if not (fi >= 0 and fj >= 0 and fi < nx - 1 and fj < ny - 1):
        return np.float32(np.nan), False
    upper = (gx - fi) + (gy - fj) > np.float32(1.0)
    v = 4 * (int(fj) * nx + int(fi))          # the quad's corners, HeightfieldRayCaster's planes
    h00, h10, h01, h11 = vertices[v], vertices[v + 4], vertices[v + 4 * nx], vertices[v + 4 * nx + 4]
    if upper:
        c0, c1, c2 = h10 + h01 - h11, h11 - h01, h11 - h10
    else:
        c0, c1, c2 = h00, h10 - h00, h01 - h00
    ox, oy = gxo - fi, gyo - fj
    num = c0 + ox * c1 + oy * c2 - zo
    den = dz - ddx * c1 - ddy * c2
    if not den < 0:
        return np.float32(np.nan), False
    rng = num / den
    u, v = ox + ddx * rng, oy + ddy * rng
    tol = np.float32(1e-3)
    one = np.float32(1.0)
    ok = (rng >= min_r and rng <= max_r and u >= -tol and v >= -tol and u <= one + tol and v <= one + tol
          and ((u + v >= one - tol) if upper else (u + v <= one + tol)))
    return rng, ok


def _range(view, d, horiz, first, probes):
    """(range or NaN, unresolved): HorizonRayCaster._ranges of one ray, the nearest valid entry
    over the probes; unresolved when a candidate within max range gave none."""
    cand = first / horiz
    if not cand <= view[-1]:
        return np.float32(np.nan), False
    best = np.float32(np.inf)
    for probe in probes:
        rng, ok = _solve(view, d, cand + probe / horiz)
        if ok and rng < best:
            best = rng
    if np.isfinite(best):
        return best, False
    return np.float32(np.nan), True


def _cast_tracks(grid, origin, d, channels, min_range, max_range):
    """(ranges (N,) float32, NaN = no hit; slope (N,) float32; rays cast on their own track).

    grid: (vertices: height and rise to the next vertex along y, x and the quad diagonal, 4 float32
    per vertex, row after row; nx, ny, resolution; the dilated tile max of the triangles'
    HeightfieldRayCaster, tiles along x and y, cells per tile), from HorizonRayCaster."""
    res = grid[3]
    n = d.shape[0]
    horiz, slope = np.empty(n, np.float32), np.empty(n, np.float32)
    for i in range(n):
        horiz[i] = max(np.float32(math.hypot(d[i, 0], d[i, 1])), np.float32(1e-6))
        slope[i] = d[i, 2] / horiz[i]
    r_min = np.float64(np.float32(min_range) * horiz.min())
    r_max = np.float64(np.float32(max_range) * horiz.max())
    inv, inv32 = 1.0 / res, np.float32(1.0 / res)
    gx0, gy0 = origin[0] * inv - 0.5, origin[1] * inv - 0.5
    z0 = np.float64(np.float32(origin[2]))
    view = (grid[0], grid[1], grid[2], np.float32(origin[0] * np.float64(inv32) - 0.5),
            np.float32(origin[1] * np.float64(inv32) - 0.5), np.float32(origin[2]), inv32,
            np.float32(min_range), np.float32(max_range))
    near_probe = (np.float32(-1e-3),)
    side_probes = (np.float32(-0.25 * res), np.float32(-0.1 * res), np.float32(0.1 * res))
    out, first = np.full(n, np.nan, np.float32), np.empty(n, np.float32)
    bad, n_bad = np.empty(n, np.int64), 0
    q, order = np.empty(channels, np.int64), np.empty(channels, np.int64)
    best, suffix = np.empty(channels, np.float32), np.empty(channels, np.float32)
    for t in range(n // channels):
        base = t * channels
        mx, my = np.float32(0.0), np.float32(0.0)
        for c in range(channels):
            mx += d[base + c, 0]
            my += d[base + c, 1]
        norm = max(np.float32(math.sqrt(mx * mx + my * my)), np.float32(1e-9))
        for c in range(channels):             # insertion sort of the beams by key (stable)
            key, k = _query_key(slope[base + c]), c
            while k > 0 and q[k - 1] > key:
                q[k], order[k] = q[k - 1], order[k - 1]
                k -= 1
            q[k], order[k] = key, c
        _track(grid, gx0, gy0, mx / norm, my / norm, r_min, r_max, z0, q, best, suffix)
        for k in range(channels):
            first[base + order[k]] = best[k]
        for i in range(base, base + channels):
            ray = (d[i, 0], d[i, 1], d[i, 2])
            out[i], unresolved = _range(view, ray, horiz[i], first[i], near_probe)
            if unresolved:      # tilted: the crossing is near the track's candidate, on another triangle
                out[i], unresolved = _range(view, ray, horiz[i], first[i], side_probes)
                if unresolved:
                    bad[n_bad] = i
                    n_bad += 1
    w = np.float32(2.0 * res)
    for b in range(n_bad):   # still not found: the ray on its own track, from just before the candidate
        i = bad[b]
        near = first[i]
        ux, uy = d[i, 0] / horiz[i], d[i, 1] / horiz[i]
        start = np.float64(max(near - w, np.float32(r_min)))
        if n_bad <= OWN_TRACKS_AT_ONCE:
            own = _own_track(grid, gx0, gy0, ux, uy, start, r_max, z0, slope[i])
        else:                # as the numpy path: near the candidate first, then on where it misses
            own = _own_track(grid, gx0, gy0, ux, uy, start, np.float64(near + w), z0, slope[i])
            if np.isinf(own):
                own = _own_track(grid, gx0, gy0, ux, uy, np.float64(near + w), r_max, z0, slope[i])
        out[i], still = _range(view, (d[i, 0], d[i, 1], d[i, 2]), horiz[i], own, near_probe)
        if still:   # a segment shorter than the probe offset, or rounding at its end: the candidate itself
            out[i] = own / horiz[i]
    return out, slope, n_bad


def _hit_boxes(origin, d, ranges, min_range, max_range, centres, rotations, halves):
    """(kind (N,) int64, fraction (N,) float64): HorizonRayCaster.cast's terrain fraction, then each
    box (heightfield_raycast.box_hits) where it is closer."""
    n = d.shape[0]
    span = max_range - min_range
    kind, fraction = np.full(n, -1, np.int64), np.full(n, np.inf)
    for i in range(n):
        if not np.isnan(ranges[i]):
            kind[i], fraction[i] = 0, max((np.float64(ranges[i]) - min_range) / span, 0.0)
    ob, db = np.empty(3), np.empty(3)
    for b in range(centres.shape[0]):
        cx, cy, cz = centres[b, 0], centres[b, 1], centres[b, 2]
        rot, half = rotations[b], halves[b]
        radius = math.sqrt(half[0] ** 2 + half[1] ** 2 + half[2] ** 2) * (1.0 + 1e-9) + 1e-9
        rx, ry = cx - origin[0], cy - origin[1]
        if math.hypot(rx, ry) - radius > max_range:
            continue
        for i in range(n):
            # A ray whose vertical plane passes farther than the radius from the centre, or that
            # leaves it behind, misses the box's bounding cylinder.
            hx, hy = d[i, 0], d[i, 1]
            cross, along, h2 = hx * ry - hy * rx, hx * rx + hy * ry, (hx * hx + hy * hy) * radius * radius
            if cross * cross > h2 or (along < 0 and along * along > h2):
                continue
            sx, sy, sz = (origin[0] + d[i, 0] * min_range, origin[1] + d[i, 1] * min_range,
                          origin[2] + d[i, 2] * min_range)
            ex, ey, ez = (origin[0] + d[i, 0] * max_range, origin[1] + d[i, 1] * max_range,
                          origin[2] + d[i, 2] * max_range)
            lx, ly, lz = ex - sx, ey - sy, ez - sz
            for a in range(3):    # (start - centre) @ rot and (end - start) @ rot: in the box frame
                ob[a] = (sx - cx) * rot[0, a] + (sy - cy) * rot[1, a] + (sz - cz) * rot[2, a]
                db[a] = lx * rot[0, a] + ly * rot[1, a] + lz * rot[2, a]
            t_near, t_far = -np.inf, np.inf
            for a in range(3):
                if db[a] == 0:
                    if abs(ob[a]) > half[a]:
                        t_near, t_far = np.inf, -np.inf
                else:
                    t1, t2 = (-half[a] - ob[a]) / db[a], (half[a] - ob[a]) / db[a]
                    t_near, t_far = max(t_near, min(t1, t2)), min(t_far, max(t1, t2))
            t_entry = max(t_near, 0.0)
            if t_near <= t_far and t_far >= 0 and t_entry <= 1.0 and t_entry < fraction[i]:
                kind[i], fraction[i] = 1 + b, t_entry
    for i in range(n):
        if kind[i] == -1:
            fraction[i] = 1.0
    return kind, fraction


try:
    from numba import njit
except ImportError:   # numba is optional: HorizonRayCaster then keeps its numpy path
    cast_tracks, hit_boxes = _cast_tracks, _hit_boxes
    COMPILED = False
else:
    _jit = njit(cache=True, nogil=True, error_model="numpy")
    _query_key, _threshold, _stop_at, _walk, _track, _own_track, _solve, _range = (
        _jit(f) for f in (_query_key, _threshold, _stop_at, _walk, _track, _own_track, _solve, _range))
    cast_tracks, hit_boxes = _jit(_cast_tracks), _jit(_hit_boxes)
    COMPILED = True


def warm_up() -> None:
    """Compile (or load from the cache) now, not at a sim's first scan, for the argument types that
    HorizonRayCaster passes."""
    grid = (np.zeros(64, np.float32), 4, 4, 0.5, np.zeros(1, np.float32), 1, 1, 4)
    directions = np.array([[0.9, 0.0, -0.4], [0.9, 0.0, 0.4]])
    ranges, _, _ = cast_tracks(grid, np.array([1.0, 1.0, 0.5]), directions.astype(np.float32), 2, 0.1, 5.0)
    hit_boxes(np.array([1.0, 1.0, 0.5]), directions, ranges, 0.1, 5.0,
              np.array([[1.5, 1.0, 0.2]]), np.eye(3)[None], np.array([[0.1, 0.1, 0.1]]))
