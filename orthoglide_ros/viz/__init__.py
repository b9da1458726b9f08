"""Visualisation streams: the Foxglove scene of the machine (pure)."""
