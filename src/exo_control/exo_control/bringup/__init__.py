"""Bringing the graph up: the bringup (`run`), its process group and the DDS environment.

`run` needs rclpy; `process_group` and `dds_env` are ROS-free (the tests and benchmarks
use them to start nodes on the loopback-only DDS profile).
"""
