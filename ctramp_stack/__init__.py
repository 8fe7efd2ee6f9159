"""The process supervisor behind run_stack.py (plain Python; the status monitor uses rclpy)."""
