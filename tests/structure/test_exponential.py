"""Exponential Runge–Kutta plant integrator (vfapipe.structure.exponential, issue 10) and the early-stop contract
of structure.solvers.integrate.

References: the φ-functions as blocks of the matrix exponential of an augmented matrix (scipy ``expm``; Higham,
"Functions of Matrices", 2008, Thm 10.40 form), the exact solution y(t) = e^{tA} y0 + t φ1(tA) b of a linear
system with constant forcing, a DOP853 rtol 1e-12 solution of a nonlinear system, and the closed-form time at
which y' = y reaches a level.
"""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest
import scipy.linalg as sla

from vfapipe.config.schema import IntegratorConfig
from vfapipe.structure.exponential import (
    GROUP_FLOOR,
    Linearisation,
    error_scale,
    finite_difference_rhs_jacobian,
    step_ladder,
    taylor_terms,
)
from vfapipe.structure.solvers import integrate, integrate_with


def _phi_blocks(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """φ1, φ2, φ3 of A (n, n) from expm of the (4n, 4n) block matrix [[A, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], 0]."""
    n = A.shape[0]
    Z = np.zeros((4 * n, 4 * n))
    Z[:n, :n] = A
    for k in range(3):
        Z[k * n : (k + 1) * n, (k + 1) * n : (k + 2) * n] = np.eye(n)
    E = sla.expm(Z)
    return E[:n, n : 2 * n], E[:n, 2 * n : 3 * n], E[:n, 3 * n :]


def _oscillators(omega: np.ndarray, zeta: float) -> np.ndarray:
    """Block-diagonal (2m, 2m) matrix of lightly damped oscillators x'' + 2ζω x' + ω² x = 0 (state (x, x'))."""
    blocks = [np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]]) for w in omega]
    return sla.block_diag(*blocks)


def _assert_step_matrices(m, step: float, J: np.ndarray) -> None:
    """The ETDRK4 step matrices ``m`` of one level against the φ-functions of step·J (expm of the block matrix)."""
    p1, p2, p3 = _phi_blocks(step * J)
    half1, _, _ = _phi_blocks(step * J / 2)
    scale = np.abs(step * p1).max()
    assert np.abs(m.full - step * p1).max() < 1e-12 * scale
    assert np.abs(m.half - step / 2 * half1).max() < 1e-12 * scale
    assert np.abs(m.b2 - step * (2 * p2 - 4 * p3)).max() < 1e-12 * scale
    assert np.abs(m.b4 - step * (-p2 + 4 * p3)).max() < 1e-12 * scale


def test_step_matrices_are_the_phi_functions_of_hJ():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(7, 7)) * 40.0
    J[0] = 0.0  # singular, as the flying wing's position states make the plant Jacobian
    h = 0.2
    ladder = step_ladder(J, h, 4)
    for k, m in ladder.items():
        step = h / 2**k
        _assert_step_matrices(m, step, J)


@pytest.mark.parametrize("level", [2, 7, 9])
def test_cached_matrices_of_any_level_are_the_phi_functions_of_hJ(level):
    """Linearisation.matrices: the batch of levels 0-6 near the anchor, the narrow batch (level − 2 … + 1) far
    from it, with the Taylor terms chosen by the norm (taylor_terms): each against expm of the block matrix."""
    rng = np.random.default_rng(2)
    modal = sla.block_diag(*[np.array([[-0.01 * w, w], [-w, -0.01 * w]]) for w in (0.5, 40.0, 250.0, 590.0)])
    mixing = np.eye(8) + 0.3 * rng.normal(size=(8, 8))  # lightly damped modes to 590 rad/s in modal amplitudes
    J = mixing @ modal @ np.linalg.inv(mixing)  # spectrum like the flying wing plant Jacobian
    lin = Linearisation(lambda y: J)
    lin.refresh(np.zeros(8))
    for k in (level, level + 1, max(level - 2, 0)):
        m = lin.matrices(0.2, k)
        step = 0.2 / 2**k
        _assert_step_matrices(m, step, J)
    assert {key[1] for key in lin.ladder} >= {level, level + 1}
    if level >= lin.levels:
        assert {key[1] for key in lin.ladder} == set(range(level - 2, level + 2))


def test_taylor_terms_bound_the_first_omitted_term():
    for norm in (1e-6, 1 / 64, 0.1, 0.25):
        m = taylor_terms(norm)
        assert norm**m / factorial(m) <= 2.0**-56 < norm ** (m - 1) / factorial(m - 1) or m == 2
    assert taylor_terms(0.25) == 13


def test_linear_stiff_oscillators_with_constant_forcing_are_exact_in_one_step_per_segment():
    """Lightly damped modes up to 600 rad/s (as the flying wing's) with a constant input: the linear part is
    propagated exactly, so 0.2-s steps (ωh = 120) reproduce the exact solution to round-off, undamped."""
    A = _oscillators(np.array([2.0, 90.0, 350.0, 600.0]), 1e-3)
    b = np.linspace(1.0, 8.0, A.shape[0])
    y0 = np.linspace(-1.0, 1.0, A.shape[0])
    t_eval = np.arange(11) * 0.2
    history = integrate(lambda t, y: A @ y + b, y0, 2.0, t_eval, method="exponential", jacobian=lambda y: A)
    exact = np.array([sla.expm(t * A) @ y0 + t * _phi_blocks(t * A)[0] @ b for t in t_eval])
    assert history.success and history.t.size == t_eval.size
    assert np.abs(history.y - exact).max() < 1e-9 * np.abs(exact).max()
    assert history.n_rhs <= 4 * 10 + 10  # one 4-stage step per 0.2-s segment (+ one start-of-segment call each)


def test_nonlinear_system_matches_a_tight_dop853_solution():
    """A stiff oscillator (400 rad/s) driven by a nonlinear pendulum, Jacobian by finite differences at y0:
    the error against DOP853 rtol 1e-12 follows the tolerance."""

    def rhs(t, y):
        theta, omega, x, v = y
        return np.array([omega, -9.81 * np.sin(theta) + 0.1 * np.cos(2 * t), v, -400.0**2 * x - 0.8 * v + 50 * theta**2])

    y0 = np.array([1.2, 0.0, 0.0, 0.0])
    t_eval = np.linspace(0.0, 4.0, 41)
    reference = integrate(rhs, y0, 4.0, t_eval, rtol=1e-12, atol=1e-14)
    errors = []
    for rtol in (1e-4, 1e-7):
        history = integrate(rhs, y0, 4.0, t_eval, method="exponential", rtol=rtol, atol=rtol * 1e-2)
        assert history.success
        errors.append(np.abs(history.y - reference.y).max() / np.abs(reference.y).max())
    assert errors[0] < 1e-4 and errors[1] < 1e-7 and errors[1] < 1e-2 * errors[0]


def test_a_reused_linearisation_evaluates_the_jacobian_once():
    A = _oscillators(np.array([5.0, 500.0]), 1e-2)
    calls = []

    def jacobian(y):
        calls.append(1)
        return A

    linearisation = Linearisation(jacobian)
    y = np.ones(4)
    for k in range(5):  # five ZOH intervals with a different constant input each
        b = np.full(4, float(k))
        history = integrate_with(IntegratorConfig(method="exponential"), lambda t, x, b=b: A @ x + b, y, 0.2,
                                 np.array([0.2]),
                                 jacobian=linearisation)
        y = history.y_end
    assert len(calls) == 1 and linearisation.refreshes == 1


def test_finite_difference_jacobian_of_a_quadratic_rhs():
    A = np.array([[1.0, 2.0], [-3.0, 0.5]])
    J = finite_difference_rhs_jacobian(lambda t, y: A @ y + np.array([y[0] * y[1], 0.0]), np.array([2.0, -1.0]))
    assert np.allclose(J, A + np.array([[-1.0, 2.0], [0.0, 0.0]]), atol=1e-6)


@pytest.mark.parametrize("method", ["exponential", "DOP853", "rk4"])
def test_a_run_that_diverges_before_the_first_output_returns_its_end_state(method):
    """y' = y crosses the divergence limit 1e3 at t = ln(1000) ≈ 6.9 s, before the only output time 10 s: the
    run stops with "diverged", no samples, and the state and time where it stopped."""
    history = integrate(lambda t, y: y, np.ones(2), 10.0, np.array([10.0]), method=method, fixed_step=1e-2,
                        divergence_limit=1e3, jacobian=lambda y: np.zeros((2, 2)))
    assert not history.success and history.message == "diverged"
    assert history.y.shape == (0, 2)
    assert np.all(history.y_end > 1e3) and history.t_end == pytest.approx(np.log(1e3), abs=1.0)
    assert history.y_end[0] == pytest.approx(np.exp(history.t_end), rel=1e-3)


@pytest.mark.parametrize("method", ["exponential", "DOP853"])
def test_samples_before_a_divergence_are_kept(method):
    t_eval = np.arange(0.0, 10.5, 1.0)
    history = integrate(lambda t, y: y, np.ones(1), 10.0, t_eval, method=method, divergence_limit=1e3,
                        jacobian=lambda y: np.zeros((1, 1)))
    assert history.message == "diverged"
    assert np.array_equal(history.t, t_eval[: history.t.size]) and history.t[-1] in (5.0, 6.0)
    assert np.allclose(history.y[:, 0], np.exp(history.t), rtol=1e-5)


def test_method_auto_is_exponential_only_where_the_caller_says_so():
    """`integrator.method: auto` (the default) is DOP853 for `vfa vibrate` and "exponential" for the plant
    (callers pass auto="exponential"): only the latter evaluates the Jacobian."""
    A = _oscillators(np.array([5.0, 500.0]), 1e-2)
    for auto, expected_calls in (("DOP853", 0), ("exponential", 1)):
        linearisation = Linearisation(lambda y: A)
        integrate_with(IntegratorConfig(), lambda t, x: A @ x, np.ones(4), 0.2, np.array([0.2]),
                       jacobian=linearisation, auto=auto)
        assert linearisation.refreshes == expected_calls


def test_an_error_group_floors_its_components_at_a_fraction_of_its_motion_about_the_anchor():
    """Outside a group the scale is atol + rtol max(|y|, |y_new|); inside, at least atol + rtol GROUP_FLOOR RMS of
    y_new − anchor over the group (here RMS 5 about an anchor of 100: the offset does not loosen the scale)."""
    y = np.array([100.0, 100.0, 100.0, 100.0, 1e-3, 1e-3])
    y_new = y + np.array([5.0, -5.0, 5.0, -5.0, 0.0, 0.0])
    anchor = np.array([100.0, 100.0, 100.0, 100.0, 0.0, 0.0])
    rtol, atol = 1e-3, 1e-5
    plain = error_scale(y, y_new, rtol, atol)
    assert np.allclose(plain, atol + rtol * np.maximum(np.abs(y), np.abs(y_new)))
    grouped = error_scale(np.r_[0.0, 0.0, y[2:]], np.r_[1e-6, 0.0, y_new[2:]], rtol, atol, (slice(0, 4),), anchor)
    motion = np.sqrt(np.mean((np.r_[1e-6, 0.0, y_new[2:4]] - anchor[:4]) ** 2))
    assert grouped[0] == pytest.approx(atol + rtol * GROUP_FLOOR * motion)
    assert grouped[2] == pytest.approx(atol + rtol * 105.0) and np.allclose(grouped[4:], plain[4:])


def test_shared_linearisations_reuse_the_jacobian_and_the_step_matrices():
    """Runs started from Linearisation.shared() evaluate J once in all and compute each step-matrix batch once;
    with refreshes switched off a run keeps that J."""
    A = _oscillators(np.array([5.0, 500.0]), 1e-2)
    calls = []

    def jacobian(y):
        calls.append(1)
        return A

    base = Linearisation(jacobian)
    base.ensure(np.zeros(4))
    for k in range(3):
        run = base.shared()
        run.refresh_levels = run.refresh_level = None
        history = integrate_with(IntegratorConfig(method="exponential"),
                                 lambda t, x, k=k: A @ x + np.full(4, float(k)) + np.r_[0.5 * x[0] ** 2, 0.0, 0.0, 0.0], np.ones(4), 0.2,
                                 np.array([0.2]), jacobian=run)
        assert history.success and run.refreshes == 0
        assert run.ladder is base.ladder
    assert len(calls) == 1 and len(base.ladder) >= 7
