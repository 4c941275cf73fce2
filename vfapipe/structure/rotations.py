"""Finite rotations: SO(3) exponential/logarithm, the H (tangent-integral) matrix, unit quaternions and the
z-y'-x'' Euler angles of the paper's attitude states (THEORY §0, §3.1, §3.2, §7.1, §9.2).

Conventions (THEORY §0): ``skew(a) @ b = a x b``; a rotation matrix T maps local components to inertial ones
(columns = local base vectors); quaternions are scalar-first, ``zeta = (zeta0, zeta_v)``, with
``T = (zeta0^2 - zeta_v.zeta_v) I + 2 zeta_v zeta_v^T + 2 zeta0 skew(zeta_v)``.
Every function is vectorised over arbitrary leading batch axes ("...").
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfapipe.jit import kernel

FloatArray = NDArray[np.float64]

SMALL_ANGLE = 1.0e-6
"""Below this rotation angle the trigonometric coefficients use their Taylor series (THEORY §3.2)."""

_H2_SERIES_ANGLE = 0.1
"""Below this angle (theta - sin theta)/theta^3 uses its series (the closed form cancels catastrophically)."""


@kernel
def so3_coefficients(angle: float, small_angle: float, series_angle: float) -> tuple[float, float, float]:
    """(sin t / t, (1 − cos t)/t², (t − sin t)/t³) of one angle t ≥ 0 in scalar arithmetic, with the series of
    :func:`_sin_over_angle`, :func:`_one_minus_cos_over_angle_sq` and :func:`_angle_minus_sin_over_angle_cube`
    below ``small_angle`` (the first two) and ``series_angle`` (the third): the coefficients of exp_so3 and of
    the right Jacobian J_r in the compiled kernels."""
    a2 = angle * angle
    if angle < small_angle:
        sin_c = 1.0 - a2 / 6.0
        cos_c = 0.5 - a2 / 24.0
    else:
        sin_c = np.sin(angle) / angle
        half = np.sin(0.5 * angle) / angle
        cos_c = 2.0 * (half * half)
    if angle < series_angle:
        cube_c = 1.0 / 6.0 - a2 * (1.0 / 120.0 - a2 * (1.0 / 5040.0 - a2 * (1.0 / 362880.0 - a2 / 39916800.0)))
    else:
        cube_c = (angle - np.sin(angle)) / (angle * a2)
    return sin_c, cos_c, cube_c


@kernel
def put_skew(out: FloatArray, t0: float, t1: float, t2: float) -> None:
    """Write skew((t0, t1, t2)) into the 3x3 array ``out`` in place (the compiled kernels' :func:`skew`)."""
    out[0, 0], out[0, 1], out[0, 2] = 0.0, -t2, t1
    out[1, 0], out[1, 1], out[1, 2] = t2, 0.0, -t0
    out[2, 0], out[2, 1], out[2, 2] = -t1, t0, 0.0


# --------------------------------------------------------------------------------------------------------------
# skew operator


def skew(v: ArrayLike) -> FloatArray:
    """Cross-product matrix, ``skew(a) @ b = a x b`` (THEORY §0). Shape (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape + (3,))  # filled entry by entry: several times faster than stacking rows
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def unskew(S: ArrayLike) -> FloatArray:
    """Axial vector of the skew-symmetric part of S (inverse of :func:`skew`). Shape (..., 3, 3) -> (..., 3)."""
    S = np.asarray(S, dtype=float)
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]], axis=-1
    )


# --------------------------------------------------------------------------------------------------------------
# scalar coefficient functions of the rotation angle (stable at 0)


def _sin_over_angle(angle: FloatArray) -> FloatArray:
    """sin(t)/t, series 1 - t^2/6 below SMALL_ANGLE."""
    small = angle < SMALL_ANGLE
    safe = np.where(small, 1.0, angle)
    return np.where(small, 1.0 - angle**2 / 6.0, np.sin(safe) / safe)


def _one_minus_cos_over_angle_sq(angle: FloatArray) -> FloatArray:
    """(1 - cos t)/t^2 = 2 sin^2(t/2)/t^2 (cancellation-free), series 1/2 - t^2/24 below SMALL_ANGLE."""
    small = angle < SMALL_ANGLE
    safe = np.where(small, 1.0, angle)
    return np.where(small, 0.5 - angle**2 / 24.0, 2.0 * (np.sin(0.5 * safe) / safe) ** 2)


def _angle_minus_sin_over_angle_cube(angle: FloatArray) -> FloatArray:
    """(t - sin t)/t^3; alternating series to t^8 below 0.1 (truncation < 1e-20), closed form above."""
    small = angle < _H2_SERIES_ANGLE
    safe = np.where(small, 1.0, angle)
    t2 = angle**2
    series = 1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 * (1.0 / 362880.0 - t2 / 39916800.0)))
    return np.where(small, series, (safe - np.sin(safe)) / safe**3)


# --------------------------------------------------------------------------------------------------------------
# SO(3) exponential, H matrix, logarithm


def exp_so3(theta_vec: ArrayLike) -> FloatArray:
    """Rotation matrix exp(skew(Theta)) by Rodrigues' formula (THEORY §3.2).

    ``exp = I + sin(t)/t Th + (1 - cos t)/t^2 Th^2``, t = |Theta|, series for t < 1e-6.
    Shape (..., 3) -> (..., 3, 3).
    """
    theta_vec = np.asarray(theta_vec, dtype=float)
    angle = np.linalg.norm(theta_vec, axis=-1)[..., None, None]
    S = skew(theta_vec)
    return np.eye(3) + _sin_over_angle(angle) * S + _one_minus_cos_over_angle_sq(angle) * (S @ S)


def h_matrix(theta_vec: ArrayLike) -> FloatArray:
    """Tangent integral H(Theta) = int_0^1 exp(tau skew(Theta)) dtau (THEORY §3.2, position update of eq. (7b)).

    ``H = I + (1 - cos t)/t^2 Th + (t - sin t)/t^3 Th^2``; series near t = 0. It satisfies
    ``skew(Theta) @ H(Theta) = exp_so3(Theta) - I``. Shape (..., 3) -> (..., 3, 3).
    """
    theta_vec = np.asarray(theta_vec, dtype=float)
    angle = np.linalg.norm(theta_vec, axis=-1)[..., None, None]
    S = skew(theta_vec)
    return (
        np.eye(3)
        + _one_minus_cos_over_angle_sq(angle) * S
        + _angle_minus_sin_over_angle_cube(angle) * (S @ S)
    )


def log_so3(R: ArrayLike) -> FloatArray:
    """Rotation vector Theta with exp_so3(Theta) = R and |Theta| in [0, pi]. Shape (..., 3, 3) -> (..., 3).

    Computed through the quaternion of R (Shepperd's branch selection), ``Theta = 2 atan2(|zeta_v|, zeta0)
    zeta_v/|zeta_v|``, which stays accurate near pi where the trace/arccos route loses half the digits.
    At exactly pi the sign of the returned axis is arbitrary (both are valid logarithms).
    """
    quat = matrix_to_quat(R)
    scalar = quat[..., 0]
    vector = quat[..., 1:]
    sin_half = np.linalg.norm(vector, axis=-1)
    small = sin_half < SMALL_ANGLE
    safe_sin = np.where(small, 1.0, sin_half)
    # angle/sin_half = 2 atan2(s, c)/s; near s = 0 (then c ~ 1): (2/c)(1 - s^2/(3 c^2))
    safe_cos = np.where(small, scalar, 1.0)
    series = 2.0 / safe_cos * (1.0 - (sin_half / safe_cos) ** 2 / 3.0)
    factor = np.where(small, series, 2.0 * np.arctan2(safe_sin, scalar) / safe_sin)
    return factor[..., None] * vector


# --------------------------------------------------------------------------------------------------------------
# quaternions (THEORY §3.1)


def quat_normalise(quat: ArrayLike) -> FloatArray:
    """Unit quaternion zeta/|zeta|. Shape (..., 4) -> (..., 4)."""
    quat = np.asarray(quat, dtype=float)
    return quat / np.linalg.norm(quat, axis=-1, keepdims=True)


def quat_to_matrix(quat: ArrayLike) -> FloatArray:
    """Rotation matrix of a unit quaternion, T = (z0^2 - zv.zv) I + 2 zv zv^T + 2 z0 skew(zv) (THEORY §3.1).

    The quaternion is used as given (normalise it with :func:`quat_normalise`). Shape (..., 4) -> (..., 3, 3).
    """
    quat = np.asarray(quat, dtype=float)
    scalar = quat[..., 0, None, None]
    vector = quat[..., 1:]
    vv = np.sum(vector**2, axis=-1)[..., None, None]
    return (
        (scalar**2 - vv) * np.eye(3)
        + 2.0 * vector[..., :, None] * vector[..., None, :]
        + 2.0 * scalar * skew(vector)
    )


def matrix_to_quat(R: ArrayLike) -> FloatArray:
    """Unit quaternion (scalar first, zeta0 >= 0) of a rotation matrix, Shepperd's method. (..., 3, 3) -> (..., 4).

    The branch with the largest of (trace, R11, R22, R33) is used, so the divisor is always >= 1/2.
    """
    R = np.asarray(R, dtype=float)
    r00, r11, r22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = r00 + r11 + r22
    # antisymmetric (4 zeta0 zeta_v) and symmetric (4 zeta_i zeta_j) off-diagonal combinations
    a0, a1, a2 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s01, s02, s12 = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        w = 0.5 * np.sqrt(np.maximum(1.0 + trace, 0.0))
        x = 0.5 * np.sqrt(np.maximum(1.0 + 2.0 * r00 - trace, 0.0))
        y = 0.5 * np.sqrt(np.maximum(1.0 + 2.0 * r11 - trace, 0.0))
        z = 0.5 * np.sqrt(np.maximum(1.0 + 2.0 * r22 - trace, 0.0))
        candidates = np.stack(
            [
                np.stack([w, a0 / (4 * w), a1 / (4 * w), a2 / (4 * w)], axis=-1),
                np.stack([a0 / (4 * x), x, s01 / (4 * x), s02 / (4 * x)], axis=-1),
                np.stack([a1 / (4 * y), s01 / (4 * y), y, s12 / (4 * y)], axis=-1),
                np.stack([a2 / (4 * z), s02 / (4 * z), s12 / (4 * z), z], axis=-1),
            ],
            axis=-2,
        )
    branch = np.argmax(np.stack([trace, r00, r11, r22], axis=-1), axis=-1)
    quat = np.take_along_axis(candidates, branch[..., None, None], axis=-2)[..., 0, :]
    quat = np.where(quat[..., :1] < 0.0, -quat, quat)
    return quat_normalise(quat)


def quat_rate(quat: ArrayLike, omega_body: ArrayLike) -> FloatArray:
    """Quaternion rate for dT/dt = T skew(omega), omega in body components (eq. (4), THEORY §3.1).

    ``dz0/dt = -1/2 omega.zv``, ``dzv/dt = 1/2 (z0 omega + zv x omega)``, i.e. ``1/2 zeta (x) (0, omega)``.
    Shapes (..., 4), (..., 3) -> (..., 4).
    """
    quat = np.asarray(quat, dtype=float)
    omega_body = np.asarray(omega_body, dtype=float)
    scalar = quat[..., :1]
    vector = quat[..., 1:]
    scalar_rate = -0.5 * np.sum(omega_body * vector, axis=-1, keepdims=True)
    vector_rate = 0.5 * (scalar * omega_body + np.cross(vector, omega_body))
    return np.concatenate([scalar_rate, vector_rate], axis=-1)


# --------------------------------------------------------------------------------------------------------------
# elementary rotations and the paper's Euler angles (THEORY §7.1, §9.2)

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2, 0: 0, 1: 1, 2: 2}


def elementary_rotation(axis: Literal["x", "y", "z", 0, 1, 2], angle: ArrayLike) -> FloatArray:
    """Right-handed elementary rotation R_a(angle) about body axis ``axis`` ('x'|'y'|'z' or 0|1|2).

    R_1 = [[1,0,0],[0,c,-s],[0,s,c]], R_2 = [[c,0,s],[0,1,0],[-s,0,c]], R_3 = [[c,-s,0],[s,c,0],[0,0,1]].
    Shape (...) -> (..., 3, 3).
    """
    if axis not in _AXIS_INDEX:
        raise ValueError(f"axis must be one of 'x', 'y', 'z', 0, 1, 2; got {axis!r}")
    angle = np.asarray(angle, dtype=float)
    cos_a, sin_a = np.cos(angle), np.sin(angle)
    i = _AXIS_INDEX[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    R = np.zeros(angle.shape + (3, 3))
    R[..., i, i] = 1.0
    R[..., j, j] = cos_a
    R[..., k, k] = cos_a
    R[..., j, k] = -sin_a
    R[..., k, j] = sin_a
    return R


def matrix_from_euler_zyx(psi: ArrayLike) -> FloatArray:
    """Attitude T_r = R3(psi3) R2(psi2) R1(psi1) (THEORY §7.1); psi = (pitch about x, roll about y, heading
    about z). Shape (..., 3) -> (..., 3, 3)."""
    psi = np.asarray(psi, dtype=float)
    return (
        elementary_rotation("z", psi[..., 2])
        @ elementary_rotation("y", psi[..., 1])
        @ elementary_rotation("x", psi[..., 0])
    )


def euler_zyx_from_matrix(T_r: ArrayLike) -> FloatArray:
    """Euler angles psi = (psi1, psi2, psi3) of T_r = R3(psi3) R2(psi2) R1(psi1) (THEORY §9.2).

    psi2 = -asin T[2,0] (evaluated as atan2(-T[2,0], hypot(T[2,1], T[2,2])), exact to round-off also near
    +-pi/2), psi1 = atan2(T[2,1], T[2,2]), psi3 = atan2(T[1,0], T[0,0]); psi2 in [-pi/2, pi/2], psi1, psi3 in
    (-pi, pi]. Shape (..., 3, 3) -> (..., 3).
    """
    T_r = np.asarray(T_r, dtype=float)
    psi1 = np.arctan2(T_r[..., 2, 1], T_r[..., 2, 2])
    psi2 = np.arctan2(-T_r[..., 2, 0], np.hypot(T_r[..., 2, 1], T_r[..., 2, 2]))
    psi3 = np.arctan2(T_r[..., 1, 0], T_r[..., 0, 0])
    return np.stack([psi1, psi2, psi3], axis=-1)


def euler_body_rate_matrix(psi: ArrayLike) -> FloatArray:
    """B(psi) with Omega' = B(psi) dpsi/dt, Omega' = body angular velocity of T_r (skew(Omega') = T_r^T dT_r/dt).

    B = [e1, R1^T e2, R1^T R2^T e3] = [[1, 0, -s2], [0, c1, s1 c2], [0, -s1, c1 c2]]. Shape (..., 3) -> (..., 3, 3).
    """
    psi = np.asarray(psi, dtype=float)
    c1, s1 = np.cos(psi[..., 0]), np.sin(psi[..., 0])
    c2, s2 = np.cos(psi[..., 1]), np.sin(psi[..., 1])
    zero, one = np.zeros_like(c1), np.ones_like(c1)
    rows = (
        np.stack([one, zero, -s2], axis=-1),
        np.stack([zero, c1, s1 * c2], axis=-1),
        np.stack([zero, -s1, c1 * c2], axis=-1),
    )
    return np.stack(rows, axis=-2)


def euler_rate_matrix(psi: ArrayLike) -> FloatArray:
    """B(psi)^-1 of eq. (11) / THEORY §7.1: dpsi/dt = B^-1 Omega' with Omega' = T_0e omega_0.

    B^-1 = (1/c2) [[c2, s1 s2, c1 s2], [0, c1 c2, -s1 c2], [0, s1, c1]] (singular at psi2 = +-pi/2).
    Shape (..., 3) -> (..., 3, 3).
    """
    psi = np.asarray(psi, dtype=float)
    c1, s1 = np.cos(psi[..., 0]), np.sin(psi[..., 0])
    c2, s2 = np.cos(psi[..., 1]), np.sin(psi[..., 1])
    zero = np.zeros_like(c1)
    rows = (
        np.stack([c2, s1 * s2, c1 * s2], axis=-1),
        np.stack([zero, c1 * c2, -s1 * c2], axis=-1),
        np.stack([zero, s1, c1], axis=-1),
    )
    return np.stack(rows, axis=-2) / c2[..., None, None]


def quat_product(p: FloatArray, q: FloatArray) -> FloatArray:
    """Hamilton product p ⊗ q (..., 4) of quaternions (..., 4), scalar first: quat_to_matrix(p ⊗ q) =
    quat_to_matrix(p) quat_to_matrix(q) (THEORY §3.1)."""
    p0, p1, p2, p3 = np.moveaxis(np.asarray(p, dtype=float), -1, 0)
    q0, q1, q2, q3 = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3, p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
                     p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1, p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0], axis=-1)


def euler_quat_and_derivative(psi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(ζ_r (4,), ∂ζ_r/∂ψ (4, 3)) of the quaternion of T_r(ψ) = R3(ψ3) R2(ψ2) R1(ψ1) (THEORY §7.1):
    ζ_r = ζ3 ⊗ ζ2 ⊗ ζ1 with ζ_a = (cos ψ_a/2, sin ψ_a/2 e_a), closed form."""
    half = 0.5 * np.asarray(psi, dtype=float)
    cos, sin = np.cos(half), np.sin(half)
    factors, derivatives = np.zeros((3, 4)), np.zeros((3, 4))
    factors[:, 0], derivatives[:, 0] = cos, -0.5 * sin
    factors[[0, 1, 2], [1, 2, 3]], derivatives[[0, 1, 2], [1, 2, 3]] = sin, 0.5 * cos
    z3, z2, z1 = factors[2], factors[1], factors[0]
    quat = quat_product(quat_product(z3, z2), z1)
    d = np.stack([quat_product(quat_product(z3, z2), derivatives[0]),
                  quat_product(quat_product(z3, derivatives[1]), z1),
                  quat_product(quat_product(derivatives[2], z2), z1)], axis=1)
    return quat, d


def euler_matrix_derivative(psi: FloatArray) -> FloatArray:
    """∂T_r/∂ψ_i (3, 3, 3), index i first, of T_r = R3(ψ3) R2(ψ2) R1(ψ1)
    (:func:`matrix_from_euler_zyx`): R_a' = R_a ẽ_a."""
    R1, R2, R3 = (elementary_rotation(axis, angle) for axis, angle in zip("xyz", psi, strict=True))
    e1, e2, e3 = (skew(e) for e in np.eye(3))
    return np.stack([R3 @ R2 @ R1 @ e1, R3 @ R2 @ e2 @ R1, R3 @ e3 @ R2 @ R1])


def euler_rate_matrix_derivative(psi: FloatArray) -> FloatArray:
    """∂B(ψ)⁻¹/∂ψ_i (3, 3, 3), index i first, of :func:`euler_rate_matrix`
    B⁻¹ = [[1, s1 t2, c1 t2], [0, c1, −s1], [0, s1/c2, c1/c2]] (t2 = tan ψ2); closed form (zero in ψ3)."""
    c1, s1 = np.cos(psi[0]), np.sin(psi[0])
    c2, s2 = np.cos(psi[1]), np.sin(psi[1])
    d = np.zeros((3, 3, 3))
    d[0] = [[0.0, c1 * s2 / c2, -s1 * s2 / c2], [0.0, -s1, -c1], [0.0, c1 / c2, -s1 / c2]]
    d[1] = [[0.0, s1 / c2**2, c1 / c2**2], [0.0, 0.0, 0.0], [0.0, s1 * s2 / c2**2, c1 * s2 / c2**2]]
    return d
