"""Recording and replay: recorder, replay, bag recovery and the exo_msgs typestore.

`recorder`, `replay`, `recover` and `typestore` are ROS-free (rosbags and mcap only);
`recorder_node` and `replay_node` are the rclpy shells.
"""
