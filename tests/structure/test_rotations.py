"""Tests of vfapipe.structure.rotations against independent references (scipy expm, quadrature, ODE
integration, finite differences, closed-form rotations)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from vfapipe.structure.rotations import (
    elementary_rotation,
    euler_body_rate_matrix,
    euler_rate_matrix,
    euler_zyx_from_matrix,
    exp_so3,
    h_matrix,
    log_so3,
    matrix_from_euler_zyx,
    matrix_to_quat,
    quat_normalise,
    quat_rate,
    quat_to_matrix,
    skew,
    unskew,
)

RNG_SEED = 20240613


def _random_unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


# rotation angles spanning the series branches, the thresholds and large angles
ANGLES = np.array(
    [0.0, 1e-12, 1e-8, 9.99e-7, 1.001e-6, 1e-4, 0.0999, 0.1001, 0.3, 1.0, 2.0, 3.0, np.pi - 1e-6, 5.0, 9.0]
)


def test_skew_is_cross_product_and_unskew_inverts_it() -> None:
    rng = np.random.default_rng(RNG_SEED)
    a, b = rng.normal(size=(2, 7, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", skew(a), b), np.cross(a, b), atol=1e-15)
    np.testing.assert_array_equal(unskew(skew(a)), a)
    # unskew takes the skew-symmetric part: a symmetric addition is ignored
    sym = rng.normal(size=(7, 3, 3))
    np.testing.assert_allclose(unskew(skew(a) + sym + np.swapaxes(sym, 1, 2)), a, atol=1e-15)


def test_exp_so3_equals_matrix_exponential() -> None:
    rng = np.random.default_rng(RNG_SEED)
    theta = ANGLES[:, None] * _random_unit_vectors(rng, ANGLES.size)
    R = exp_so3(theta)
    reference = np.array([expm(skew(t)) for t in theta])
    np.testing.assert_allclose(R, reference, atol=1e-14)
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=5e-15)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)


def test_exp_so3_batch_shape_and_axis_invariance() -> None:
    rng = np.random.default_rng(RNG_SEED)
    theta = rng.normal(size=(4, 5, 3))
    R = exp_so3(theta)
    assert R.shape == (4, 5, 3, 3)
    # the rotation axis is a fixed vector: R theta = theta
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", R, theta), theta, atol=1e-14)


def test_h_matrix_equals_quadrature_of_exponential() -> None:
    """H(Theta) = int_0^1 expm(tau skew(Theta)) dtau by 40-point Gauss-Legendre (exact to round-off for an
    entire integrand with |Theta| <= 9: error ~ 9^80 / 80! ~ 1e-43)."""
    rng = np.random.default_rng(RNG_SEED + 1)
    theta = ANGLES[:, None] * _random_unit_vectors(rng, ANGLES.size)
    nodes, weights = np.polynomial.legendre.leggauss(40)
    tau, weights = 0.5 * (nodes + 1.0), 0.5 * weights
    H = h_matrix(theta)
    for k, theta_k in enumerate(theta):
        reference = sum(w * expm(t * skew(theta_k)) for t, w in zip(tau, weights, strict=True))
        np.testing.assert_allclose(H[k], reference, atol=1e-12, err_msg=f"|theta| = {ANGLES[k]}")


def test_h_matrix_identities() -> None:
    """skew(Theta) H = exp - I (d/dtau exp(tau Th) = Th exp(tau Th)); H(-Theta) = H(Theta)^T; H(0) = I."""
    rng = np.random.default_rng(RNG_SEED + 2)
    theta = ANGLES[:, None] * _random_unit_vectors(rng, ANGLES.size)
    H = h_matrix(theta)
    np.testing.assert_allclose(skew(theta) @ H, exp_so3(theta) - np.eye(3), atol=1e-14)
    np.testing.assert_allclose(h_matrix(-theta), np.swapaxes(H, 1, 2), atol=1e-15)
    np.testing.assert_array_equal(h_matrix(np.zeros(3)), np.eye(3))


@pytest.mark.parametrize(
    "angle", [0.0, 1e-10, 1e-7, 1e-3, 0.5, 2.0, 3.1, np.pi - 1e-6, np.pi - 1e-9, np.pi - 1e-12]
)
def test_log_exp_round_trip(angle: float) -> None:
    rng = np.random.default_rng(RNG_SEED + 3)
    theta = angle * _random_unit_vectors(rng, 6)
    recovered = log_so3(exp_so3(theta))
    # the quaternion route keeps full accuracy up to pi - 1e-12 (the trace/arccos route would give ~1e-6 there)
    np.testing.assert_allclose(recovered, theta, rtol=0, atol=1e-14)
    np.testing.assert_allclose(exp_so3(recovered), exp_so3(theta), atol=1e-14)


def test_log_at_exactly_pi_and_beyond() -> None:
    rng = np.random.default_rng(RNG_SEED + 4)
    axes = _random_unit_vectors(rng, 5)
    R_pi = exp_so3(np.pi * axes)
    theta_pi = log_so3(R_pi)
    np.testing.assert_allclose(np.linalg.norm(theta_pi, axis=1), np.pi, atol=1e-14)
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", theta_pi, axes)), np.pi, atol=1e-13)
    np.testing.assert_allclose(exp_so3(theta_pi), R_pi, atol=1e-14)
    # angles above pi map to the equivalent vector (angle - 2 pi) along the same axis
    theta_big = 4.0 * axes
    np.testing.assert_allclose(log_so3(exp_so3(theta_big)), (4.0 - 2 * np.pi) * axes, atol=1e-14)


def test_quaternion_matrix_round_trip_and_half_angle_form() -> None:
    rng = np.random.default_rng(RNG_SEED + 5)
    axes = _random_unit_vectors(rng, ANGLES.size)
    angles = np.minimum(ANGLES, np.pi)
    quat = np.concatenate([np.cos(angles / 2)[:, None], np.sin(angles / 2)[:, None] * axes], axis=1)
    # zeta = (cos a/2, sin a/2 n) is the rotation exp(a skew(n))
    np.testing.assert_allclose(quat_to_matrix(quat), exp_so3(angles[:, None] * axes), atol=5e-15)
    np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(quat)), quat, atol=5e-15)
    # random matrices, incl. all four Shepperd branches: R -> zeta -> R; sign convention zeta0 >= 0
    R = exp_so3(rng.uniform(0, np.pi, size=(200, 1)) * _random_unit_vectors(rng, 200))
    R = np.concatenate([R, np.diag([1.0, -1.0, -1.0])[None], np.diag([-1.0, 1.0, -1.0])[None]], axis=0)
    quat_R = matrix_to_quat(R)
    np.testing.assert_allclose(quat_to_matrix(quat_R), R, atol=5e-15)
    np.testing.assert_allclose(np.linalg.norm(quat_R, axis=1), 1.0, atol=1e-15)
    assert np.all(quat_R[:, 0] >= 0.0)
    np.testing.assert_allclose(quat_normalise(3.0 * quat), quat, atol=1e-15)


def test_quat_rate_is_derivative_of_matrix() -> None:
    """d/dt quat_to_matrix(zeta) along zeta_dot = quat_rate(zeta, omega) equals T skew(omega) (eq. (4)).
    quat_to_matrix is quadratic, so the central difference is exact up to round-off."""
    rng = np.random.default_rng(RNG_SEED + 6)
    quat = quat_normalise(rng.normal(size=(10, 4)))
    omega = rng.normal(size=(10, 3))
    rate = quat_rate(quat, omega)
    step = 1e-4
    derivative = (quat_to_matrix(quat + step * rate) - quat_to_matrix(quat - step * rate)) / (2 * step)
    np.testing.assert_allclose(derivative, quat_to_matrix(quat) @ skew(omega), atol=1e-11)
    # the rate is tangent to the unit sphere
    np.testing.assert_allclose(np.einsum("ni,ni->n", quat, rate), 0.0, atol=1e-15)


def test_quaternion_integration_of_constant_body_rate() -> None:
    """dT/dt = T skew(omega), omega constant in body axes => T(t) = T(0) exp(t skew(omega))."""
    T_start = exp_so3(np.array([0.4, -1.1, 2.0]))
    omega = np.array([0.7, -0.3, 1.9])
    t_end = 4.0
    solution = solve_ivp(
        lambda _t, z: quat_rate(z, omega),
        (0.0, t_end),
        matrix_to_quat(T_start),
        method="DOP853",
        rtol=1e-13,
        atol=1e-14,
        dense_output=True,
    )
    times = np.linspace(0.0, t_end, 9)
    quat = quat_normalise(solution.sol(times).T)
    np.testing.assert_allclose(quat_to_matrix(quat), T_start @ exp_so3(times[:, None] * omega), atol=1e-10)


def test_elementary_rotations_are_right_handed() -> None:
    e1, e2, e3 = np.eye(3)
    quarter = np.pi / 2
    np.testing.assert_allclose(elementary_rotation("x", quarter) @ e2, e3, atol=1e-16)
    np.testing.assert_allclose(elementary_rotation("y", quarter) @ e3, e1, atol=1e-16)
    np.testing.assert_allclose(elementary_rotation("z", quarter) @ e1, e2, atol=1e-16)
    angles = np.array([-2.0, 0.3, 1.7])
    for axis, unit in zip((0, 1, 2), np.eye(3), strict=True):
        np.testing.assert_allclose(
            elementary_rotation(axis, angles), exp_so3(angles[:, None] * unit), atol=1e-15
        )
    with pytest.raises(ValueError):
        elementary_rotation("w", 0.1)  # type: ignore[arg-type]


def _random_euler(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n),
            rng.uniform(-np.pi, np.pi, n),
        ],
        axis=1,
    )


def test_euler_zyx_round_trip_and_definition() -> None:
    rng = np.random.default_rng(RNG_SEED + 8)
    psi = _random_euler(rng, 500)
    T_r = matrix_from_euler_zyx(psi)
    product = (
        elementary_rotation("z", psi[:, 2])
        @ elementary_rotation("y", psi[:, 1])
        @ elementary_rotation("x", psi[:, 0])
    )
    np.testing.assert_allclose(T_r, product, atol=1e-15)
    np.testing.assert_allclose(euler_zyx_from_matrix(T_r), psi, atol=1e-12)
    # THEORY §9.2 formulas, written out
    np.testing.assert_allclose(psi[:, 1], -np.arcsin(T_r[:, 2, 0]), atol=1e-9)
    # THEORY §7.1: gravity in T_r-body axes, T_r^T (0, 0, -g) = -g (-s2, s1 c2, c1 c2)
    g = 9.80665
    s1, c1, s2, c2 = np.sin(psi[:, 0]), np.cos(psi[:, 0]), np.sin(psi[:, 1]), np.cos(psi[:, 1])
    np.testing.assert_allclose(
        np.einsum("nji,j->ni", T_r, np.array([0.0, 0.0, -g])),
        -g * np.stack([-s2, s1 * c2, c1 * c2], 1),
        atol=1e-14,
    )
    # a pure pitch psi1 about x tilts the forward axis e2 up: R1(psi1) e2 = (0, c1, s1)
    np.testing.assert_allclose(
        matrix_from_euler_zyx([0.2, 0.0, 0.0]) @ np.eye(3)[1], [0, np.cos(0.2), np.sin(0.2)]
    )


def test_euler_rate_matrix_against_finite_differences() -> None:
    """psi_dot = B^-1 Omega' with skew(Omega') = T_r^T dT_r/dt (THEORY §7.1), checked by central differences of
    matrix_from_euler_zyx along random psi_dot (step 1e-5, error ~1e-10)."""
    rng = np.random.default_rng(RNG_SEED + 9)
    psi = _random_euler(rng, 50) * np.array([1.0, 0.9, 1.0])
    psi_dot = rng.normal(size=(50, 3))
    step = 1e-5
    T_dot = (matrix_from_euler_zyx(psi + step * psi_dot) - matrix_from_euler_zyx(psi - step * psi_dot)) / (
        2 * step
    )
    body_rate = unskew(np.swapaxes(matrix_from_euler_zyx(psi), 1, 2) @ T_dot)
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", euler_rate_matrix(psi), body_rate), psi_dot, rtol=0, atol=1e-8
    )
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", euler_body_rate_matrix(psi), psi_dot), body_rate, atol=1e-8
    )
    np.testing.assert_allclose(
        euler_rate_matrix(psi) @ euler_body_rate_matrix(psi),
        np.broadcast_to(np.eye(3), (50, 3, 3)),
        atol=1e-12,
    )


def test_euler_rate_matrix_small_angle_form() -> None:
    """THEORY §7.1: B^-1 = I + D(psi) + O(psi^2), D = [[0,0,psi2],[0,0,-psi1],[0,psi1,0]]."""
    rng = np.random.default_rng(RNG_SEED + 10)
    direction = rng.normal(size=3)
    errors = []
    for scale in (1e-2, 5e-3):
        psi = scale * direction
        D = np.array([[0, 0, psi[1]], [0, 0, -psi[0]], [0, psi[0], 0]])
        errors.append(np.abs(euler_rate_matrix(psi) - np.eye(3) - D).max())
    assert errors[0] < 2.0 * np.dot(direction, direction) * 1e-4
    np.testing.assert_allclose(errors[0] / errors[1], 4.0, rtol=0.05)  # second order
