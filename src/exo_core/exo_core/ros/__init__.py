"""rclpy helpers shared by the nodes: the only part of exo_core that imports ROS."""
