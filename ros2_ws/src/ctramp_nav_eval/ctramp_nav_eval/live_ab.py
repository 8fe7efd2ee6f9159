"""The analysis of the live A/B check (benchmarks/live_ab.py): the running stack's team coverage
with and without the prediction, paired by seed (plain numpy, no rclpy).

- ``coverage_at(series, t_s)``: team coverage at a sim time from (sim time, coverage) samples;
- ``seed_row``: one seed's pair of runs and their difference (with - without);
- ``summarize``: median paired difference with its 95 % bootstrap CI (ctramp_nav_eval.report.median_ci),
  the Wilcoxon signed-rank p (ctramp_nav_eval.paired_stats) and the verdict: on how many seeds the
  difference has the sign of the offline exploration result (prediction-scored frontiers explore
  faster than nearest frontier, so +: more coverage with the prediction), and whether that is at
  least 7 in 10 of the seeds;
- ``time_to_coverage`` / ``time_summary``: the offline exploration experiment's own measure from the
  same runs, sim time until the team coverage first reached 80 %, paired the same way (the
  verdict stays on the coverage at --at-s, the read-out fixed before the runs);
- ``markdown``: the summary a user reads.

What --at-s counts from (``ALIGNS``): ``mapping``, the sim time from which every robot of the run
was mapping (each run its own), so both runs of a pair drive equally long however long their
start-up took (loading the model); ``clock``, the sim clock's start, start-up included. Results
written before the choice existed have no ``align`` and were read by the clock.

A run that failed (its stack died, its clock stalled) has no coverage: its seed has no difference,
is left out of the median and the test, and counts as not matching the expected sign.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ctramp_nav_eval.paired_stats import wilcoxon_p
from ctramp_nav_eval.report import median_ci

EXPECT_SIGNS = ("+", "-")
ALIGNS = ("mapping", "clock")
ALIGN_FROM = {"mapping": "after every robot was mapping", "clock": "from the sim clock's start"}
AGREE_TENTHS = 7          # the verdict wants the expected sign on >= 7 of every 10 seeds
COVERAGE_GOAL = 0.8       # the offline exploration experiment's goal (run_stack --task explore's default)
WITH, WITHOUT = "with_prediction", "without_prediction"


def coverage_at(series: Sequence[Sequence[float]], t_s: float) -> float:
    """Coverage at sim time t_s: that of the last sample stamped at or before t_s.

    NaN when the series says nothing about t_s: empty, first sample after t_s, or last sample
    before it (the run was not observed that long)."""
    if not len(series):
        return math.nan
    s = _by_time(series)
    if s[-1, 0] < t_s:
        return math.nan
    k = int(np.searchsorted(s[:, 0], t_s, side="right")) - 1
    return float(s[k, 1]) if k >= 0 else math.nan


def _by_time(series: Sequence[Sequence[float]]) -> np.ndarray:
    """(N, 2) (sim time, coverage) samples sorted by time (they arrive in message order)."""
    s = np.asarray(series, np.float64).reshape(-1, 2)
    return s[np.argsort(s[:, 0], kind="stable")]


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def seed_row(seed: int, with_run: dict, without_run: dict) -> dict:
    """One seed: both runs (each with 'coverage', None when it failed) and the difference."""
    a, b = with_run.get("coverage"), without_run.get("coverage")
    return {"seed": seed, WITH: with_run, WITHOUT: without_run,
            "difference": a - b if _finite(a) and _finite(b) else None}


def sign_matches(differences: Sequence[float | None], expect_sign: str) -> int:
    """How many differences have the expected sign (a zero or a missing one never does)."""
    if expect_sign not in EXPECT_SIGNS:
        raise ValueError(f"expect_sign must be one of {EXPECT_SIGNS}, got {expect_sign!r}")
    sign = 1.0 if expect_sign == "+" else -1.0
    return sum(1 for d in differences if _finite(d) and sign * d > 0.0)


def needed_matches(n_seeds: int) -> int:
    """Seeds that must have the expected sign: 7 of 10, in integers (0.7 * 10 is not 7 in floats)."""
    return (AGREE_TENTHS * n_seeds + 9) // 10


def summarize(rows: list[dict], expect_sign: str = "+") -> dict:
    """The paired summary over seed rows (seed_row)."""
    diffs = [r["difference"] for r in rows]
    ok = [d for d in diffs if _finite(d)]
    med, lo, hi, n = median_ci(ok)
    p = wilcoxon_p(ok) if ok else math.nan
    matches, needed = sign_matches(diffs, expect_sign), needed_matches(len(rows))
    return {"n_seeds": len(rows), "n_paired": n, "failed_seeds": [r["seed"] for r in rows if not _finite(r["difference"])],
            "median_difference": _json(med), "ci95": [_json(lo), _json(hi)], "wilcoxon_p": _json(p),
            "expect_sign": expect_sign, "sign_matches": matches, "needed": needed, "agrees": matches >= needed}


def time_to_coverage(run: dict, goal: float = COVERAGE_GOAL, align: str = "mapping") -> tuple[float | None, bool]:
    """(sim seconds of driving until the team coverage first reached goal, whether it did).

    Driving counts from the run's start per align (its robots all mapping, or the clock's start).
    A run that never reached the goal gets its whole observed driving time (censored, as the
    offline experiment censors at its time limit); a failed run (no coverage) gets None."""
    series = run.get("series") or []
    start = run.get("team_mapping_from_s") if align == "mapping" else 0.0
    if run.get("coverage") is None or not len(series) or not _finite(start):
        return None, False
    s = _by_time(series)
    hit = np.flatnonzero(s[:, 1] >= goal)
    if hit.size:
        return max(0.0, float(s[hit[0], 0]) - start), True
    end = run.get("read_at_s")
    return max(0.0, (float(end) if _finite(end) else float(s[-1, 0])) - start), False


def time_summary(rows: list[dict], align: str = "mapping", goal: float = COVERAGE_GOAL) -> dict:
    """Paired time to the coverage goal (with - without; < 0: the prediction got there sooner)."""
    pairs = [(time_to_coverage(r[WITH], goal, align), time_to_coverage(r[WITHOUT], goal, align)) for r in rows]
    diffs = [a[0] - b[0] for a, b in pairs if a[0] is not None and b[0] is not None]
    med, lo, hi, n = median_ci(diffs)
    return {"goal": goal, "n_paired": n, "median_difference_s": _json(med), "ci95_s": [_json(lo), _json(hi)],
            "wilcoxon_p": _json(wilcoxon_p(diffs)) if diffs else None,
            "sooner_with": sum(1 for d in diffs if d < 0.0),
            "reached_with": sum(1 for a, _ in pairs if a[1]), "reached_without": sum(1 for _, b in pairs if b[1])}


def _time_text(run: dict, goal: float, align: str) -> str:
    t, reached = time_to_coverage(run, goal, align)
    return "-" if t is None else (f"{t:.0f}" if reached else f">{t:.0f}")


def _json(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _pct(x: float | None, signed: bool = False) -> str:
    return "-" if x is None else (f"{100 * x:+.1f}" if signed else f"{100 * x:.1f}")


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def mapping_lag_s(rows: list[dict]) -> float | None:
    """Median over seeds of how much later (sim s) every robot was mapping with the prediction than without."""
    lags = [r[WITH]["team_mapping_from_s"] - r[WITHOUT]["team_mapping_from_s"] for r in rows
            if _finite(r[WITH].get("team_mapping_from_s")) and _finite(r[WITHOUT].get("team_mapping_from_s"))]
    return float(np.median(lags)) if lags else None


def read_time(at_s: float, align: str) -> str:
    """When the coverage is read, in words: 'at 150 s' or '150 s after every robot was mapping'."""
    if align not in ALIGNS:
        raise ValueError(f"align must be one of {ALIGNS}, got {align!r}")
    return f"at {at_s:g} s" if align == "clock" else f"{at_s:g} s after every robot was mapping"


def verdict_line(summary: dict, at_s: float, align: str = "clock") -> str:
    word = "higher" if summary["expect_sign"] == "+" else "lower"
    n, m, need = summary["n_seeds"], summary["sign_matches"], summary["needed"]
    failed = len(summary["failed_seeds"])
    return (f"Verdict: team coverage {read_time(at_s, align)} is {word} with the prediction on {m} of {n} seeds"
            + (f" ({failed} failed, counted as not matching)" if failed else "")
            + f"; the offline exploration result (prediction-scored frontiers explore faster than nearest "
            f"frontier) expects {summary['expect_sign']}; needed >= {need} of {n}: "
            + ("**agrees**" if summary["agrees"] else "**does not agree**"))


def _run_note(run: dict) -> str:
    return run.get("error") or run.get("note") or ""


def markdown(result: dict) -> str:
    """The report: what ran, the per-seed table, the paired summary and the verdict."""
    at_s, s, align = result["at_s"], result["summary"], result.get("align", "clock")
    when = f"at {at_s:g} s of sim time" if align == "clock" else f"{at_s:g} s of sim time after every robot was mapping"
    lines = [f"# Live A/B: team coverage {when}, with and without the prediction", "",
             f"`{result['command']}`", "",
             f"{result['robots']} robots, `run_stack.py --task explore`, seeds {result['seeds'][0]}..{result['seeds'][-1]} "
             f"(never used in training); commit {result['commit']}; CPU {result['cpu']}, {result['cores']} cores, "
             f"load average {result['load_start']:.1f} at the start. Without the prediction (`--no-inference`) the "
             "explorer scores frontiers as nearest frontier. Coverage: the team's, as run_stack's status line "
             "shows it (ctramp_stack.status), from the robots' /robotN/map. "
             + ("Read at each run's own time: its robots drive equally long, whatever their start-up took "
                "(`--align mapping`)." if align == "mapping" else
                "Read at the same sim time in both runs, start-up included (`--align clock`)."), "",
             "| seed | coverage with [%] | without [%] | difference [points] | RTF with / without | "
             "all robots mapping from [sim s] with / without | read at [sim s] with / without | "
             f"wall with / without [s] | time to {100 * COVERAGE_GOAL:.0f}% with / without [s] | note |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        a, b = r[WITH], r[WITHOUT]
        note = "; ".join(f"{k}: {_run_note(x)}" for k, x in (("with", a), ("without", b)) if _run_note(x))
        lines.append(f"| {r['seed']} | {_pct(a.get('coverage'))} | {_pct(b.get('coverage'))} | "
                     f"{_pct(r['difference'], signed=True)} | {_num(a.get('rtf'), '.2f')} / {_num(b.get('rtf'), '.2f')} | "
                     f"{_num(a.get('team_mapping_from_s'), '.1f')} / {_num(b.get('team_mapping_from_s'), '.1f')} | "
                     f"{_num(a.get('read_at_s'), '.1f')} / {_num(b.get('read_at_s'), '.1f')} | "
                     f"{_num(a.get('wall_s'), '.0f')} / {_num(b.get('wall_s'), '.0f')} | "
                     f"{_time_text(a, COVERAGE_GOAL, align)} / {_time_text(b, COVERAGE_GOAL, align)} | {note} |")
    lo, hi = s["ci95"]
    ci = f" [95% CI {_pct(lo, True)}, {_pct(hi, True)}]" if lo is not None else ""
    p = s["wilcoxon_p"]
    lines += ["", f"Median paired difference (with - without) over {s['n_paired']} seeds: "
              f"{_pct(s['median_difference'], True)} points{ci}; Wilcoxon signed-rank p "
              f"{'-' if p is None else f'{p:.2g}'}.", ""]
    slow = [f"{r['seed']} {k}" for r in result["rows"] for k, x in (("with", r[WITH]), ("without", r[WITHOUT]))
            if _finite(x.get("rtf")) and x["rtf"] < 0.9]
    if slow:
        lines += [f"Runs below RTF 0.9 ({', '.join(slow)}): the machine did not keep up, so predictions came "
                  "later in sim time there.", ""]
    lag = mapping_lag_s(result["rows"])
    if lag is not None and lag >= 1.0 and align == "clock":
        lines += [f"With the prediction the robots' first maps came a median {lag:.1f} s of sim time later: the "
                  "sim clock runs from the start, while the robots' processes also load the model. That head start "
                  "of the runs without it is part of the difference (`--align mapping` leaves it out).", ""]
    elif lag is not None and lag >= 1.0:
        lines += [f"With the prediction the robots' first maps came a median {lag:.1f} s of sim time later; the "
                  "coverage is read from each run's own start of mapping, so that does not count against it.", ""]
    ts = time_summary(result["rows"], align)
    if ts["n_paired"]:
        lo, hi = ts["ci95_s"]
        p = ts["wilcoxon_p"]
        lines += [f"Time to {100 * ts['goal']:.0f}% team coverage (the offline exploration experiment's measure, from "
                  "the same runs; a run that did not get there counts with its whole driving time, '>' in the "
                  f"table): sooner with the prediction on {ts['sooner_with']} of {ts['n_paired']} seeds; median "
                  f"paired difference {ts['median_difference_s']:+.1f} s"
                  + (f" [95% CI {lo:+.1f}, {hi:+.1f}]" if lo is not None else "")
                  + f"; Wilcoxon p {'-' if p is None else f'{p:.2g}'}; reached by {ts['reached_with']} with, "
                  f"{ts['reached_without']} without. The verdict reads the coverage at the time --at-s fixes.", ""]
    lines += [verdict_line(s, at_s, align), ""]
    return "\n".join(lines)
