"""run_stack's status line: explored fraction, predictions made and information gain computed
from the maps it receives (I = (P_N - H_N) / E_N, thesis eq. 3.2), sim time and RTF from /clock."""
import re

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def test_status_line_figures_match_the_maps(ros_node):
    from builtin_interfaces.msg import Time
    from ctramp_common.conversions import occupancy_grid_msg
    from ctramp_common.qos import MAP_QOS
    from ctramp_mapping.layers import height_occupancy
    from nav_msgs.msg import OccupancyGrid
    from rosgraph_msgs.msg import Clock

    from ctramp_stack.status import StatusMonitor

    monitor = StatusMonitor(2, use_sim_time=True)
    try:
        node = ros_node.node
        own = node.create_publisher(OccupancyGrid, "/robot1/map", MAP_QOS)
        pred = node.create_publisher(OccupancyGrid, "/robot1/predicted_map", MAP_QOS)
        clock = node.create_publisher(Clock, "/clock", 10)
        observed = np.full((40, 50), np.nan, np.float32)
        observed[:10, :] = 0.1                             # 500 of 2000 cells known: 25.0 %
        predicted = observed.copy()
        predicted[10:16, :] = 0.2                          # 300 more cells: IG = 300 / 2000 = +0.150

        def matched() -> bool:
            monitor.spin_some(0.05)
            return (own.get_subscription_count() > 0 and pred.get_subscription_count() > 0
                    and clock.get_subscription_count() > 0)

        assert ros_node.spin_until(matched, 30.0)
        own.publish(occupancy_grid_msg(height_occupancy(observed), 0.6, 1.0))
        assert ros_node.spin_until(lambda: (monitor.spin_some(0.05), "robot1" in monitor.known)[1], 20.0)
        pred.publish(occupancy_grid_msg(height_occupancy(predicted), 0.6, 1.0))
        for k in range(1, 4):
            clock.publish(Clock(clock=Time(sec=10 * k)))
        assert ros_node.spin_until(lambda: (monitor.spin_some(0.05), monitor.predictions["robot1"] == 1
                                            and monitor.sim_time_s == 30.0)[1], 20.0)
        line = monitor.status_line(12.0)
        assert "wall   12.0s" in line and "sim   30.0s" in line
        assert re.search(r"robot1: explored 25\.0% pred 1 IG \+0\.150", line), line
        assert re.search(r"robot2: explored\s+--\s+pred 0$", line), line
    finally:
        monitor.close()
