"""Samples from one environment: map-completion triplets and CTrAMP trajectory-map pairs.

Triplets (thesis 4.4.1, with real peers instead of masking): for each ordered robot pair
(observer i, peer j) and snapshot time t >= min_time_s,
    input  = robot i's partial map at t
    target = robot i's map fused with robot j's map at t (i's value where i knows the cell,
             else j's), i.e. what i would know if it had j's observations
    peer_traj = robot j's trajectory up to t.
With ``masking`` (the thesis's variant) the input is the target with random rectangles unknown.
Pairs (thesis 4.3.1): (robot r's trajectory up to t, robot r's map at t), plus sub-trajectories
of the same map.

Maps are reduced to ``cells`` by block nanmean (2x2 for 256 -> 128), the GT obstacle mask by
block max. Every sample is emitted under each quarter-turn rotation in ``rotations``
(augment.rotate_grid / rotate_xy). Deterministic per environment seed.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ctramp_inference.data.augment import (pad_points, random_rect_mask, resample_points, rotate_grid,
                                           rotate_xy, subtrajectory_windows)
from ctramp_inference.data.bag_reader import EnvRecord

TRIPLET_KEYS = ("input_height", "target_height", "gt_height", "gt_obstacle", "peer_traj", "peer_traj_len",
                "env_seed", "rotation", "t_s", "observer", "peer")
PAIR_KEYS = ("traj", "traj_len", "height", "env_seed", "rotation", "is_subtrajectory", "t_s", "robot")


@dataclass(frozen=True)
class SampleConfig:
    cells: int = 128                 # output grid C (source cells must be a multiple)
    rotations: tuple[int, ...] = (0, 1, 2, 3)
    traj_points: int = 512           # L: trajectories longer than this are thinned evenly
    min_time_s: float = 10.0         # earliest snapshot used for triplets
    masking: bool = False
    subtrajectories: int = 2         # extra pairs per (trajectory, map); 0 = none
    min_subtraj_points: int = 20
    stamp_tolerance_s: float = 0.5   # map <-> trajectory snapshot matching

    def validate(self) -> None:
        if self.cells < 1:
            raise ValueError(f"cells must be >= 1, got {self.cells}")
        if not self.rotations or any(k not in (0, 1, 2, 3) for k in self.rotations):
            raise ValueError(f"rotations must be a non-empty subset of 0,1,2,3, got {self.rotations}")
        if self.traj_points < 2:
            raise ValueError(f"traj_points must be >= 2, got {self.traj_points}")
        if self.subtrajectories < 0 or self.min_subtraj_points < 2:
            raise ValueError("subtrajectories must be >= 0 and min_subtraj_points >= 2")


def block_reduce(a: np.ndarray, cells: int, how: str = "nanmean") -> np.ndarray:
    """(H, W) -> (cells, cells) by square-block nanmean (NaN where a block is all unknown) or max."""
    rows, cols = a.shape
    if rows != cols or rows % cells:
        raise ValueError(f"grid {a.shape} cannot be reduced to {cells} x {cells} (needs a square multiple)")
    f = rows // cells
    if f == 1:
        return a.copy()
    blocks = a.reshape(cells, f, cells, f)
    if how == "max":
        return blocks.max(axis=(1, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)  # all-NaN blocks -> NaN
        return np.nanmean(blocks, axis=(1, 3)).astype(np.float32)


def fuse_maps(own: np.ndarray, peer: np.ndarray) -> np.ndarray:
    """Cell-wise: own value where own is known, else the peer's (NaN where neither knows)."""
    return np.where(np.isnan(own), peer, own).astype(np.float32)


def _env_rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0xDA7A, stream]))


def _traj_xy(xy: np.ndarray, cfg: SampleConfig) -> tuple[np.ndarray, int]:
    pts = resample_points(np.asarray(xy, np.float32), cfg.traj_points)
    return pad_points(pts, cfg.traj_points), pts.shape[0]


def _stack(rows: list[dict], keys: tuple[str, ...], dtypes: dict) -> dict[str, np.ndarray]:
    if not rows:
        return {}
    return {k: np.asarray([r[k] for r in rows], dtype=dtypes[k]) for k in keys}


TRIPLET_DTYPES = dict(input_height=np.float16, target_height=np.float16, gt_height=np.float16,
                      gt_obstacle=np.uint8, peer_traj=np.float32, peer_traj_len=np.int32, env_seed=np.int64,
                      rotation=np.int8, t_s=np.float32, observer=np.int8, peer=np.int8)
PAIR_DTYPES = dict(traj=np.float32, traj_len=np.int32, height=np.float16, env_seed=np.int64, rotation=np.int8,
                   is_subtrajectory=bool, t_s=np.float32, robot=np.int8)


def robot_index(robot_id: str) -> int:
    """'robot3' -> 3 (the number in the id, as stored in observer / peer / robot)."""
    return int(robot_id[5:])


def make_triplets(env: EnvRecord, cfg: SampleConfig) -> dict[str, np.ndarray]:
    """All triplets of one environment (TRIPLET_KEYS arrays), deterministic order."""
    cfg.validate()
    tol = int(cfg.stamp_tolerance_s * 1e9)
    snaps = {rid: {s: (m, t) for s, m, t in rec.snapshot_pairs(tol)} for rid, rec in env.robots.items()}
    gt_h = block_reduce(env.gt_height, cfg.cells)
    gt_o = block_reduce(env.gt_obstacle.astype(np.uint8), cfg.cells, "max")
    rng = _env_rng(env.seed, 1)
    rows = []
    ids = list(snaps)
    for obs in ids:
        for peer in ids:
            if peer == obs:
                continue
            peer_stamps = np.asarray(sorted(snaps[peer]), np.int64)
            if peer_stamps.size == 0:
                continue
            for stamp in sorted(snaps[obs]):
                if stamp < cfg.min_time_s * 1e9:
                    continue
                k = int(np.argmin(np.abs(peer_stamps - stamp)))
                if abs(int(peer_stamps[k]) - stamp) > tol:
                    continue
                own_map, _ = snaps[obs][stamp]
                peer_map, peer_traj = snaps[peer][int(peer_stamps[k])]
                if peer_traj.shape[0] < 2:
                    continue
                target = block_reduce(fuse_maps(own_map, peer_map), cfg.cells)
                if cfg.masking:
                    inp = target.copy()
                    inp[random_rect_mask(inp.shape, rng)] = np.nan
                else:
                    inp = block_reduce(own_map, cfg.cells)
                for rot in cfg.rotations:
                    traj, n = _traj_xy(rotate_xy(peer_traj, rot, env.size_m), cfg)
                    rows.append(dict(
                        input_height=rotate_grid(inp, rot), target_height=rotate_grid(target, rot),
                        gt_height=rotate_grid(gt_h, rot), gt_obstacle=rotate_grid(gt_o, rot),
                        peer_traj=traj, peer_traj_len=n, env_seed=env.seed, rotation=rot,
                        t_s=stamp * 1e-9, observer=robot_index(obs), peer=robot_index(peer)))
    return _stack(rows, TRIPLET_KEYS, TRIPLET_DTYPES)


def make_pairs(env: EnvRecord, cfg: SampleConfig) -> dict[str, np.ndarray]:
    """All (trajectory, own partial map) pairs of one environment, with sub-trajectories."""
    cfg.validate()
    tol = int(cfg.stamp_tolerance_s * 1e9)
    rng = _env_rng(env.seed, 2)
    rows = []
    for rid, rec in env.robots.items():
        for stamp, hmap, traj in rec.snapshot_pairs(tol):
            if traj.shape[0] < 2:
                continue
            small = block_reduce(hmap, cfg.cells)
            windows = [((0, traj.shape[0]), False)]
            windows += [(w, True) for w in subtrajectory_windows(
                traj.shape[0], cfg.subtrajectories, rng, cfg.min_subtraj_points)]
            for (a, b), is_sub in windows:
                for rot in cfg.rotations:
                    xy, n = _traj_xy(rotate_xy(traj[a:b], rot, env.size_m), cfg)
                    rows.append(dict(traj=xy, traj_len=n, height=rotate_grid(small, rot), env_seed=env.seed,
                                     rotation=rot, is_subtrajectory=is_sub, t_s=stamp * 1e-9,
                                     robot=robot_index(rid)))
    return _stack(rows, PAIR_KEYS, PAIR_DTYPES)
