"""Median seconds per training step of the ``cpu`` preset (CTrAMP and each VAE ensemble).

Run: .venv/bin/python benchmarks/bench_train_step.py [--config cpu] [--steps 7] [--bf16]
     [--ctramp-batch 64] [--vae-batch 32] [--only vae_cl fill_residual] [--data data/dataset]
     [--channels-last on|off] [--compile on|off] [--cache-prefill on|off]
Times forward + backward + AdamW step at the preset's map size (2 threads), after 2 warm-up
steps, and prints the median / min of ``--steps`` runs, the time per phase (each network's
forward, the loss, backward + AdamW) and samples/s. With ``--data`` the batch is a real one from
the train split and the DataLoader's time per batch (what ctramp-train pays: resampling,
rasterising, the fill_residual pre-fills) is measured and included in samples/s; without it the
batches are synthetic.

Under torchrun the model is wrapped in DistributedDataParallel and the CLIP loss gathers over
ranks, as in ctramp-train, so the two launches compare side by side (the per-rank batch is the
given one):
    .venv/bin/python benchmarks/bench_train_step.py --only ctramp
    .venv/bin/torchrun --standalone --nproc_per_node 1 benchmarks/bench_train_step.py --only ctramp
"""
from __future__ import annotations

import argparse
import contextlib
import statistics
import time

import numpy as np
import torch
from torch.utils.data import DataLoader

from ctramp_inference.models.clip import clamp_logit_scale_, clip_loss, param_groups
from ctramp_inference.models.ensemble import ensemble_loss
from ctramp_inference.models.inputs import map_channels, rasterize_trajectory
from ctramp_inference.tokenizer import tokenize_batch
from ctramp_inference.training import distributed
from ctramp_inference.training.distributed import gather_with_grad, unwrap
from ctramp_inference.training.configs import load_preset
from ctramp_inference.models.prefill import prefill_channels
from ctramp_inference.training.datasets import TripletDataset
from ctramp_inference.training.train import STAGES, build_ctramp, build_ensemble, ensemble_inputs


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
    return {"input_height": t(inp), "target_height": t(tgt), "gt_height": t(gt), "gt_obstacle": t(obstacle),
            "height": t(inp),
            "tokens": t(tokens), "attention_mask": t(mask), "raster": t(raster)}


class PhaseTimer:
    """Wall time per phase of a step (forward, loss, backward) and per network forward (hooks)."""

    def __init__(self, model: torch.nn.Module, per_network: bool = True) -> None:
        self.totals: dict[str, float] = {}
        nets = dict(model.networks()) if per_network else {}   # hooks in a compiled network break its graph
        if getattr(model, "trajectory_encoder", None) is not None:
            nets["trajectory_encoder"] = model.trajectory_encoder
        for name, net in nets.items():
            net.register_forward_pre_hook(lambda *_a, n=name: self._start(f"fwd {n}"))
            net.register_forward_hook(lambda *_a, n=name: self._stop(f"fwd {n}"))
        self._t0: dict[str, float] = {}

    def _start(self, key: str) -> None:
        self._t0[key] = time.perf_counter()

    def _stop(self, key: str) -> None:
        self.totals[key] = self.totals.get(key, 0.0) + time.perf_counter() - self._t0.pop(key)

    @contextlib.contextmanager
    def __call__(self, key: str):
        self._start(key)
        try:
            yield
        finally:
            self._stop(key)

    def report(self, n_steps: int) -> str:
        return "per step: " + ", ".join(f"{k} {v / n_steps * 1000:.0f} ms" for k, v in self.totals.items())


def _triplets(data: str, stage: str, preset, model) -> TripletDataset:
    return TripletDataset(data, "train", preset.map_cells, limit=2048, prefill=model.cfg.joint,
                          obstacle_threshold_m=model.cfg.observed_obstacle_threshold_m,
                          cache_prefill=preset.stage_train(stage).cache_prefill)


def real_batch(data: str, stage: str, b: int, preset, model) -> dict:
    ds = _triplets(data, stage, preset, model)
    return next(iter(DataLoader(ds, batch_size=b, shuffle=True, generator=torch.Generator().manual_seed(0))))


def loader_seconds(data: str, stage: str, b: int, preset, n: int) -> float:
    """Median seconds to draw one shuffled train batch from the real dataset (ctramp-train's loader)."""
    t0 = time.perf_counter()
    ds = _triplets(data, stage, preset, build_ensemble(preset, stage))
    print(f"    loading {len(ds)} train samples (pre-fills included for fill_residual): "
          f"{(time.perf_counter() - t0) / len(ds) * 1e3:.2f} ms per sample, once per run", flush=True)
    it = iter(DataLoader(ds, batch_size=b, shuffle=True, generator=torch.Generator().manual_seed(0)))
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        next(it)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def time_steps(step, n: int, after_warmup=None) -> list[float]:
    for _ in range(2):
        step()
    if after_warmup is not None:
        after_warmup()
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
    ap.add_argument("--only", nargs="+", default=None, help="stages: ctramp vae vae_cl vae_traj_raster fill_residual")
    ap.add_argument("--channels-last", choices=("preset", "on", "off"), default="preset",
                    help="NHWC map networks (default: the preset's channels_last)")
    ap.add_argument("--compile", choices=("preset", "on", "off"), default="preset",
                    help="torch.compile the map networks (default: the stage's compile setting)")
    ap.add_argument("--cache-prefill", choices=("preset", "on", "off"), default="preset",
                    help="fill_residual pre-fills computed once at load (default: the stage's cache_prefill)")
    ap.add_argument("--data", default=None, help="dataset dir: time the real train-split loader and use real batches")
    args = ap.parse_args()
    preset = load_preset(args.config)
    if args.channels_last != "preset":
        preset.channels_last = args.channels_last == "on"
    flags = {k: v == "on" for k, v in (("compile", args.compile), ("cache_prefill", args.cache_prefill))
             if v != "preset"}
    for k, v in flags.items():   # every map-completion stage, whatever its overrides say
        setattr(preset.vae_train, k, v)
        for overrides in preset.vae_train_overrides.values():
            overrides[k] = v
    torch.set_num_threads(preset.num_threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    info, dev = distributed.init("cpu")
    for stage in STAGES:
        if args.only and stage not in args.only:
            continue
        phases = None
        if stage == "ctramp":
            b = args.ctramp_batch or preset.ctramp_train.batch_size
            model = build_ctramp(preset).train()
            batch = fake_batch(b, preset.map_cells, rng)
            maps = map_channels(batch["height"])
            if preset.channels_last:   # as ctramp-train does
                model = model.to(memory_format=torch.channels_last)
                maps = maps.contiguous(memory_format=torch.channels_last)
            opt = torch.optim.AdamW(param_groups(model, 0.1), lr=1e-4)
            model = distributed.wrap(model, info, dev)

            def step() -> None:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=args.bf16):
                    t, m, scale = model(batch["tokens"], batch["attention_mask"], maps)
                loss = clip_loss(gather_with_grad(t.float()), gather_with_grad(m.float()), scale)
                opt.zero_grad()
                loss.backward()
                opt.step()
                clamp_logit_scale_(unwrap(model))
                distributed.any_rank(False, dev)  # the loop's per-step time-budget check
        else:
            b = args.vae_batch or preset.stage_train(stage).batch_size
            compile_networks = preset.stage_train(stage).compile
            model = build_ensemble(preset, stage).train()
            batch = real_batch(args.data, stage, b, preset, model) if args.data else fake_batch(b, preset.map_cells, rng)
            if stage == "fill_residual" and "prefill" not in batch:
                batch["prefill"] = torch.stack([torch.from_numpy(prefill_channels(
                    h.numpy(), np.zeros((0, 2)), preset.size_m)) for h in batch["input_height"]])
            opt = torch.optim.AdamW(param_groups(model, 1e-5), lr=1e-3)
            x, kw = ensemble_inputs(batch, stage, dev)
            if preset.channels_last:   # as ctramp-train does (configs.PresetConfig.channels_last)
                model = model.to(memory_format=torch.channels_last)
                x = x.contiguous(memory_format=torch.channels_last)
            if compile_networks:   # as ctramp-train does with the stage's compile: true
                for network in model.networks().values():
                    network.compile()
            phases = PhaseTimer(model, per_network=not compile_networks)
            model = distributed.wrap(model, info, dev)

            def step() -> None:
                with phases("forward"), torch.autocast("cpu", dtype=torch.bfloat16, enabled=args.bf16):
                    out = model(x, **kw)
                with phases("loss"):
                    loss, _ = ensemble_loss(out, batch["input_height"], batch["target_height"], batch["gt_obstacle"],
                                            unwrap(model).cfg, batch["gt_height"])
                with phases("backward+AdamW"):
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                distributed.any_rank(False, dev)
        times = time_steps(step, args.steps, after_warmup=phases.totals.clear if phases else None)
        med = statistics.median(times)
        n_params = sum(p.numel() for p in model.parameters())
        if not info.is_main:
            continue
        launch = f"torchrun W={info.world_size}" if info.enabled else "plain"
        load_s = loader_seconds(args.data, stage, b, preset, args.steps) if args.data and stage != "ctramp" else 0.0
        compiled = "" if stage == "ctramp" else (f" compile={compile_networks} "
                                                 f"cache_prefill={preset.stage_train(stage).cache_prefill}")
        print(f"{launch:12s} {stage:16s} batch {b:3d} cells {preset.map_cells} bf16={args.bf16} "
              f"channels_last={preset.channels_last}{compiled}: median {med:.3f} s/step "
              f"(min {min(times):.3f}, {args.steps} runs), {n_params / 1e6:.2f} M params, "
              f"{b / (med + load_s):.1f} samples/s incl. data loading {load_s:.3f} s/batch, "
              f"10 min = {600 / (med + load_s):.0f} steps", flush=True)
        if stage != "ctramp":
            print("    " + phases.report(args.steps), flush=True)   # the timed steps, warm-up (compile) excluded
    distributed.close()


if __name__ == "__main__":
    main()
