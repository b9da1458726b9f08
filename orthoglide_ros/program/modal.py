"""The modal state of the interpreter and the G/M code tables (LinuxCNC's modal groups).

Codes are kept as integers in tenths (G90.1 is 901, G1 is 10) so that decimal codes compare
exactly. The state is SI in the machine frame: the position, the feed (m/s, physical, so a
G20/G21 change keeps it as LinuxCNC converts it), the path tolerance (m).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray

MM = 1.0e-3       # m per program unit under G21
INCH = 25.4e-3    # m per program unit under G20
AXES = 'XYZ'
CENTRE_LETTERS = 'IJK'   # the centre offset along X, Y, Z


class Plane(enum.Enum):
    """The arc plane: (first axis, second axis, normal axis) as indices into x, y, z.

    G2/G3 turn clockwise/counter-clockwise seen from the normal's positive end, from the
    first axis toward the second; G18's order is Z then X, so its normal Z x X is +Y.
    """

    XY = (0, 1, 2)      # G17
    ZX = (2, 0, 1)      # G18
    YZ = (1, 2, 0)      # G19

    @property
    def label(self) -> str:
        first, second, _ = self.value
        return f'{AXES[first]}{AXES[second]}'

    @property
    def normal(self) -> FloatArray:
        vector = np.zeros(3)
        vector[self.value[2]] = 1.0
        return vector


# Modal groups of the G codes supported (LinuxCNC's numbering); M codes below, also in tenths
# (M30 is 300); the ones with a notice are accepted and not acted on.
G_GROUPS: dict[int, str] = {
    0: 'motion', 10: 'motion', 20: 'motion', 30: 'motion', 800: 'motion',
    170: 'plane', 180: 'plane', 190: 'plane',
    900: 'distance', 910: 'distance',
    901: 'arc distance', 911: 'arc distance',
    930: 'feed mode', 940: 'feed mode',
    200: 'units', 210: 'units',
    400: 'cutter compensation',
    430: 'tool length offset', 490: 'tool length offset',
    540: 'coordinate system', 550: 'coordinate system', 560: 'coordinate system',
    570: 'coordinate system', 580: 'coordinate system', 590: 'coordinate system',
    610: 'path control', 611: 'path control', 640: 'path control',
    40: 'non-modal', 280: 'non-modal', 530: 'non-modal',
    970: 'spindle speed mode',
}

# G codes LinuxCNC knows and this interpreter refuses, with the reason.
G_REFUSED: dict[int, str] = {
    410: 'cutter radius compensation (G41/G42) is not supported',
    411: 'cutter radius compensation (G41/G42) is not supported',
    420: 'cutter radius compensation (G41/G42) is not supported',
    421: 'cutter radius compensation (G41/G42) is not supported',
    50: 'splines (G5) are not supported', 51: 'splines (G5.1) are not supported',
    52: 'NURBS (G5.2) are not supported',
    100: 'G10 (setting offsets and tool data) is not supported: set the work offsets in the '
         'configuration (program.g54 ... program.g59)',
    300: 'G30 is not supported (G28 goes to program.g28_position)',
    330: 'threading (G33) is not supported', 331: 'rigid tapping (G33.1) is not supported',
    382: 'probing (G38.x) is not supported', 383: 'probing (G38.x) is not supported',
    384: 'probing (G38.x) is not supported', 385: 'probing (G38.x) is not supported',
    920: 'G92 offsets are not supported', 921: 'G92 offsets are not supported',
    922: 'G92 offsets are not supported', 923: 'G92 offsets are not supported',
    950: 'feed per revolution (G95) is not supported (no spindle)',
    960: 'constant surface speed (G96) is not supported (no spindle)',
    980: 'canned cycles (G98/G99) are not supported', 990: 'canned cycles (G98/G99) are not supported',
    **{code * 10: f'canned cycles (G{code}) are not supported'
       for code in (73, 76, 81, 82, 83, 84, 85, 86, 87, 88, 89)},
}

M_GROUPS: dict[int, str] = {
    0: 'stopping', 10: 'stopping', 20: 'stopping', 300: 'stopping', 600: 'stopping',
    60: 'tool change',
    30: 'spindle', 40: 'spindle', 50: 'spindle',
    70: 'coolant', 80: 'coolant', 90: 'coolant',
}

M_NOTICES: dict[int, str] = {
    30: 'spindle on (M3): no spindle, ignored', 40: 'spindle on (M4): no spindle, ignored',
    50: 'spindle off (M5): no spindle, ignored', 60: 'tool change (M6): no tool changer, ignored',
    70: 'coolant (M7): no coolant, ignored', 80: 'coolant (M8): no coolant, ignored',
    90: 'coolant off (M9): no coolant, ignored',
}

G_NOTICES: dict[int, str] = {
    400: 'G40 (cutter compensation off): no compensation is ever active',
    430: 'G43 (tool length offset): no tool table, no offset applied',
    490: 'G49 (tool length offset cancel): no offset is ever active',
    800: 'G80 (canned cycle cancel): the motion mode is cancelled',
    970: 'G97 (spindle RPM mode): no spindle, ignored',
}


def code_label(letter: str, code: int) -> str:
    """'G90.1' from ('G', 901), 'M30' from ('M', 300)."""
    whole, tenth = divmod(code, 10)
    return f'{letter}{whole}' + (f'.{tenth}' if tenth else '')


@dataclass
class ModalState:
    """What persists from block to block (start-up modes: G21 G17 G90 G91.1 G94 G64 G54 G80)."""

    position: FloatArray                   # machine frame, m
    motion: int = 800                      # G80: no motion mode until a G0-G3
    plane: Plane = Plane.XY
    unit: float = MM                       # m per program unit
    absolute: bool = True                  # G90 / G91
    arc_absolute: bool = False             # G90.1 / G91.1
    inverse_time: bool = False             # G93 / G94
    feed: float = 0.0                      # m/s under G94 (0: none set yet)
    exact_stop: bool = False               # G61 / G64
    tolerance: float | None = None         # m, G64 P; None: the default path tolerance
    coordinate_system: int = 0             # 0 = G54 ... 5 = G59
