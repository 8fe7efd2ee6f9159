"""Team options of ctramp-nav-eval without a sim: what peers hear through the radio, option checks,
run keys, and a team that does not fit."""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_mapping.trajectory_recorder import TrajectoryRecorder
from ctramp_nav_eval import cli, units
from ctramp_nav_eval import goal_reaching
from ctramp_nav_eval.goal_reaching import GoalConfig
from ctramp_nav_eval.peer_radio import PeerRadio
from ctramp_nav_eval.team import TeamPlacementError, place_apart, team_starts
from ctramp_sim.terrain import Terrain

IDS = ["robot1", "robot2", "robot3"]
POSITIONS = [(0.0, 0.0), (7.0, 0.0), (30.0, 0.0)]   # robot 2 is 7 m from robot 1, robot 3 far from both


def _trajectory(x0: float, n: int = 20) -> TrajectoryRecorder:
    traj = TrajectoryRecorder(0.1)
    for k in range(n):
        traj.add(0.1 * k, x0 + 0.2 * k, 1.0, 0.0)
    return traj


def _radio(comm_range_m: float, link_loss: float = 0.0, ticks: int = 4) -> PeerRadio:
    radio = PeerRadio(IDS, comm_range_m, link_loss, seed=1_000_000)
    trajs = [_trajectory(x) for x, _ in POSITIONS]
    for k in range(ticks):
        radio.tick(0.5 * k, POSITIONS, trajs)
        radio.share_maps(0.5 * k, [np.full((4, 4), float(i)) for i in range(3)], map_bytes=100)
    return radio


def test_comm_range_decides_who_is_heard():
    short, long = _radio(5.0), _radio(20.0)
    assert short.points_heard("robot1") == 0 and short.maps_heard("robot1") == 0
    assert long.peers_heard("robot1") == 1 and long.points_heard("robot1") == 20   # robot 2 only
    assert long.maps_heard("robot1") == 1 and long.bytes_delivered["robot1"] > 0
    assert long.peers_heard("robot3") == 0                                          # 23 m and 30 m away
    heard = long.heard_trajectories("robot1")[0]                                    # robot 2 first: heard
    np.testing.assert_allclose(heard[:, 0], 7.0 + 0.2 * np.arange(20), rtol=1e-6)


def test_link_loss_one_hears_nothing_even_in_range():
    radio = _radio(40.0, link_loss=1.0)
    for rid in IDS:
        assert radio.points_heard(rid) == 0 and radio.maps_heard(rid) == 0 and radio.bytes_delivered[rid] == 0
    lossy = _radio(40.0, link_loss=0.5, ticks=12)    # an acknowledged link resends until it gets through
    assert lossy.points_heard("robot1") == 40


def test_peers_are_listed_most_recently_heard_first():
    radio = PeerRadio(IDS, 10.0)
    trajs = [_trajectory(x) for x, _ in POSITIONS]
    radio.tick(0.0, [(0, 0), (30, 0), (5, 0)], trajs)      # robot 3 heard at t = 0
    radio.tick(1.0, [(0, 0), (5, 0), (30, 0)], trajs)      # robot 2 at t = 1, robot 3 out of range
    assert radio.sources("robot1") == ["robot2", "robot3"]


@pytest.mark.parametrize("argv, option", [
    (["--robots", "5"], "--robots"), (["--robots", "1"], "--robots"),
    (["--comm-range", "0"], "--comm-range"), (["--comm-range", "5,-1"], "--comm-range"),
    (["--comm-range", "ten"], "--comm-range"), (["--comm-range", "inf"], "--comm-range"),
    (["--link-loss", "1.5"], "--link-loss"), (["--link-loss", "-0.1"], "--link-loss"),
    (["--link-loss", "nan"], "--link-loss"),
])
def test_out_of_range_team_options_exit_2_naming_them(argv, option, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.parse_args(argv)
    assert exc.value.code == 2
    assert option in capsys.readouterr().err


def test_default_keys_are_unchanged_and_every_setting_gets_its_own():
    keys = [u[0] for u in units.make_units(cli.parse_args(["--envs", "1"]))]
    assert keys == ["goals/default/1000000", "explore/default/1000000/nearest_frontier",
                    "explore/default/1000000/predicted", "explore/default/1000000/map_share", "goals/dense/1000000"]
    team = units.make_units(cli.parse_args(["--envs", "1", "--experiment", "goals", "--settings", "default",
                                            "--robots", "3", "--comm-range", "5,10,20", "--link-loss", "0.2"]))
    assert [u[0] for u in team] == [f"goals/default/1000000/robots3/range{r}/loss0.2" for r in (5, 10, 20)]
    assert [u[5] for u in team] == [(3, r, 0.2) for r in (5.0, 10.0, 20.0)]
    # goal reaching with two robots is gated only when a radio option is given
    assert units.make_units(cli.parse_args(["--envs", "1", "--experiment", "goals", "--settings", "default",
                                            "--link-loss", "0"]))[0][5] == (2, 10.0, 0.0)
    assert GoalConfig().link_range_m is None and GoalConfig(robots=3).link_range_m == 10.0


def _small_region(cells: int = 12) -> np.ndarray:
    region = np.zeros((256, 256), bool)
    region[100:100 + cells, 100:100 + cells] = True
    return region


def test_a_team_that_does_not_fit_raises_naming_seed_robots_and_area():
    res = 30.0 / 256
    with pytest.raises(TeamPlacementError, match=r"team of 4 robots in world seed 1000007: .*free area 2\.0 m\^2"):
        place_apart(_small_region(), 4, 8.0, np.random.default_rng(0), res, seed=1_000_007)
    with pytest.raises(TeamPlacementError, match="of 3 robots in world seed 5: the traversable region is too small"):
        place_apart(_small_region(8), 3, 8.0, np.random.default_rng(0), res, seed=5)
    starts = team_starts(_small_region(40), res, np.random.default_rng(0), (2.0, 4.0), 4, seed=1)
    assert starts.shape == (4, 3)
    d = np.hypot(*(starts[:, None, :2] - starts[None, :, :2]).transpose(2, 0, 1))
    assert (d[np.triu_indices(4, 1)] >= 1.0).all()


def test_cli_exits_2_saying_why_a_team_cannot_be_placed(monkeypatch, tmp_path, capsys):
    flat = Terrain.from_heights(np.zeros((256, 256), np.float32), 30.0 / 256)
    monkeypatch.setattr(goal_reaching, "make_environment", lambda seed, settings: (flat, _small_region()))
    monkeypatch.setattr(cli, "run_units", lambda fn, units, workers, on_ray=False: map(fn, units))
    rc = cli.main(["--experiment", "goals", "--settings", "default", "--envs", "1", "--robots", "4",
                   "--goal-timeout", "2", "--out", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "cannot place a team of 4 robots in world seed 1000000" in err and "free area 2.0 m^2" in err
    assert not (tmp_path / "runs.jsonl").exists() or "goals/default" not in (tmp_path / "runs.jsonl").read_text()
