"""Goal reaching, phase A: the team in one world; robot 1 stands and scans, robots 2..N drive.

Robot 1 stands at its start and scans now and then; each of robots 2..N drives its own sampled
route of waypoints (at least ``route_min_dist_m`` from robot 1's start) for ``phase_a_s``. Starts
are pairwise 8 m apart (team.place_apart). With a radio link (GoalConfig.link_range_m not None),
every robot's position and trajectory go through ctramp_nav_eval.peer_radio.PeerRadio every
``RADIO_PERIOD_S``, and every open link shares the source's map too; what each robot holds at
the end is what it hears in phase B. Without one (two robots, no radio option), robot 1 later
gets robot 2's whole trajectory and map, as the experiment always did.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctramp_navigation.traversability import sample_points
from ctramp_relay.wire import heightmap_bytes
from ctramp_sim.world import PhysicsConfig, SimWorld
from ctramp_nav_eval.nav_sim import SimRobot
from ctramp_nav_eval.peer_radio import PeerRadio
from ctramp_nav_eval.team import place_apart

RADIO_PERIOD_S = 0.5     # as team exploration's radio tick
START_SEPARATION_M = 8.0


@dataclass
class PhaseA:
    robots: list[SimRobot]
    starts: list[tuple[float, float, float]]   # phase-B start of each robot: robot 1's start, the others' end
    radio: PeerRadio | None


def run_phase_a(seed: int, cfg, terrain, region: np.ndarray, clearance: np.ndarray) -> PhaseA:
    """cfg: a GoalConfig (robots, routes, phase_a_s, link settings)."""
    s, n = cfg.settings, cfg.robots
    rng = np.random.default_rng([seed, 0x60A1])
    res = terrain.resolution_m
    starts = place_apart(region, n, START_SEPARATION_M, rng, res, seed)
    start1 = starts[0]
    far = region & (np.hypot(*np.meshgrid((np.arange(region.shape[1]) + 0.5) * res - start1[0],
                                          (np.arange(region.shape[0]) + 0.5) * res - start1[1])) > cfg.route_min_dist_m)
    routes = [sample_points(far if far.sum() > 50 else region, cfg.route_waypoints, 3.0, rng, res)
              for _ in range(n - 1)]
    yaw = rng.uniform(-np.pi, np.pi, n)
    lidar = s.lidar(seed)
    robots = [SimRobot(k, terrain, s, lidar, clearance) for k in range(n)]
    r1, drivers = robots[0], robots[1:]
    for r, route in zip(drivers, routes):
        r.nav.set_waypoints(route)
    poses = [[starts[k][0], starts[k][1], yaw[k]] for k in range(n)]
    radio = None if cfg.link_range_m is None else PeerRadio([r.id for r in robots], cfg.link_range_m,
                                                            cfg.link_loss, seed)
    map_bytes = heightmap_bytes(*terrain.shape[::-1])
    steps = int(round(cfg.phase_a_s / s.control_period_s))
    scan_every = max(1, int(round(1.0 / (s.lidar_rate_hz * s.control_period_s))))
    radio_every = max(1, int(round(RADIO_PERIOD_S / s.control_period_s)))
    with SimWorld(terrain, poses, lidar, physics=PhysicsConfig(), spec=s.jackal_spec()) as world:
        for step in range(steps):
            t = world.sim_time_s
            p = {r.k: world.robot_pose(r.k) for r in drivers}
            for r in drivers:
                r.observe_pose(t, p[r.k].position)
                if step % scan_every == 0:
                    r.fuse(world.scan(r.k))
            if step % (10 * scan_every) == 0:  # robot 1 stands still: a scan now and then
                r1.fuse(world.scan(0))
            if step % 10 == 0:
                for r in drivers:
                    r.push_map()
            if radio is not None and step % radio_every == 0:
                p0 = world.robot_pose(0)
                r1.observe_pose(t, p0.position)
                xy = [p0.position[:2]] + [p[r.k].position[:2] for r in drivers]
                radio.tick(t, xy, [r.traj for r in robots])
                radio.share_maps(t, [r.emap.elevation for r in robots], map_bytes)
            if all(r.nav.state.value == "finished" for r in drivers):
                break
            for r in drivers:
                v, w = r.nav.compute_cmd(*p[r.k].xy_yaw(), t)
                world.set_cmd_vel(r.k, v, w)
            world.step_for(s.control_period_s)
        ends = [world.robot_pose(k).xy_yaw() for k in range(n)]
    phase_b_starts = [(float(start1[0]), float(start1[1]), float(yaw[0]))] + [tuple(e) for e in ends[1:]]
    return PhaseA(robots, phase_b_starts, radio)
