#!/usr/bin/env python3
"""Where one peer prediction's CPU goes, in-process (no DDS): the live inference node's predictor.

    .venv/bin/python benchmarks/bench_predictor.py                 # 256 x 256 map, 1 torch thread
    .venv/bin/python benchmarks/bench_predictor.py --batches 1 2 5 --layers

Times, as medians of --runs (process CPU time, one torch thread as the node runs by default; the
compared configurations timed round-robin, since this machine's speed drifts from minute to minute):
- ``predict_windowed`` on a 256 x 256 map with the left half observed and a 150-point peer path
  (what the node runs per peer, with its predictor options, LIVE_OPTIONS; and without the traced
  network), the network's eager forward pass alone (and as the offline evaluations run it), and
  the rest (resampling, the pre-fill channels, the fill rule, pasting the window);
- the forward pass per map at batch sizes --batches: whether predicting several peers in one
  pass would be cheaper per peer;
- a new map over --peers peers' predictions: fusing them again against laying the map over the
  fusion the node keeps (ctramp_inference.fusion.apply_observed);
- with --layers, every convolution of the network alone, on NCHW and NHWC tensors.
Prints the CPU model; compare figures only from one run on one machine.
"""
from __future__ import annotations

import argparse
import copy
import functools
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def interleaved_ms(fns: dict, runs: int, warmup: int = 3) -> dict:
    """Median CPU ms of each callable, timed round-robin (one call of each per round) so that a
    machine whose speed drifts during the benchmark drifts alike for all of them."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict = {k: [] for k in fns}
    for _ in range(runs):
        for k, fn in fns.items():
            t0 = time.process_time()
            fn()
            times[k].append(time.process_time() - t0)
    return {k: 1e3 * float(np.median(v)) for k, v in times.items()}


def layer_table(model, run, runs: int) -> list[tuple[str, str, tuple, float, float]]:
    """(name, type, input shape, NCHW ms, NHWC ms) for every convolution of the model, on the
    inputs each gets when ``run()`` runs the model once."""
    import torch
    from torch import nn

    inputs: dict[str, torch.Tensor] = {}
    hooks = [m.register_forward_hook(lambda m, inp, out, n=n: inputs.__setitem__(n, inp[0].detach().clone()))
             for n, m in model.named_modules() if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d))]
    with torch.no_grad():
        run()
    for h in hooks:
        h.remove()
    modules = dict(model.named_modules())
    rows = []
    with torch.no_grad():
        for name, inp in inputs.items():
            fns = {}
            for fmt in (torch.contiguous_format, torch.channels_last):
                layer = copy.deepcopy(modules[name]).to(memory_format=fmt)
                fns[fmt] = functools.partial(layer, inp.contiguous(memory_format=fmt))
            ms = interleaved_ms(fns, runs)
            rows.append((name, type(modules[name]).__name__, tuple(inp.shape),
                         ms[torch.contiguous_format], ms[torch.channels_last]))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=ROOT / "models")
    ap.add_argument("--method", default="fill_residual")
    ap.add_argument("--cells", type=int, default=256, help="map edge [cells] (30 m)")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 2, 5])
    ap.add_argument("--peers", type=int, default=5, help="peers whose predictions are fused")
    ap.add_argument("--layers", action="store_true", help="also time every convolution alone")
    args = ap.parse_args()
    if args.cells < 16 or args.runs < 1 or args.peers < 1 or min(args.batches) < 1:
        ap.error("--cells must be >= 16, --runs, --peers and every --batches value >= 1")

    import torch

    from ctramp_common.sysinfo import cpu_model
    from ctramp_inference.models.inputs import resample_height
    from ctramp_inference.predictor import LIVE_OPTIONS, MapPredictor
    from ctramp_inference.fusion import apply_observed, fuse_peers, fuse_predictions
    from ctramp_inference.windowing import GridGeometry, predict_windowed

    torch.set_num_threads(1)
    predictor = MapPredictor.load(args.model_dir, method=args.method, **LIVE_OPTIONS)
    untraced = MapPredictor.load(args.model_dir, method=args.method, **{**LIVE_OPTIONS, "trace": False})
    offline = MapPredictor.load(args.model_dir, method=args.method)   # NCHW, BatchNorm kept: the evaluations'
    cfg = predictor.cfg
    rng = np.random.default_rng(0)
    height = rng.uniform(0.0, 0.3, (args.cells, args.cells)).astype(np.float32)
    height[:, args.cells // 2:] = np.nan
    path = np.c_[np.linspace(2.0, 28.0, 150), np.linspace(3.0, 20.0, 150)]
    geom = GridGeometry((0.0, 0.0), cfg.size_m / args.cells, args.cells, args.cells)
    x, extra = predictor._inputs(resample_height(height, cfg.map_cells), path)   # what fields() feeds the model

    def forward(b: int, p: MapPredictor = predictor):
        xb = x.repeat(b, 1, 1, 1).contiguous(memory_format=p.memory_format)
        kw = {k: v.repeat(b, *([1] * (v.dim() - 1))) for k, v in extra.items()}
        return lambda: p.model(xb, **kw)

    print(f"CPU: {cpu_model()}; method {cfg.method}; map {args.cells} x {args.cells}; network input "
          f"{tuple(x.shape[1:])}; torch {torch.__version__}, 1 thread; medians of {args.runs}")
    with torch.no_grad():
        ms = interleaved_ms({"whole": lambda: predict_windowed(predictor, height, geom, path),
                             "untraced": lambda: predict_windowed(untraced, height, geom, path),
                             "offline": forward(1, offline), **{b: forward(b) for b in args.batches}}, args.runs)
        net_ms = ms[1] if 1 in ms else interleaved_ms({1: forward(1)}, args.runs)[1]
        print(f"predict_windowed: {ms['whole']:.2f} ms (without the traced network: {ms['untraced']:.2f} ms); "
              f"eager forward pass {net_ms:.2f} ms (the evaluations' NCHW with BatchNorm: {ms['offline']:.2f} ms); "
              f"the rest {ms['untraced'] - net_ms:.2f} ms")
        print("forward pass per map: " + ", ".join(f"batch {b}: {ms[b] / b:.2f} ms" for b in args.batches))
        preds = [predict_windowed(predictor, height, geom, path[::-1] if k % 2 else path) for k in range(args.peers)]
        peers = fuse_peers(preds, height.shape)
        fuse = interleaved_ms({"again": lambda: fuse_predictions(height, preds),
                               "kept": lambda: apply_observed(height, peers)}, args.runs)
        print(f"a new map with {args.peers} peers' predictions: fused again {fuse['again']:.2f} ms, laid over "
              f"the kept fusion {fuse['kept']:.2f} ms")
    if args.layers:
        print(f"{'layer':22s} {'type':16s} {'input':20s} {'NCHW ms':>8s} {'NHWC ms':>8s}")
        for name, kind, shape, a, b in layer_table(predictor.model, forward(1), args.runs):
            print(f"{name:22s} {kind:16s} {str(shape):20s} {a:8.3f} {b:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
