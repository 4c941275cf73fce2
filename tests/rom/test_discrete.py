"""Tests of the relinearised discrete model, eqs. (19)-(20) (THEORY §9.1)."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from vfapipe.rom.discrete import discrete_step, exponential_integral, relinearised_discrete_model
from vfapipe.rom.quadratic import QuadraticROM

N_STATES, N_INPUTS = 6, 2


def random_rom(seed: int, heading_state: bool = False, quadratic: float = 1.0) -> QuadraticROM:
    """Random quadratic ROM; with ``heading_state`` state 0 enters nothing (like psi_3): A~(s) singular."""
    rng = np.random.default_rng(seed)
    A_r = rng.standard_normal((N_STATES, N_STATES)) - np.eye(N_STATES)
    Q_r = quadratic * rng.standard_normal((N_STATES, N_STATES, N_STATES))
    Q_r = 0.5 * (Q_r + Q_r.transpose(0, 2, 1))
    if heading_state:
        A_r[:, 0] = 0.0
        Q_r[:, 0, :] = 0.0
        Q_r[:, :, 0] = 0.0
    return QuadraticROM(
        A_r=A_r,
        B_r=rng.standard_normal((N_STATES, N_INPUTS)),
        C_r=rng.standard_normal((3, N_STATES)),
        Q_r=Q_r,
        R=np.eye(N_STATES),
        R_pinv=np.eye(N_STATES),
    )


def phi1_taylor(A: np.ndarray, dt: float, n_terms: int = 40) -> np.ndarray:
    """Phi_1 = sum_k dt^(k+1) A^k / (k+1)! (valid for singular A)."""
    term, total = np.eye(A.shape[0]) * dt, np.zeros_like(A)
    for k in range(n_terms):
        total = total + term
        term = term @ A * dt / (k + 2)
    return total


def accurate_step(rom: QuadraticROM, s: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Reference: DOP853 integration of eq. (17) with u held over [0, dt]."""
    solution = solve_ivp(lambda t, x: rom.rhs(x, u), (0.0, dt), s, method="DOP853", rtol=1e-13, atol=1e-15)
    return solution.y[:, -1]


def test_at_trim_state_matrix_is_matrix_exponential():
    rom = random_rom(seed=0)
    dt = 0.2
    S_bar_A, S_bar_B = relinearised_discrete_model(rom, np.zeros(N_STATES), dt)
    np.testing.assert_allclose(S_bar_A, sla.expm(dt * rom.A_r), atol=1e-12)
    np.testing.assert_allclose(S_bar_B, phi1_taylor(rom.A_r, dt) @ rom.B_r, atol=1e-12)


def test_matches_literal_eq19_for_invertible_jacobian():
    rom = random_rom(seed=1)
    rng = np.random.default_rng(2)
    s = 0.3 * rng.standard_normal(N_STATES)
    dt = 0.2
    jacobian = rom.jacobian(s)
    assert np.linalg.cond(jacobian) < 1e4
    literal_phi1 = np.linalg.solve(jacobian, sla.expm(dt * jacobian) - np.eye(N_STATES))
    S_bar_A, S_bar_B = relinearised_discrete_model(rom, s, dt)
    np.testing.assert_allclose(
        S_bar_A, np.eye(N_STATES) + literal_phi1 @ (rom.A_r + rom.quadratic_matrix(s)), atol=1e-10
    )
    np.testing.assert_allclose(S_bar_B, literal_phi1 @ rom.B_r, atol=1e-10)


def test_singular_jacobian_gives_finite_taylor_result():
    """With a heading-like state A~(s) has an exact zero eigenvalue; eq. (19) with A~^{-1} is undefined."""
    rom = random_rom(seed=3, heading_state=True)
    s = 0.3 * np.random.default_rng(4).standard_normal(N_STATES)
    dt = 0.2
    jacobian = rom.jacobian(s)
    assert np.abs(np.linalg.eigvals(jacobian)).min() < 1e-14
    S_bar_A, S_bar_B = relinearised_discrete_model(rom, s, dt)
    assert np.all(np.isfinite(S_bar_A)) and np.all(np.isfinite(S_bar_B))
    phi1 = phi1_taylor(jacobian, dt)
    np.testing.assert_allclose(
        S_bar_A, np.eye(N_STATES) + phi1 @ (rom.A_r + rom.quadratic_matrix(s)), atol=1e-12
    )
    np.testing.assert_allclose(S_bar_B, phi1 @ rom.B_r, atol=1e-12)
    np.testing.assert_allclose(exponential_integral(jacobian, dt), phi1, atol=1e-12)


def test_linear_rom_step_is_exact_zoh():
    """Without Q_r the linearisation is exact: one step equals the integrated ODE with u held."""
    rom = random_rom(seed=5, quadratic=0.0)
    rng = np.random.default_rng(6)
    s, u = rng.standard_normal(N_STATES), rng.standard_normal(N_INPUTS)
    np.testing.assert_allclose(discrete_step(rom, s, u, 0.2), accurate_step(rom, s, u, 0.2), atol=1e-11)


def test_one_step_error_is_third_order_in_dt_and_quadratic_in_state():
    """Local error of (19) = -dt^3/3 Q_r(c, c) + O(dt^4), c = ds/dt at s_i: ratio 8 when halving dt.

    (The global error over a fixed horizon is O(dt^2), see the next test; THEORY §11 item 14.)
    """
    rom = random_rom(seed=0)
    rng = np.random.default_rng(7)
    s, u = 0.1 * rng.standard_normal(N_STATES), 0.1 * rng.standard_normal(N_INPUTS)
    errors = {}
    for amplitude in (1.0, 0.5):
        for dt in (0.1, 0.05, 0.025):
            error = discrete_step(rom, amplitude * s, amplitude * u, dt) - accurate_step(
                rom, amplitude * s, amplitude * u, dt
            )
            errors[amplitude, dt] = np.linalg.norm(error)
            rate = rom.rhs(amplitude * s, amplitude * u)
            leading = -(dt**3) / 3 * np.einsum("ijk,j,k->i", rom.Q_r, rate, rate)
            # the next term is O(dt^4): relative deviation from the leading term ~ dt (measured 1.05 dt)
            assert np.linalg.norm(error - leading) < 1.5 * dt * np.linalg.norm(leading)
    for amplitude in (1.0, 0.5):
        assert errors[amplitude, 0.05] / errors[amplitude, 0.025] == pytest.approx(8.0, rel=0.1)
        assert errors[amplitude, 0.1] / errors[amplitude, 0.05] == pytest.approx(8.0, rel=0.1)
    # Halving state and input (c halves) divides the error by about 4.
    assert errors[1.0, 0.025] / errors[0.5, 0.025] == pytest.approx(4.0, rel=0.15)


def test_global_error_over_fixed_horizon_is_second_order():
    rom = random_rom(seed=0)
    rng = np.random.default_rng(7)
    s0, u = 0.1 * rng.standard_normal(N_STATES), 0.1 * rng.standard_normal(N_INPUTS)
    reference = accurate_step(rom, s0, u, 1.0)
    errors = []
    for dt in (0.1, 0.05, 0.025):
        s = s0.copy()
        for _ in range(math.floor(1.0 / dt + 0.5)):
            s = discrete_step(rom, s, u, dt)
        errors.append(np.linalg.norm(s - reference))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 4.0, rtol=0.1)
