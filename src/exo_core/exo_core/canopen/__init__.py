"""CANopen definitions shared by the EPOS4 driver and the drive emulator (ROS-free)."""
