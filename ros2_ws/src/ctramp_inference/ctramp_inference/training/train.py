"""Train CTrAMP and the map-completion ensembles (``ctramp-train``).

    ctramp-train --config cpu --data data/dataset --out runs/cpu                 # all stages
    ctramp-train --config cpu --data data/dataset --out runs/cpu --stage ctramp --max-minutes 30
    ctramp-train --config cpu --data data/dataset --out runs/cpu --stage vae_cl --resume
    ctramp-train --config thesis --data data/dataset --out runs/thesis --bf16    # on a GPU
    torchrun --nproc_per_node 4 -m ctramp_inference.training.train --config thesis \
        --data data/dataset --out runs/thesis --bf16          # DDP on 4 GPUs (training/distributed.py)

Stages: ``ctramp`` (contrastive pretraining), ``vae`` (baseline ensemble, no trajectory),
``vae_cl`` (ensemble conditioned on the frozen CTrAMP trajectory embedding; needs ``ctramp``
first), ``vae_traj_raster`` (trajectory rasterized as an input channel), ``fill_residual`` (one
network over classical pre-fills + trajectory geometry, models/prefill.py), ``all`` (in that order).

Outputs under --out:
    <stage>/checkpoint.pt   every epoch: model + optimizer state, epoch, config (torch.save of
                            tensors/plain types only; loaded with weights_only=True) for --resume
    <stage>/metrics.csv     one row per epoch; <stage>/loss.png  loss curves
    models/                 the exported model dir (models/bundle.py layout) the predictor reads:
                            best-validation weights as safetensors + JSON configs

Schedule and stopping (the stage's train config, config/<preset>.yaml): linear warm-up, then a
constant or cosine learning rate (to ``min_lr_frac`` x lr at ``max_steps``, else at the last
epoch's end). A validation round runs every ``val_every_steps`` steps (else per epoch) on a fixed
subset of ``val_samples`` val samples; each round is one metrics row, a checkpoint, and an export
when val loss improved (the exported weights are always the best on val). A stage stops at
``max_steps``, at ``max_minutes`` (or --max-minutes), after ``patience`` rounds without a better
val loss (early stopping), or after its epochs. --resume continues from the last round, mid-epoch
included (the same shuffled order, the trained batches skipped).

Under torchrun each stage trains with DistributedDataParallel: the preset's batch is the global
batch (batch_size / W per rank), every rank sees its own share of each epoch, the CLIP loss
contrasts the global batch, and rank 0 alone validates, logs, checkpoints and exports.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, RandomSampler
from tqdm import tqdm

from ctramp_inference.models.bundle import load_ctramp, load_ensemble, save_ctramp, save_ensemble
from ctramp_inference.models.clip import clamp_logit_scale_, param_groups
from ctramp_inference.models.serialization import ModelLoadError
from ctramp_inference.training.calibration import apply_calibration, calibrate, summary as calibration_summary
from ctramp_inference.training.configs import PresetConfig, StageTrainConfig, load_preset
from ctramp_inference.training import distributed
from ctramp_inference.training.datasets import PairDataset, TripletDataset, evenly_spaced_subset
from ctramp_inference.training.distributed import DistInfo, RankSplitSampler
from ctramp_inference.training.preflight import check_dataset, check_run_dir
from ctramp_inference.training.run_log import MetricsLog, seed_everything
from ctramp_inference.training.steps import (VAL_POOL, build_ctramp, build_ensemble, ctramp_step_loss,  # noqa: F401
                                             ensemble_inputs, ensemble_step_loss, validate_ctramp,
                                             validate_ensemble)

STAGES = ("ctramp", "vae", "vae_cl", "vae_traj_raster", "fill_residual")


def _lr_at(step: int, cfg: StageTrainConfig, total_steps: int) -> float:
    """Linear warm-up, then constant or cosine decay to ``min_lr_frac * lr`` at ``total_steps``."""
    if cfg.warmup_steps > 0 and step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.schedule == "cosine" and total_steps > cfg.warmup_steps:
        frac = min(1.0, (step - cfg.warmup_steps) / (total_steps - cfg.warmup_steps))
        return cfg.lr * (cfg.min_lr_frac + (1.0 - cfg.min_lr_frac) * 0.5 * (1.0 + math.cos(math.pi * frac)))
    return cfg.lr


def run_stage(stage: str, preset: PresetConfig, data_dir: Path, out_dir: Path, device: torch.device,
              epochs: int | None, max_minutes: float | None, resume: bool, limit: int | None = None,
              log=print, dinfo: DistInfo = DistInfo()) -> dict:
    """Train one stage; returns the last epoch's metrics row (rank 0's, under torchrun)."""
    seed_everything(preset.seed)
    stage_dir = out_dir / stage
    stage_dir.mkdir(parents=True, exist_ok=True)
    model_dir = out_dir / "models"
    tcfg = preset.stage_train(stage)
    n_epochs = epochs if epochs is not None else tcfg.epochs
    budget_s = 60.0 * (max_minutes if max_minutes is not None else tcfg.max_minutes)

    if stage == "ctramp":
        model = build_ctramp(preset)
        train_ds = PairDataset(data_dir, "train", preset.map_cells, preset.random_subtrajectory_prob,
                               limit=limit, seed=preset.seed)
        val_ds = PairDataset(data_dir, "val", preset.map_cells, include_subtrajectories=False, limit=limit)
    else:
        model = build_ensemble(preset, stage)
        if stage == "vae_cl":
            try:
                ctramp = load_ctramp(model_dir)
            except ModelLoadError as exc:
                raise SystemExit(f"stage vae_cl needs a trained CTrAMP (run --stage ctramp first): {exc}")
            if ctramp.cfg.trajectory != model.cfg.trajectory:
                raise SystemExit(f"{model_dir / 'ctramp.json'}: trajectory encoder config differs from the preset's")
            model.trajectory_encoder.load_state_dict(ctramp.trajectory_encoder.state_dict())
        kw = {"prefill": model.cfg.joint, "cache_prefill": tcfg.cache_prefill,
              "obstacle_threshold_m": model.cfg.observed_obstacle_threshold_m}
        train_ds = TripletDataset(data_dir, "train", preset.map_cells, limit=limit, **kw)
        val_ds = TripletDataset(data_dir, "val", preset.map_cells, limit=limit, **kw)
    if len(train_ds) == 0:
        raise SystemExit(f"{data_dir}: the train split has no samples for stage {stage}")
    model.to(device)
    if preset.channels_last:   # NHWC conv weights (the map networks); the transformer is unchanged
        model.to(memory_format=torch.channels_last)
    if tcfg.compile and stage != "ctramp":   # in place: saving and loading see the same state_dict
        for network in model.networks().values():
            network.compile()
    groups = param_groups(model, tcfg.weight_decay)
    optimizer = torch.optim.AdamW(groups, lr=tcfg.lr)
    shuffle_gen = torch.Generator()  # same seed on every rank: one order, split by RankSplitSampler
    sampler = RankSplitSampler(RandomSampler(train_ds, generator=shuffle_gen), dinfo.rank, dinfo.world_size)
    batch_size = distributed.per_rank_batch(tcfg.batch_size, dinfo)
    if len(sampler) == 0:
        raise SystemExit(f"{data_dir}: {len(train_ds)} train samples for stage {stage} cannot be split "
                         f"over {dinfo.world_size} processes")
    drop_last = stage == "ctramp" and len(sampler) > batch_size
    loader = DataLoader(train_ds, batch_size=batch_size, sampler=sampler, drop_last=drop_last,
                        generator=shuffle_gen)

    val_ds = evenly_spaced_subset(val_ds, tcfg.val_samples)
    total_steps = tcfg.max_steps if tcfg.max_steps > 0 else n_epochs * len(loader)
    ckpt_path = stage_dir / "checkpoint.pt"
    start_epoch, step, best_val, stale, skip = 0, 0, math.inf, 0, 0
    if resume and ckpt_path.is_file():
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        if ckpt.get("config") != preset.to_dict():
            log(f"warning: {ckpt_path} was trained with a different config; resuming with the new one")
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        start_epoch, step, best_val = int(ckpt["epoch"]), int(ckpt["step"]), float(ckpt["best_val"])
        stale, skip = int(ckpt.get("stale", 0)), int(ckpt.get("epoch_batches", 0))
        log(f"[{stage}] resumed from {ckpt_path} at step {step} (epoch {start_epoch} + {skip} batches)")
        if ckpt.get("stopped"):
            log(f"[{stage}] already stopped ({ckpt['stopped']}); nothing to train")
            if tcfg.calibrate and stage != "ctramp" and dinfo.is_main:   # idempotent: raw logits
                _calibrate_export(stage, model_dir, stage_dir, val_ds,
                                  device, tcfg.batch_size, log)
            return {}
    metrics_log = MetricsLog(stage_dir / "metrics.csv", resume and ckpt_path.is_file())
    if start_epoch >= n_epochs:
        log(f"[{stage}] already trained for {start_epoch} epochs; nothing to do")
        return metrics_log.rows[-1] if metrics_log.rows else {}
    net, model = model, distributed.wrap(model, dinfo, device)  # net: the plain module to save/validate

    t0 = time.monotonic()
    row: dict = {}
    stop = ""
    for epoch in range(start_epoch, n_epochs):
        model.train()
        shuffle_gen.manual_seed(preset.seed * 1000 + epoch)  # a resumed run sees the same order
        losses, parts_sum, n_batches = [], {}, 0
        bar = tqdm(loader, desc=f"{stage} epoch {epoch + 1}/{n_epochs}", leave=False, mininterval=10.0,
                   disable=not dinfo.is_main)
        round_t0 = time.monotonic()
        for seen, batch in enumerate(bar, start=1):
            if seen <= skip:  # resumed mid-epoch: these batches were trained before the checkpoint
                continue
            for g in optimizer.param_groups:
                g["lr"] = _lr_at(step, tcfg, total_steps)
            if stage == "ctramp":
                loss, parts = ctramp_step_loss(model, batch, device, preset.bf16, preset.channels_last), {}
            else:
                loss, parts = ensemble_step_loss(model, batch, device, preset.bf16, preset.channels_last)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if tcfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_([p for g in groups for p in g["params"]], tcfg.grad_clip)
            optimizer.step()
            if stage == "ctramp":
                clamp_logit_scale_(net)
            step += 1
            n_batches += 1
            losses.append(float(loss.detach()))
            for k, v in parts.items():
                parts_sum[k] = parts_sum.get(k, 0.0) + v
            bar.set_postfix(loss=f"{losses[-1]:.4f}")
            # all ranks take the same decisions (any_rank), so they stop and validate together
            if distributed.any_rank(time.monotonic() - t0 > budget_s, device):
                stop = f"time budget ({budget_s / 60:.1f} min)"
            elif tcfg.max_steps and step >= tcfg.max_steps:
                stop = f"max_steps ({tcfg.max_steps})"
            end_of_epoch = seen == len(loader)
            if not (stop or end_of_epoch or (tcfg.val_every_steps and step % tcfg.val_every_steps == 0)):
                continue
            train_s = time.monotonic() - round_t0
            means = distributed.mean_over_ranks(
                {"train_loss": float(np.mean(losses)),
                 **{f"train_{k}": v / n_batches for k, v in parts_sum.items()}}, device)
            improved = False
            if dinfo.is_main:  # rank 0 alone validates, logs, exports and checkpoints
                if stage == "ctramp":
                    val = validate_ctramp(net, val_ds, device, tcfg.batch_size, preset.bf16)
                else:
                    val = validate_ensemble(net, val_ds, device, tcfg.batch_size, preset.bf16)
                row = {"epoch": round(epoch + seen / len(loader), 3), "step": step,
                       "train_loss": means["train_loss"],
                       **{k: v for k, v in means.items() if k != "train_loss"}, **val,
                       "lr": optimizer.param_groups[0]["lr"], "train_s": round(train_s, 2),
                       "s_per_step": round(train_s / max(n_batches, 1), 4), "partial_epoch": not end_of_epoch}
                if stage == "ctramp":
                    row["logit_scale"] = float(net.logit_scale.detach().exp())
                metrics_log.append(row)
                metrics_log.plot(stage_dir / "loss.png", f"{stage} ({preset.name})")
                score = row.get("val_loss", row["train_loss"])
                score = row["train_loss"] if not math.isfinite(score) else score
                improved = score < best_val
                if improved or not (model_dir / _export_marker(stage)).is_file():
                    best_val = min(best_val, score)
                    (save_ctramp if stage == "ctramp" else save_ensemble)(net, model_dir)
                stale = 0 if improved else stale + 1
                if not stop and tcfg.patience and stale >= tcfg.patience:
                    stop = f"early stopping: no better val loss in {stale} validations"
                torch.save({"model": net.state_dict(), "optimizer": optimizer.state_dict(),
                            "epoch": epoch + int(end_of_epoch), "epoch_batches": 0 if end_of_epoch else seen,
                            "step": step, "best_val": best_val, "stale": stale, "stopped": stop,
                            "config": preset.to_dict(), "stage": stage}, ckpt_path)
                log(f"[{stage}] epoch {row['epoch']}: " + ", ".join(
                    f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items() if k != "epoch"))
            if distributed.any_rank(bool(stop), device):
                stop = stop or "stopped on rank 0"
                break
            losses, parts_sum, n_batches, round_t0 = [], {}, 0, time.monotonic()
        bar.close()
        skip = 0
        if stop:
            log(f"[{stage}] stopped: {stop}")
            break
    if tcfg.calibrate and stage != "ctramp" and dinfo.is_main:
        _calibrate_export(stage, model_dir, stage_dir, val_ds, device, tcfg.batch_size, log)
    return row


def _calibrate_export(stage: str, model_dir: Path, stage_dir: Path, val_ds, device: torch.device,
                      batch_size: int, log) -> None:
    """Re-export the best-val model with decision thresholds chosen on val (training/calibration.py)."""
    best = load_ensemble(model_dir, stage).to(device)
    result = calibrate(best, val_ds, device, batch_size)
    apply_calibration(best.cfg, result)
    save_ensemble(best, model_dir)
    (stage_dir / "calibration.json").write_text(json.dumps(result, indent=1) + "\n")
    log(f"[{stage}] calibrated on val: {calibration_summary(result)}")


def _export_marker(stage: str) -> str:
    return "ctramp.safetensors" if stage == "ctramp" else f"{stage}/ensemble.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp-train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="cpu", help="preset name (cpu, thesis) or a YAML/JSON file")
    ap.add_argument("--data", required=True, help="dataset directory (manifest.json + npz shards)")
    ap.add_argument("--out", required=True, help="run directory")
    ap.add_argument("--stage", default="all", choices=STAGES + ("all",))
    ap.add_argument("--epochs", type=int, default=None, help="override the preset's epochs")
    ap.add_argument("--max-minutes", type=float, default=None, help="time budget per stage")
    ap.add_argument("--resume", action="store_true", help="continue from <out>/<stage>/checkpoint.pt")
    ap.add_argument("--device", default="auto", help="auto (cuda when present), cpu, cuda, cuda:1 ...")
    ap.add_argument("--bf16", action="store_true", help="bf16 autocast (overrides the preset)")
    ap.add_argument("--batch-size", type=int, default=None, help="override both stages' batch size")
    ap.add_argument("--limit", type=int, default=None, help="use at most N samples per split (smoke runs)")
    args = ap.parse_args(argv)

    stages = STAGES if args.stage == "all" else (args.stage,)
    try:  # bad input is one line naming the path and the fix, exit 2 (training/preflight.py)
        preset = load_preset(args.config)
        check_dataset(Path(args.data), stages)
        check_run_dir(Path(args.out), stages, preset, args.resume)
    except (FileNotFoundError, ValueError) as exc:
        print(f"ctramp-train: error: {exc}", file=sys.stderr)
        return 2
    if args.bf16:
        preset.bf16 = True
    if args.batch_size:
        preset.ctramp_train.batch_size = preset.vae_train.batch_size = args.batch_size
    dinfo, device = distributed.init(args.device)
    try:
        for tcfg in (preset.ctramp_train, preset.vae_train):
            distributed.per_rank_batch(tcfg.batch_size, dinfo)  # refuse before any work
        # CPU ranks on one machine share its cores; under torchrun N = 1 this is the preset's count
        threads = preset.num_threads if device.type == "cuda" else preset.num_threads // dinfo.local_world_size
        torch.set_num_threads(max(1, threads))
        out_dir = Path(args.out)
        out_dir.mkdir(parents=True, exist_ok=True)
        log = print if dinfo.is_main else (lambda *_a, **_k: None)
        ranks = f", {dinfo.world_size} processes (DDP)" if dinfo.enabled else ""
        log(f"ctramp-train: preset {preset.name}, device {device}{ranks}, stages {', '.join(stages)}, out {out_dir}")
        for stage in stages:
            run_stage(stage, preset, Path(args.data), out_dir, device, args.epochs, args.max_minutes,
                      args.resume, args.limit, log=log, dinfo=dinfo)
            distributed.barrier()  # the next stage (vae_cl) reads what rank 0 exported
        log(f"models written to {out_dir / 'models'}")
    finally:
        distributed.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
