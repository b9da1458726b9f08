"""Homing (pure): one axis after the other seeks its home switch, latches its encoder
reference on the switch edge and returns to rho = L, jerk-limited."""
from __future__ import annotations

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.drive.buffer import Reference
from orthoglide_ros.drive.config import DriveConfig


class Homing:
    """Axis after axis: seek the home switch, latch the reference on its edge, go to rho = L.

    The switch is active above ``home_switch``; an axis that starts on it seeks downward and
    latches where it releases. The highest axis goes first, so that the platform stays away
    from the workspace edges where the reflected mass soars. Motion is jerk-limited (Ruckig
    online, one step per servo period).
    """

    def __init__(self, config: DriveConfig, start: Reference, switch_active: np.ndarray) -> None:
        self._config = config
        self._generator = Ruckig(3, config.servo_period_ns * 1e-9)
        self._input = InputParameter(3)
        self._output = OutputParameter(3)
        self._input.current_position = start.position.tolist()
        self._input.current_velocity = [0.0] * 3
        self._input.current_acceleration = [0.0] * 3
        self._input.max_velocity = [config.homing_speed] * 3
        self._input.max_acceleration = config.max_acceleration.tolist()
        self._input.max_jerk = config.max_jerk.tolist()
        self._order = [int(i) for i in np.argsort(-start.position, kind='stable')]
        self._seek(switch_active)

    @property
    def done(self) -> bool:
        return not self._order

    @property
    def axis(self) -> int:
        """The axis being homed."""
        return self._order[0]

    def _seek(self, switch_active: np.ndarray) -> None:
        """Run the current axis toward the switch edge (the others hold)."""
        self._start_switch = switch_active.copy()
        direction = -1.0 if switch_active[self.axis] else 1.0
        velocity = [0.0] * 3
        velocity[self.axis] = direction * self._config.homing_speed
        self._input.control_interface = ControlInterface.Velocity
        self._input.target_velocity = velocity
        self._input.target_acceleration = [0.0] * 3
        self._returning = False

    def _go_home(self) -> None:
        self._input.control_interface = ControlInterface.Position
        target = list(self._input.current_position)
        target[self.axis] = float(self._config.home_position[self.axis])
        self._input.target_position = target
        self._input.target_velocity = [0.0] * 3
        self._input.target_acceleration = [0.0] * 3
        self._returning = True

    def latch_edge(self, switch_active: np.ndarray) -> bool:
        """True when the current axis' switch has just changed state (the edge to latch on)."""
        return (not self.done and not self._returning
                and bool(switch_active[self.axis] != self._start_switch[self.axis]))

    def latched(self, correction: FloatArray) -> None:
        """The encoder reference moved by ``correction``: shift the plan, then return home."""
        self._input.current_position = (np.array(self._input.current_position) + correction).tolist()
        self._go_home()

    def step(self, switch_active: np.ndarray) -> Reference:
        """The reference for the next servo step."""
        result = self._generator.update(self._input, self._output)
        self._output.pass_to_input(self._input)
        if self._returning and result == Result.Finished:
            self._order.pop(0)
            if not self.done:
                self._seek(switch_active)
        return Reference(np.array(self._output.new_position), np.array(self._output.new_velocity),
                         np.array(self._output.new_acceleration))
