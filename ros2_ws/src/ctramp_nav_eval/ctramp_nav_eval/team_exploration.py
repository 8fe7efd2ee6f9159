"""Team exploration: 2 to 4 robots explore one environment at once, each with its own Explorer.

Variants (same seed, starts and LiDAR noise):
- ``nearest_frontier``: own map only, nearest reachable frontier;
- ``predicted``: the peers' trajectories reach each robot through the relay's radio model
  (ctramp_nav_eval.peer_radio over ctramp_relay.RadioNetwork: range gate ``comm_range_m``, each
  message lost with ``link_loss`` and resent, wire bytes counted) and the default model predicts
  from each peer heard, fused over peers with the inference node's rule (team_prediction);
  frontiers are scored by expected information per metre;
- ``map_share``: while a link is open the peer's whole elevation map is delivered every
  ``map_share_period_s`` (heightmap bytes counted, each delivery lost with ``link_loss``); a
  robot merges the maps of every peer it holds one of (the same fusion rule), used as a
  confidence-1 prediction.

The team starts together (robots 2..N within ``start_spread_m`` of robot 1, a common base, at
least 1 m apart), so the links are open at first and close as the robots spread out. LiDAR at
2 Hz (dataset generation's rate) so the ground rings sweep the area the robots drive through.
Team coverage = cells of the largest traversable region observed by any robot (known cells
after the explorer's gap closing, ctramp_navigation.frontiers.explored_mask) / cells of that
region, sampled every ``sample_period_s``. A run ends at ``coverage_goal``, at
``time_limit_s``, or when every explorer reports no reachable frontier.

A variant may also be one of ``candidates`` (variants.Candidate): its prediction from the peers
heard, as ``predicted`` (no prediction: nearest frontier), and its own navigator settings.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ctramp_navigation.exploration import Explorer, ExplorerConfig
from ctramp_navigation.frontiers import FrontierConfig, explored_mask
from ctramp_relay.wire import heightmap_bytes
from ctramp_sim.world import PhysicsConfig, SimWorld
from ctramp_nav_eval.nav_sim import SimRobot, SimSettings, clearance_to_obstacles_m, make_environment
from ctramp_nav_eval.peer_radio import PeerRadio, check_link
from ctramp_nav_eval.team import check_team_size, team_starts
from ctramp_nav_eval.team_prediction import predict_from_peers
from ctramp_nav_eval.variants import EXPLORE_VARIANTS, Candidate, PredictionSource, find_candidate

RADIO_PERIOD_S = 0.5


@dataclass(frozen=True)
class ExploreConfig:
    settings: SimSettings = SimSettings(lidar_rate_hz=2.0)
    time_limit_s: float = 150.0       # nearest frontier needs ~100 s to 80 %: 90-100 s censored it
    start_spread_m: tuple[float, float] = (2.0, 4.0)
    coverage_goal: float = 0.8
    comm_range_m: float = 10.0
    link_loss: float = 0.0            # the radio's drop_probability per message (and per map delivery)
    robots: int = 2
    map_share_period_s: float = 1.0
    sample_period_s: float = 2.0
    variants: tuple[str, ...] = EXPLORE_VARIANTS
    model_dir: str = "models"
    candidates: tuple[Candidate, ...] = ()   # variants of their own names (variants.Candidate)

    def __post_init__(self) -> None:
        check_team_size(self.robots)
        check_link(self.comm_range_m, self.link_loss)


def _source(variant: str, cfg: ExploreConfig) -> tuple[PredictionSource | None, ExploreConfig]:
    """The variant's prediction (None: none) and the config with its navigator settings."""
    candidate = find_candidate(cfg.candidates, variant)
    if candidate is not None:
        cfg = replace(cfg, settings=candidate.navigator_settings(cfg.settings, "explore"))
        return (None if candidate.prediction == "none" else candidate.source()), cfg
    if variant not in EXPLORE_VARIANTS:
        raise ValueError(f"variant must be one of {EXPLORE_VARIANTS} or a candidate, got {variant!r}")
    kind = {"nearest_frontier": None, "predicted": "default", "map_share": "map_share"}[variant]
    return (None if kind is None else PredictionSource(kind, cfg.model_dir)), cfg


def run_explore(seed: int, variant: str, cfg: ExploreConfig) -> dict:
    """One team run with one variant; TeamPlacementError (team.py) when the team does not fit."""
    source, cfg = _source(variant, cfg)
    s, n = cfg.settings, cfg.robots
    terrain, region = make_environment(seed, s)
    res = terrain.resolution_m
    clearance = clearance_to_obstacles_m(terrain.obstacle_mask, res)
    rng = np.random.default_rng([seed, 0xE8])
    starts = team_starts(region, res, rng, cfg.start_spread_m, n, seed)
    lidar = s.lidar(seed)
    scoring = "nearest" if source is None else "information"
    robots = [SimRobot(k, terrain, s, lidar, clearance) for k in range(n)]
    explorers = [Explorer(r.nav, ExplorerConfig(frontiers=FrontierConfig(scoring=scoring))) for r in robots]
    radio = PeerRadio([r.id for r in robots], cfg.comm_range_m, cfg.link_loss, seed)
    map_bytes = heightmap_bytes(terrain.shape[1], terrain.shape[0])
    sent_bytes = 0
    region_cells = max(int(region.sum()), 1)
    ctl = s.control_period_s
    every = lambda period: max(1, int(round(period / ctl)))  # noqa: E731
    scan_every, map_every, pred_every = every(1.0 / s.lidar_rate_hz), every(s.map_update_period_s), \
        every(s.prediction_period_s)
    sample_every, share_every, radio_every = every(cfg.sample_period_s), every(cfg.map_share_period_s), \
        every(RADIO_PERIOD_S)
    times, coverage = [], []
    t_goal = None
    end = "time_limit"
    pred_key = {r.id: None for r in robots}
    fused_max = {r.id: 0 for r in robots}
    with SimWorld(terrain, starts, lidar, physics=PhysicsConfig(), spec=s.jackal_spec()) as world:
        for step in range(int(round(cfg.time_limit_s / ctl)) + 1):
            t = world.sim_time_s
            poses = [world.robot_pose(k) for k in range(n)]
            for r, p in zip(robots, poses):
                r.observe_pose(t, p.position)
            if step % scan_every == 0:
                for r, scan in zip(robots, world.scan_all()):
                    r.fuse(scan)
            if step % sample_every == 0:
                seen = explored_mask(np.logical_or.reduce([r.emap.known for r in robots]), res)
                cov = float((seen & region).sum()) / region_cells
                times.append(round(t, 2))
                coverage.append(round(cov, 4))
                if t_goal is None and cov >= cfg.coverage_goal:
                    t_goal, end = t, "coverage_goal"
                    break
            if step % map_every == 0:
                for r in robots:
                    r.push_map()
            if source is not None and step % radio_every == 0:
                xy = [p.position[:2] for p in poses]
                if variant == "map_share":
                    radio.tick(t, xy, None)  # range gates only (no trajectory is given to the radio)
                    if step % share_every == 0:
                        sent_bytes += radio.share_maps(t, [r.emap.elevation for r in robots], map_bytes)
                else:
                    sent_bytes += radio.tick(t, xy, [r.traj for r in robots])
            if source is not None and step % pred_every == 0:
                for r in robots:
                    trajs, maps = radio.heard_trajectories(r.id), radio.heard_maps(r.id)
                    key = (r.emap.revision, tuple(len(p) for p in trajs), tuple(m is not None for m in maps))
                    if key == pred_key[r.id]:
                        continue
                    pred_key[r.id] = key
                    pred, n_peers = predict_from_peers(source, r.emap.elevation, trajs, maps)
                    if pred is not None:
                        r.nav.update_prediction(*pred, stamp_s=t)
                        fused_max[r.id] = max(fused_max[r.id], n_peers)
            for r, ex, p in zip(robots, explorers, poses):
                x, y, yaw = p.xy_yaw()
                ex.update(x, y, t)
                v, w = r.nav.compute_cmd(x, y, yaw, t)
                world.set_cmd_vel(r.k, v, w)
            if all(ex.done for ex in explorers):
                end = "no_reachable_frontier"
                break
            world.step_for(ctl)
    return {"experiment": "explore", "seed": seed, "density": s.obstacle_density, "variant": variant,
            "time_to_goal_s": None if t_goal is None else round(t_goal, 2), "end": end,
            "coverage_goal": cfg.coverage_goal, "time_limit_s": cfg.time_limit_s, "unknown_cost": s.unknown_cost,
            "final_coverage": coverage[-1] if coverage else 0.0, "times_s": times, "coverage": coverage,
            "frontiers_reached": [ex.reached for ex in explorers],
            "frontiers_given_up": [ex.given_up for ex in explorers],
            "path_m": [round(r.distance_m, 2) for r in robots],
            "collisions": sum(r.collisions for r in robots), "bytes": sent_bytes,
            "robots": n, "comm_range_m": cfg.comm_range_m, "link_loss": cfg.link_loss,
            "peers_heard": [radio.peers_heard(r.id) for r in robots],
            "peer_maps_heard": [radio.maps_heard(r.id) for r in robots],
            "peers_fused_max": [fused_max[r.id] for r in robots]}


def time_to_coverage(times: list[float], coverage: list[float], level: float) -> float:
    """First sample time with coverage >= level; NaN when never reached."""
    for t, c in zip(times, coverage):
        if c >= level:
            return float(t)
    return math.nan
