"""Orthoglide kinematics after Wenger & Chablat (the seed paper, §2.3 and §3).

Conventions (docs/kinematics.md): frame ``orthoglide_base`` with its origin at the isotropic
point, x, y, z along actuators 1, 2, 3. Slider i sits at ``rho_i * e_i``; the platform point P at
``p``; every leg keeps ``|p - rho_i e_i| = L``. In the seed's notation b_i = rho_i e_i, c_i = p,
and the unit actuator direction (b_i - a_i)/|b_i - a_i| = e_i, so that a positive joint rate moves
the slider along +e_i. At the isotropic point p = 0 and rho = (L, L, L).

Every function accepts one point (shape (3,)) or a chunk of N points (shape (N, 3)) and
returns arrays of the matching shape; positions in m, velocities in m/s and so on.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orthoglide_ros.core.errors import KinematicsError

FloatArray = NDArray[np.float64]

# For leg i, the two Cartesian coordinates orthogonal to actuator axis i.
_OTHER_AXES = np.array([[1, 2], [0, 2], [0, 1]])


def _as_points(values: ArrayLike, name: str) -> FloatArray:
    """Return ``values`` as a float array of shape (..., 3); reject NaN/Inf and bad shapes."""
    array = np.asarray(values, dtype=np.float64)
    if array.shape[-1:] != (3,) or array.ndim > 2:
        raise KinematicsError(f'{name} must have shape (3,) or (N, 3), got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise KinematicsError(f'{name} contains NaN or Inf')
    return array


def _across(x: FloatArray) -> FloatArray:
    """For each axis i, the sum of the two coordinates of x (..., 3) orthogonal to it."""
    return x[..., _OTHER_AXES[:, 0]] + x[..., _OTHER_AXES[:, 1]]


def _leg_root(p: FloatArray, leg_length: float) -> FloatArray:
    """s_i = sqrt(L^2 - |p_perp,i|^2): leg i's extent along axis i, shape (..., 3), m.

    Raises when a leg cannot reach: the point is farther than L from actuator axis i.
    """
    others = p[..., _OTHER_AXES]                      # (..., 3, 2)
    radicand = leg_length ** 2 - np.sum(others ** 2, axis=-1)
    if np.any(radicand <= 0.0):
        bad = np.argwhere(np.atleast_1d(radicand <= 0.0).reshape(-1, 3))[0]
        raise KinematicsError(
            f'point out of reach: leg {bad[-1] + 1} of length {leg_length} m cannot reach it'
            + (f' (sample {bad[0]})' if p.ndim == 2 else ''),
            sample=int(bad[0]) if p.ndim == 2 else None)
    return np.sqrt(radicand)


def inverse_kinematics(position: ArrayLike, leg_length: float) -> FloatArray:
    """Closed-form IK in the working mode: rho_i = p_i + sqrt(L^2 - sum_{j!=i} p_j^2), m.

    The + root is the working mode (slider beyond the platform along its axis, eta_i < 0),
    which gives rho = (L, L, L) at the isotropic point.
    """
    p = _as_points(position, 'position')
    return p + _leg_root(p, leg_length)


def forward_kinematics(actuators: ArrayLike, leg_length: float) -> FloatArray:
    """Closed-form FK (intersection of the three leg spheres) in the assembly mode, m.

    With k = L^2 - |p|^2, each sphere gives p_i = (rho_i^2 - k) / (2 rho_i), and |p|^2 = L^2 - k
    yields alpha k^2 - k/2 + (sum rho_i^2 / 4 - L^2) = 0 with alpha = sum 1/(4 rho_i^2).
    The larger root is the solution on the origin's side of the plane through the three sliders
    (sum p_i/rho_i = 1 - sqrt(D) < 1), the machine's assembly mode.
    """
    rho = _as_points(actuators, 'actuator positions')
    if np.any(rho <= 0.0):
        raise KinematicsError('actuator positions must be positive (sliders beyond the origin)')
    alpha = np.sum(0.25 / rho ** 2, axis=-1)
    discriminant = 0.25 - alpha * (np.sum(rho ** 2, axis=-1) - 4.0 * leg_length ** 2)
    if np.any(discriminant < 0.0):
        raise KinematicsError('actuator positions have no real solution: the legs do not meet')
    k = (0.5 + np.sqrt(discriminant)) / (2.0 * alpha)
    p = (rho ** 2 - k[..., np.newaxis]) / (2.0 * rho)
    if np.any(p - rho >= 0.0):
        raise KinematicsError('actuator positions are outside the working mode (a leg is beyond its slider)')
    return p


def leg_vectors(position: FloatArray, actuators: FloatArray) -> FloatArray:
    """c_i - b_i = p - rho_i e_i for each leg; rows of the parallel Jacobian A (eq. 3), m."""
    return position[..., np.newaxis, :] - actuators[..., :, np.newaxis] * np.eye(3)


def parallel_jacobian(position: ArrayLike, leg_length: float) -> FloatArray:
    """A of eq. (3): rows (c_i - b_i)^T, shape (..., 3, 3), m."""
    p = _as_points(position, 'position')
    return leg_vectors(p, inverse_kinematics(p, leg_length))


def serial_jacobian_diagonal(position: ArrayLike, leg_length: float) -> FloatArray:
    """eta_i = (c_i - b_i)^T e_i = p_i - rho_i, the diagonal of B (eq. 3, 5), m.

    With the slider direction e_i, eta_i = -sqrt(L^2 - ...) < 0 in the working mode and -L at the
    isotropic point (the seed orients a_i -> b_i the other way and gets +L; J^-1 is the same).
    eta_i -> 0 is the serial singularity, leg i perpendicular to its actuator axis.
    """
    p = _as_points(position, 'position')
    return -_leg_root(p, leg_length)


def inverse_jacobian(position: ArrayLike, leg_length: float) -> FloatArray:
    """J^-1 = B^-1 A (eq. 4b, 5): row i = (c_i - b_i)^T / eta_i, so that rho_dot = J^-1 p_dot."""
    p = _as_points(position, 'position')
    root = _leg_root(p, leg_length)
    legs = leg_vectors(p, p + root)
    return legs / (-root)[..., np.newaxis]


def jacobian(position: ArrayLike, leg_length: float) -> FloatArray:
    """J = A^-1 B (eq. 4a), so that p_dot = J rho_dot."""
    return np.linalg.inv(inverse_jacobian(position, leg_length))


def inverse_jacobian_derivative(position: ArrayLike, velocity: ArrayLike,
                                leg_length: float) -> FloatArray:
    """d(J^-1)/dt along a motion with Cartesian velocity p_dot, 1/s.

    Row i is d/dt[n_i / eta_i] = n_dot_i / eta_i - n_i eta_dot_i / eta_i^2, with n_i = p - rho_i e_i,
    n_dot_i = p_dot - rho_dot_i e_i and eta_dot_i = p_dot_i - rho_dot_i.
    """
    p = _as_points(position, 'position')
    v = _as_points(velocity, 'velocity')
    root = _leg_root(p, leg_length)
    eta = -root
    legs = leg_vectors(p, p + root)
    inverse = legs / eta[..., np.newaxis]
    rho_dot = np.einsum('...ij,...j->...i', inverse, v)
    legs_dot = leg_vectors(v, rho_dot)
    eta_dot = v - rho_dot
    return (legs_dot / eta[..., np.newaxis]
            - legs * (eta_dot / eta ** 2)[..., np.newaxis])


def actuator_derivatives(position: ArrayLike, velocity: ArrayLike, acceleration: ArrayLike,
                         jerk: ArrayLike, leg_length: float
                         ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """rho and its first three time derivatives from the closed-form IK, differentiated exactly.

    For leg i with w the two coordinates orthogonal to axis i and s = sqrt(L^2 - w.w):
    a = w.w_dot, b = w_dot.w_dot + w.w_ddot, b_dot = 3 w_dot.w_ddot + w.w_dddot, and
    s_dot = -a/s, s_ddot = -b/s - a^2/s^3, s_dddot = -b_dot/s - 3ab/s^3 - 3a^3/s^5;
    rho_i^(k) = p_i^(k) + s^(k). Equivalent to rho_dot = J^-1 p_dot and
    rho_ddot = J^-1 p_ddot + d(J^-1)/dt p_dot (eq. 4b), without forming matrices.
    Returns (rho m, rho_dot m/s, rho_ddot m/s^2, rho_dddot m/s^3).
    """
    p = _as_points(position, 'position')
    v = _as_points(velocity, 'velocity')
    acc = _as_points(acceleration, 'acceleration')
    jrk = _as_points(jerk, 'jerk')
    s = _leg_root(p, leg_length)
    a = _across(p * v)
    b = _across(v * v + p * acc)
    b_dot = _across(3.0 * v * acc + p * jrk)
    # s_ddot = -(b + a^2/s^2)/s and s_dddot = -(b_dot + 3 a (b + a^2/s^2)/s^2)/s: without
    # powers of s (np.power takes most of the time of the whole on chunks of samples)
    inverse = 1.0 / s
    inverse2 = inverse * inverse
    bend = b + a * a * inverse2
    return (p + s, v - a * inverse, acc - bend * inverse,
            jrk - (b_dot + 3.0 * a * inverse2 * bend) * inverse)


@dataclass(frozen=True)
class Conditioning:
    """Kinetostatic indices at one point or a chunk of points (arrays broadcast over N).

    psi: velocity amplification factors psi_1 >= psi_2 >= psi_3 of §3.3 (eq. 8), the singular
        values of J = 1 / singular values of J^-1 (dimensionless, 1 at the isotropic point).
    kappa: condition number sigma_max / sigma_min of J^-1 (equal for J), >= 1.
    eta: diagonal of B, m (negative in the working mode).
    serial_margin: |eta_i| / L = cosine of the angle between leg i and its axis; 0 at a serial
        singularity, 1 at the isotropic point.
    parallel_margin: |det A| / L^3, the volume spanned by the unit leg vectors; 0 at a parallel
        singularity (legs coplanar, eq. 5-6), 1 at the isotropic point.
    """

    psi: FloatArray
    kappa: FloatArray
    eta: FloatArray
    serial_margin: FloatArray
    parallel_margin: FloatArray

    @property
    def psi_max(self) -> FloatArray:
        return self.psi[..., 0]

    @property
    def psi_min(self) -> FloatArray:
        return self.psi[..., 2]


_NEAR_DOUBLE = 1e-6      # |r| above 1 - this: two eigenvalues (nearly) equal, LAPACK instead
_FEW = 200               # matrices below which LAPACK alone is faster (its overhead is per call)


def symmetric_eigenvalues(matrix: FloatArray) -> FloatArray:
    """Eigenvalues, ascending, of symmetric 3x3 matrices (..., 3, 3).

    In closed form where that is accurate, Smith's trigonometric solution of the
    characteristic cubic: with q = tr(A) / 3, p = sqrt(|A - q I|_F^2 / 6) and
    r = det((A - q I) / p) / 2, they are q + 2 p cos(phi + 2 pi k / 3), phi = acos(r) / 3.
    Near a double eigenvalue (|r| -> 1, as on the workspace's diagonal) acos amplifies
    rounding by 1 / sqrt(1 - r^2): there np.linalg.eigvalsh takes over, so the result is as
    accurate as LAPACK's everywhere (~1e-13 relative), in about a third of its time for many
    matrices (its per-matrix overhead dominated the guard check of a 100,000-segment path);
    for fewer than _FEW, LAPACK alone is faster.
    """
    a = np.asarray(matrix, dtype=np.float64)
    if a.size < 9 * _FEW:
        return np.linalg.eigvalsh(a)
    q = np.trace(a, axis1=-2, axis2=-1) / 3.0
    a11, a22, a33 = a[..., 0, 0] - q, a[..., 1, 1] - q, a[..., 2, 2] - q
    a12, a13, a23 = a[..., 0, 1], a[..., 0, 2], a[..., 1, 2]
    p = np.sqrt((a11 * a11 + a22 * a22 + a33 * a33
                 + 2.0 * (a12 * a12 + a13 * a13 + a23 * a23)) / 6.0)
    determinant = (a11 * (a22 * a33 - a23 * a23) - a12 * (a12 * a33 - a23 * a13)
                   + a13 * (a12 * a23 - a22 * a13))
    with np.errstate(invalid='ignore', divide='ignore'):
        r = determinant / (2.0 * p ** 3)
    phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
    largest = q + 2.0 * p * np.cos(phi)
    smallest = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    values = np.stack([smallest, 3.0 * q - largest - smallest, largest], axis=-1)
    exact = ~(np.abs(r) <= 1.0 - _NEAR_DOUBLE)          # (p = 0 gives NaN: exact too)
    if np.any(exact):
        values[exact] = np.linalg.eigvalsh(a[exact])
    return values


def _gram(m: FloatArray) -> FloatArray:
    """m^T m of 3x3 matrices (..., 3, 3), entry by entry (einsum takes five times as long)."""
    out = np.empty(m.shape)
    for i in range(3):
        for j in range(i, 3):
            out[..., i, j] = out[..., j, i] = (m[..., 0, i] * m[..., 0, j]
                                               + m[..., 1, i] * m[..., 1, j]
                                               + m[..., 2, i] * m[..., 2, j])
    return out


def _determinant(m: FloatArray) -> FloatArray:
    """det of 3x3 matrices (..., 3, 3) by cofactors (np.linalg.det: ten times as long)."""
    return (m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
            - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
            + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0]))


def conditioning(position: ArrayLike, leg_length: float) -> Conditioning:
    """Compute psi, kappa and singularity distances (eq. 3, 5, 7, 8) at one or N points."""
    p = _as_points(position, 'position')
    root = _leg_root(p, leg_length)
    legs = leg_vectors(p, p + root)
    inverse = legs / (-root)[..., np.newaxis]
    # Singular values of J^-1 from the eigenvalues of the symmetric (J^-1)^T J^-1, ascending.
    gram = _gram(inverse)
    sigma = np.sqrt(np.clip(symmetric_eigenvalues(gram), 0.0, None))
    with np.errstate(divide='ignore'):
        psi = 1.0 / sigma          # descending: psi_1 = 1 / sigma_min(J^-1)
        kappa = sigma[..., 2] / sigma[..., 0]
    return Conditioning(
        psi=psi,
        kappa=kappa,
        eta=-root,
        serial_margin=root / leg_length,
        parallel_margin=np.abs(_determinant(legs)) / leg_length ** 3,
    )
