"""The team settings of ctramp-nav-eval's rows: (robots, comm range, link loss), one report section each.

Rows written before teams and radio settings existed carry none of the three fields; they are
read as the default setting of their experiment (two robots, no loss; goal reaching without a
radio model, exploration at the relay's 10 m range), which is what they ran.
"""
from __future__ import annotations

from ctramp_nav_eval.peer_radio import DEFAULT_COMM_RANGE_M
from ctramp_nav_eval.team import MIN_ROBOTS, setting_suffix

TeamKey = tuple  # (robots, comm_range_m or None, link_loss)


def default_team(experiment: str) -> TeamKey:
    return (MIN_ROBOTS, None if experiment == "goals" else DEFAULT_COMM_RANGE_M, 0.0)


def team_key(row: dict) -> TeamKey:
    robots, comm, loss = default_team(row["experiment"])
    return (int(row.get("robots", robots)), row.get("comm_range_m", comm), float(row.get("link_loss", loss)))


def team_keys(rows: list[dict], experiment: str) -> list[TeamKey]:
    """The settings these rows hold, the experiment's default first, then by robots, range, loss."""
    keys = {team_key(r) for r in rows if r["experiment"] == experiment}
    default = default_team(experiment)
    return sorted(keys, key=lambda k: (k != default, k[0], -1.0 if k[1] is None else k[1], k[2]))


def radio_title(key: TeamKey) -> str:
    """', comm range 5 m, link loss 0.2' (or ', no radio model (...), link loss 0')."""
    _, comm, loss = key
    link = "no radio model (the peer's whole trajectory)" if comm is None else f"comm range {comm:g} m"
    return f", {link}, link loss {loss:g}"


def team_title(key: TeamKey, experiment: str) -> str:
    """'' for the default setting (its section keeps its old title), else ', 3 robots, comm range
    5 m, link loss 0.2' (every part, so the sections of a sweep read alike)."""
    return "" if key == default_team(experiment) else f", {key[0]} robots{radio_title(key)}"


def team_name(key: TeamKey, experiment: str) -> str:
    """A file-name-safe name of the setting ('' for the default): summary keys and plot names."""
    return setting_suffix(experiment, *key).replace("/", "_")
