#!/usr/bin/env python3
"""Windowed prediction on maps of other sizes and origins: the share of predicted
cells within 12 m of the peer's path on a 60 m map, the largest difference after a whole-cell
shift, and the time of one windowed prediction (median of --runs) for a 30 m and a 60 m map.

    .venv/bin/python benchmarks/bench_map_geometry.py --model-dir models --runs 5
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from ctramp_inference.predictor import MapPredictor
from ctramp_inference.windowing import GridGeometry, predict_windowed
from ctramp_sim.terrain import TerrainConfig, generate_terrain

ROOT = Path(__file__).resolve().parent.parent


def distance_to_path_m(path_xy: np.ndarray, cells: int, res: float) -> np.ndarray:
    img = np.full((cells, cells), 255, np.uint8)
    cv2.polylines(img, [np.floor(path_xy / res).astype(np.int32).reshape(-1, 1, 2)], False, 0, 1)
    return cv2.distanceTransform(img, cv2.DIST_L2, 5) * res


def scene(size_m: float, cells: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Observed map (8 m around an observer's path near y = 8 m) and a diagonal peer path."""
    res = size_m / cells
    t = generate_terrain(TerrainConfig(size_m=size_m, cells=cells), seed=seed)
    observer = np.stack([np.linspace(5, 0.4 * size_m, 40), np.full(40, 8.0)], axis=1)
    observed = np.where(distance_to_path_m(observer, cells, res) < 8.0, t.heights, np.nan).astype(np.float32)
    s = np.linspace(0.0, 1.0, 300)
    peer = np.stack([0.15 * size_m + 0.65 * size_m * s, 0.2 * size_m + 0.6 * size_m * s + 3 * np.sin(8 * s)], 1)
    return observed, peer


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=ROOT / "models")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1_000_003, 1_000_011, 1_000_019])
    args = ap.parse_args()
    torch.set_num_threads(1)
    for method in ("vae_cl", "vae_traj_raster", "vae"):
        predictor = MapPredictor.load(args.model_dir, method)
        shares, shift_err = [], 0.0
        for seed in args.seeds:
            observed, peer = scene(60.0, 512, seed)
            res = 60.0 / 512
            geom = GridGeometry((0.0, 0.0), res, 512, 512)
            out = predict_windowed(predictor, observed, geom, peer)
            pm = out.predicted_mask
            dist = distance_to_path_m(peer, 512, res)
            shares.append(float(np.mean(dist[pm] <= 12.0)) if pm.any() else float("nan"))
            old = predictor.predict(observed, peer).predicted_mask   # before: 60 m squeezed into 30 m
            old_share = float(np.mean(dist[old] <= 12.0)) if old.any() else float("nan")
            pad = 40
            big = np.full((592, 592), np.nan, np.float32)
            big[pad:-pad, pad:-pad] = observed
            g = GridGeometry((-pad * res, -pad * res), res, 592, 592)
            a = predict_windowed(predictor, big, g, peer)
            b = predict_windowed(predictor, np.roll(big, (17, -23), axis=(0, 1)), g, peer + (-23 * res, 17 * res))
            d = np.abs(np.roll(a.height, (17, -23), axis=(0, 1)) - b.height)
            nan_mismatch = np.isnan(np.roll(a.height, (17, -23), axis=(0, 1))) != np.isnan(b.height)
            shift_err = max(shift_err, float(np.nanmax(d, initial=0.0)), float("inf") if nan_mismatch.any() else 0.0)
            print(f"{method} seed {seed}: {int(pm.sum())} predicted cells in {len(out.windows)} windows, "
                  f"{100 * shares[-1]:.1f}% within 12 m of the path (whole map squeezed into the model's 30 m, "
                  f"as before: {100 * old_share:.1f}%)")
        timings = {}
        for size_m, cells in ((30.0, 256), (60.0, 512)):
            observed, peer = scene(size_m, cells, args.seeds[0])
            geom = GridGeometry((0.0, 0.0), size_m / cells, cells, cells)
            ts = []
            for _ in range(args.runs):
                t0 = time.perf_counter()
                predict_windowed(predictor, observed, geom, peer)
                ts.append(time.perf_counter() - t0)
            timings[size_m] = statistics.median(ts)
        print(f"{method}: 60 m map, share within 12 m: min {100 * min(shares):.1f}% median "
              f"{100 * statistics.median(shares):.1f}%; whole-cell shift max |diff| {shift_err:.2e} m; "
              f"median prediction {1000 * timings[30.0]:.0f} ms (30 m map) / {1000 * timings[60.0]:.0f} ms (60 m map)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
