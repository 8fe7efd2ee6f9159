"""Median seconds per training step of the ``cpu`` preset (CTrAMP and each VAE ensemble).

Run: .venv/bin/python benchmarks/bench_train_step.py [--config cpu] [--steps 7] [--bf16]
     [--ctramp-batch 64] [--vae-batch 32]
Times forward + backward + AdamW step on random synthetic batches at the preset's map size
(2 threads), after 2 warm-up steps, and prints the median / min of ``--steps`` runs and how many
steps / samples fit in 10 minutes.

Under torchrun the model is wrapped in DistributedDataParallel and the CLIP loss gathers over
ranks, as in ctramp-train, so the two launches compare side by side (the per-rank batch is the
given one):
    .venv/bin/python benchmarks/bench_train_step.py --only ctramp
    .venv/bin/torchrun --standalone --nproc_per_node 1 benchmarks/bench_train_step.py --only ctramp
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from ctramp_inference.models.clip import clamp_logit_scale_, clip_loss, param_groups
from ctramp_inference.models.ensemble import ensemble_loss
from ctramp_inference.models.inputs import map_channels, rasterize_trajectory
from ctramp_inference.tokenizer import tokenize_batch
from ctramp_inference.training import distributed
from ctramp_inference.training.distributed import gather_with_grad, unwrap
from ctramp_inference.training.configs import load_preset
from ctramp_inference.training.train import build_ctramp, build_ensemble, ensemble_inputs


def fake_batch(b: int, cells: int, rng: np.random.Generator) -> dict:
    gt = rng.uniform(0, 0.3, size=(b, cells, cells)).astype(np.float32)
    obstacle = (rng.random((b, cells, cells)) > 0.95).astype(np.float32)
    gt += 0.7 * obstacle
    inp, tgt = gt.copy(), gt.copy()
    inp[:, :, cells // 2:] = np.nan
    tgt[:, :, 3 * cells // 4:] = np.nan
    xy = np.cumsum(rng.normal(0, 0.3, size=(b, 300, 2)), axis=1) + 15.0
    tokens, mask = tokenize_batch(xy)
    raster = np.stack([rasterize_trajectory(t, cells, 30.0) for t in xy])
    t = torch.from_numpy
    return {"input_height": t(inp), "target_height": t(tgt), "gt_obstacle": t(obstacle), "height": t(inp),
            "tokens": t(tokens), "attention_mask": t(mask), "raster": t(raster)}


def time_steps(step, n: int) -> list[float]:
    for _ in range(2):
        step()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        step()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--steps", type=int, default=7)
    ap.add_argument("--bf16", action="store_true")
    ap.add_argument("--ctramp-batch", type=int, default=None)
    ap.add_argument("--vae-batch", type=int, default=None)
    ap.add_argument("--only", default=None, help="ctramp, vae, vae_cl or vae_traj_raster")
    args = ap.parse_args()
    preset = load_preset(args.config)
    torch.set_num_threads(preset.num_threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    info, dev = distributed.init("cpu")
    for stage in ("ctramp", "vae", "vae_cl", "vae_traj_raster"):
        if args.only and stage != args.only:
            continue
        if stage == "ctramp":
            b = args.ctramp_batch or preset.ctramp_train.batch_size
            model = build_ctramp(preset).train()
            batch = fake_batch(b, preset.map_cells, rng)
            opt = torch.optim.AdamW(param_groups(model, 0.1), lr=1e-4)
            model = distributed.wrap(model, info, dev)

            def step() -> None:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=args.bf16):
                    t, m, scale = model(batch["tokens"], batch["attention_mask"], map_channels(batch["height"]))
                loss = clip_loss(gather_with_grad(t.float()), gather_with_grad(m.float()), scale)
                opt.zero_grad()
                loss.backward()
                opt.step()
                clamp_logit_scale_(unwrap(model))
                distributed.any_rank(False, dev)  # the loop's per-step time-budget check
        else:
            b = args.vae_batch or preset.vae_train.batch_size
            model = build_ensemble(preset, stage).train()
            batch = fake_batch(b, preset.map_cells, rng)
            opt = torch.optim.AdamW(param_groups(model, 1e-5), lr=1e-3)
            x, kw = ensemble_inputs(batch, stage, dev)
            model = distributed.wrap(model, info, dev)

            def step() -> None:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=args.bf16):
                    out = model(x, **kw)
                loss, _ = ensemble_loss(out, batch["input_height"], batch["target_height"], batch["gt_obstacle"],
                                        unwrap(model).cfg)
                opt.zero_grad()
                loss.backward()
                opt.step()
                distributed.any_rank(False, dev)
        times = time_steps(step, args.steps)
        med = statistics.median(times)
        n_params = sum(p.numel() for p in model.parameters())
        if not info.is_main:
            continue
        launch = f"torchrun W={info.world_size}" if info.enabled else "plain"
        print(f"{launch:12s} {stage:16s} batch {b:3d} cells {preset.map_cells} bf16={args.bf16}: median {med:.3f} s/step "
              f"(min {min(times):.3f}, {args.steps} runs), {n_params / 1e6:.2f} M params, "
              f"10 min = {600 / med:.0f} steps = {600 / med * b:.0f} samples", flush=True)
    distributed.close()


if __name__ == "__main__":
    main()
