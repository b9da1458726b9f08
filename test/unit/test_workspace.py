"""The workspace cube of §3.3-3.4: within the psi bounds everywhere, and no larger cube is."""
from __future__ import annotations

import numpy as np
import pytest

from orthoglide_ros.core.errors import WorkspaceError
from orthoglide_ros.core.kinematics import conditioning, inverse_kinematics
from orthoglide_ros.core.workspace import design_workspace, leg_length_for_side, sample_cube

L = 0.31025


@pytest.fixture(scope='module')
def design():
    return design_workspace(L, 1 / 3, 3.0)


def psi_within(points: np.ndarray, psi_min: float, psi_max: float) -> bool:
    indices = conditioning(points, L)
    return bool(indices.psi_max.max() <= psi_max + 1e-9 and indices.psi_min.min() >= psi_min - 1e-9)


def test_every_sampled_point_of_the_cube_is_within_the_bounds(design) -> None:
    # Different random points from the ones the design itself used (seed 0).
    points = sample_cube(design.cube_min, design.cube_max, seed=123)
    assert psi_within(points, 1 / 3, 3.0)
    assert design.cube_min < 0.0 < design.cube_max


@pytest.mark.parametrize('centre', ['cube centre', 'isotropic point'])
def test_a_one_percent_larger_cube_violates_the_bounds(design, centre: str) -> None:
    middle = 0.5 * (design.cube_min + design.cube_max) if centre == 'cube centre' else 0.0
    low = middle + 1.01 * (design.cube_min - middle)
    high = middle + 1.01 * (design.cube_max - middle)
    assert not psi_within(sample_cube(low, high), 1 / 3, 3.0)


def test_shifted_cubes_of_the_same_side_violate_the_bounds(design) -> None:
    side = 1.01 * design.side
    for low in np.linspace(design.cube_min - 0.02, design.cube_max - side + 0.02, 9):
        if low < 0.0 < low + side:
            assert not psi_within(sample_cube(low, low + side), 1 / 3, 3.0)


def test_the_diagonal_corners_sit_at_the_bound(design) -> None:
    for t in (design.cube_min, design.cube_max):
        assert conditioning(np.full(3, t), L).psi_max == pytest.approx(3.0, abs=1e-6)
    assert design.low_corner_bound == design.high_corner_bound == 'psi_max'


def test_actuator_range_is_the_ik_range_over_the_cube(design) -> None:
    rho = inverse_kinematics(sample_cube(design.cube_min, design.cube_max, seed=5), L)
    assert rho.min() >= design.actuator_min - 1e-12
    assert rho.max() <= design.actuator_max + 1e-12
    assert rho.min() == pytest.approx(design.actuator_min, abs=1e-12)   # reached at a corner
    assert inverse_kinematics([design.cube_max, 0, 0], L)[0] == pytest.approx(design.actuator_max)


def test_prototype_bounds_give_the_published_200_mm_cube() -> None:
    """Chablat & Wenger's Orthoglide: psi in [1/2, 2] with L = 310.25 mm gives a 200 mm cube."""
    assert design_workspace(L, 0.5, 2.0).side == pytest.approx(0.200, abs=0.001)


def test_leg_length_for_a_requested_side() -> None:
    needed = leg_length_for_side(0.3)
    assert design_workspace(needed).side == pytest.approx(0.3, rel=1e-9)
    assert leg_length_for_side(0.2, 0.5, 2.0) == pytest.approx(L, rel=0.01)


@pytest.mark.parametrize('bounds', [(0.1, 10.0)])
def test_bounds_without_a_safe_diagonal_cube_are_refused(bounds) -> None:
    with pytest.raises(WorkspaceError, match='psi leaves'):
        design_workspace(1.0, *bounds)


@pytest.mark.parametrize('args', [(-1.0, 0.3, 3.0), (1.0, 3.0, 0.3), (1.0, 1.0, 3.0), (1.0, 0.0, 3.0)])
def test_invalid_design_questions_are_refused(args) -> None:
    with pytest.raises(WorkspaceError):
        design_workspace(*args)
    with pytest.raises(WorkspaceError):
        leg_length_for_side(-0.2)
