"""Column ("horizon") LiDAR ray caster: one ground track per azimuth, shared by its beams.

SimWorld(ray_caster="horizon"). All beams of one azimuth of a spinning LiDAR leave the same
point, and for a level sensor they share one ground track: beam c hits where the ground first
rises above it, i.e. at the first horizontal distance r where the slope seen from the sensor,
s(r) = (ground(r) - z_sensor) / r, reaches the beam's tan(elevation). So the terrain is read once
per track and each beam only looks up the running maximum of s (np.maximum.accumulate, then
searchsorted), instead of marching each of the 16 beams over the same cells.

Exact on the surface of HeightfieldRayCaster (SimWorld's ray mesh): along a track the ground is
linear between its crossings of the vertex grid lines (x, y) and of the quad diagonals, and on
such a segment s(r) is monotone, so its maximum lies on a crossing. The crossings of each of
the three line families are evenly spaced along the track; each family is scanned on its own
and the first crossing with s >= tan(elevation) over the three ends the segment that holds the
hit. The range is then solved exactly on the plane of the triangle just before that crossing,
on the ray's own line, and kept where it lies inside that triangle. Slopes are compared as
integers quantised to 3e-5 (0.4 mm of height at 12 m): a beam grazing the ground closer than
that may take the neighbouring crossing.

A tilted sensor (the robot pitches and rolls on the terrain) fans the beams of one azimuth
out sideways by about tilt * tan(elevation) rad, so the track (the mean horizontal direction of
the azimuth's beams) is only close to each beam's own ground path: about tilt * (sensor height
above the hit) sideways, ~4 cm at 5 deg. A ray whose crossing is not on the candidate's
triangle is solved on the triangles a little before and after it; the few left (the track saw
ground the ray passes beside) are cast again on their own track, which is exact for them.
What remains is a ray whose first crossing lies before its track's and is not found by those:
tests/test_horizon_raycast.py measures agreement with pybullet's rays on level and tilted sensors.
The tilt is the robot's attitude plus the LiDAR's mounting pitch: agreement is >= 0.98 of the
rays up to 10 deg and >= 0.97 up to 20-30 deg (16-128 rings, measured on rough terrain), so
mounts pitched more than MAX_MOUNT_PITCH_DEG are refused (SimWorld, the sim's parameters): cast
those with the heightfield or pybullet caster, which are exact per ray.

Boxes (static obstacles, other robots' chassis) are intersected exactly (heightfield_raycast.
box_hits) on the rays of the azimuths that can reach them.

Two paths compute the same hits. Where numba is installed, cast() runs compiled loops
(ctramp_sim.horizon_kernels: each track's crossings walked in order, with the same float
operations as the numpy steps described above, about 5x less CPU per scan); CTRAMP_HORIZON_KERNEL=
numpy or HorizonRayCaster(..., compiled=False) selects the numpy path, also the fallback without
numba. A sensor off the grid and beams steeper than the slope keys take the per-ray march either way.
"""
from __future__ import annotations

import os

import numpy as np

from ctramp_sim import horizon_kernels
from ctramp_sim.heightfield_raycast import NO_HIT, TERRAIN, HeightfieldRayCaster, box_hits
from ctramp_sim.horizon_kernels import KEY_LOW as _KEY_LOW, KEY_SCALE as _KEY_SCALE, KEY_TOP as _KEY_TOP
from ctramp_sim.horizon_kernels import OWN_TRACKS_AT_ONCE as _OWN_TRACKS_AT_ONCE, SLOPE_LIMIT as _SLOPE_LIMIT

_KEY_GAP = 2 ** 18           # > 2 * _SLOPE_LIMIT * _KEY_SCALE: the key range of one track
MAX_MOUNT_PITCH_DEG = 20.0   # steeper mounts: heightfield or pybullet (see the module docstring)
KERNEL_ENV = "CTRAMP_HORIZON_KERNEL"   # "numpy": the numpy path even where numba is installed


def _kernel_array(a: np.ndarray) -> np.ndarray:
    """C-ordered and writable: the array type the kernels were compiled for (no compile at run time)."""
    return np.require(a, requirements=["C", "W"])


class HorizonRayCaster:
    """cast(origin, directions, min_range_m, max_range_m, boxes) for one scan of a spinning LiDAR.

    directions: (tracks * channels, 3) world-frame unit vectors, track-major (consecutive
    ``channels`` rays share an azimuth), as LidarModel.directions rotated to the map.
    compiled: the numba loops (horizon_kernels; None: where numba is installed, unless the
    environment sets CTRAMP_HORIZON_KERNEL=numpy) or the numpy path, which gives the same hits.
    """

    def __init__(self, heights: np.ndarray, resolution_m: float, channels: int, compiled: bool | None = None) -> None:
        if channels < 1:
            raise ValueError(f"channels must be >= 1, got {channels}")
        if compiled is None:
            compiled = horizon_kernels.COMPILED and os.environ.get(KERNEL_ENV, "") != "numpy"
        elif compiled and not horizon_kernels.COMPILED:
            raise ValueError("compiled=True needs numba, which is not installed")
        self.compiled = bool(compiled)
        if self.compiled:
            horizon_kernels.warm_up()     # loads the cached machine code now, not at the first scan
        self._surface = HeightfieldRayCaster(heights, resolution_m)    # the triangles; a march off the grid
        self.heights, self.res, self.channels = self._surface.heights, self._surface.res, int(channels)
        h = self.heights
        self._ny, self._nx = h.shape
        # Flat heights and, per vertex, the rise to its neighbour up (+y), right (+x) and, for the
        # diagonal of the quad above it, from (i, j+1) to (i+1, j): each crossing is one lerp.
        self._flat = np.ascontiguousarray(h.ravel())
        self._dy = np.zeros_like(h)
        self._dy[:-1] = h[1:] - h[:-1]
        self._dx = np.zeros_like(h)
        self._dx[:, :-1] = h[:, 1:] - h[:, :-1]
        self._diag = np.zeros_like(h)            # indexed at (i, j+1): h[j, i+1] - h[j+1, i]
        self._diag[1:, :-1] = h[:-1, 1:] - h[1:, :-1]
        # (height, rise) of each vertex as one 8-byte item per family: one gather per crossing
        self._pairs = [np.ascontiguousarray(np.stack([h.ravel(), rise.ravel()], axis=1)).view(np.int64).ravel()
                       for rise in (self._dy, self._dx, self._diag)]
        # The compiled path's: height and the three rises per vertex (one cache line serves the
        # crossings and the triangle at a vertex), and the triangles' tile map.
        vertices = np.ascontiguousarray(np.stack([h, self._dy, self._dx, self._diag], axis=-1)).ravel()
        surface = self._surface
        self._grid = (vertices, self._nx, self._ny, self.res, surface._tile_max, surface._ntx, surface._nty,
                      surface.tile_cells)
        self.own_track_rays = 0     # rays of the last cast() that needed their own track (tilt)

    # --------------------------------------------------------------- tracks
    def _family(self, g0: float, a: np.ndarray, other0: float, a_other: np.ndarray,
                r_min: float | np.ndarray, r_end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The crossings of every track g(r) = g0 + a r with the lines g = integer, r_min <= r <= r_end,
        flat and track after track: (count (T,), r (M,), line index (M,) int32, other coordinate (M,)).

        Track t crosses its n-th line (n = 0, 1, ...) at r = (frac0 + n) / |a_t|, where the other grid
        coordinate is other0 + a_other_t r: everything is linear in n with per-track coefficients."""
        big = np.abs(a) > 1e-9
        inv_a = np.where(big, 1.0 / np.where(big, np.abs(a), 1.0), 0.0)
        step = np.where(a > 0, 1.0, -1.0)
        first = np.where(a > 0, np.floor(g0) + 1.0, np.ceil(g0) - 1.0)        # first line crossed
        frac0 = np.abs(first - g0)
        n0 = np.maximum(np.ceil(r_min * np.abs(a) - frac0), 0.0)
        n1 = np.where(big, np.floor(r_end * np.abs(a) - frac0) + 1.0, 0.0)
        count = np.maximum(n1 - n0, 0).astype(np.int64)
        f32 = (lambda v: np.repeat(np.asarray(v, np.float32), count))
        nl = np.arange(int(count.sum()), dtype=np.float32) - f32(np.cumsum(count) - count)   # n - n0
        r = f32((frac0 + n0) * inv_a) + f32(inv_a) * nl
        line = (f32(first + step * n0) + f32(step) * nl).astype(np.int32)
        other = np.float32(other0) + f32(a_other) * r
        return count, r, line, other

    def _first_crossings(self, origin: np.ndarray, ux: np.ndarray, uy: np.ndarray, slope: np.ndarray,
                         r_min: float | np.ndarray, r_max: float | np.ndarray) -> np.ndarray:
        """(T, C) horizontal distance along track t = (ux, uy)[t] of the first grid-line crossing in
        [r_min, r_max] (scalars or per track) where the slope seen from the origin reaches slope[t, c];
        inf if none."""
        inv = 1.0 / self.res
        gx0, gy0 = origin[0] * inv - 0.5, origin[1] * inv - 0.5
        ax, ay = ux.astype(np.float64) * inv, uy.astype(np.float64) * inv
        nx = self._nx
        with np.errstate(divide="ignore", invalid="ignore"):     # where each track leaves the vertex grid
            exit_x = np.where(ax > 0, (nx - 1 - gx0) / ax, np.where(ax < 0, -gx0 / ax, np.inf))
            exit_y = np.where(ay > 0, (self._ny - 1 - gy0) / ay, np.where(ay < 0, -gy0 / ay, np.inf))
        r_end = np.minimum(np.minimum(exit_x, exit_y), r_max)
        tracks, channels = slope.shape
        # Integer keys: slope quantised to 2^-15, plus track * 2^18, so that one sorted array holds
        # every track's running max (int32 search and accumulate are ~1.5x faster than float64).
        key_type = np.int32 if tracks < 2 ** 12 else np.int64
        offset = np.arange(tracks, dtype=key_type) * key_type(_KEY_GAP)
        query = (self._keys(slope) + offset[:, None]).ravel()
        first = np.full(slope.size, np.inf, np.float32)
        for family in ("x", "y", "d"):
            if family == "x":     # column `line`, between rows floor(gy) and floor(gy) + 1
                count, r, line, gy = self._family(gx0, ax, gy0, ay, r_min, r_end)
                k = gy.astype(np.int32)
                idx, w, pairs = k * nx + line, gy - k, self._pairs[0]
            elif family == "y":   # row `line`, between columns floor(gx) and floor(gx) + 1
                count, r, line, gx = self._family(gy0, ay, gx0, ax, r_min, r_end)
                k = gx.astype(np.int32)
                idx, w, pairs = line * nx + k, gx - k, self._pairs[1]
            else:                 # diagonal gx + gy = line of quad (i, j = line - 1 - i), (i, j+1) -> (i+1, j)
                count, r, line, gx = self._family(gx0 + gy0, ax + ay, gx0, ax, r_min, r_end)
                i = np.minimum(gx.astype(np.int32), nx - 2)
                idx, w, pairs = (line - i) * nx + i, gx - i, self._pairs[2]
            hr = np.take(pairs, idx, mode="clip").view(np.float32).reshape(-1, 2)    # (height, rise)
            z = hr[:, 0] + hr[:, 1] * w
            key = np.clip((z - np.float32(origin[2])) / (r * np.float32(1 / _KEY_SCALE)) + _KEY_LOW, 0, _KEY_TOP)
            key = key.astype(key_type) + np.repeat(offset, count)
            running = np.maximum.accumulate(key)        # per track: the offsets keep tracks apart, sorted
            found = np.searchsorted(running, query)
            found = np.where(found < np.repeat(np.cumsum(count), channels), found, len(r))   # else: none
            first = np.minimum(first, np.append(r, np.float32(np.inf))[found])
        return first.reshape(slope.shape)

    @staticmethod
    def _keys(slope: np.ndarray) -> np.ndarray:
        """Slopes as int32 multiples of 2^-15 from -4 (beams are far shallower than +-4)."""
        return np.clip(slope * np.float32(_KEY_SCALE) + _KEY_LOW, 0, _KEY_TOP).astype(np.int32)

    # --------------------------------------------------------------- rays
    def cast_terrain(self, origin: np.ndarray, directions: np.ndarray, min_range_m: float,
                     max_range_m: float) -> np.ndarray:
        """(N,) range [m] of each ray's first ground hit; NaN where none within max_range_m."""
        o = np.asarray(origin, np.float64)
        d = np.asarray(directions, np.float32)
        n = len(d)
        if n % self.channels:
            raise ValueError(f"{n} rays are not whole tracks of {self.channels} channels")
        self.own_track_rays = 0
        if n == 0:
            return np.full(0, np.nan, np.float32)
        gx, gy = o[0] / self.res - 0.5, o[1] / self.res - 0.5
        if not (0 <= gx <= self._nx - 1 and 0 <= gy <= self._ny - 1):
            # Off the terrain (a robot that drove over the edge): rays may pass under the mesh's
            # edge, which the tracks (rays that start above the ground) do not model; march them.
            return self._march(o, d, min_range_m, max_range_m)
        if self.compiled:
            out, slope, own = horizon_kernels.cast_tracks(self._grid, _kernel_array(o), _kernel_array(d), self.channels,
                                                          float(min_range_m), float(max_range_m))
            self.own_track_rays = int(own)
            return self._march_steep(o, d, slope, out, min_range_m, max_range_m)
        tracks = n // self.channels
        horiz = np.maximum(np.hypot(d[:, 0], d[:, 1]), np.float32(1e-6))           # (N,)
        slope = d[:, 2] / horiz                                                       # tan(world elevation)
        mean = d[:, :2].reshape(tracks, self.channels, 2).sum(axis=1)
        mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-9)
        r_min, r_max = float(min_range_m * horiz.min()), float(max_range_m * horiz.max())
        first = self._first_crossings(o, mean[:, 0], mean[:, 1], slope.reshape(tracks, self.channels), r_min, r_max)
        first = first.ravel()
        out, bad = self._ranges(o, d, horiz, first, min_range_m, max_range_m)
        if bad.size:     # tilted: the crossing is near the track's candidate, on another triangle
            probes = tuple(np.array([-0.25, -0.1, 0.1]) * self.res)
            out[bad], unresolved = self._ranges(o, d[bad], horiz[bad], first[bad], min_range_m, max_range_m, probes)
            bad = bad[unresolved]
        self.own_track_rays = int(bad.size)
        if bad.size:
            # Still not found: each such ray on its own track, exact, from just before the candidate
            # (few rays: to the end at once; many: near the candidate first, then on where it misses).
            near = first[bad]
            w = 2.0 * self.res
            ux, uy, sl = d[bad, 0] / horiz[bad], d[bad, 1] / horiz[bad], slope[bad, None]
            start = np.maximum(near - w, r_min)
            if bad.size <= _OWN_TRACKS_AT_ONCE:
                own = self._first_crossings(o, ux, uy, sl, start, r_max).ravel()
            else:
                own = self._first_crossings(o, ux, uy, sl, start, near + w).ravel()
                further = np.isinf(own)
                if further.any():
                    own[further] = self._first_crossings(o, ux[further], uy[further], sl[further],
                                                         near[further] + w, r_max).ravel()
            out[bad], still = self._ranges(o, d[bad], horiz[bad], own, min_range_m, max_range_m)
            # Not solved on the triangle before an exact candidate: a segment shorter than the 1 mm
            # probe offset, or rounding at its end; the candidate itself is then within ~1 mm.
            out[bad[still]] = own[still] / horiz[bad[still]]
        return self._march_steep(o, d, slope, out, min_range_m, max_range_m)

    def _march_steep(self, o: np.ndarray, d: np.ndarray, slope: np.ndarray, out: np.ndarray, min_range_m: float,
                     max_range_m: float) -> np.ndarray:
        steep = np.flatnonzero(np.abs(slope) > 0.99 * _SLOPE_LIMIT)    # > 76 deg: beyond the slope keys
        if steep.size:
            out[steep] = self._march(o, d[steep], min_range_m, max_range_m)
        return out

    def _ranges(self, o: np.ndarray, d: np.ndarray, horiz: np.ndarray, first: np.ndarray, min_range_m: float,
                max_range_m: float, probes_m: tuple[float, ...] = (-1e-3,)) -> tuple[np.ndarray, np.ndarray]:
        """(ranges, NaN = no hit; indices of the rays not resolved): each ray's entry into the
        triangle under it at horizontal distance first + probe (the nearest entry over the probes)."""
        out = np.full(len(d), np.nan, np.float32)
        cand = first / horiz                                # along the ray; inf: no candidate
        rays = np.flatnonzero(cand <= max_range_m)          # beyond: the ray ends above the ground
        if rays.size == 0:
            return out, rays
        at = cand[rays, None] + np.asarray(probes_m, np.float32) / horiz[rays, None]     # (R, P)
        dr = d[rays] if len(probes_m) == 1 else np.repeat(d[rays], len(probes_m), axis=0)
        ranges, bad = self._solve_on_triangle(o, dr, at.ravel(), min_range_m, max_range_m)
        ranges = np.where(bad, np.inf, ranges).reshape(at.shape).min(axis=1)
        ok = np.isfinite(ranges)
        out[rays[ok]] = ranges[ok]
        return out, rays[~ok]

    def _march(self, o: np.ndarray, d: np.ndarray, min_range_m: float, max_range_m: float) -> np.ndarray:
        d = d.astype(np.float64)
        f = self._surface.cast_terrain(o + d * min_range_m, o + d * max_range_m)
        return (min_range_m + f * (max_range_m - min_range_m)).astype(np.float32)

    def _solve_on_triangle(self, o: np.ndarray, d: np.ndarray, at: np.ndarray, min_range_m: float,
                           max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(ranges, not valid) of each ray's entry into the plane of the triangle under the ray at
        range `at`; valid where the ray enters it from above inside that triangle, in range."""
        inv = np.float32(1.0 / self.res)
        gxo, gyo = np.float32(o[0] * inv - 0.5), np.float32(o[1] * inv - 0.5)
        dx, dy = d[:, 0] * inv, d[:, 1] * inv
        gx, gy = gxo + dx * at, gyo + dy * at
        fi, fj = np.floor(gx), np.floor(gy)
        upper = (gx - fi) + (gy - fj) > 1
        tri = (fj.astype(np.int32) * self._nx + fi.astype(np.int32)) * 2 + upper
        c = np.take(self._surface._planes, tri, axis=0, mode="clip")                  # (R, 3)
        ox, oy = gxo - fi, gyo - fj                                                   # origin in quad coords
        num = c[:, 0] + ox * c[:, 1] + oy * c[:, 2] - np.float32(o[2])
        den = d[:, 2] - dx * c[:, 1] - dy * c[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            rng = num / den
        u, v = ox + dx * rng, oy + dy * rng
        tol = np.float32(1e-3)                     # grid units: 0.1 mm, rounding at triangle edges
        ok = ((den < 0) & (rng >= min_range_m) & (rng <= max_range_m) & (u >= -tol) & (v >= -tol)
              & (u <= 1 + tol) & (v <= 1 + tol) & np.where(upper, u + v >= 1 - tol, u + v <= 1 + tol)
              & (fi >= 0) & (fj >= 0) & (fi < self._nx - 1) & (fj < self._ny - 1))
        return rng, ~ok

    def cast(self, origin: np.ndarray, directions: np.ndarray, min_range_m: float, max_range_m: float,
             boxes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = ()) -> tuple[np.ndarray, np.ndarray]:
        """(kind (N,) int: NO_HIT, TERRAIN or 1 + box index; fraction (N,)) of each ray's first hit,
        fraction along [origin + min_range * d, origin + max_range * d], as pybullet reports it.

        boxes: (centre (3,), rotation box -> map (3, 3), half extents (3,)) each.
        """
        o = np.asarray(origin, np.float64)
        d = np.asarray(directions, np.float64)
        span = max_range_m - min_range_m
        ranges = self.cast_terrain(o, d, min_range_m, max_range_m)
        if self.compiled:
            centres, rotations, halves = (np.array([box[k] for box in boxes], np.float64).reshape((-1,) + shape)
                                          for k, shape in enumerate([(3,), (3, 3), (3,)]))
            return horizon_kernels.hit_boxes(_kernel_array(o), _kernel_array(d), ranges, float(min_range_m),
                                             float(max_range_m), centres, rotations, halves)
        ranges = ranges.astype(np.float64)
        fraction = (ranges - min_range_m) / span
        kind = np.where(np.isnan(fraction), NO_HIT, TERRAIN)
        fraction = np.where(np.isnan(fraction), np.inf, np.maximum(fraction, 0.0))
        tracks = self._track_azimuths(d) if len(boxes) else None
        for b, (centre, rotation, half) in enumerate(boxes):
            rays = self._rays_near(o, tracks, np.asarray(centre, np.float64), float(np.linalg.norm(half)),
                                   max_range_m)
            if rays.size == 0:
                continue
            starts = o + d[rays] * min_range_m
            fb = box_hits(starts, o + d[rays] * max_range_m, centre, rotation, half)
            closer = fb < fraction[rays]
            kind[rays[closer]], fraction[rays[closer]] = 1 + b, fb[closer]
        fraction[kind == NO_HIT] = 1.0
        return kind, fraction

    def _track_azimuths(self, d: np.ndarray) -> tuple[np.ndarray, float]:
        """(azimuth of each track (T,), largest angle between a ray and its track's azimuth)."""
        az = np.arctan2(d[:, 1], d[:, 0]).reshape(-1, self.channels)
        track = az[:, self.channels // 2]
        spread = float(np.abs((az - track[:, None] + np.pi) % (2 * np.pi) - np.pi).max())
        return track, spread

    def _rays_near(self, o: np.ndarray, tracks: tuple[np.ndarray, float], centre: np.ndarray, radius: float,
                   max_range_m: float) -> np.ndarray:
        """Indices of the rays whose horizontal direction may meet the circle under the box's
        bounding sphere (tracks within that angle plus the rays' spread): the others cannot hit it."""
        azimuth, spread = tracks
        rel = centre[:2] - o[:2]
        dist = float(np.hypot(*rel))
        if dist - radius > max_range_m:
            return np.zeros(0, np.int64)
        if dist <= radius + 1e-6:
            return np.arange(len(azimuth) * self.channels)
        off = np.abs((azimuth - np.arctan2(rel[1], rel[0]) + np.pi) % (2 * np.pi) - np.pi)
        near = np.flatnonzero(off <= np.arcsin(radius / dist) + spread + 1e-3)
        return (near[:, None] * self.channels + np.arange(self.channels)).ravel()
