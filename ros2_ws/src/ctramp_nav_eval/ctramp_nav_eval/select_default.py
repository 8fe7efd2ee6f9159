"""ctramp-select-default: choose the shipped default prediction by what it does for robots, on validation seeds only.

    ctramp-select-default --candidates ros2_ws/src/ctramp_nav_eval/config/default_candidates.yaml \\
        --val-seed0 5000000 --envs 100 --workers 2 --out runs/select_default \\
        --offline-data data/dataset data/dataset_val60

Every candidate (a prediction, fill-rule overrides and navigator settings: ctramp_nav_eval.candidates)
drives ctramp-nav-eval's experiments in this process, through its units and runs.jsonl (rows in
<out>/closed_loop/runs.jsonl as units finish; a rerun skips the units there, a changed candidate
gets new ones): goal reaching at the default and the dense obstacle density, and two-robot
exploration, beside own / nearest_frontier and map_share, on the seeds --val-seed0 ..
--val-seed0 + --envs - 1, which must lie in the validation block 5,000,000-5,999,999
(ctramp_nav_eval.validation_seeds: a training, calibration or test seed exits 2). The offline
benchmark runs on the --offline-data validation sets (a dataset's val split, or a val set of the
held-out suite; test data exits 2: selection_offline). The rule (ctramp_nav_eval.selection)
ranks them; <out>/selection.md and selection.json hold the table, the winner and the sentence for
the model card. Nothing in models/ or the code changes: the lines that would ship the winner are
printed.
"""
from __future__ import annotations

import argparse
import datetime
import json
import platform
import shlex
import subprocess
import sys
from pathlib import Path

from ctramp_nav_eval.validation_seeds import VALIDATION_BLOCK, validation_seeds_problem

EPILOG = """examples:
  ctramp-select-default --candidates ros2_ws/src/ctramp_nav_eval/config/default_candidates.yaml \\
      --val-seed0 5000000 --envs 100 --workers 2 --out runs/select_default --offline-data data/dataset
  ctramp-select-default --candidates my_candidates.yaml --val-seed0 5000000 --envs 5 --out /tmp/sel \\
      --goal-timeout 30 --explore-seconds 60       # a quick look

Candidates file: ros2_ws/src/ctramp_nav_eval/ctramp_nav_eval/candidates.py; rule: selection.py;
docs: ros2_ws/src/ctramp_nav_eval/README.md."""


def build_parser() -> argparse.ArgumentParser:
    from ctramp_nav_eval.goal_reaching import GoalConfig
    from ctramp_nav_eval.team_exploration import ExploreConfig
    p = argparse.ArgumentParser(prog="ctramp-select-default", description=__doc__.split("\n\n")[0],
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--candidates", type=Path, required=True, metavar="FILE.yaml", help="the candidates file")
    p.add_argument("--val-seed0", type=int, default=VALIDATION_BLOCK[0],
                   help=f"first closed-loop seed, in the validation block {VALIDATION_BLOCK[0]:,}-"
                        f"{VALIDATION_BLOCK[1] - 1:,}")
    p.add_argument("--envs", type=int, default=30, help="environments per experiment and density")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--workers", type=int, default=1, help="processes for the closed-loop units")
    p.add_argument("--offline-data", type=Path, nargs="+", default=[], metavar="DIR",
                   help="validation datasets for the offline guards: a dataset with a val split, or a val set "
                        "of the held-out suite (e.g. data/ood/val_ridged/dataset)")
    p.add_argument("--offline-envs", type=int, default=200, help="environments per offline set (the first, sorted)")
    p.add_argument("--offline-samples-per-env", type=int, default=5)
    p.add_argument("--suite-config", type=Path, default=None,
                   help="the held-out suite file naming the val sets (default: ctramp_inference's ood_suite.yaml)")
    p.add_argument("--goal-timeout", type=float, default=GoalConfig.goal_timeout_s, help="[s] sim time per goal")
    p.add_argument("--explore-seconds", type=float, default=ExploreConfig.time_limit_s, help="[s] sim time limit")
    p.add_argument("--dense-density", type=float, default=0.2, help="obstacle density of the dense setting")
    return p


def _nav_eval_args(a: argparse.Namespace, candidates: tuple) -> argparse.Namespace:
    """ctramp-nav-eval's options for the closed loop: the baselines, the references and the candidates."""
    from ctramp_nav_eval import cli
    nav = cli.parse_args(["--seed0", str(a.val_seed0), "--envs", str(a.envs), "--workers", str(a.workers),
                          "--out", str(a.out / "closed_loop"), "--variants", "own,map_share",
                          "--dense-variants", "own,map_share", "--explore-variants", "nearest_frontier,map_share",
                          "--goal-timeout", str(a.goal_timeout), "--explore-seconds", str(a.explore_seconds),
                          "--dense-density", str(a.dense_density)], seeds_problem=validation_seeds_problem)
    nav.candidates = candidates
    return nav


def _rows(nav: argparse.Namespace) -> tuple[list[dict], list[str]]:
    """The rows and errors of this run's units only (runs.jsonl may hold other candidates' too)."""
    from ctramp_nav_eval import cli
    keys = set(cli.unit_keys(nav))
    rows, errors = [], []
    path = nav.out / "runs.jsonl"
    for line in path.read_text().splitlines() if path.exists() else []:
        unit = json.loads(line) if line.strip() else None
        if unit and unit["key"] in keys:
            rows += unit["rows"]
            if unit.get("error"):
                errors.append(f"{unit['key']}: {unit['error']}")
    return rows, errors


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cpu() -> str:
    info = Path("/proc/cpuinfo")
    lines = info.read_text().splitlines() if info.exists() else []
    return next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), platform.processor())


def _check(p: argparse.ArgumentParser, a: argparse.Namespace):
    """Every input checked before anything runs (exit 2 naming what is wrong): (candidates, offline sets)."""
    from ctramp_nav_eval.candidates import CandidateError, load_candidates
    from ctramp_nav_eval.selection_offline import OfflineDataError, resolve_sets
    from ctramp_nav_eval.variants import load_predictor
    for name in ("envs", "workers", "offline_envs", "offline_samples_per_env"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    if problem := validation_seeds_problem(a.val_seed0, a.envs):
        p.error(problem)
    try:
        candidates = load_candidates(a.candidates)
        sets = resolve_sets(a.offline_data, a.suite_config)
    except (CandidateError, OfflineDataError) as exc:
        p.error(str(exc))
    for c in candidates:
        if c.learned:
            try:
                load_predictor(c.model_dir, c.prediction, c.fill)
            except Exception as exc:  # a corrupt file or a config the overrides break: named, before hours of runs
                p.error(f"candidate {c.name!r}: {c.model_dir}/{c.prediction} does not load: {exc}")
    return candidates, sets


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    a = p.parse_args(argv)
    candidates, sets = _check(p, a)
    from ctramp_nav_eval import cli
    from ctramp_nav_eval.selection import rank_candidates
    from ctramp_nav_eval.selection_offline import OfflineDataError, offline_metrics
    from ctramp_nav_eval.selection_report import write_selection
    try:
        offline = offline_metrics(candidates, sets, a.offline_envs, a.offline_samples_per_env)
    except OfflineDataError as exc:
        print(f"ctramp-select-default: error: {exc}", file=sys.stderr)
        return 2
    nav = _nav_eval_args(a, candidates)
    nav.out.mkdir(parents=True, exist_ok=True)
    if rc := cli.run_pending(nav, nav.out / "runs.jsonl"):
        return rc
    rows, errors = _rows(nav)
    ranked = rank_candidates(rows, candidates, offline)
    argv_list = list(sys.argv[1:] if argv is None else argv)
    context = {"command": "ctramp-select-default " + shlex.join(argv_list),
               "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"), "commit": _commit(),
               "cpu": _cpu(), "seeds": f"{a.val_seed0:,}-{a.val_seed0 + a.envs - 1:,}", "envs": a.envs,
               "runs": str(nav.out / "runs.jsonl"), "n_candidates": len(candidates), "offline": offline,
               "offline_sets": [{"name": s.name, "what": s.what, "dataset": str(s.dataset), "split": s.split,
                                 "n_envs": min(len(set(s.seeds)), a.offline_envs)} for s in sets],
               "errors": errors}
    record = write_selection(a.out, ranked, {c.name: c for c in candidates}, context)
    print(f"selection: {a.out / 'selection.md'}")
    if record["winner"] is None:
        print("no candidate is eligible: the shipped default stays as it is")
        return 0
    print(f"winner: {record['winner']}")
    for line in record["changes"] or ["nothing to change: it is the shipped default already"]:
        print(f"  {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
