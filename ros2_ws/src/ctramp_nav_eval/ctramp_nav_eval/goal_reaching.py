"""Goal reaching: robots 2..N drive first; then robots are sent to places a peer has been and
they have not seen, once per variant, each time from the same starts and the same maps.

Phase A (ctramp_nav_eval.goal_phase_a): robot 1 stands at its start and scans; robots 2..N
each drive their own route for ``phase_a_s``. Goals: points of peers' trajectories that the
robot has not observed, at least ``goal_min_dist_m`` from its start, with ground-truth
clearance and a ground-truth path; ranked by how many cells of obstacles the peers saw (and the
robot did not) the straight line from the robot crosses, so the prediction has something to
change. Each goal row stores ``shortest_m``, the length of that ground-truth path (the planner on
the true costmap), and ``spl`` = success * shortest_m / max(path_m, shortest_m) (success
weighted by path length, Anderson et al. 2018).

Phase B, two robots (``robots=2``): robot 1 only, in a fresh world per variant and goal, from its
start with its phase-A map. Phase B, three or four robots: every robot gets a goal of its own
(goals of different robots at least ``goal_min_separation_m`` apart), robot 1 from its start and
robots 2..N from where phase A left them; all robots of the team drive at once, in one fresh
world per variant and goal index (a robot with no qualifying goal stands at its start). Each
robot's prediction fuses every peer it heard (ctramp_nav_eval.team_prediction, the inference
node's rule), refreshed every ``prediction_period_s``.

What a robot hears: with a radio link (``link_range_m`` is not None: ``comm_range_m`` or
``link_loss`` given, or three or more robots, at the relay's default 10 m range), the peer
trajectories and maps that reached it through the relay's radio model during phase A
(peer_radio; map_share uses each peer's map as of its last delivery). Two robots with no radio
setting keep the experiment as it always was: robot 1 gets robot 2's whole trajectory and map.

A goal that is not reached within ``goal_timeout_s``, or that the navigator skips (no path,
stuck), is a failure; its time counts as the time limit in the censored time.

``variants`` may name ``candidates`` (variants.Candidate) beside GOAL_VARIANTS: each drives the
same goals from the same phase A with its own prediction and navigator settings.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import numpy as np

from ctramp_navigation.costmap import build_costmap, obstacle_layer_from_elevation
from ctramp_navigation.planner import plan
from ctramp_relay.wire import heightmap_bytes, peer_update_bytes
from ctramp_sim.world import PhysicsConfig, SimWorld
from ctramp_nav_eval.goal_phase_a import PhaseA, run_phase_a
from ctramp_nav_eval.nav_sim import SimRobot, SimSettings, clearance_to_obstacles_m, make_environment
from ctramp_nav_eval.peer_radio import DEFAULT_COMM_RANGE_M, check_link
from ctramp_nav_eval.team import check_team_size
from ctramp_nav_eval.team_prediction import predict_from_peers
from ctramp_nav_eval.variants import GOAL_VARIANTS, Candidate, PredictionSource, find_candidate


@dataclass(frozen=True)
class GoalConfig:
    settings: SimSettings = SimSettings()
    phase_a_s: float = 45.0
    route_waypoints: int = 4
    route_min_dist_m: float = 6.0
    goals_per_env: int = 1
    goal_min_dist_m: float = 6.0
    goal_min_separation_m: float = 4.0
    goal_min_clearance_m: float = 0.6
    goal_timeout_s: float = 90.0      # own-map robots need 52-65 s (median): 40 s censored own's median
    variants: tuple[str, ...] = GOAL_VARIANTS
    model_dir: str = "models"
    robots: int = 2
    comm_range_m: float | None = None   # [m] the radio's range gate; None: see link_range_m
    link_loss: float = 0.0              # the radio's drop_probability per message
    candidates: tuple[Candidate, ...] = ()   # variants of their own names (variants.Candidate)

    def __post_init__(self) -> None:
        check_team_size(self.robots)
        unknown = [v for v in self.variants if v not in GOAL_VARIANTS and find_candidate(self.candidates, v) is None]
        if unknown:
            raise ValueError(f"variants {unknown} are neither {GOAL_VARIANTS} nor a candidate")
        check_link(DEFAULT_COMM_RANGE_M if self.comm_range_m is None else self.comm_range_m, self.link_loss)

    @property
    def link_range_m(self) -> float | None:
        """The radio range the peers are heard through; None = no radio model (two robots, no
        radio setting: robot 1 gets robot 2's whole trajectory and map)."""
        if self.comm_range_m is not None:
            return float(self.comm_range_m)
        return DEFAULT_COMM_RANGE_M if self.robots >= 3 or self.link_loss > 0.0 else None


def spl(success: bool, shortest_m: float, path_m: float) -> float:
    """Success weighted by path length: success * L / max(P, L) (Anderson et al. 2018)."""
    if not success:
        return 0.0
    if not shortest_m > 0.0:
        return 1.0
    return float(shortest_m / max(path_m, shortest_m))


def path_length_m(xy: np.ndarray) -> float:
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def _line_cells(a: tuple[float, float], b: tuple[float, float], res: float) -> tuple[np.ndarray, np.ndarray]:
    n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.5 * res)))
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    return (ys / res).astype(int), (xs / res).astype(int)


def choose_goals(known: np.ndarray, peer_obstacle: np.ndarray, peer_trajectories: list[np.ndarray],
                 start_xy: tuple[float, float], gt_clearance_m: np.ndarray, gt_costmap, res: float,
                 cfg: GoalConfig, taken: list[dict] | tuple = ()) -> list[dict]:
    """Goals per the module docstring: [{xy, crossing_cells, straight_m, shortest_m}], best first.

    known: the robot's observed cells; peer_obstacle: obstacles its peers observed; taken: goals
    of other robots, which a goal keeps goal_min_separation_m away from."""
    hidden_obstacle = peer_obstacle & ~known
    pts = np.concatenate([np.asarray(t).reshape(-1, 2)[::5] for t in peer_trajectories]) \
        if peer_trajectories else np.zeros((0, 2))
    cands = []
    for x, y in pts:
        i, j = int(x / res), int(y / res)
        d = math.hypot(x - start_xy[0], y - start_xy[1])
        if d < cfg.goal_min_dist_m or known[j, i] or gt_clearance_m[j, i] < cfg.goal_min_clearance_m:
            continue
        jj, ii = _line_cells(start_xy, (x, y), res)
        cands.append((int(hidden_obstacle[jj, ii].sum()), d, (float(x), float(y))))
    cands.sort(key=lambda c: (-c[0], -c[1]))
    goals: list[dict] = []
    for crossing, d, xy in cands:
        if len(goals) >= cfg.goals_per_env:
            break
        if any(math.hypot(xy[0] - g["xy"][0], xy[1] - g["xy"][1]) < cfg.goal_min_separation_m
               for g in [*goals, *taken]):
            continue
        path = plan(gt_costmap, start_xy, xy)
        if path is None:  # unreachable even with the true map
            continue
        goals.append({"xy": xy, "crossing_cells": crossing, "straight_m": round(d, 3),
                      "shortest_m": round(path_length_m(path.path_xy), 3)})
    return goals


@dataclass
class Heard:
    """What one robot holds from its peers when phase B starts, the most recently heard first."""
    trajectories: list[np.ndarray]
    maps: list[np.ndarray | None]
    points: int
    peers: int            # peers from which it holds trajectory points
    maps_heard: int
    trajectory_bytes: int


@dataclass
class GoalTask:
    k: int
    goal: dict
    goal_index: int
    heard: Heard


def heard_by(phase: PhaseA, k: int) -> Heard:
    robots, radio = phase.robots, phase.radio
    if radio is None:  # two robots, no radio model: robot 2's whole trajectory and map
        peer = robots[1]
        traj = peer.trajectory_xy
        return Heard([traj], [peer.emap.elevation], len(traj), 1, 1,
                     peer_update_bytes(len(traj), True, peer.id, robots[k].id))
    rid = robots[k].id
    return Heard(radio.heard_trajectories(rid), radio.heard_maps(rid), radio.points_heard(rid),
                 radio.peers_heard(rid), radio.maps_heard(rid), radio.bytes_delivered[rid])


def run_goals(seed: int, variant: str, tasks: list[GoalTask], phase: PhaseA, world_robots: list[int],
              terrain, clearance, cfg: GoalConfig) -> list[dict]:
    """The tasks' robots drive to their goals at once with one variant (a world holding the
    robots world_robots, at their phase-B starts); one row per task."""
    candidate = find_candidate(cfg.candidates, variant)
    if candidate is None:
        source = PredictionSource(variant, cfg.model_dir)
    else:   # its prediction, and its navigator settings in the robots and the rows
        source = candidate.source()
        cfg = replace(cfg, settings=candidate.navigator_settings(cfg.settings, "goals"))
    s = cfg.settings
    lidar = s.lidar(seed + 7)
    slot = {k: i for i, k in enumerate(world_robots)}
    drivers = []
    for task in tasks:
        robot = SimRobot(task.k, terrain, s, lidar, clearance, emap=copy.deepcopy(phase.robots[task.k].emap))
        robot.nav.set_waypoints(np.asarray([task.goal["xy"]]))
        drivers.append({"task": task, "robot": robot, "outcome": "timeout", "t_end": cfg.goal_timeout_s,
                        "rev": -1, "fused": 0, "done": False})
    scan_every = max(1, int(round(1.0 / (s.lidar_rate_hz * s.control_period_s))))
    map_every = max(1, int(round(s.map_update_period_s / s.control_period_s)))
    pred_every = max(1, int(round(s.prediction_period_s / s.control_period_s)))
    steps = int(round(cfg.goal_timeout_s / s.control_period_s))
    with SimWorld(terrain, [phase.starts[k] for k in world_robots], lidar, physics=PhysicsConfig(),
                  spec=s.jackal_spec()) as world:
        for step in range(steps):
            t = world.sim_time_s
            for d in drivers:
                if not d["done"]:
                    _drive_step(d, world, slot[d["task"].k], source, step, t, scan_every, map_every, pred_every)
            if all(d["done"] for d in drivers):
                break
            world.step_for(s.control_period_s)
    return [_row(seed, variant, d, source, terrain, cfg) for d in drivers]


def _drive_step(d: dict, world, w_k: int, source: PredictionSource, step: int, t: float,
                scan_every: int, map_every: int, pred_every: int) -> None:
    robot, heard = d["robot"], d["task"].heard
    p = world.robot_pose(w_k)
    robot.observe_pose(t, p.position)
    if step % scan_every == 0:
        robot.fuse(world.scan(w_k))
    if step % map_every == 0:
        robot.push_map()
    if step % pred_every == 0 and robot.emap.revision != d["rev"]:
        d["rev"] = robot.emap.revision
        pred, n_peers = predict_from_peers(source, robot.emap.elevation, heard.trajectories, heard.maps)
        if pred is not None:
            robot.nav.update_prediction(*pred, stamp_s=t)
            d["fused"] = max(d["fused"], n_peers)
    v, w = robot.nav.compute_cmd(*p.xy_yaw(), t)
    done = [e for e in robot.nav.pop_events() if e.kind in ("goal_reached", "goal_skipped")]
    if done:
        d["outcome"] = "reached" if done[0].kind == "goal_reached" else f"skipped_{done[0].reason}"
        d["t_end"], d["done"] = t, True
        v, w = 0.0, 0.0
    world.set_cmd_vel(w_k, v, w)


def _row(seed: int, variant: str, d: dict, source: PredictionSource, terrain, cfg: GoalConfig) -> dict:
    s, robot, task = cfg.settings, d["robot"], d["task"]
    goal, heard = task.goal, task.heard
    if variant == "map_share":
        sent = heightmap_bytes(*terrain.shape[::-1]) * heard.maps_heard
    elif source.uses_trajectory:
        sent = heard.trajectory_bytes
    else:
        sent = 0
    st = robot.nav.stats
    success = d["outcome"] == "reached"
    t_end = d["t_end"]
    return {"experiment": "goals", "seed": seed, "density": s.obstacle_density, "variant": variant,
            "goal_xy": list(goal["xy"]), "crossing_cells": goal["crossing_cells"],
            "straight_m": goal["straight_m"], "success": success, "outcome": d["outcome"],
            "unknown_cost": s.unknown_cost, "time_s": round(t_end, 2) if success else None,
            "time_censored_s": round(t_end if success else cfg.goal_timeout_s, 2),
            "path_m": round(robot.distance_m, 3), "replans": st["plans"], "recoveries": st["recoveries"],
            "collisions": robot.collisions, "bytes": sent, "peer_points": heard.points,
            "goal_index": task.goal_index, "robot": robot.id, "robots": cfg.robots,
            "comm_range_m": cfg.link_range_m, "link_loss": cfg.link_loss, "shortest_m": goal["shortest_m"],
            "spl": round(spl(success, goal["shortest_m"], robot.distance_m), 4),
            "peers_heard": heard.peers, "peer_maps_heard": heard.maps_heard, "peers_fused_max": d["fused"]}


def team_goals(phase: PhaseA, terrain, clearance, gt_cm, cfg: GoalConfig) -> list[list[dict]]:
    """Each robot's goals (robot 1's only with two robots), chosen robot by robot."""
    res = terrain.resolution_m
    n = cfg.robots
    obstacles = [obstacle_layer_from_elevation(r.emap.elevation, res)[0] for r in phase.robots]
    goals: list[list[dict]] = []
    taken: list[dict] = []
    for k in range(1 if n == 2 else n):
        peers = [j for j in range(n) if j != k]
        peer_obstacle = np.logical_or.reduce([obstacles[j] for j in peers])
        g = choose_goals(phase.robots[k].emap.known, peer_obstacle, [phase.robots[j].trajectory_xy for j in peers],
                         phase.starts[k][:2], clearance, gt_cm, res, cfg, taken)
        goals.append(g)
        taken += g
    return goals


def run_goal_env(seed: int, cfg: GoalConfig) -> list[dict]:
    """Every variant on every goal of one environment (rows; [] when no goal qualifies).

    TeamPlacementError (team.py) when the team does not fit the environment."""
    terrain, region = make_environment(seed, cfg.settings)
    clearance = clearance_to_obstacles_m(terrain.obstacle_mask, terrain.resolution_m)
    phase = run_phase_a(seed, cfg, terrain, region, clearance)
    gt_cm = build_costmap(terrain.obstacle_mask, terrain.resolution_m)
    goals = team_goals(phase, terrain, clearance, gt_cm, cfg)
    world_robots = [0] if cfg.robots == 2 else list(range(cfg.robots))
    rows = []
    for g_idx in range(max(len(g) for g in goals)):
        tasks = [GoalTask(k, g[g_idx], g_idx, heard_by(phase, k))
                 for k, g in enumerate(goals) if g_idx < len(g)]
        for variant in cfg.variants:
            rows += run_goals(seed, variant, tasks, phase, world_robots, terrain, clearance, cfg)
    return rows
