"""The simulated drive (the driver node's logic): servo axes, CiA 402-like state machine, command buffer, homing."""
