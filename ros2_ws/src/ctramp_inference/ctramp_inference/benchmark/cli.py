"""Offline benchmark: learned predictors vs non-learned references on unseen test environments.

Runnable commands (the unseen test split is its own dataset, data/dataset_test, built by
tools/reproduce_models.sh; data/dataset holds train and val only)::

    ctramp-benchmark --data data/dataset_test --split test --train-data data/dataset \
        --model-dir models --n-envs 200                                 # -> runs/benchmark/
    ctramp-benchmark --data data/dataset_test --methods corridor nearest telea oracle --out runs/refs
    ctramp-benchmark --data data/dataset --split val --model-dir models --n-envs 10 --out runs/val
    ctramp-benchmark --live-bag bags/live_run --out runs/benchmark      # live section only (appended)
    ctramp-benchmark --suite ood --model-dir models --out runs/ood       # held-out worlds and sensors (docs/ood.md)

The committed reports in results/ are only rewritten when asked: ``--out results``. A requested
method without weights, a --model-dir that does not exist or holds models for another map size,
and a dataset without the requested split are errors (exit 2; the message names the splits the
dataset has and a sibling dataset that has the split); ``--allow-missing`` reports missing
methods as "missing" rows instead.

Every learned method M also gets a ``nearest_same_cells[M]`` row: the nearest-known-height fill
kept only on the cells M predicted for the same sample (no extra network call), so M's heights,
obstacles and accuracy are compared with a plain fill of exactly those cells; the pair's terrain MAE
on the cells both call ground (terrain_mae_both_ground_m) is over one set of cells for both rows. The report checks
the acceptance targets (docs/targets.md) for ``--default-method`` (fill_residual when it ran, else
vae_cl).

Every method sees the same test-split triplets (``--samples-per-env`` per environment, picked with
``--seed``); environments are the first ``--n-envs`` test seeds of the manifest in sorted order, and
the run refuses test seeds that also appear in the train or val split. Metrics are averaged per
environment first, then reported as mean and 95% bootstrap interval over environments. Nothing
here is tuned: baseline parameters are the defaults in ``ctramp_inference.baselines``.
"""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Optional, Sequence

from ctramp_inference.benchmark.analysis import (NON_LEARNED_REFERENCES, mean_curves, per_env,  # noqa: F401
                                                  same_cells_name, summarize, target_check)
from ctramp_inference.benchmark.core import (ALL_METHODS, LEARNED_METHODS, BenchmarkResult, Method,  # noqa: F401
                                              Sample, build_methods, check_unseen, datasets_with_split,
                                              leaked_into, load_manifest, missing_split, run, select_samples,
                                              unusable_methods)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ctramp-benchmark", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, help="dataset directory with manifest.json")
    p.add_argument("--split", default="test")
    p.add_argument("--model-dir", type=Path, default=None)
    p.add_argument("--train-data", type=Path, nargs="*", default=[],
                   help="datasets the models were trained on: fail if any test seed is in them")
    p.add_argument("--n-envs", type=int, default=200)
    p.add_argument("--samples-per-env", type=int, default=1)
    p.add_argument("--methods", nargs="+", default=None, choices=ALL_METHODS,
                   help="default: all; with --suite: methods to run beside the default and its same-cells nearest")
    p.add_argument("--out", type=Path, default=Path("runs/benchmark"),
                   help="report directory (results/ holds the committed reports: name it to update them)")
    p.add_argument("--allow-missing", action="store_true",
                   help="report requested methods without weights as 'missing' instead of failing")
    p.add_argument("--seed", type=int, default=0, help="sample choice and bootstrap seed")
    p.add_argument("--n-panels", type=int, default=3, help="sample panels to draw")
    p.add_argument("--default-method", choices=LEARNED_METHODS, default=None,
                   help="the model the target check is about (default: fill_residual if it ran, else vae_cl)")
    p.add_argument("--no-worse-tol", type=float, default=0.0,
                   help="tolerance of the target 'curve on or above vae's' (accuracy units)")
    p.add_argument("--live-bag", type=Path, default=None,
                   help="recorded live run: append per-robot metrics over time to the report")
    p.add_argument("--suite", choices=("ood",), default=None,
                   help="run a suite of datasets instead of --data: 'ood' = the held-out worlds and sensors "
                        "(ood.md and ood.json in --out; --model-dir defaults to models)")
    p.add_argument("--suite-config", type=Path, default=None,
                   help="the suite file (default: ros2_ws/src/ctramp_inference/config/ood_suite.yaml)")
    p.add_argument("--roles", default="val,test",
                   help="with --suite: the roles of the sets to run, a comma list of val, test (design choices "
                        "run --roles val only)")
    p.add_argument("--require-all", action="store_true",
                   help="with --suite: exit 2 when a set's dataset is not generated (default: reported)")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    argv_list = list(sys.argv[1:] if argv is None else argv)
    command = "ctramp-benchmark " + " ".join(shlex.quote(a) for a in argv_list)
    if args.suite is not None:
        from ctramp_inference.benchmark import ood
        return ood.run_suite(args, command)
    if args.data is None and args.live_bag is None:
        print("ctramp-benchmark: give --data and/or --live-bag", file=sys.stderr)
        return 2
    for name, v in (("--n-envs", args.n_envs), ("--samples-per-env", args.samples_per_env)):
        if v < 1:
            print(f"ctramp-benchmark: {name} must be >= 1 (got {v})", file=sys.stderr)
            return 2
    from ctramp_inference.benchmark import report
    if args.data is not None:
        try:
            manifest = load_manifest(args.data)
            split_error = missing_split(args.data, manifest, args.split)
            if split_error:
                print(f"ctramp-benchmark: {split_error}", file=sys.stderr)
                return 2
            split_seeds = check_unseen(manifest, args.split)
            leak = leaked_into(split_seeds, args.train_data, args.split)
            if leak:
                raise ValueError(leak)
            samples = select_samples(args.data, manifest, args.split, args.n_envs,
                                     args.samples_per_env, args.seed)
        except FileNotFoundError as exc:
            print(f"ctramp-benchmark: {exc}", file=sys.stderr)
            return 2
        except (ValueError, KeyError) as exc:
            print(f"ctramp-benchmark: {exc}", file=sys.stderr)
            return 1
        if not samples:
            print(f"ctramp-benchmark: no {args.split} triplets in {args.data}", file=sys.stderr)
            return 1
        methods = build_methods(args.methods or list(ALL_METHODS), args.model_dir,
                                float(manifest.get("size_m", 30.0)))
        for m in methods.values():
            print(f"{m.name:16s} {m.status:8s} {m.detail}")
        problem = unusable_methods(methods, args.model_dir)
        if problem and not args.allow_missing:
            print(f"ctramp-benchmark: {problem}; pass --allow-missing to report them as missing", file=sys.stderr)
            return 2
        args.out.mkdir(parents=True, exist_ok=True)
        result = run(samples, methods, float(manifest.get("size_m", 30.0)), n_panels=args.n_panels)
        summary = summarize(result, seed=args.seed)
        check = target_check(result, summary, args.default_method, args.no_worse_tol, seed=args.seed)
        report.write_offline_report(args.out, result, summary, mean_curves(result), check,
                                    command=command, dataset=str(args.data), split=args.split,
                                    split_seeds=split_seeds, manifest=manifest,
                                    size_m=float(manifest.get("size_m", 30.0)), seed=args.seed)
        print(f"target check ({check['default_method']}): {'PASS' if check['passed'] else 'FAIL'} "
              f"({check['reason']})")
    if args.live_bag is not None:
        from ctramp_inference.benchmark import live
        try:
            series = live.live_metrics(live.read_live_bag(args.live_bag))
        except (FileNotFoundError, ValueError) as exc:
            print(f"ctramp-benchmark: live bag {args.live_bag}: {exc}", file=sys.stderr)
            return 1
        args.out.mkdir(parents=True, exist_ok=True)
        live.write_live_section(args.out, series, bag=str(args.live_bag), command=command)
    print(f"report: {args.out / 'benchmark.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
