"""CTrAMP retrieval evaluation: recall@1/5/10 and median rank, trajectory->map and map->trajectory.

    ctramp-eval-retrieval --model-dir runs/cpu/models --data data/dataset [--split test]
                          [--pool-size 1000] [--out retrieval.json]

The pool is fixed: the split's pairs that are not sub-trajectories (a sub-trajectory shares its
map with its parent, which would make "the" right answer ambiguous); when there are more than
``--pool-size`` the pool is a seeded (``--seed``, default 0) choice of that many, sorted, so the
numbers compare across models and batch sizes. Chance levels are printed beside the results:
recall@k = k / N, median rank = (N + 1) / 2.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from ctramp_inference.models.bundle import load_ctramp
from ctramp_inference.models.clip import CTrAMP
from ctramp_inference.models.inputs import map_channels

KS = (1, 5, 10)


def _ranks(sims: torch.Tensor) -> torch.Tensor:
    """(N, N) similarities, row i's right answer at column i -> (N,) 1-based ranks."""
    diag = sims.diagonal().unsqueeze(1)
    return (sims > diag).sum(dim=1) + 1


def retrieval_metrics(traj_emb: torch.Tensor, map_emb: torch.Tensor, ks: tuple[int, ...] = KS) -> dict:
    """(N, E) L2-normalised embeddings, pair i = (traj i, map i) -> metrics and chance levels."""
    sims = traj_emb.float() @ map_emb.float().t()  # (N, N)
    n = sims.shape[0]
    out: dict = {"pool_size": n}
    for name, s in (("traj_to_map", sims), ("map_to_traj", sims.t())):
        r = _ranks(s).float()
        out[name] = {**{f"recall@{k}": float((r <= k).float().mean()) for k in ks},
                     "median_rank": float(r.median()) if n else float("nan")}
    out["chance"] = {**{f"recall@{k}": min(k, n) / max(n, 1) for k in ks}, "median_rank": (n + 1) / 2}
    return out


@torch.no_grad()
def embed_pairs(model: CTrAMP, dataset, device: torch.device, batch_size: int = 64,
                bf16: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Dataset of {tokens, attention_mask, height} -> (traj_emb, map_emb) (N, E) on the CPU."""
    was_training = model.training
    model.eval()
    trajs, maps = [], []
    for batch in DataLoader(dataset, batch_size=batch_size, shuffle=False):
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
            t = model.encode_trajectory(batch["tokens"].to(device), batch["attention_mask"].to(device))
            m = model.encode_map(map_channels(batch["height"].to(device)))
        trajs.append(t.float().cpu())
        maps.append(m.float().cpu())
    model.train(was_training)
    if not trajs:
        return torch.zeros(0, 1), torch.zeros(0, 1)
    return torch.cat(trajs), torch.cat(maps)


def fixed_pool(n_available: int, pool_size: int, seed: int = 0) -> np.ndarray:
    if n_available <= pool_size:
        return np.arange(n_available)
    return np.sort(np.random.default_rng(seed).choice(n_available, size=pool_size, replace=False))


def format_report(metrics: dict) -> str:
    n = metrics["pool_size"]
    lines = [f"retrieval on a pool of {n} pairs" + (f" (all there are; fewer than requested {metrics['requested_pool_size']})"
                                                     if n < metrics.get("requested_pool_size", n) else "")]
    header = ["direction"] + [f"R@{k}" for k in KS] + ["median rank"]
    lines.append("  ".join(f"{h:>12}" for h in header))
    for name in ("traj_to_map", "map_to_traj", "chance"):
        m = metrics[name]
        lines.append("  ".join([f"{name:>12}"] + [f"{m[f'recall@{k}']:12.3f}" for k in KS] + [f"{m['median_rank']:12.1f}"]))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from ctramp_inference.training.datasets import PairDataset

    ap = argparse.ArgumentParser(prog="ctramp-eval-retrieval", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model-dir", required=True, help="directory holding ctramp.json + ctramp.safetensors")
    ap.add_argument("--data", required=True, help="dataset directory (manifest.json + shards)")
    ap.add_argument("--split", default="test", choices=("train", "val", "test"))
    ap.add_argument("--pool-size", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--out", default=None, help="JSON output (default <model-dir>/retrieval_<split>.json)")
    args = ap.parse_args(argv)
    torch.set_num_threads(min(2, torch.get_num_threads()))
    device = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available() else
                          ("cpu" if args.device == "auto" else args.device))
    model = load_ctramp(args.model_dir).to(device)
    ds = PairDataset(args.data, args.split, cells=model.cfg.map_cells, include_subtrajectories=False)
    idx = fixed_pool(len(ds), args.pool_size, args.seed)
    traj_emb, map_emb = embed_pairs(model, Subset(ds, idx.tolist()), device, args.batch_size)
    metrics = retrieval_metrics(traj_emb, map_emb)
    metrics.update({"requested_pool_size": args.pool_size, "split": args.split, "data": str(args.data),
                    "model_dir": str(args.model_dir), "seed": args.seed})
    print(format_report(metrics))
    out = Path(args.out) if args.out else Path(args.model_dir) / f"retrieval_{args.split}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(metrics, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
