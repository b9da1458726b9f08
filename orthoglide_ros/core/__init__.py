"""The pure core every part shares: types, errors, the parameter schema and typed settings, the machine description, kinematics, workspace, chunks."""
