"""exo_core: the ROS-free core every package of the exoskeleton stack depends on.

errors (one base exception), joints (names and their order), interfaces (topic and
service names, modes, statuses, gait phases), robot (robot files, the pinocchio leg
model, URDF, anthropometrics), safety (deadline monitor); and, in the `ros` subpackage
only, the rclpy helpers the nodes share.
"""
