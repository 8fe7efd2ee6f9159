"""Seeded procedural office floor plans: a spine corridor, cross corridors, rows of rooms, doors.

Layout (built along the long axis, then rotated / mirrored at random):
- a rectangular footprint ``width_m`` x ``depth_m`` with exterior walls ``exterior_wall_m`` thick;
- a spine corridor along the long axis and 0-2 cross corridors spanning the depth;
- each block between corridors and the exterior is a band of rooms along the corridor; deep bands
  (>= ``two_rows_min_depth_m``) are split into an inner and an outer row;
- interior walls (``interior_wall_m``) sit centred on room boundaries, so neighbours share one;
- every inner-row room has a door to the spine; outer-row rooms open onto a cross corridor or the
  inner room they share most wall with; some neighbours get an extra door or become one open room;
- optional clutter (desks, cabinets; rectangles against a wall or free-standing), each piece
  kept only if it disconnects no free space, and away from doors.

Everything is drawn from ``np.random.default_rng(seed)``: the same seed gives the same plan.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from ctramp_floorplan.grid import FREE, OBSTACLE, VOID, FloorPlan


@dataclass
class GeneratorConfig:
    resolution_m: float = 0.1
    width_m: list[float] = field(default_factory=lambda: [34.0, 56.0])     # long side, uniform
    depth_m: list[float] = field(default_factory=lambda: [18.0, 30.0])     # short side
    margin_m: float = 0.6                                                   # void border
    corridor_width_m: list[float] = field(default_factory=lambda: [1.6, 2.6])
    cross_corridors: list[int] = field(default_factory=lambda: [0, 2])     # inclusive range
    room_width_m: list[float] = field(default_factory=lambda: [2.6, 6.0])  # along the corridor
    two_rows_min_depth_m: float = 9.0
    two_rows_prob: float = 0.7
    interior_wall_m: list[float] = field(default_factory=lambda: [0.1, 0.2])
    exterior_wall_m: list[float] = field(default_factory=lambda: [0.2, 0.4])
    door_width_m: list[float] = field(default_factory=lambda: [0.8, 1.2])
    open_plan_prob: float = 0.08
    extra_door_prob: float = 0.15
    clutter: bool = True
    clutter_per_room: list[int] = field(default_factory=lambda: [0, 4])    # inclusive range
    clutter_size_m: list[float] = field(default_factory=lambda: [0.4, 1.6])

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class _Room:
    r0: int
    c0: int
    r1: int
    c1: int
    label: int


class _Builder:
    """Holds the building-local grid while one plan is drawn."""

    def __init__(self, cfg: GeneratorConfig, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self.W = self.cells(rng.uniform(*cfg.width_m))
        self.H = self.cells(rng.uniform(*cfg.depth_m))
        self.ti = self.cells(rng.uniform(*cfg.interior_wall_m))
        self.te = self.cells(rng.uniform(*cfg.exterior_wall_m))
        self.grid = np.full((self.H, self.W), FREE, np.uint8)
        self.labels = np.zeros((self.H, self.W), np.int32)
        self.kinds: list[str] = []
        self.doors = np.zeros((self.H, self.W), np.uint8)

    def cells(self, metres: float) -> int:
        return max(1, int(round(metres / self.cfg.resolution_m)))

    def new_label(self, kind: str) -> int:
        self.kinds.append(kind)
        return len(self.kinds)

    def wall_band(self, b: int) -> tuple[int, int]:
        """Cells [lo, hi) of the wall centred on boundary coordinate ``b``."""
        lo = b - self.ti // 2
        return lo, lo + self.ti

    def draw_room(self, room: _Room) -> None:
        self.labels[room.r0:room.r1, room.c0:room.c1] = room.label
        rows = (max(self.wall_band(room.r0)[0], 0), self.wall_band(room.r1)[1])
        cols = (max(self.wall_band(room.c0)[0], 0), self.wall_band(room.c1)[1])
        for b in (room.r0, room.r1):
            lo, hi = self.wall_band(b)
            self.grid[max(lo, 0):max(hi, 0), cols[0]:cols[1]] = OBSTACLE
        for b in (room.c0, room.c1):
            lo, hi = self.wall_band(b)
            self.grid[rows[0]:rows[1], max(lo, 0):max(hi, 0)] = OBSTACLE

    def door(self, horizontal: bool, b: int, lo: int, hi: int) -> None:
        """Open a door in the wall on boundary ``b`` (a row if ``horizontal``), somewhere in [lo, hi)."""
        dw = self.cells(self.rng.uniform(*self.cfg.door_width_m))
        lo, hi = lo + self.ti + 2, hi - self.ti - 2
        if hi - lo < dw:
            if hi - lo < max(4, dw // 2):
                return
            dw = hi - lo
        s = int(self.rng.integers(lo, hi - dw + 1))
        wlo, whi = self.wall_band(b)
        if horizontal:
            self.grid[max(wlo, 0):whi, s:s + dw] = FREE
            self.doors[max(wlo, 0):whi, s:s + dw] = 1
        else:
            self.grid[s:s + dw, max(wlo, 0):whi] = FREE
            self.doors[s:s + dw, max(wlo, 0):whi] = 1

    def split(self, lo: int, hi: int) -> list[tuple[int, int]]:
        """Partition [lo, hi) into room widths drawn from ``room_width_m``."""
        wmin = self.cells(self.cfg.room_width_m[0])
        cuts, x = [lo], lo
        while hi - x > 2 * wmin:
            x += min(self.cells(self.rng.uniform(*self.cfg.room_width_m)), hi - x - wmin)
            cuts.append(x)
        cuts.append(hi)
        return list(zip(cuts[:-1], cuts[1:]))


def _corridors(b: _Builder) -> tuple[int, int, list[tuple[int, int]]]:
    """Spine rows [y0, y1) and the x-segments between cross corridors; labels the corridors."""
    cfg, rng = b.cfg, b.rng
    cw = b.cells(rng.uniform(*cfg.corridor_width_m))
    y0 = int(b.H * rng.uniform(0.38, 0.55)) - cw // 2
    y1 = y0 + cw
    b.labels[y0:y1, :] = b.new_label("corridor")
    n_cross = int(rng.integers(cfg.cross_corridors[0], cfg.cross_corridors[1] + 1))
    min_sep = b.cells(8.0)
    xs: list[int] = []
    for _ in range(20 * max(n_cross, 1)):
        if len(xs) >= n_cross:
            break
        x = int(rng.uniform(0.2, 0.8) * b.W)
        if all(abs(x - o) >= min_sep for o in xs):
            xs.append(x)
    segments, start = [], 0
    for x in sorted(xs):
        ccw = b.cells(rng.uniform(*cfg.corridor_width_m))
        b.labels[:, x:x + ccw] = b.new_label("corridor")
        segments.append((start, x))
        start = x + ccw
    segments.append((start, b.W))
    return y0, y1, [(a, c) for a, c in segments if c - a > b.cells(cfg.room_width_m[0])]


def _rooms(b: _Builder, y0: int, y1: int, segments: list[tuple[int, int]]) -> list[_Room]:
    cfg, rng = b.cfg, b.rng
    rooms: list[_Room] = []
    for a, c in segments:
        for top in (True, False):
            r_lo, r_hi = (0, y0) if top else (y1, b.H)
            depth = r_hi - r_lo
            if depth < b.cells(2.0):
                continue
            rows = [(r_lo, r_hi)]
            if depth >= b.cells(cfg.two_rows_min_depth_m) and rng.random() < cfg.two_rows_prob:
                cut = r_lo + int(round(depth * rng.uniform(0.4, 0.6)))
                rows = [(cut, r_hi), (r_lo, cut)] if top else [(r_lo, cut), (cut, r_hi)]  # inner first
            inner: list[_Room] = []
            for k, (ra, rb) in enumerate(rows):
                row = [_Room(ra, s0, rb, s1, b.new_label("room")) for s0, s1 in b.split(a, c)]
                for room in row:
                    b.draw_room(room)
                for room in row:
                    if k == 0:  # inner row: door onto the spine
                        b.door(True, y0 if top else y1, room.c0, room.c1)
                    else:
                        _outer_door(b, room, inner, a, c, top)
                for left, right in zip(row[:-1], row[1:]):
                    u = rng.random()
                    if u < cfg.open_plan_prob:
                        lo, hi = b.wall_band(right.c0)
                        b.grid[left.r0 + b.ti:left.r1 - b.ti, lo:hi] = FREE
                    elif u < cfg.open_plan_prob + cfg.extra_door_prob:
                        b.door(False, right.c0, left.r0, left.r1)
                inner = row if k == 0 else inner
                rooms += row
    return rooms


def _outer_door(b: _Builder, room: _Room, inner: list[_Room], a: int, c: int, top: bool) -> None:
    """Outer-row room: a door onto an adjacent cross corridor, else into the best inner room."""
    on_cross = [(room.c0 == a and a > 0, room.c0), (room.c1 == c and c < b.W, room.c1)]
    sides = [x for ok, x in on_cross if ok]
    if sides and b.rng.random() < 0.6:
        b.door(False, sides[int(b.rng.integers(len(sides)))], room.r0, room.r1)
        return
    overlaps = [(min(room.c1, r.c1) - max(room.c0, r.c0), r) for r in inner]
    _, best = max(overlaps, key=lambda t: t[0])
    shared = room.r1 if top else room.r0
    b.door(True, shared, max(room.c0, best.c0), min(room.c1, best.c1))


def _clutter(b: _Builder, rooms: list[_Room], rng: np.random.Generator) -> None:
    cfg = b.cfg
    keepout = cv2.dilate(b.doors, np.ones((2 * b.cells(0.9) + 1,) * 2, np.uint8)) > 0
    n_main = _main_free_cells(b.grid)
    for room in rooms:
        for _ in range(int(rng.integers(cfg.clutter_per_room[0], cfg.clutter_per_room[1] + 1))):
            h, w = (b.cells(rng.uniform(*cfg.clutter_size_m)) for _ in range(2))
            if rng.random() < 0.5:
                h = min(h, b.cells(0.8))  # desks and cabinets are shallow
            r_lo, r_hi = room.r0 + b.ti, room.r1 - b.ti - h
            c_lo, c_hi = room.c0 + b.ti, room.c1 - b.ti - w
            if r_hi <= r_lo or c_hi <= c_lo:
                continue
            r, c = int(rng.integers(r_lo, r_hi + 1)), int(rng.integers(c_lo, c_hi + 1))
            if rng.random() < 0.6:  # against a wall
                r = r_lo if rng.random() < 0.5 else r_hi
            win = (slice(r, r + h), slice(c, c + w))
            if (b.grid[win] != FREE).any() or keepout[win].any():
                continue
            b.grid[win] = OBSTACLE
            n = _main_free_cells(b.grid)
            if n < n_main - h * w:  # it cut something off: take it back
                b.grid[win] = FREE
            else:
                n_main = n


def _main_free_cells(grid: np.ndarray) -> int:
    n, _, stats, _ = cv2.connectedComponentsWithStats((grid == FREE).astype(np.uint8), connectivity=4)
    return int(stats[1:, cv2.CC_STAT_AREA].max()) if n > 1 else 0


def generate_floor_plan(seed: int, cfg: GeneratorConfig | None = None) -> FloorPlan:
    """One office floor plan; deterministic in ``seed``."""
    cfg = cfg or GeneratorConfig()
    rng = np.random.default_rng(seed)
    b = _Builder(cfg, rng)
    turns, mirror = int(rng.integers(4)), bool(rng.random() < 0.5)
    y0, y1, segments = _corridors(b)
    rooms = _rooms(b, y0, y1, segments)
    te = b.te
    b.grid[:te, :] = b.grid[-te:, :] = OBSTACLE
    b.grid[:, :te] = b.grid[:, -te:] = OBSTACLE
    if cfg.clutter:
        _clutter(b, rooms, np.random.default_rng([seed, 1]))  # own stream: the layout ignores it
    m = b.cells(cfg.margin_m)
    grid = np.full((b.H + 2 * m, b.W + 2 * m), VOID, np.uint8)
    grid[m:m + b.H, m:m + b.W] = b.grid
    labels = np.zeros(grid.shape, np.int32)
    labels[m:m + b.H, m:m + b.W] = b.labels
    plan = FloorPlan(grid, cfg.resolution_m, labels, b.kinds, name=f"office_{seed}", seed=seed)
    return plan.transformed(turns, mirror)
