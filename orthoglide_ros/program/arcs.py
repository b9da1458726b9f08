"""Arc geometry of G2/G3: the centre from I/J/K or R, the radius check, the signed sweep.

Everything here is in the machine frame, m, in the coordinates of the arc's plane
(:class:`~orthoglide_ros.program.modal.Plane`): ``a`` the first axis, ``b`` the second, the
normal axis moves linearly with the angle (a helix). G3 sweeps counter-clockwise (positive
about the plane's normal), G2 clockwise. Errors are returned as reasons (LinuxCNC's wording);
the interpreter adds the file and line.
"""
from __future__ import annotations

import math

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.program.modal import Plane

# grbl's and LinuxCNC's rule for start and end radii that disagree: refused when the
# difference exceeds 0.5 mm, or exceeds 0.005 mm and 0.1 % of the radius.
RADIUS_ABSOLUTE_LIMIT = 0.5e-3        # m
RADIUS_SMALL_DIFFERENCE = 0.005e-3    # m
RADIUS_RELATIVE_LIMIT = 1.0e-3
# End and start closer than this in the plane: a full circle (I/J/K) or no arc (R).
SAME_POINT = 1.0e-9                   # m
MAX_TURNS = 100                       # most turns one G2/G3 P word may ask for


class ArcError(Exception):
    """An arc that cannot be made; the message is the reason (file and line added by the caller)."""


def in_plane(point: FloatArray, plane: Plane) -> FloatArray:
    """The (first, second) coordinates of a point in the plane, shape (2,)."""
    first, second, _ = plane.value
    return np.array([point[first], point[second]])


def centre_from_radius(start: FloatArray, end: FloatArray, radius: float, clockwise: bool,
                       plane: Plane) -> FloatArray:
    """The in-plane centre (2,) of the arc of signed ``radius`` (m) from start to end.

    Positive R: the arc of at most 180 degrees; negative: the longer one. The centre lies to
    the left of the chord for a short G3 or a long G2, to the right otherwise.
    """
    a, b = in_plane(start, plane), in_plane(end, plane)
    chord = b - a
    distance = float(np.hypot(*chord))
    if distance <= SAME_POINT:
        raise ArcError('Current point same as end point of arc (a full circle needs I/J/K)')
    half = 0.5 * distance
    if abs(radius) < half - RADIUS_SMALL_DIFFERENCE:
        raise ArcError(f'Arc radius too small to reach end point (R {abs(radius) * 1e3:.4f} mm, '
                       f'half the chord {half * 1e3:.4f} mm)')
    height = math.sqrt(max(0.0, radius * radius - half * half))
    left = np.array([-chord[1], chord[0]]) / distance
    side = 1.0 if (radius > 0.0) != clockwise else -1.0
    return 0.5 * (a + b) + side * height * left


def check_radii(start: FloatArray, end: FloatArray, centre: FloatArray, plane: Plane) -> float:
    """The start radius (m); ArcError when it is zero or the end radius differs too much."""
    start_radius = float(np.hypot(*(in_plane(start, plane) - centre)))
    end_radius = float(np.hypot(*(in_plane(end, plane) - centre)))
    if start_radius <= SAME_POINT:
        raise ArcError('Zero radius arc')
    difference = abs(end_radius - start_radius)
    if difference > RADIUS_ABSOLUTE_LIMIT or (difference > RADIUS_SMALL_DIFFERENCE and
                                               difference > RADIUS_RELATIVE_LIMIT * start_radius):
        raise ArcError(f'Radius to end of arc differs from radius to start: start '
                       f'{start_radius * 1e3:.4f} mm, end {end_radius * 1e3:.4f} mm (difference '
                       f'{difference * 1e3:.4f} mm)')
    return start_radius


def sweep(start: FloatArray, end: FloatArray, centre: FloatArray, clockwise: bool, plane: Plane,
          turns: int = 1) -> float:
    """Signed sweep angle, rad: positive counter-clockwise (G3) about the plane's normal.

    End equal to start (in the plane) is a full circle; ``turns`` > 1 (the P word) adds whole
    turns.
    """
    a, b = in_plane(start, plane) - centre, in_plane(end, plane) - centre
    angle = math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])
    if clockwise:
        angle = -((-angle) % (2.0 * math.pi))
    else:
        angle = angle % (2.0 * math.pi)
    closed = float(np.hypot(*(in_plane(end, plane) - in_plane(start, plane)))) <= SAME_POINT
    if closed or angle == 0.0:
        angle = -2.0 * math.pi if clockwise else 2.0 * math.pi
    extra = (turns - 1) * 2.0 * math.pi
    return angle - extra if clockwise else angle + extra


def centre_point(start: FloatArray, centre: FloatArray, plane: Plane) -> FloatArray:
    """The 3-D centre (m): the in-plane centre at the start point's height along the normal."""
    first, second, _ = plane.value
    point = np.array(start, dtype=np.float64)
    point[first], point[second] = centre
    return point
