"""The closed-form kinematics against identities, finite differences and known configurations."""
from __future__ import annotations

import math

import numpy as np
import pytest

from orthoglide_ros.core.errors import KinematicsError
from orthoglide_ros.core.kinematics import (
    actuator_derivatives, conditioning, forward_kinematics, inverse_jacobian,
    inverse_jacobian_derivative, inverse_kinematics, jacobian, parallel_jacobian,
    serial_jacobian_diagonal, symmetric_eigenvalues,
)
from orthoglide_ros.core.workspace import design_workspace

L = 0.31025
DESIGN = design_workspace(L)


def random_points(count: int, seed: int = 1, margin: float = 0.0) -> np.ndarray:
    """Uniform points in the workspace cube (optionally grown by ``margin`` m)."""
    return np.random.default_rng(seed).uniform(DESIGN.cube_min - margin, DESIGN.cube_max + margin,
                                               (count, 3))


def test_forward_of_inverse_is_identity_on_thousands_of_points() -> None:
    points = random_points(20_000, margin=0.02)
    assert np.max(np.abs(forward_kinematics(inverse_kinematics(points, L), L) - points)) < 1e-12


def test_inverse_of_forward_is_identity() -> None:
    rho = inverse_kinematics(random_points(5_000, seed=2), L)
    assert np.max(np.abs(inverse_kinematics(forward_kinematics(rho, L), L) - rho)) < 1e-12


def test_every_leg_keeps_its_length() -> None:
    points = random_points(1_000, seed=3)
    rho = inverse_kinematics(points, L)
    for axis in range(3):
        slider = np.zeros_like(points)
        slider[:, axis] = rho[:, axis]
        assert np.allclose(np.linalg.norm(points - slider, axis=1), L, atol=1e-14)


def test_scalar_and_vectorized_forms_agree() -> None:
    points = random_points(50, seed=4)
    chunk = conditioning(points, L)
    for index, point in enumerate(points):
        single = conditioning(point, L)
        assert np.allclose(single.psi, chunk.psi[index])
        assert math.isclose(single.kappa, chunk.kappa[index])
        assert np.allclose(inverse_kinematics(point, L), inverse_kinematics(points, L)[index])
        assert np.allclose(inverse_jacobian(point, L), inverse_jacobian(points, L)[index])


def test_isotropic_point() -> None:
    origin = np.zeros(3)
    assert np.allclose(inverse_kinematics(origin, L), [L, L, L])
    assert np.allclose(jacobian(origin, L), np.eye(3))
    indices = conditioning(origin, L)
    assert np.allclose(indices.psi, 1.0)
    assert math.isclose(indices.kappa, 1.0)
    assert np.allclose(indices.eta, -L)
    assert np.allclose(indices.serial_margin, 1.0)
    assert math.isclose(indices.parallel_margin, 1.0)


def test_inverse_jacobian_matches_finite_differences_of_ik() -> None:
    step = 1e-7
    for point in random_points(200, seed=5):
        numeric = np.column_stack([
            (inverse_kinematics(point + step * e, L) - inverse_kinematics(point - step * e, L)) / (2 * step)
            for e in np.eye(3)])
        assert np.allclose(inverse_jacobian(point, L), numeric, atol=1e-6)


def test_jacobian_factors_match_eq_4b() -> None:
    """J^-1 = B^-1 A (eq. 4b) and J J^-1 = I."""
    points = random_points(500, seed=6)
    a_matrix = parallel_jacobian(points, L)
    eta = serial_jacobian_diagonal(points, L)
    assert np.allclose(a_matrix / eta[:, :, np.newaxis], inverse_jacobian(points, L))
    assert np.allclose(np.einsum('nij,njk->nik', jacobian(points, L), inverse_jacobian(points, L)),
                       np.eye(3), atol=1e-12)


def test_inverse_jacobian_derivative_matches_finite_differences() -> None:
    rng = np.random.default_rng(7)
    step = 1e-6
    for point in random_points(200, seed=8):
        velocity = rng.uniform(-1.0, 1.0, 3)
        numeric = (inverse_jacobian(point + step * velocity, L)
                   - inverse_jacobian(point - step * velocity, L)) / (2 * step)
        assert np.allclose(inverse_jacobian_derivative(point, velocity, L), numeric, atol=1e-5)


def test_actuator_derivatives_match_jacobians_and_finite_differences() -> None:
    """rho_dot = J^-1 p_dot, rho_ddot = J^-1 p_ddot + dJ^-1/dt p_dot, rho_dddot by differences."""
    rng = np.random.default_rng(9)
    for point in random_points(100, seed=10):
        v, a, j = rng.uniform(-1, 1, 3), rng.uniform(-10, 10, 3), rng.uniform(-500, 500, 3)
        rho, rho1, rho2, rho3 = actuator_derivatives(point, v, a, j, L)
        inverse = inverse_jacobian(point, L)
        assert np.allclose(rho, inverse_kinematics(point, L))
        assert np.allclose(rho1, inverse @ v, atol=1e-12)
        assert np.allclose(rho2, inverse @ a + inverse_jacobian_derivative(point, v, L) @ v, atol=1e-9)

        def state(t: float) -> tuple[np.ndarray, ...]:
            """The cubic p(t) = p + v t + a t^2/2 + j t^3/6 and its derivatives."""
            return (point + v * t + a * t * t / 2 + j * t ** 3 / 6, v + a * t + j * t * t / 2,
                    a + j * t, j)
        dt = 1e-5
        later = actuator_derivatives(*state(dt), L)[2]
        earlier = actuator_derivatives(*state(-dt), L)[2]
        assert np.allclose(rho3, (later - earlier) / (2 * dt), rtol=1e-5, atol=1e-4)


def test_serial_singularity_is_detected() -> None:
    """|eta_1| -> 0 when leg 1 turns perpendicular to axis 1 (y^2 + z^2 -> L^2)."""
    margins = [conditioning([0.0, 0.0, L * (1 - eps)], L).serial_margin[0] for eps in (1e-2, 1e-4, 1e-6)]
    assert margins[0] > margins[1] > margins[2]
    assert margins[2] < 2e-3
    assert conditioning([0.0, 0.0, L * (1 - 1e-6)], L).psi_max > 100
    with pytest.raises(KinematicsError, match='leg 1'):
        inverse_kinematics([0.0, 0.0, 1.01 * L], L)


def test_parallel_singularity_on_the_diagonal() -> None:
    """On the diagonal the legs are coplanar (det A = 0, eq. 5) at t = L / sqrt(6)."""
    t = L / math.sqrt(6.0)
    at_singularity = conditioning([t, t, t], L)
    assert at_singularity.parallel_margin < 1e-12
    assert at_singularity.psi_max > 1e6
    assert conditioning([0.9 * t] * 3, L).parallel_margin > 0.1


def test_forward_kinematics_rejects_impossible_actuator_positions() -> None:
    with pytest.raises(KinematicsError, match='no real solution'):
        forward_kinematics([2 * L, 2 * L, 2 * L], L)
    with pytest.raises(KinematicsError, match='positive'):
        forward_kinematics([-0.1, L, L], L)
    with pytest.raises(KinematicsError, match='NaN'):
        forward_kinematics([math.nan, L, L], L)


@pytest.mark.parametrize('bad', [[math.inf, 0, 0], [0, 0], [[0, 0, 0, 0]]])
def test_inverse_kinematics_rejects_malformed_input(bad: list) -> None:
    with pytest.raises(KinematicsError):
        inverse_kinematics(bad, L)


def test_velocity_amplification_is_scale_invariant() -> None:
    points = random_points(100, seed=11)
    assert np.allclose(conditioning(points, L).psi, conditioning(points * 2, 2 * L).psi)


def test_conditioning_matches_the_svd_and_determinant_of_the_jacobians() -> None:
    """psi and kappa from the singular values of J^-1 (eq. 8), the parallel margin from
    det A (eq. 5), against LAPACK's on thousands of points, one point and a near-singular one."""
    t = L / math.sqrt(6.0)
    for points in (random_points(5000, seed=9), random_points(1, seed=10),
                   np.array([[0.999 * t] * 3])):
        indices = conditioning(points, L)
        sigma = np.linalg.svd(inverse_jacobian(points, L), compute_uv=False)   # descending
        np.testing.assert_allclose(indices.psi, 1.0 / sigma[:, ::-1], rtol=1e-9)
        np.testing.assert_allclose(indices.kappa, sigma[:, 0] / sigma[:, 2], rtol=1e-9)
        np.testing.assert_allclose(indices.parallel_margin,
                                   np.abs(np.linalg.det(parallel_jacobian(points, L))) / L ** 3,
                                   rtol=1e-12, atol=1e-15)


def test_closed_form_eigenvalues_match_lapack_on_the_workspace_and_its_diagonals() -> None:
    """conditioning's eigenvalues of (J^-1)^T J^-1: the closed form where it is accurate,
    LAPACK near double eigenvalues (the diagonals, where two singular values are equal) and
    for few matrices; each case at LAPACK's accuracy."""
    line = np.linspace(DESIGN.cube_min, DESIGN.cube_max, 500)
    diagonals = np.concatenate([np.stack([line, line, line], axis=1),
                                np.stack([line, line, -line], axis=1),
                                np.stack([line, np.zeros_like(line), line], axis=1)])
    for points in (random_points(20000, seed=5), diagonals, random_points(3, seed=6)):
        inverse = inverse_jacobian(points, L)
        gram = np.einsum('...ki,...kj->...ij', inverse, inverse)
        expected = np.linalg.eigvalsh(gram)
        got = symmetric_eigenvalues(gram)
        assert got.shape == expected.shape
        assert np.max(np.abs(got - expected) / expected[:, 2:]) < 1e-12
        assert np.max(np.abs(got[:, 0] - expected[:, 0]) / expected[:, 0]) < 1e-11
    assert np.allclose(symmetric_eigenvalues(np.broadcast_to(2.5 * np.eye(3), (300, 3, 3))), 2.5,
                       rtol=1e-15, atol=0.0)
