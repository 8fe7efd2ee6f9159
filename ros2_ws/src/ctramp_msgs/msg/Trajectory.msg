# A robot's trajectory in the map frame, oldest point first, or a contiguous
# segment of it (see first_index).
#
# Points are parallel arrays, not geometry_msgs/PoseStamped[], because a
# trajectory holds thousands of points and per-element message objects cost
# milliseconds to convert in rclpy.

std_msgs/Header header        # frame_id: "map"; stamp: time of the newest point
string robot_id               # e.g. "robot1"
uint32 first_index            # index of point 0 of this message in the robot's full trajectory (0 = from the start)
float64[] stamps              # [s] time of each point on the publishing clock (sim time when use_sim_time)
float32[] x                   # [m] x of each point in frame_id
float32[] y                   # [m] y of each point in frame_id
float32[] z                   # [m] z of each point in frame_id (may be empty for planar trajectories)
