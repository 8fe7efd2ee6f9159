"""ctramp-nav-eval's report: per-run JSON, a markdown summary with medians and 95% bootstrap CIs
over environments, paired differences against ``own`` / nearest frontier with their Wilcoxon
signed-rank p-values (ctramp_nav_eval.paired_stats), bytes, PNG plots (report_plots).

One section per team setting (robots, comm range, link loss; team_report), the default
setting's under the titles it always had. Goal tables add SPL (success weighted by path length):
the mean with its 95% bootstrap CI (SPL is usually reported as a mean), the mean paired
difference against ``own`` with its CI and Wilcoxon p. Goal rows pair by (seed, robot, goal).

Times of failed goals (and explorations that never reach the coverage goal) are censored at
the time limit, so a failure never looks fast; the success counts are given beside them.
"""
from __future__ import annotations

import json
import math
import platform
from pathlib import Path

import numpy as np

from ctramp_inference.metrics import mean_ci
from ctramp_nav_eval.environments import terrain_line
from ctramp_nav_eval.paired_stats import wilcoxon_p
from ctramp_nav_eval.team_exploration import time_to_coverage
from ctramp_nav_eval.report_plots import coverage_at as _coverage_at, plots
from ctramp_nav_eval.team_report import TeamKey, default_team, radio_title, team_key, team_keys, team_name, team_title
from ctramp_nav_eval.variants import EXPLORE_VARIANTS, GOAL_VARIANTS


def median_ci(values, level: float = 0.95, n_boot: int = 2000, seed: int = 0) -> tuple[float, float, float, int]:
    """Median and percentile-bootstrap CI, NaNs dropped -> (median, lo, hi, n)."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan, 0
    if v.size == 1:
        return float(v[0]), math.nan, math.nan, 1
    boots = np.median(v[np.random.default_rng(seed).integers(0, v.size, (n_boot, v.size))], axis=1)
    a = (1 - level) / 2
    return float(np.median(v)), float(np.quantile(boots, a)), float(np.quantile(boots, 1 - a)), int(v.size)


def _fmt(m: tuple, digits: int = 1) -> str:
    med, lo, hi, n = m
    if not math.isfinite(med):
        return "-"
    ci = f" [{lo:.{digits}f}, {hi:.{digits}f}]" if math.isfinite(lo) else ""
    return f"{med:.{digits}f}{ci}"


def _p_text(diff) -> str:
    """The Wilcoxon signed-rank p-value of paired differences, '-' when none is non-zero."""
    p = wilcoxon_p(diff)
    return "-" if not math.isfinite(p) else (f"{p:.2g}" if p >= 1e-4 else "< 1e-4")


def load_rows(out: Path) -> tuple[list[dict], list[str]]:
    rows, errors = [], []
    path = out / "runs.jsonl"
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                unit = json.loads(line)
                rows += unit["rows"]
                if unit.get("error"):
                    errors.append(f"{unit['key']}: {unit['error']}")
    return rows, errors


def _seed(r: dict) -> int:
    return r["seed"]


def _goal_unit(r: dict) -> tuple:
    """What pairs goal rows across variants: one robot's goal in one environment."""
    return r["seed"], r.get("robot", "robot1"), r.get("goal_index", 0)


def _paired(rows: list[dict], variants, key: str, unit=_seed) -> dict[str, dict]:
    """variant -> {unit: value} (a unit is a seed, or _goal_unit's), only units every variant has;
    a value the rows lack (rows from before it was recorded) is NaN."""
    by = {v: {unit(r): math.nan if r.get(key) is None else r[key] for r in rows if r["variant"] == v}
          for v in variants}
    common = set.intersection(*(set(d) for d in by.values())) if by else set()
    return {v: {s: d[s] for s in sorted(common)} for v, d in by.items()}


def _unknown_cost(rows: list[dict]) -> str:
    """The navigator's unknown_cost of these rows ('not recorded' for rows from before it was)."""
    costs = sorted({r.get("unknown_cost") for r in rows}, key=lambda c: -1.0 if c is None else c)
    return ", ".join("not recorded" if c is None else f"{c:g}" for c in costs) or "?"


def goal_section(rows: list[dict], setting: str, timeout_s: float,
                 team: TeamKey | None = None) -> tuple[list[str], dict]:
    """One setting's goal table; team: the rows' (robots, comm range, link loss), the default if None."""
    team = team or default_team("goals")
    rows = [r for r in rows if r["experiment"] == "goals" and r["setting"] == setting and team_key(r) == team]
    variants = [v for v in GOAL_VARIANTS if any(r["variant"] == v for r in rows)]
    if "own" not in variants:
        return [], {}
    t = _paired(rows, variants, "time_censored_s", _goal_unit)
    spl = _paired(rows, variants, "spl", _goal_unit)
    seeds = sorted(t["own"])
    n_envs = len({u[0] for u in seeds})
    goals = "1 goal each" if len(seeds) == n_envs else f"{len(seeds)} goals (one per robot)"
    lines = [f"### Goal reaching, {setting} obstacle density "
             f"({rows[0]['density'] if rows else '?'}){team_title(team, 'goals')}, {n_envs} environments, {goals}", "",
             f"Time to goal censored at {timeout_s:.0f} s for failures; navigator unknown_cost "
             f"{_unknown_cost(rows)}. Medians [95% bootstrap CI over environments]; Wilcoxon signed-rank p "
             "of the paired differences. SPL (success weighted by the ground-truth shortest path over the "
             "path driven): means [95% bootstrap CI].", "",
             "| variant | success | time to goal [s] | paired diff vs own [s] | Wilcoxon p | gain vs own | path [m] | "
             "replans | recoveries | collisions (total) | bytes (median) | SPL (mean) | paired SPL diff vs own "
             "(mean) | SPL Wilcoxon p |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    summary = {}
    sel = {v: [r for r in rows if r["variant"] == v and _goal_unit(r) in t["own"]] for v in variants}
    own_med = float(np.median([t["own"][s] for s in seeds])) if seeds else math.nan
    for v in variants:
        vals = [t[v][s] for s in seeds]
        diff = [t[v][s] - t["own"][s] for s in seeds]
        med = float(np.median(vals)) if vals else math.nan
        gain = 1.0 - med / own_med if own_med > 0 else math.nan
        rs = sel[v]
        succ = sum(r["success"] for r in rs)
        spl_vals = [spl[v][s] for s in seeds]
        spl_diff = [spl[v][s] - spl["own"][s] for s in seeds]
        diff_ci = median_ci(diff)   # (median, lo, hi, n): one bootstrap for the summary and the table
        summary[v] = {"n": len(rs), "success": succ, "median_time_s": med, "gain_vs_own": gain,
                      "collisions": sum(r["collisions"] for r in rs),
                      "bytes_median": float(np.median([r["bytes"] for r in rs])) if rs else math.nan,
                      "median_diff_s": diff_ci[0], "median_diff_ci_s": diff_ci[1:3],
                      "spl_mean": mean_ci(spl_vals)[0],
                      "spl_diff_mean": mean_ci(spl_diff)[0]}
        lines.append(f"| {v} | {succ}/{len(rs)} | {_fmt(median_ci(vals))} | {_fmt(diff_ci)} | "
                     f"{_p_text(diff)} | {100 * gain:+.1f}% | {_fmt(median_ci([r['path_m'] for r in rs]))} | "
                     f"{_fmt(median_ci([r['replans'] for r in rs]), 0)} | {_fmt(mean_ci([r['recoveries'] for r in rs]), 2)} (mean) | "
                     f"{summary[v]['collisions']} | {summary[v]['bytes_median']:.0f} | {_fmt(mean_ci(spl_vals), 3)} | "
                     f"{_fmt(mean_ci(spl_diff), 3)} | {_p_text(spl_diff)} |")
    crossing = [r["crossing_cells"] > 0 for r in sel["own"]]
    who = ("robot 1", "robot 2") if team[0] == 2 else ("the robot", "its peers")
    lines += ["", f"Goals whose straight line from {who[0]} crosses obstacles {who[1]} saw: "
              f"{sum(crossing)}/{len(crossing)}.", ""]
    return lines + _goal_targets(summary, team[0]), summary


# Acceptance targets (docs/targets.md): the share of map sharing's gain over own that the default
# must recover in goal reaching (teams of four: GOAL_SHARE_TEAM4), and in exploration with the
# margin over nearest frontier (MapEx's 25 %).
GOAL_SHARE, GOAL_SHARE_TEAM4 = 0.7, 0.6
EXPLORE_SHARE, EXPLORE_MARGIN = 0.7, 0.25


def _goal_targets(s: dict, robots: int = 2) -> list[str]:
    if "map_share" not in s or "default" not in s:
        return []
    ceiling, gain = s["map_share"]["gain_vs_own"], s["default"]["gain_vs_own"]
    rec = gain / ceiling if ceiling > 0 else math.nan
    d, o, m = s["default"], s["own"], s["map_share"]
    share = GOAL_SHARE_TEAM4 if robots >= 4 else GOAL_SHARE
    lo, hi = d.get("median_diff_ci_s", (math.nan, math.nan))
    checks = [
        (f"ceiling: map_share gains {100 * ceiling:+.1f}% in median time over own", None),
        (f"default recovers >= {100 * share:.0f}% of map_share's gain: {100 * rec:.0f}%",
         rec >= share if math.isfinite(rec) else False),
        (f"paired median difference from own < 0 with its 95% CI excluding 0: {d['median_diff_s']:+.1f} s "
         f"[{lo:.1f}, {hi:.1f}]", bool(math.isfinite(hi) and hi < 0.0)),
        (f"no more collisions than own: {d['collisions']} vs {o['collisions']}", d["collisions"] <= o["collisions"]),
        (f"no lower success rate than own: {d['success']}/{d['n']} vs {o['success']}/{o['n']}",
         d["success"] / max(d["n"], 1) >= o["success"] / max(o["n"], 1)),
        (f"<= 1/20 of map sharing's bytes: {d['bytes_median']:.0f} vs {m['bytes_median']:.0f} "
         f"({d['bytes_median'] / max(m['bytes_median'], 1):.4f})", d["bytes_median"] <= m["bytes_median"] / 20),
    ]
    if math.isfinite(d["spl_mean"]) and math.isfinite(o["spl_mean"]):
        checks.append((f"SPL >= own's + 0.05 (means): {d['spl_mean']:.3f} vs {o['spl_mean']:.3f} "
                       f"(paired {d['spl_diff_mean']:+.3f})", d["spl_mean"] >= o["spl_mean"] + 0.05))
    if ceiling >= 0.2:
        checks.append((f"map_share gains >= 20% here, so default must gain >= 12.4%: {100 * gain:+.1f}%", gain >= 0.124))
    out = ["Targets:"]
    for text, ok in checks:
        out.append(f"- {text}" + ("" if ok is None else (" -- **met**" if ok else " -- **missed**")))
    return out + [""]


def explore_section(rows: list[dict], team: TeamKey | None = None) -> tuple[list[str], dict]:
    """One team setting's exploration table (the default setting if team is None)."""
    team = team or default_team("explore")
    rows = [r for r in rows if r["experiment"] == "explore" and team_key(r) == team]
    variants = [v for v in EXPLORE_VARIANTS if any(r["variant"] == v for r in rows)]
    if "nearest_frontier" not in variants:
        return [], {}
    limit = rows[0]["time_limit_s"]
    goal = rows[0]["coverage_goal"]
    for r in rows:
        t = r["time_to_goal_s"]
        r["t_goal_censored"] = t if t is not None else limit
    t = _paired(rows, variants, "t_goal_censored")
    seeds = sorted(t["nearest_frontier"])
    base = float(np.median([t["nearest_frontier"][s] for s in seeds])) if seeds else math.nan
    radio = "" if team == default_team("explore") else radio_title(team)
    lines = [f"### Team exploration, {team[0]} robots{radio}, {len(seeds)} environments", "",
             f"Time to {100 * goal:.0f}% (and 60%) team coverage of the traversable area, censored at the "
             f"{limit:.0f} s limit; navigator unknown_cost {_unknown_cost(rows)}. Medians [95% bootstrap CI "
             f"over environments]; Wilcoxon signed-rank p of the paired differences. Runs stop at the "
             "coverage goal.", "",
             f"| variant | reached {100 * goal:.0f}% | time to {100 * goal:.0f}% [s] | paired diff vs nearest [s] | "
             "Wilcoxon p | gain vs nearest | time to 60% [s] | coverage at 60 s | frontiers reached | collisions | "
             "bytes (median) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    summary = {}
    for v in variants:
        rs = [r for r in rows if r["variant"] == v and r["seed"] in t["nearest_frontier"]]
        vals = [t[v][s] for s in seeds]
        diff = [t[v][s] - t["nearest_frontier"][s] for s in seeds]
        med = float(np.median(vals)) if vals else math.nan
        gain = 1.0 - med / base if base > 0 else math.nan
        cov60 = [_coverage_at(r, 60.0) for r in rs]
        t60 = [_censored(time_to_coverage(r["times_s"], r["coverage"], 0.6), limit) for r in rs]
        summary[v] = {"n": len(rs), "reached": sum(r["time_to_goal_s"] is not None for r in rs),
                      "median_time_s": med, "gain_vs_nearest": gain,
                      "bytes_median": float(np.median([r["bytes"] for r in rs])) if rs else math.nan}
        lines.append(f"| {v} | {summary[v]['reached']}/{len(rs)} | {_fmt(median_ci(vals))} | {_fmt(median_ci(diff))} | "
                     f"{_p_text(diff)} | {100 * gain:+.1f}% | {_fmt(median_ci(t60))} | {_fmt(median_ci(cov60), 3)} | "
                     f"{_fmt(median_ci([sum(r['frontiers_reached']) for r in rs]), 0)} | "
                     f"{sum(r['collisions'] for r in rs)} | {summary[v]['bytes_median']:.0f} |")
    lines.append("")
    if "predicted" in summary:
        g = summary["predicted"]["gain_vs_nearest"]
        ms = summary.get("map_share", {}).get("gain_vs_nearest", math.nan)
        rec = g / ms if ms and ms > 0 else math.nan
        lines += ["Targets:",
                  f"- prediction-scored frontiers reach the coverage goal >= {100 * EXPLORE_MARGIN:.0f}% sooner than "
                  f"nearest frontier: {100 * g:+.1f}%" + (" -- **met**" if g >= EXPLORE_MARGIN else " -- **missed**")]
        if math.isfinite(ms):
            ok = math.isfinite(rec) and rec >= EXPLORE_SHARE
            lines.append(f"- and recover >= {100 * EXPLORE_SHARE:.0f}% of map sharing's gain ({100 * ms:+.1f}%): "
                         + (f"{100 * rec:.0f}%" if math.isfinite(rec) else "undefined (map sharing gains nothing)")
                         + (" -- **met**" if ok else " -- **missed**"))
        lines.append("")
    return lines, summary


def _censored(t: float, limit: float) -> float:
    return limit if not math.isfinite(t) else t


def write_report(out: Path, args: dict) -> None:
    out = Path(out)
    rows, errors = load_rows(out)
    goals = [r for r in rows if r["experiment"] == "goals"]
    explore = [r for r in rows if r["experiment"] == "explore"]
    (out / "goals.json").write_text(json.dumps(goals, indent=1))
    (out / "explore.json").write_text(json.dumps(explore, indent=1))
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else ""
    lines = ["# Navigation and exploration with predicted maps", "",
             "Generated by `ctramp-nav-eval` (ros2_ws/src/ctramp_nav_eval); per-run rows in goals.json and "
             f"explore.json. CPU: {cpu}. Arguments: `{json.dumps({k: str(v) for k, v in args.items()})}`.", "",
             terrain_line(rows), ""]
    summaries = {}
    for team in team_keys(goals, "goals"):   # the default team setting first, with today's section titles
        for setting in ("default", "dense"):
            sec, summ = goal_section(goals, setting, float(args.get("goal_timeout", 40.0)), team)
            lines += sec
            summaries[f"goals_{setting}{team_name(team, 'goals')}"] = summ
    for team in team_keys(explore, "explore"):
        sec, summ = explore_section(explore, team)
        lines += sec
        summaries[f"explore{team_name(team, 'explore')}"] = summ
    files = plots(out, rows)
    lines += ["Plots: " + ", ".join(f"[{f}]({f})" for f in files), ""]
    if errors:
        lines += ["Runs that failed:", ""] + [f"- {e}" for e in errors] + [""]
    (out / "summary.json").write_text(json.dumps(summaries, indent=1, default=float))
    (out / "report.md").write_text("\n".join(lines) + "\n")
