"""The live status line of run_stack.py: sim time, real-time factor, each robot's explored
fraction, predictions made and the last information gain (thesis eq. 3.2, I = (P_N - H_N) / E_N),
and the team's coverage (cells any robot observed, after the explorer's gap closing:
ctramp_navigation.frontiers.explored_mask) with each robot's frontiers reached (task explore).
Each map is placed in the map frame by its origin, which a rolling map moves with its robot
(team_explored_fraction)."""
from __future__ import annotations

import json
import time

import numpy as np
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ctramp_common.grid_shift import cell_offset
from ctramp_common.node_runtime import make_executor
from ctramp_common.qos import STATUS_QOS
from ctramp_navigation.frontiers import explored_mask
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import String
from rosgraph_msgs.msg import Clock

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _known_cells(msg: OccupancyGrid) -> np.ndarray:
    """Flat bool mask of the grid's cells that hold a value (-1 = unknown)."""
    return np.frombuffer(msg.data, dtype=np.int8) >= 0


def team_explored_fraction(grids: list[tuple[np.ndarray, tuple[float, float]]], resolution_m: float
                           ) -> float | None:
    """Share of the cells of the robots' map squares that any robot observed (gap-closed).

    ``grids``: (known mask [j, i], origin xy) per robot. Squares are placed by their origins on the
    first one's lattice (a rolling map moves by whole cells; one off that lattice is left out).
    Overlapping squares are merged (known cells OR-ed, each cell counted once), so maps of one
    fixed geometry give the share of their union; squares apart are counted each on its own.
    """
    if not grids or resolution_m <= 0:
        return None
    placed = []   # (mask, i0, j0) in cells of the first origin
    for mask, origin in grids:
        d = cell_offset(grids[0][1], origin, resolution_m)
        if d is not None:
            placed.append((mask, d[0], d[1]))

    def overlap(a: tuple, b: tuple) -> bool:
        return (a[1] < b[1] + b[0].shape[1] and b[1] < a[1] + a[0].shape[1]
                and a[2] < b[2] + b[0].shape[0] and b[2] < a[2] + a[0].shape[0])

    clusters: list[list[tuple]] = []
    for item in placed:
        joined = [c for c in clusters if any(overlap(item, other) for other in c)]
        clusters = [c for c in clusters if c not in joined] + [sum(joined, []) + [item]]
    explored = cells = 0
    for cluster in clusters:
        i0, j0 = min(m[1] for m in cluster), min(m[2] for m in cluster)
        shape = (max(m[2] + m[0].shape[0] for m in cluster) - j0, max(m[1] + m[0].shape[1] for m in cluster) - i0)
        known, covered = np.zeros(shape, bool), np.zeros(shape, bool)
        for mask, i, j in cluster:
            window = (slice(j - j0, j - j0 + mask.shape[0]), slice(i - i0, i - i0 + mask.shape[1]))
            known[window] |= mask
            covered[window] = True
        explored += int(np.count_nonzero(explored_mask(known, resolution_m) & covered))
        cells += int(np.count_nonzero(covered))
    return explored / cells if cells else None


class StatusMonitor:
    def __init__(self, num_robots: int, use_sim_time: bool = True, node_name: str = "run_stack_status") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = make_executor(context=self.context)  # $CTRAMP_EXECUTOR, as the nodes
        self.executor.add_node(self.node)
        self.robots = [f"robot{k}" for k in range(1, num_robots + 1)]
        self.sim_time_s: float | None = None
        self.clock_samples: list[tuple[float, float]] = []  # (wall, sim)
        self.known: dict[str, int] = {}
        self.total: dict[str, int] = {}
        self.predictions: dict[str, int] = {r: 0 for r in self.robots}
        self.info_gain: dict[str, float | None] = {r: None for r in self.robots}
        self.known_masks: dict[str, np.ndarray] = {}
        self.map_origins: dict[str, tuple[float, float]] = {}   # a rolling map's moves between messages
        self.resolution_m = 0.0
        self.goal_status: dict[str, dict] = {}
        if use_sim_time:
            self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        # The int8 OccupancyGrids (-1 = unknown), not the HeightMaps: the same known cells in 1/12 of
        # the bytes (elevation_map carries three float32 layers), deserialized 2x per second per robot.
        for r in self.robots:
            self.node.create_subscription(OccupancyGrid, f"/{r}/map",
                                          lambda m, r=r: self._on_map(r, m), LATCHED)
            self.node.create_subscription(OccupancyGrid, f"/{r}/predicted_map",
                                          lambda m, r=r: self._on_prediction(r, m), LATCHED)
            self.node.create_subscription(String, f"/{r}/goal_status",
                                          lambda m, r=r: self._on_goal_status(r, m), STATUS_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9
        now = time.monotonic()
        if not self.clock_samples or now - self.clock_samples[-1][0] > 0.25:
            self.clock_samples.append((now, self.sim_time_s))
            self.clock_samples = self.clock_samples[-40:]

    def _on_map(self, robot: str, msg: OccupancyGrid) -> None:
        known = _known_cells(msg)
        width, height = msg.info.width, msg.info.height
        self.known[robot] = int(np.count_nonzero(known))
        self.total[robot] = int(width * height)
        if known.size == width * height:
            self.known_masks[robot] = known.reshape(height, width)
            self.map_origins[robot] = (msg.info.origin.position.x, msg.info.origin.position.y)
            self.resolution_m = float(msg.info.resolution)

    def _on_goal_status(self, robot: str, msg: String) -> None:
        try:
            self.goal_status[robot] = json.loads(msg.data)
        except ValueError:
            pass

    def team_coverage(self) -> float | None:
        """Fraction of the maps any robot has observed (gap-closed); None before the first map."""
        grids = [(mask, self.map_origins.get(r, (0.0, 0.0))) for r, mask in sorted(self.known_masks.items())]
        return team_explored_fraction(grids, self.resolution_m)

    def exploration_done(self, coverage_goal: float) -> str:
        """Why a team exploration is over ('' while it goes on)."""
        cov = self.team_coverage()
        if cov is not None and cov >= coverage_goal:
            return f"team coverage {100 * cov:.1f}% reached the goal of {100 * coverage_goal:.0f}%"
        st = [self.goal_status.get(r, {}) for r in self.robots]
        if all(g.get("state") == "finished" and g.get("reason") == "no_reachable_frontier" for g in st):
            return "no reachable frontier left for any robot" + (
                f" (team coverage {100 * cov:.1f}%)" if cov is not None else "")
        return ""

    def _on_prediction(self, robot: str, msg: OccupancyGrid) -> None:
        n_pred = int(np.count_nonzero(_known_cells(msg)))
        total = max(int(msg.info.width * msg.info.height), 1)
        self.predictions[robot] += 1
        self.info_gain[robot] = (n_pred - self.known.get(robot, 0)) / total

    def spin_some(self, duration_s: float) -> None:
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.02, deadline - time.monotonic())))

    def real_time_factor(self) -> float | None:
        if len(self.clock_samples) < 2:
            return None
        (w0, s0), (w1, s1) = self.clock_samples[max(0, len(self.clock_samples) - 20)], self.clock_samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else None

    def status_line(self, wall_s: float) -> str:
        rtf = self.real_time_factor()
        parts = [f"wall {wall_s:6.1f}s",
                 f"sim {self.sim_time_s:6.1f}s" if self.sim_time_s is not None else "sim   --  ",
                 f"RTF {rtf:4.2f}" if rtf is not None else "RTF  -- "]
        cov = self.team_coverage()
        if cov is not None:
            parts.append(f"team coverage {100.0 * cov:4.1f}%")
        for r in self.robots:
            explored = (f"{100.0 * self.known[r] / self.total[r]:4.1f}%" if self.total.get(r) else "  -- ")
            ig = self.info_gain[r]
            fr = self.goal_status.get(r, {}).get("frontiers_reached")
            parts.append(f"{r}: explored {explored} pred {self.predictions[r]}"
                         + (f" IG {ig:+.3f}" if ig is not None else "")
                         + (f" frontiers {fr}" if fr is not None else ""))
        return " | ".join(parts)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        if self.context.ok():
            self.context.shutdown()
