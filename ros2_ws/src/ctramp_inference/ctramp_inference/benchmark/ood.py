"""ctramp-benchmark --suite ood: the offline benchmark on each held-out world and sensor set.

    ctramp-benchmark --suite ood --model-dir models --out runs/ood            # config/ood_suite.yaml
    ctramp-benchmark --suite ood --suite-config my_suite.yaml --methods vae_cl --out runs/ood
    ctramp-benchmark --suite ood --require-all --train-data data/dataset_mix --out runs/ood

Each set of the suite file (suite.py) whose dataset exists runs the benchmark core in this process
(core.run, the same samples and statistics as ctramp-benchmark --data): the default method
(``--default-method``, else the one the stack loads), the nearest fill of exactly its cells
(``nearest_same_cells``), and any ``--methods``. Each set's full report goes to
``<out>/sets/<name>/``; ``<out>/ood.md`` and ``ood.json`` hold one table per role (val, test) and
axis (terrain family, obstacles, sensor) and the held-out targets (suite.OOD_TARGETS) of every set.
A set without a dataset is reported as "not generated" with the commands that make it, or, with
``--require-all``, stops the run (exit 2) naming it. Exit 2 also for a bad suite file or a default
model that cannot run; exit 1 when a dataset is there but unusable (wrong split, seeds outside the
set's, seeds the models were trained on), after the report is written.
"""
from __future__ import annotations

import dataclasses

import sys
from pathlib import Path
from typing import Any, Callable

from ctramp_common.constants import DEFAULT_PREDICTION_METHOD
from ctramp_inference.benchmark import ood_report
from ctramp_inference.benchmark.analysis import mean_curves, same_cells_comparison, summarize, target_check
from ctramp_inference.benchmark.core import (Method, build_methods, check_unseen, leaked_into, load_manifest,
                                             missing_split, run, select_samples, unusable_methods)
from ctramp_inference.benchmark.suite import (DEFAULT_SUITE, SetOutcome, SuiteError, SuiteSet, draw_mismatch,
                                              load_suite, ood_targets, world_draw_summary)


def evaluate_set(s: SuiteSet, args: Any, methods_for: Callable[[float], dict[str, Method]], default: str,
                 out: Path, command: str) -> SetOutcome:
    """One set through the benchmark core; its full report in ``out/sets/<name>/``."""
    if not (s.dataset / "manifest.json").is_file():
        return SetOutcome(s, "not generated", f"no {s.dataset}/manifest.json")
    manifest = load_manifest(s.dataset)
    problem = missing_split(s.dataset, manifest, s.split)
    try:
        seeds = [] if problem else check_unseen(manifest, s.split)
    except ValueError as exc:
        problem = f"{s.dataset}: {exc}"
    outside = sorted(x for x in seeds if not s.seeds[0] <= x < s.seeds[1])
    if not problem and outside:
        problem = (f"{s.dataset}: {len(outside)} {s.split} seeds ({outside[0]}, ...) are outside the set's "
                   f"seeds {s.seeds_text}: not the dataset the suite describes")
    if not problem:
        problem = leaked_into(seeds, args.train_data, s.split)
    samples = [] if problem else select_samples(s.dataset, manifest, s.split, args.n_envs,
                                                args.samples_per_env, args.seed)
    if not problem and not samples:
        problem = f"{s.dataset}: no {s.split} triplets"
    if problem:
        return SetOutcome(s, "error", problem)
    size_m = float(manifest.get("size_m", 30.0))
    methods = methods_for(size_m)
    result = run(samples, methods, size_m, n_panels=args.n_panels)
    summary = summarize(result, seed=args.seed)
    envs = sorted({x.env_seed for x in samples})
    draws = world_draw_summary(manifest, envs)
    paired = same_cells_comparison(result, args.seed)
    set_dir = out / "sets" / s.name
    from ctramp_inference.benchmark import report   # matplotlib: only once a set runs
    check = target_check(result, summary, default, seed=args.seed)
    report.write_offline_report(set_dir, result, summary, mean_curves(result), check,
                                command=f"{command}  # set {s.name}", dataset=str(s.dataset), split=s.split,
                                split_seeds=seeds, manifest=manifest, size_m=size_m, seed=args.seed)
    return SetOutcome(s, "ok", env_seeds=envs, draws=draws, mismatch=draw_mismatch(s.world_config, draws),
                      methods=methods, references=dict(result.references), summary=summary, paired=paired,
                      targets=ood_targets(summary, paired, default), report=str(set_dir / "benchmark.md"))


def _fail(message: str) -> int:
    print(f"ctramp-benchmark: {message}", file=sys.stderr)
    return 2


def run_suite(args: Any, command: str) -> int:
    """``ctramp-benchmark --suite ood``: every set, then ood.md and ood.json in ``args.out``."""
    if args.data is not None or args.live_bag is not None:
        return _fail("--suite runs the datasets of its suite file: leave out --data and --live-bag")
    for name, v in (("--n-envs", args.n_envs), ("--samples-per-env", args.samples_per_env)):
        if v < 1:
            return _fail(f"{name} must be >= 1 (got {v})")
    suite_path = args.suite_config or DEFAULT_SUITE
    try:
        suite = load_suite(suite_path)
    except SuiteError as exc:
        return _fail(str(exc))
    roles = [r.strip() for r in str(getattr(args, "roles", "val,test")).split(",") if r.strip()]
    if not roles or set(roles) - {"val", "test"}:
        return _fail(f"--roles must be a comma list of val, test (got {getattr(args, 'roles', '')!r})")
    suite = dataclasses.replace(suite, sets=tuple(s for s in suite.sets if s.role in roles))
    if not suite.sets:
        return _fail(f"{suite_path}: no set has the role {' or '.join(roles)}")
    missing = [s for s in suite.sets if not (s.dataset / "manifest.json").is_file()]
    if missing and args.require_all:
        s = missing[0]
        return _fail(f"--require-all: set {s.name!r} is not generated (no {s.dataset}/manifest.json); make it "
                     f"with: {' && '.join(s.make_commands())}"
                     + (f" (also not generated: {', '.join(m.name for m in missing[1:])})" if missing[1:] else ""))
    default = args.default_method or DEFAULT_PREDICTION_METHOD
    names = [default] + [m for m in (args.methods or []) if m != default]
    model_dir = args.model_dir if args.model_dir is not None else Path("models")
    built: dict[float, dict[str, Method]] = {}

    def methods_for(size_m: float) -> dict[str, Method]:
        if size_m not in built:
            built[size_m] = build_methods(names, model_dir, size_m)
        return built[size_m]

    if len(missing) < len(suite.sets):   # the models are checked once, before any set runs
        first = next(s for s in suite.sets if s not in missing)
        methods = methods_for(float(load_manifest(first.dataset).get("size_m", 30.0)))
        for m in methods.values():
            print(f"{m.name:16s} {m.status:8s} {m.detail}")
        problem = unusable_methods(methods, model_dir)
        if problem and not args.allow_missing:
            return _fail(f"{problem}; pass --allow-missing to report them as missing")
    args.out.mkdir(parents=True, exist_ok=True)
    outcomes = []
    for s in suite.sets:
        outcome = evaluate_set(s, args, methods_for, default, args.out, command)
        outcomes.append(outcome)
        verdict = ("PASS" if outcome.targets["passed"] else "FAIL") if outcome.targets else ""
        print(f"{s.name:20s} {s.role:4s} {outcome.status:13s} {verdict} {outcome.detail or outcome.mismatch}")
    paths = ood_report.write_ood_report(args.out, outcomes, command=command, suite_path=suite.path,
                                        model_dir=model_dir, default=default, names=names)
    print(f"report: {paths[0]}")
    errors = [o for o in outcomes if o.status == "error"]
    for o in errors:
        print(f"ctramp-benchmark: set {o.set.name!r}: {o.detail}", file=sys.stderr)
    return 1 if errors else 0
