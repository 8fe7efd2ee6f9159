"""``ctramp-predict``: complete one heightmap from a peer trajectory with a trained model.

    ctramp-predict --heightmap H.npy --trajectory T.csv --out P.npy [--png P.png]
                   [--model-dir models] [--method fill_residual] [--region-threshold 0.5]
                   [--origin X Y] [--resolution R]
    ctramp-predict --dataset data/dataset --split test --index 0 --out P.npy   # input from a triplet

Formats:
- ``H.npy``: (H, W) float heights [m] in the A[j, i] layout (row j = y, column i = x, row 0 at
  the y = origin edge), NaN = unknown. Its geometry: ``--origin X Y`` = map-frame corner of
  cell (0, 0) (default 0 0), ``--resolution R`` [m/cell] (default: the model's extent, 30 m,
  divided by W, i.e. a 30 m map). Any size: prediction runs in windows of the model's extent
  along the peer's path (ctramp_inference.windowing).
- ``T.csv``: header ``x,y`` then one point per line, metres in the same frame as ``--origin``;
  may be empty after the header (method ``vae`` ignores it).
- ``P.npy``: (H, W) float32 predicted heightmap [m]: observed cells kept, predicted cells filled,
  NaN elsewhere. ``P.confidence.npy`` beside it: (H, W) float32 confidence in [0, 1].
- ``P.png`` (optional): input, prediction and confidence side by side.
``--model-dir`` holds <method>/ensemble.json + weights (ctramp_inference.models.bundle).
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from ctramp_inference.models.ensemble import DEFAULT_METHOD, METHODS
from ctramp_inference.models.serialization import ModelLoadError
from ctramp_inference.predictor import MapPredictor
from ctramp_inference.windowing import GridGeometry, WindowedPrediction, predict_windowed


def read_trajectory_csv(path: str | Path) -> np.ndarray:
    """CSV with header x,y [m] -> (N, 2) float64."""
    path = Path(path)
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows or [c.strip().lower() for c in rows[0][:2]] != ["x", "y"]:
        raise ValueError(f"{path}: the first line must be the header 'x,y'")
    pts = []
    for n, row in enumerate(rows[1:], start=2):
        if not row or not "".join(row).strip():
            continue
        try:
            pts.append((float(row[0]), float(row[1])))
        except (ValueError, IndexError) as exc:
            raise ValueError(f"{path}:{n}: expected two numbers x,y, got {row!r}") from exc
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def read_dataset_sample(dataset: str | Path, split: str, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Triplet ``index`` of ``split`` (shard order) -> (observer heightmap (C, C), peer trajectory (N, 2))."""
    import json
    dataset = Path(dataset)
    manifest_path = dataset / "manifest.json"
    if not manifest_path.is_file():
        raise ValueError(f"{manifest_path}: no dataset manifest (build it with ctramp-build-dataset)")
    shards = json.loads(manifest_path.read_text()).get("splits", {}).get(split, {}).get("triplet_shards", [])
    if not shards:
        raise ValueError(f"{dataset}: no {split!r} triplets (ctramp-build-dataset --test-seeds / --val-seeds)")
    seen = 0
    for shard in shards:
        with np.load(dataset / shard) as f:
            n = f["env_seed"].shape[0]
            if index < seen + n:
                row = index - seen
                traj = f["peer_traj"][row, :int(f["peer_traj_len"][row])]
                return f["input_height"][row].astype(np.float32), traj.astype(np.float64)
        seen += n
    raise ValueError(f"{dataset}: --index {index} out of range, split {split!r} has {seen} triplets")


def save_png(path: str | Path, height: np.ndarray, pred: WindowedPrediction, traj: np.ndarray,
             geom: GridGeometry) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    (x0, y0), res = geom.origin_xy_m, geom.resolution_m
    extent = (x0, x0 + geom.cols * res, y0, y0 + geom.rows * res)
    for ax, img, title, cmap, vmax in ((axes[0], height, "input [m]", "terrain", 1.0),
                                       (axes[1], pred.height, "prediction [m]", "terrain", 1.0),
                                       (axes[2], pred.confidence, "confidence", "viridis", 1.0)):
        im = ax.imshow(img, origin="lower", extent=extent, cmap=cmap, vmin=0.0, vmax=vmax)
        if traj.size:
            ax.plot(traj[:, 0], traj[:, 1], "r-", lw=1)
        ax.set_title(title)
        fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp-predict", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--heightmap", help="H.npy observed heightmap (or --dataset)")
    ap.add_argument("--trajectory", help="T.csv peer trajectory (or --dataset)")
    ap.add_argument("--dataset", help="take heightmap and peer trajectory from a dataset triplet instead")
    ap.add_argument("--split", default="test", help="--dataset split")
    ap.add_argument("--index", type=int, default=0, help="--dataset triplet index in the split")
    ap.add_argument("--out", required=True)
    ap.add_argument("--png", default=None)
    ap.add_argument("--model-dir", default="models")
    ap.add_argument("--method", default=DEFAULT_METHOD, choices=METHODS)
    ap.add_argument("--region-threshold", type=float, default=None)
    ap.add_argument("--origin", type=float, nargs=2, default=(0.0, 0.0), metavar=("X", "Y"),
                    help="map-frame x, y [m] of the corner of cell (0, 0) (default 0 0)")
    ap.add_argument("--resolution", type=float, default=None, metavar="R",
                    help="[m/cell] of the heightmap (default: the model's extent / its width)")
    args = ap.parse_args(argv)
    if args.resolution is not None and not args.resolution > 0:
        ap.error(f"--resolution must be > 0 m, got {args.resolution}")
    if (args.dataset is None) == (args.heightmap is None or args.trajectory is None):
        ap.error("give --heightmap and --trajectory, or --dataset")
    try:
        if args.dataset is not None:
            height, traj = read_dataset_sample(args.dataset, args.split, args.index)
        else:
            height = np.load(args.heightmap, allow_pickle=False).astype(np.float32)
            traj = read_trajectory_csv(args.trajectory)
        if height.ndim != 2:
            raise ValueError(f"heightmap must be 2-D (H, W), got shape {height.shape}")
        predictor = MapPredictor.load(args.model_dir, args.method)
        res = args.resolution or predictor.cfg.size_m / height.shape[1]
        geom = GridGeometry(tuple(args.origin), res, *height.shape)
        pred = predict_windowed(predictor, height, geom, traj, region_threshold=args.region_threshold)
    except (OSError, ValueError, ModelLoadError) as exc:
        print(f"ctramp-predict: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, pred.height)
    np.save(out.with_suffix(".confidence.npy"), pred.confidence)
    if args.png:
        save_png(args.png, height, pred, traj, geom)
    print(f"ctramp-predict: {int(pred.predicted_mask.sum())} cells predicted ({args.method}); wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
