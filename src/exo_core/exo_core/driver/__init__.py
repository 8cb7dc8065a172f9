"""The ROS-free core of a joint driver: its period loop and timing report.

`exo_sim`'s simulated driver uses it now, the EPOS4 driver will: one set of period,
deadline and fault rules for both, so the graph cannot tell the drivers apart.
"""
