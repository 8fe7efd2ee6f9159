"""Write the small fixed model-regression set (tests/fixtures/regression_set.npz) from a test split.

    .venv/bin/python tools/make_regression_set.py --data data/dataset_test --n-envs 40

One triplet from each of the first ``--n-envs`` test environments (sorted seeds, picked with
``--seed`` exactly as ctramp-benchmark picks them), float16 heights, compressed: a few MB.
tests/test_model_regression.py predicts these with the shipped default model and fails when it
falls below the acceptance targets' floors (region precision, terrain MAE against a nearest fill of the
same cells). Environments are unseen by every shipped model (test split).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ctramp_inference.benchmark.cli import load_manifest, select_samples

ROOT = Path(__file__).resolve().parents[1]
MAX_LEN = 512


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="data/dataset_test")
    ap.add_argument("--split", default="test")
    ap.add_argument("--n-envs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "tests" / "fixtures" / "regression_set.npz"))
    args = ap.parse_args()
    data = Path(args.data)
    samples = select_samples(data, load_manifest(data), args.split, args.n_envs, 1, args.seed)
    traj = np.full((len(samples), MAX_LEN, 2), np.nan, np.float32)
    for k, s in enumerate(samples):
        traj[k, :min(MAX_LEN, len(s.peer_traj))] = s.peer_traj[:MAX_LEN]
    meta = {"dataset": str(data), "split": args.split, "n_envs": args.n_envs, "seed": args.seed,
            "size_m": float(json.loads((data / "manifest.json").read_text())["size_m"])}
    np.savez_compressed(
        args.out,
        input_height=np.stack([s.input_height for s in samples]).astype(np.float16),
        target_height=np.stack([s.target_height for s in samples]).astype(np.float16),
        gt_height=np.stack([s.gt_height for s in samples]).astype(np.float16),
        gt_obstacle=np.stack([s.gt_obstacle for s in samples]).astype(np.uint8),
        peer_traj=traj, peer_traj_len=np.array([min(MAX_LEN, len(s.peer_traj)) for s in samples], np.int32),
        env_seed=np.array([s.env_seed for s in samples], np.int64), meta=np.array(json.dumps(meta)))
    print(f"{args.out}: {len(samples)} samples from {len({s.env_seed for s in samples})} environments, "
          f"{Path(args.out).stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
