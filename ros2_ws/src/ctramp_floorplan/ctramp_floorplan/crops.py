"""Frontier crops: a ``crop_cells`` square of the robot's map around a frontier cluster centre,
the centred ``target_cells`` square as the prediction mask, and the ground truth beneath it.

A crop is stored as one uint8 per cell, ``code = 3 * known + truth`` (known: UNKNOWN / KNOWN_FREE /
KNOWN_OBSTACLE; truth: FREE / OBSTACLE / VOID), so a 256 x 256 crop takes 64 KiB. Cells beyond
the plan's edge are unknown and void.
"""
from __future__ import annotations

import numpy as np

from ctramp_floorplan.exploration import ExplorationRecord
from ctramp_floorplan.grid import OBSTACLE, UNKNOWN, VOID, FloorPlan, crop_with_fill, target_slice


def encode(known: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return (3 * known.astype(np.uint8) + truth.astype(np.uint8)).astype(np.uint8)


def decode(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """codes (..., C, C) -> (known, truth), both uint8."""
    return codes // 3, codes % 3


def extract(known_map: np.ndarray, plan: FloorPlan, center_rc: tuple[int, int], crop_cells: int) -> np.ndarray:
    known = crop_with_fill(known_map, center_rc, crop_cells, UNKNOWN)
    truth = crop_with_fill(plan.grid, center_rc, crop_cells, VOID)
    return encode(known, truth)


def target_fractions(known_map: np.ndarray, plan: FloorPlan, center_rc: tuple[int, int],
                     target_cells: int) -> tuple[float, float]:
    """(building fraction of the target square, unknown fraction of its building cells)."""
    truth = crop_with_fill(plan.grid, center_rc, target_cells, VOID)
    known = crop_with_fill(known_map, center_rc, target_cells, UNKNOWN)
    building = truth != VOID
    n = int(building.sum())
    if n == 0:
        return 0.0, 0.0
    return n / truth.size, float((building & (known == UNKNOWN)).sum() / n)


def sample_crops(record: ExplorationRecord, plan: FloorPlan, crop_cells: int, target_cells: int,
                 n_crops: int, min_unknown_fraction: float, min_building_fraction: float,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``n_crops`` crops at distinct (step, frontier) candidates that pass both fractions.

    Returns (codes (N, C, C) uint8, meta (N, 3) int32 = step, row, col).
    """
    order = rng.permutation(len(record.candidates))
    codes, meta = [], []
    for i in order:
        if len(codes) >= n_crops:
            break
        step, rc = record.candidates[int(i)]
        snap = record.snapshots[step]
        building, unknown = target_fractions(snap, plan, rc, target_cells)
        if building < min_building_fraction or unknown < min_unknown_fraction:
            continue
        codes.append(extract(snap, plan, rc, crop_cells))
        meta.append((step, rc[0], rc[1]))
    if not codes:
        return np.zeros((0, crop_cells, crop_cells), np.uint8), np.zeros((0, 3), np.int32)
    return np.stack(codes), np.asarray(meta, np.int32)


def target_mask(crop_cells: int, target_cells: int) -> np.ndarray:
    """(C, C) bool, True on the centred target square."""
    m = np.zeros((crop_cells, crop_cells), bool)
    s = target_slice(crop_cells, target_cells)
    m[s, s] = True
    return m


def score_masks(codes: np.ndarray, target_cells: int) -> dict[str, np.ndarray]:
    """For codes (N, C, C): truth_obstacle, known (uint8), and the ``target`` / ``unknown`` scorings."""
    known, truth = decode(np.asarray(codes))
    scored = target_mask(codes.shape[-1], target_cells) & (truth != VOID)
    return {"truth_obstacle": truth == OBSTACLE, "known": known, "target": scored,
            "unknown": scored & (known == UNKNOWN)}
