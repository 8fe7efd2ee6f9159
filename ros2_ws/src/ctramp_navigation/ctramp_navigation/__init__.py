"""Navigation for one robot (our move_base): traversability, costmap, A* planner, pure pursuit,
the waypoint navigator and its node. Imports neither pybullet nor torch."""
