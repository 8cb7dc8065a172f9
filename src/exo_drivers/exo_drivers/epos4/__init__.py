"""The Maxon EPOS4 joint driver over CANopen CiA 402: configuration, units, bus master."""
