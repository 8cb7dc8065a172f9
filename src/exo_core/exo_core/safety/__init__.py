"""Safety primitives shared by every driver (ROS-free)."""
