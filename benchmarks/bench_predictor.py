#!/usr/bin/env python3
"""Where one peer prediction's CPU goes, in-process (no DDS): the live inference node's predictor.

    .venv/bin/python benchmarks/bench_predictor.py                 # 256 x 256 map, 1 torch thread
    .venv/bin/python benchmarks/bench_predictor.py --batches 1 2 5 --layers

Times, as medians of --runs (process CPU time, one torch thread as the node runs by default):
- ``predict_windowed`` on a 256 x 256 map with the left half observed and a 150-point peer path
  (what the node runs per peer), the network's forward pass alone, and the rest (resampling,
  the pre-fill channels, the fill rule, pasting the window);
- the forward pass per map at batch sizes --batches: whether predicting several peers in one
  pass would be cheaper per peer;
- with --layers, every convolution of the network alone, on NCHW and NHWC tensors.
Prints the CPU model; compare figures only from one run on one machine.
"""
from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def median_cpu_ms(fn, runs: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return 1e3 * float(np.median(times))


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
            ms = []
            for fmt in (torch.contiguous_format, torch.channels_last):
                layer = copy.deepcopy(modules[name]).to(memory_format=fmt)
                xi = inp.contiguous(memory_format=fmt)
                ms.append(median_cpu_ms(lambda: layer(xi), runs))
            rows.append((name, type(modules[name]).__name__, tuple(inp.shape), ms[0], ms[1]))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=ROOT / "models")
    ap.add_argument("--method", default="fill_residual")
    ap.add_argument("--cells", type=int, default=256, help="map edge [cells] (30 m)")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 2, 5])
    ap.add_argument("--layers", action="store_true", help="also time every convolution alone")
    args = ap.parse_args()
    if args.cells < 16 or args.runs < 1 or min(args.batches) < 1:
        ap.error("--cells must be >= 16, --runs and every --batches value >= 1")

    import torch

    from ctramp_common.sysinfo import cpu_model
    from ctramp_inference.models.inputs import resample_height
    from ctramp_inference.predictor import MapPredictor
    from ctramp_inference.windowing import GridGeometry, predict_windowed

    torch.set_num_threads(1)
    predictor = MapPredictor.load(args.model_dir, method=args.method, channels_last=True)
    cfg = predictor.cfg
    rng = np.random.default_rng(0)
    height = rng.uniform(0.0, 0.3, (args.cells, args.cells)).astype(np.float32)
    height[:, args.cells // 2:] = np.nan
    path = np.c_[np.linspace(2.0, 28.0, 150), np.linspace(3.0, 20.0, 150)]
    geom = GridGeometry((0.0, 0.0), cfg.size_m / args.cells, args.cells, args.cells)
    x, extra = predictor._inputs(resample_height(height, cfg.map_cells), path)   # what fields() feeds the model

    def forward(b: int):
        xb = x.repeat(b, 1, 1, 1).contiguous(memory_format=torch.channels_last)
        kw = {k: v.repeat(b, *([1] * (v.dim() - 1))) for k, v in extra.items()}
        return lambda: predictor.model(xb, **kw)

    print(f"CPU: {cpu_model()}; method {cfg.method}; map {args.cells} x {args.cells}; network input "
          f"{tuple(x.shape[1:])}; torch {torch.__version__}, 1 thread; medians of {args.runs}")
    with torch.no_grad():
        whole = median_cpu_ms(lambda: predict_windowed(predictor, height, geom, path), args.runs)
        net_ms = median_cpu_ms(forward(1), args.runs)
        print(f"predict_windowed: {whole:.2f} ms; forward pass {net_ms:.2f} ms; the rest {whole - net_ms:.2f} ms")
        per_item = {b: median_cpu_ms(forward(b), args.runs) / b for b in args.batches}
        print("forward pass per map: " + ", ".join(f"batch {b}: {ms:.2f} ms" for b, ms in per_item.items()))
    if args.layers:
        print(f"{'layer':22s} {'type':16s} {'input':20s} {'NCHW ms':>8s} {'NHWC ms':>8s}")
        for name, kind, shape, a, b in layer_table(predictor.model, forward(1), args.runs):
            print(f"{name:22s} {kind:16s} {str(shape):20s} {a:8.3f} {b:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
