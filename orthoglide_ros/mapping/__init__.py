"""What the kinematics node does: Cartesian chunks to actuator chunks, measured state to tool state and machine geometry."""
