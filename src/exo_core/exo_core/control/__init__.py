"""Control laws shared by the controller and the drivers (ROS-free)."""
