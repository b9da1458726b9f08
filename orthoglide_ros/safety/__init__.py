"""The guard's logic: the rules, the monitor of the joint_reference stream, the controlled stop."""
