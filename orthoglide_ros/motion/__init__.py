"""Motion planning (the trajectory node's logic): Ruckig moves, the look-ahead, the planner."""
