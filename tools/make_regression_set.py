"""Write the small fixed model-regression set (tests/fixtures/regression_set.npz) from a test split.

    .venv/bin/python tools/make_regression_set.py --data data/dataset_test --n-envs 40
    .venv/bin/python tools/make_regression_set.py --data data/ood/test_terraces/dataset --name test_terraces

One triplet from each of the first ``--n-envs`` test environments (sorted seeds, picked with
``--seed`` exactly as ctramp-benchmark picks them), float16 heights, compressed: a few MB.
tests/test_model_regression.py predicts these with the shipped default model and fails when it
falls below the acceptance targets' floors (region precision, terrain MAE against a nearest fill of the
same cells). Environments are unseen by every shipped model (test split).

``--name`` makes the fixture of a held-out set (docs/ood.md), tests/fixtures/regression_set_<name>.npz,
and records the name and the world draws of its environments (families, obstacle kinds, rings) in
its meta; the regression test runs the same checks on every such fixture that exists.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ctramp_inference.benchmark.core import load_manifest, missing_split, select_samples
from ctramp_inference.benchmark.suite import world_draw_summary

ROOT = Path(__file__).resolve().parents[1]
MAX_LEN = 512


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="data/dataset_test")
    ap.add_argument("--split", default="test")
    ap.add_argument("--n-envs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--name", default=None,
                    help="a held-out set's name (e.g. test_terraces): default --out "
                         "tests/fixtures/regression_set_<name>.npz, name and world draws in the meta")
    ap.add_argument("--out", default=None, help="default: tests/fixtures/regression_set[_<name>].npz")
    args = ap.parse_args(argv)
    if args.name is not None and not re.fullmatch(r"[a-z0-9_]+", args.name):
        ap.error(f"--name must be lower-case letters, digits and '_', got {args.name!r}")
    out = Path(args.out or ROOT / "tests" / "fixtures" /
               (f"regression_set_{args.name}.npz" if args.name else "regression_set.npz"))
    data = Path(args.data)
    try:
        manifest = load_manifest(data)
    except FileNotFoundError as exc:
        print(f"make_regression_set: {exc}", file=sys.stderr)
        return 2
    problem = missing_split(data, manifest, args.split)
    if problem:
        print(f"make_regression_set: {problem}", file=sys.stderr)
        return 2
    samples = select_samples(data, manifest, args.split, args.n_envs, 1, args.seed)
    traj = np.full((len(samples), MAX_LEN, 2), np.nan, np.float32)
    for k, s in enumerate(samples):
        traj[k, :min(MAX_LEN, len(s.peer_traj))] = s.peer_traj[:MAX_LEN]
    meta = {"dataset": str(data), "split": args.split, "n_envs": args.n_envs, "seed": args.seed,
            "size_m": float(manifest["size_m"])}
    if args.name is not None:
        draws = world_draw_summary(manifest, sorted({s.env_seed for s in samples}))
        meta.update(name=args.name, world_draws={k: v for k, v in draws.items() if k != "text"})
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        out,
        input_height=np.stack([s.input_height for s in samples]).astype(np.float16),
        target_height=np.stack([s.target_height for s in samples]).astype(np.float16),
        gt_height=np.stack([s.gt_height for s in samples]).astype(np.float16),
        gt_obstacle=np.stack([s.gt_obstacle for s in samples]).astype(np.uint8),
        peer_traj=traj, peer_traj_len=np.array([min(MAX_LEN, len(s.peer_traj)) for s in samples], np.int32),
        env_seed=np.array([s.env_seed for s in samples], np.int64), meta=np.array(json.dumps(meta)))
    print(f"{out}: {len(samples)} samples from {len({s.env_seed for s in samples})} environments, "
          f"{out.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
