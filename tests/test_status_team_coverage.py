"""The status line's team coverage (union of the robots' maps, gap-closed) and the end of a team
exploration: coverage goal reached, or no reachable frontier left for any robot."""
import numpy as np

from ctramp_stack.status import StatusMonitor


def test_team_coverage_and_exploration_end():
    monitor = StatusMonitor(2, use_sim_time=False)
    try:
        assert monitor.team_coverage() is None and monitor.exploration_done(0.8) == ""
        a = np.zeros((40, 40), bool)
        b = np.zeros((40, 40), bool)
        a[:, :20] = True            # robot1 saw the left half
        b[:10, :] = True            # robot2 the bottom quarter
        monitor.known_masks = {"robot1": a, "robot2": b}
        monitor.resolution_m = 0.5
        assert monitor.team_coverage() == np.mean(a | b)
        assert "team coverage 62.5%" in monitor.status_line(1.0)
        assert monitor.exploration_done(0.8) == ""
        assert "reached the goal" in monitor.exploration_done(0.6)
        monitor.goal_status = {r: {"state": "finished", "reason": "no_reachable_frontier"}
                               for r in ("robot1", "robot2")}
        assert "no reachable frontier" in monitor.exploration_done(0.8)
    finally:
        monitor.close()
