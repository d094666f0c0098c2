"""Simulated arms exposed through exactly the ROS interfaces of a ros2_control arm, behind a
rosbridge server (``cobench node sim-arm --ros``), and the bridge that plays their commands."""
