"""Types shared by the motion modules (moves, lookahead, planner), below all of them."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CartesianLimits:
    """Limits Ruckig plans with along a line (or per axis for a 3-DoF move): m/s, m/s^2, m/s^3."""

    velocity: float
    acceleration: float
    jerk: float

    def capped(self, caps: 'CartesianLimits') -> 'CartesianLimits':
        return CartesianLimits(min(self.velocity, caps.velocity),
                               min(self.acceleration, caps.acceleration), min(self.jerk, caps.jerk))

    def time_scaled(self, factor: float) -> 'CartesianLimits':
        """The limits of the same motion run ``factor`` times slower."""
        return CartesianLimits(self.velocity / factor, self.acceleration / factor ** 2,
                               self.jerk / factor ** 3)
