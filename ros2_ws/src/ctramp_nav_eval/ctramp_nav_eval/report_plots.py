"""ctramp-nav-eval's PNG plots: team coverage over time and time to goal, one per team setting.

The default team setting's files keep their names (coverage_over_time.png,
time_to_goal_<setting>.png); another setting's carry its name (team_report.team_name), e.g.
time_to_goal_default_robots3_range5.png.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ctramp_nav_eval.team_report import team_key, team_keys, team_name, team_title
from ctramp_nav_eval.variants import EXPLORE_VARIANTS, GOAL_VARIANTS


def coverage_at(r: dict, t_s: float) -> float:
    """Coverage at t_s (the last value holds after a run stopped at the coverage goal)."""
    times, cov = r["times_s"], r["coverage"]
    if not times:
        return math.nan
    k = int(np.searchsorted(times, t_s, side="right")) - 1
    return float(cov[max(k, 0)]) if times[-1] >= t_s or r["end"] == "coverage_goal" else math.nan


def _coverage_plot(plt, out: Path, ex: list[dict], name: str, title: str) -> str:
    fig, ax = plt.subplots(figsize=(6, 4))
    grid = np.arange(0, ex[0]["time_limit_s"] + 1, 2.0)
    for v in EXPLORE_VARIANTS:
        curves = np.array([[coverage_at(r, t) for t in grid] for r in ex if r["variant"] == v])
        if len(curves):
            ax.plot(grid, np.nanmedian(curves, axis=0), label=f"{v} (median, n={len(curves)})")
            ax.fill_between(grid, np.nanpercentile(curves, 25, axis=0), np.nanpercentile(curves, 75, axis=0),
                            alpha=0.2)
    ax.axhline(ex[0]["coverage_goal"], color="grey", lw=0.8, ls="--")
    ax.set(xlabel="sim time [s]", ylabel="team coverage of traversable area", title=title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    file = f"coverage_over_time{name}.png"
    fig.savefig(out / file, dpi=110)
    plt.close(fig)
    return file


def _goal_plot(plt, out: Path, gr: list[dict], setting: str, name: str, title: str) -> str:
    vs = [v for v in GOAL_VARIANTS if any(r["variant"] == v for r in gr)]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.boxplot([[r["time_censored_s"] for r in gr if r["variant"] == v] for v in vs], tick_labels=vs)
    ax.set(ylabel="time to goal [s] (failures at the limit)", title=title)
    fig.tight_layout()
    file = f"time_to_goal_{setting}{name}.png"
    fig.savefig(out / file, dpi=110)
    plt.close(fig)
    return file


def plots(out: Path, rows: list[dict]) -> list[str]:
    """Every plot of these rows; the file names written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    files = []
    for key in team_keys(rows, "explore"):
        ex = [r for r in rows if r["experiment"] == "explore" and team_key(r) == key]
        title = f"Team exploration{team_title(key, 'explore')} (IQR bands)"
        files.append(_coverage_plot(plt, out, ex, team_name(key, "explore"), title))
    for key in team_keys(rows, "goals"):
        for setting in sorted({r["setting"] for r in rows if r["experiment"] == "goals"}):
            gr = [r for r in rows if r["experiment"] == "goals" and r["setting"] == setting and team_key(r) == key]
            if gr:
                title = f"Goal reaching, {setting} density{team_title(key, 'goals')}"
                files.append(_goal_plot(plt, out, gr, setting, team_name(key, "goals"), title))
    return files
