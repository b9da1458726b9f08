"""Workspace design (seed §3.3-3.4): the cube where the velocity amplification stays bounded.

The prescribed bounds psi_min <= psi_i <= psi_max hold on an interval [t_low, t_high] of the
(1,1,1) diagonal around the isotropic point. Any cube [a, b]^3 that contains the isotropic point
and is symmetric about the diagonal contains the diagonal segment from (a,a,a) to (b,b,b), so
[a, b] lies within [t_low, t_high]: the diagonal cube [t_low, t_high]^3 is the largest possible.
It is accepted when dense sampling of its volume finds every psi_i within the bounds (true for
the seed's [1/3, 3] and for the Orthoglide prototype's [1/2, 2]); otherwise the design fails
with WorkspaceError instead of returning a cube that is not safe.

Every index is invariant to scale (psi depends on p / L only), so the cube side is
proportional to L; that answers the inverse design question in closed form.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from orthoglide_ros.core.errors import KinematicsError, WorkspaceError
from orthoglide_ros.core.kinematics import FloatArray, conditioning

# Dense check of a candidate cube: a regular grid plus random points, in units of the side.
_GRID_POINTS_PER_AXIS = 41
_RANDOM_POINTS = 20_000
_BISECTION_STEPS = 60


@dataclass(frozen=True)
class WorkspaceDesign:
    """The workspace cube [cube_min, cube_max]^3 and what follows from it (m, dimensionless)."""

    leg_length: float
    psi_min: float
    psi_max: float
    cube_min: float            # a: every Cartesian coordinate >= a
    cube_max: float            # b: every Cartesian coordinate <= b
    low_corner_bound: str      # which bound limits the diagonal at (a, a, a): 'psi_max' or 'psi_min'
    high_corner_bound: str
    actuator_min: float        # IK range over the cube, the same for the three actuators
    actuator_max: float
    worst_psi_max: float       # extremes found by the dense check of the cube
    worst_psi_min: float
    worst_kappa: float

    @property
    def side(self) -> float:
        return self.cube_max - self.cube_min

    @property
    def corners(self) -> FloatArray:
        """The eight cube corners, shape (8, 3), m."""
        values = (self.cube_min, self.cube_max)
        return np.array([[x, y, z] for x in values for y in values for z in values])

    @property
    def edges(self) -> FloatArray:
        """The twelve cube edges as (start, end) corner pairs, shape (12, 2, 3), m: two corners
        share an edge when they differ in exactly one coordinate."""
        corners = self.corners
        return np.array([[corners[i], corners[j]] for i, j in combinations(range(8), 2)
                         if np.count_nonzero(corners[i] != corners[j]) == 1])

    def contains(self, points: FloatArray, tolerance: float = 0.0) -> np.ndarray:
        """True where every coordinate of a point (shape (3,) or (N, 3)) is inside the cube."""
        inside = (points >= self.cube_min - tolerance) & (points <= self.cube_max + tolerance)
        # (by coordinate: np.all(axis=-1) takes seven times as long on 100,000 points)
        return inside[..., 0] & inside[..., 1] & inside[..., 2]

    def summary(self) -> str:
        """The one line a user reads at start-up."""
        return (f'workspace cube [{self.cube_min * 1e3:.2f}, {self.cube_max * 1e3:.2f}] mm per axis '
                f'(side {self.side * 1e3:.2f} mm) for psi in [{self.psi_min:.4g}, {self.psi_max:.4g}], '
                f'L = {self.leg_length * 1e3:.2f} mm; actuator range '
                f'[{self.actuator_min * 1e3:.2f}, {self.actuator_max * 1e3:.2f}] mm')


def _bounds_violated(t: float, leg_length: float, psi_min: float, psi_max: float) -> str | None:
    """Which psi bound is violated at the diagonal point (t, t, t), or None."""
    if 2.0 * t * t >= leg_length ** 2:
        return 'reach'
    indices = conditioning(np.array([t, t, t]), leg_length)
    if indices.psi_max > psi_max:
        return 'psi_max'
    if indices.psi_min < psi_min:
        return 'psi_min'
    return None


def _diagonal_limit(direction: float, leg_length: float, psi_min: float, psi_max: float
                    ) -> tuple[float, str]:
    """Largest |t| along ``direction`` (+1 or -1) up to which the psi bounds hold on the diagonal.

    Bisection between the isotropic point (valid) and the end of reach (|t| = L/sqrt(2)).
    Assumes the valid set along the diagonal is an interval around the origin, which the dense
    check of the resulting cube then confirms.
    """
    inside, outside = 0.0, leg_length / math.sqrt(2.0)
    for _ in range(_BISECTION_STEPS):
        middle = 0.5 * (inside + outside)
        if _bounds_violated(direction * middle, leg_length, psi_min, psi_max) is None:
            inside = middle
        else:
            outside = middle
    reason = _bounds_violated(direction * outside, leg_length, psi_min, psi_max) or 'psi_max'
    return direction * inside, reason


def sample_cube(cube_min: float, cube_max: float, seed: int = 0) -> FloatArray:
    """Dense samples of [cube_min, cube_max]^3: a regular grid plus uniform random points."""
    axis = np.linspace(cube_min, cube_max, _GRID_POINTS_PER_AXIS)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing='ij'), axis=-1).reshape(-1, 3)
    random = np.random.default_rng(seed).uniform(cube_min, cube_max, (_RANDOM_POINTS, 3))
    return np.concatenate([grid, random])


def design_workspace(leg_length: float, psi_min: float = 1.0 / 3.0, psi_max: float = 3.0
                     ) -> WorkspaceDesign:
    """The largest diagonal-symmetric cube around the isotropic point with psi in bounds."""
    if not (leg_length > 0.0 and 0.0 < psi_min < 1.0 < psi_max):
        raise WorkspaceError(f'need L > 0 and 0 < psi_min < 1 < psi_max, got L={leg_length}, '
                             f'psi=[{psi_min}, {psi_max}]')
    cube_min, low_bound = _diagonal_limit(-1.0, leg_length, psi_min, psi_max)
    cube_max, high_bound = _diagonal_limit(+1.0, leg_length, psi_min, psi_max)
    try:
        indices = conditioning(sample_cube(cube_min, cube_max), leg_length)
    except KinematicsError as error:
        raise WorkspaceError(f'the diagonal cube is not reachable everywhere: {error}') from None
    worst_max, worst_min = float(indices.psi_max.max()), float(indices.psi_min.min())
    tolerance = 1e-9
    if worst_max > psi_max + tolerance or worst_min < psi_min - tolerance:
        raise WorkspaceError(
            f'psi leaves [{psi_min:g}, {psi_max:g}] inside the diagonal cube '
            f'(found [{worst_min:.4g}, {worst_max:.4g}]): no diagonal-symmetric cube is bounded by '
            'the diagonal for these bounds')
    # rho_i = p_i + sqrt(L^2 - p_j^2 - p_k^2): smallest at p_i = a with |p_j| = |p_k| largest,
    # largest at p_i = b with p_j = p_k = 0 (the cube contains the isotropic point).
    farthest = max(abs(cube_min), abs(cube_max))
    return WorkspaceDesign(
        leg_length=leg_length, psi_min=psi_min, psi_max=psi_max,
        cube_min=cube_min, cube_max=cube_max,
        low_corner_bound=low_bound, high_corner_bound=high_bound,
        actuator_min=cube_min + math.sqrt(leg_length ** 2 - 2.0 * farthest ** 2),
        actuator_max=cube_max + leg_length,
        worst_psi_max=worst_max, worst_psi_min=worst_min,
        worst_kappa=float(indices.kappa.max()),
    )


def leg_length_for_side(side: float, psi_min: float = 1.0 / 3.0, psi_max: float = 3.0) -> float:
    """The leg length L whose workspace cube has the requested side (m): side scales with L."""
    if not side > 0.0:
        raise WorkspaceError(f'the cube side must be positive, got {side}')
    return side / design_workspace(1.0, psi_min, psi_max).side
