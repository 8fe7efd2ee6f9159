"""ctramp-nav-eval: do predicted maps help robots? Goal reaching and team exploration, headless.

    ctramp-nav-eval --envs 30 --workers 2 --out results/navigation            # both experiments
    ctramp-nav-eval --experiment explore --envs 5 --out /tmp/nav               # one experiment
    ctramp-nav-eval --report-only --out results/navigation                     # rewrite the report

Environments are the unseen test seeds seed0, seed0 + 1, ... (>= 1,000,000, never used in
training); their worlds are generated from the seed, or come from terrain files (--terrain-dir)
or a world draw (--world-config), ctramp_nav_eval.environments. Settings: ``default``
(TerrainConfig's obstacle density 0.12) and ``dense`` (--dense-density, goal reaching only).
Teams of --robots 2..4; the radio's --comm-range (one setting per value of a comma list) and
--link-loss (ctramp_nav_eval.peer_radio) decide what each robot hears of its peers; each
non-default (robots, comm range, link loss) setting has run keys and report sections of its own.
Units run on a process pool (--workers) or as Ray tasks (--ray), with the same rows. Each finished
(experiment, setting, seed[, variant]) unit is appended to <out>/runs.jsonl at once, so an
interrupted run keeps its rows and a rerun skips what is there; the report (report.md, goals.json,
explore.json, PNG plots) is written at the end from every row in runs.jsonl. ctramp-select-default
runs its candidates (variants.Candidate) through the same units (``a.candidates``, run_pending).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ctramp_nav_eval.options import parse_args
from ctramp_nav_eval.runner import run_units
from ctramp_nav_eval.team import TeamPlacementError
from ctramp_nav_eval.units import make_units, run_unit, unit_keys

__all__ = ["main", "parse_args", "run_pending", "unit_keys"]   # select_default drives these


def run_pending(a: argparse.Namespace, runs: Path) -> int:
    """Every unit not yet in runs.jsonl, appended as it finishes; 2 when --ray cannot start, 130
    when interrupted (Ctrl-C: what finished is recorded, a rerun goes on from there)."""
    done = set()
    if runs.exists():
        done = {json.loads(line)["key"] for line in runs.read_text().splitlines() if line.strip()}
    todo = [u + (a,) for u in make_units(a) if u[0] not in done]
    for note in a.environments.notes:
        print(f"ctramp-nav-eval: note: {note}", file=sys.stderr)
    owns_ray = False
    if a.ray is not None and todo:
        from ctramp_datasets import ray_runner
        try:
            owns_ray = ray_runner.connect(a.ray, a.workers)
        except ray_runner.RayUnavailable as exc:
            print(f"ctramp-nav-eval: {exc}", file=sys.stderr)
            return 2
    from tqdm import tqdm
    recorded = 0
    try:
        with runs.open("a") as fh, tqdm(total=len(todo), desc="nav-eval", unit="run") as bar:
            for key, rows, wall, error in run_units(run_unit, todo, a.workers, on_ray=a.ray is not None):
                bar.update(1)
                if rows is None:   # a Ray task lost every time: not recorded, so a rerun retries it
                    tqdm.write(f"{key}: {error}; not recorded, rerun to retry")
                    continue
                if error.startswith(f"{TeamPlacementError.__name__}: "):   # the team never fits: stop, say why
                    tqdm.write(f"ctramp-nav-eval: error: {error.split(': ', 1)[1]}", file=sys.stderr)
                    return 2
                fh.write(json.dumps({"key": key, "wall_s": round(wall, 2), "error": error, "rows": rows}) + "\n")
                fh.flush()
                recorded += 1
                if error:
                    tqdm.write(f"{key}: {error}")
    except KeyboardInterrupt:   # the pool's workers ignore SIGINT; leaving the pool ends them
        print(f"ctramp-nav-eval: interrupted; {recorded} of {len(todo)} units recorded in {runs} this run, "
              "rerun the same command to go on", file=sys.stderr)
        return 130
    finally:
        if owns_ray:
            ray_runner.shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if not a.report_only and (rc := run_pending(a, a.out / "runs.jsonl")):
        return rc
    from ctramp_nav_eval.report import write_report
    write_report(a.out, {k: ",".join(v) if isinstance(v, tuple) else v for k, v in vars(a).items()
                         if k not in ("environments", "candidates")})
    return 0


if __name__ == "__main__":
    sys.exit(main())
