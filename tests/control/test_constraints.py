"""Input saturation and rate limits of the MPC (vfapipe.control.constraints), solved with OSQP.

Reference: the box-constrained problem written as a bounded linear least-squares problem and solved by scipy's
bounded-variable least squares (``lsq_linear(method="bvls")``, an active-set method, exact up to round-off), an
algorithm independent of OSQP's operator splitting. With rate limits only, the increments Δ = D U − E1 u_{T-1}
are the variables (U = cumulative sum), so the rate limits are again simple bounds.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.linalg import block_diag, cholesky, expm
from scipy.optimize import lsq_linear

from tests.control.test_mpc import DT, N_INPUTS, N_OUTPUTS, _unstable_plant
from vfapipe.control.constraints import InputBounds, constrained_plan
from vfapipe.control.mpc import MPCWeights, RelinearisingMPC, prediction_matrices, riccati_factor

H = 15


def _least_squares_form(A, B, C, weights, s_T, u_prev):
    """(M, b) with J(U) = ||M vec U − b||² (zero references; THEORY §9.2 condensed form, square-root weights)."""
    calA, calB = prediction_matrices(A, B, H)
    calC = np.kron(np.eye(H), C)
    W_out = block_diag(*([weights.W1] * (H - 1)), weights.W4)
    L_out = cholesky(W_out)  # upper: W = LᵀL
    L2, L3 = cholesky(np.kron(np.eye(H), weights.W2)), cholesky(np.kron(np.eye(H), weights.W3))
    D = np.eye(H * N_INPUTS) - np.eye(H * N_INPUTS, k=-N_INPUTS)
    first = np.zeros(H * N_INPUTS)
    first[:N_INPUTS] = u_prev
    M = np.vstack([L_out @ calC @ calB, L2, L3 @ D])
    b = np.concatenate([-L_out @ calC @ calA @ s_T, np.zeros(H * N_INPUTS), L3 @ first])
    return M, b, D, first


@pytest.fixture(scope="module")
def problem():
    A, B, C = _unstable_plant()
    weights = MPCWeights.paper()
    rng = np.random.default_rng(11)
    s_T, u_prev = rng.standard_normal(6), 0.01 * rng.standard_normal(N_INPUTS)
    factor = riccati_factor(A, B, C, weights, H)
    U_free, _ = factor.solve(s_T, None, None, u_prev)
    return A, B, C, weights, s_T, u_prev, factor, U_free


def test_loose_bounds_return_the_unconstrained_optimum(problem):
    _, _, _, _, s_T, u_prev, factor, U_free = problem
    peak = np.abs(U_free).max(axis=0)
    increments = np.abs(np.diff(np.vstack([u_prev, U_free]), axis=0)).max(axis=0)
    loose = InputBounds(-1.01 * peak, 1.01 * peak, -1.01 * increments, 1.01 * increments)
    U, X, active = constrained_plan(factor, loose, s_T, None, None, u_prev)
    assert not active
    np.testing.assert_array_equal(U, U_free)


def test_input_saturation_matches_bounded_least_squares(problem):
    A, B, C, weights, s_T, u_prev, factor, U_free = problem
    half = 0.5 * np.abs(U_free).max(axis=0)
    bounds = InputBounds(-half, half, np.full(N_INPUTS, -np.inf), np.full(N_INPUTS, np.inf))
    U, X, active = constrained_plan(factor, bounds, s_T, None, None, u_prev)
    assert active
    assert np.all(U >= -half) and np.all(U <= half)  # no commanded input exceeds its bound
    M, b, _, _ = _least_squares_form(A, B, C, weights, s_T, u_prev)
    reference = lsq_linear(M, b, bounds=(np.tile(-half, H), np.tile(half, H)), method="bvls", tol=1e-14, max_iter=100_000).x
    assert np.abs(U.ravel() - reference).max() <= 1e-6 * np.abs(reference).max()
    at_bound = np.isclose(np.abs(U), half, rtol=0, atol=1e-12 * half.max())
    assert at_bound.sum() >= 2  # the bounds are active (measured: channels saturate over several steps)
    state, predicted = s_T, []
    for nu in U:
        state = A @ state + B @ nu
        predicted.append(state)
    np.testing.assert_allclose(X, predicted, rtol=1e-12, atol=1e-12)


def test_rate_limits_match_bounded_least_squares_on_the_increments(problem):
    A, B, C, weights, s_T, u_prev, factor, U_free = problem
    increments = np.diff(np.vstack([u_prev, U_free]), axis=0)
    limit = 0.3 * np.abs(increments).max(axis=0)
    bounds = InputBounds(np.full(N_INPUTS, -np.inf), np.full(N_INPUTS, np.inf), -limit, limit)
    U, _, active = constrained_plan(factor, bounds, s_T, None, None, u_prev)
    assert active
    applied = np.abs(np.diff(np.vstack([u_prev, U]), axis=0))
    assert np.all(applied <= limit * (1 + 1e-12))  # no commanded increment exceeds its limit (to round-off)
    M, b, D, first = _least_squares_form(A, B, C, weights, s_T, u_prev)
    D_inv = np.linalg.inv(D)  # U = D⁻¹ (Δ + E1 u_{T-1}): block lower-triangular ones (cumulative sum)
    reference_increments = lsq_linear(
        M @ D_inv, b - M @ D_inv @ first, bounds=(np.tile(-limit, H), np.tile(limit, H)), method="bvls", tol=1e-14,
        max_iter=100_000,
    ).x
    reference = D_inv @ (reference_increments + first)
    assert np.abs(U.ravel() - reference).max() <= 1e-6 * np.abs(reference).max()


def test_bounded_mpc_closed_loop_never_exceeds_the_bounds(problem):
    """Linear MPC with a flap box of ±0.5 of the unconstrained peak on the unstable plant: every applied input
    is within the bounds, the bounds are reached at the start, and the loop still regulates to zero."""
    A, B, C, weights, _, _, _, _ = problem
    state0 = np.ones(6)
    free = RelinearisingMPC(lambda s: (A, B), C, weights, H=H, update=False)
    peak = np.abs(free.step(state0))
    bounds = InputBounds(-0.5 * peak, 0.5 * peak, np.full(N_INPUTS, -np.inf), np.full(N_INPUTS, np.inf))
    controller = RelinearisingMPC(lambda s: (A, B), C, weights, H=H, update=False, bounds=bounds)
    state, active = state0, []
    for _ in range(100):
        u = controller.step(state)
        assert np.all(u >= bounds.lower) and np.all(u <= bounds.upper)
        active.append(controller.bounds_active)
        state = A @ state + B @ u
    assert active[0] and not active[-1]
    assert np.linalg.norm(state) < 1e-3 * np.linalg.norm(state0)
    with pytest.raises(ValueError, match="lower <= 0 <= upper"):
        InputBounds(np.ones(N_INPUTS), 2 * np.ones(N_INPUTS), -np.ones(N_INPUTS), np.ones(N_INPUTS))


def test_reused_osqp_set_up_gives_the_fresh_solution(problem):
    """The workspace of constrained_plan (the linear MPC's unchanged model: OSQP set up once, then only q, l, u
    updated) gives the fresh set-up's plan at other states and previous inputs, matches the bounded
    least-squares reference as the fresh one does, and is replaced when the factor changes."""
    A, B, C, weights, s_T, u_prev, factor, U_free = problem
    half = 0.5 * np.abs(U_free).max(axis=0)
    bounds = InputBounds(-half, half, np.full(N_INPUTS, -np.inf), np.full(N_INPUTS, np.inf))
    workspace: dict = {}
    rng = np.random.default_rng(3)
    for k in range(3):
        state, previous = s_T + 0.3 * k * rng.standard_normal(6), u_prev * (1 - 0.5 * k)
        U_fresh, _, active = constrained_plan(factor, bounds, state, None, None, previous)
        U_reused, _, _ = constrained_plan(factor, bounds, state, None, None, previous, workspace=workspace)
        assert active and workspace["factor"] is factor
        assert np.abs(U_reused - U_fresh).max() <= 1e-8 * np.abs(U_fresh).max()
        M, b, _, _ = _least_squares_form(A, B, C, weights, state, previous)
        reference = lsq_linear(M, b, bounds=(np.tile(-half, H), np.tile(half, H)), method="bvls", tol=1e-14,
                               max_iter=100_000).x
        assert np.abs(U_reused.ravel() - reference).max() <= 1e-6 * np.abs(reference).max()
    other = riccati_factor(A, B, C, weights, H)
    constrained_plan(other, bounds, s_T, None, None, u_prev, workspace=workspace)
    assert workspace["factor"] is other


def _fast_unstable_plant(seed: int) -> tuple[np.ndarray, ...]:
    """ZOH 6-state plant with a real pole at +2.6 s⁻¹ (|λ| = 1.68 per 0.2-s step, the largest eigenvalue of the
    ROM re-linearised at the Fig. 11 point v2(0) = 7 m/s, M2(0) = 60 kNm), the phugoid pair, a stable oscillator
    and a stable real pole, mixed by a random similarity; random B (6, 6), C (10, 6) and a state s_T (6,) of
    norm ~250 (203 at that point). Returns (A, B, C, s_T)."""
    rng = np.random.default_rng(seed)
    modal = np.zeros((6, 6))
    modal[0, 0] = 2.6
    modal[1:3, 1:3] = [[0.06, 0.56], [-0.56, 0.06]]
    modal[3:5, 3:5] = [[-0.3, 1.2], [-1.2, -0.3]]
    modal[5, 5] = -0.45
    similarity = rng.standard_normal((6, 6)) + 3.0 * np.eye(6)
    augmented = np.zeros((12, 12))
    augmented[:6, :6] = similarity @ modal @ np.linalg.inv(similarity)
    augmented[:6, 6:] = rng.standard_normal((6, N_INPUTS))
    exponential = expm(DT * augmented)
    return exponential[:6, :6], exponential[:6, 6:], rng.standard_normal((N_OUTPUTS, 6)), 100.0 * rng.standard_normal(6)


@pytest.mark.parametrize("seed, scale", [(23, 1.0), (7, 0.1)])
def test_feasible_qp_of_a_strongly_unstable_model_is_solved_not_declared_infeasible(monkeypatch, seed, scale):
    """Issue 11, Fig. 11 point v2(0) = 7 m/s, M2(0) = 60 kNm: a box QP (always feasible: ν = 0 satisfies it) of a
    model with |λ| = 1.68 per step is "primal infeasible" to OSQP's default certificate test (seed 23: after 425
    iterations) or not solved within its iterations (seed 7); with detection off and the normalised last rung the
    plan equals the bounded least-squares optimum (bvls). Short OSQP ladder to keep the test fast."""
    import osqp

    from vfapipe.control import constraints
    from vfapipe.control.constraints import _sparse_qp

    A, B, C, s_T = _fast_unstable_plant(seed)
    s_T = scale * s_T
    weights = MPCWeights.paper()
    u_prev = np.zeros(N_INPUTS)
    half = np.array([0.314, 0.157, 25.0, 11.0, 0.052, 1.0])  # the documented flap and thrust boxes [rad, N]
    bounds = InputBounds(-half, half, np.full(N_INPUTS, -np.inf), np.full(N_INPUTS, np.inf))
    factor = riccati_factor(A, B, C, weights, H)
    P, q, A_c, lower, upper = _sparse_qp(A, B, C, weights, s_T, np.zeros((H, N_OUTPUTS)), np.zeros((H, N_INPUTS)),
                                         u_prev, np.zeros(6), bounds)
    default = osqp.OSQP()  # constrained_plan's settings before the fix, with its short ladder
    default.setup(P, q, A_c, lower, upper, eps_abs=1e-10, eps_rel=1e-10, max_iter=4000, polishing=True, verbose=False)
    U_free, X_free = factor.solve(s_T, None, None, u_prev)
    default.warm_start(x=np.concatenate([U_free.ravel(), X_free.ravel()]))
    assert default.solve(raise_error=False).info.status in ("primal infeasible", "maximum iterations reached")
    monkeypatch.setattr(constraints, "OSQP_TOLERANCES", ((1e-10, 4000), (1e-6, 4000)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", constraints.QPNotConvergedWarning)
        U, _, active = constrained_plan(factor, bounds, s_T, None, None, u_prev)
    assert active and np.all(np.abs(U) <= half)
    M, b, _, _ = _least_squares_form(A, B, C, weights, s_T, u_prev)
    reference = lsq_linear(M, b, bounds=(np.tile(-half, H), np.tile(half, H)), method="bvls", tol=1e-14,
                           max_iter=100_000).x
    assert np.abs(U.ravel() - reference).max() <= 1e-9 * np.abs(reference).max()


def test_bounds_unreachable_from_the_previous_input_have_no_solution(problem):
    """The only infeasible box-and-rate QP: u_{T-1} so far outside the box that one rate-limited step cannot
    enter it. It raises (the closed loop's "mpc_failed"); one rate step inside the reach it is solved."""
    _, _, _, _, s_T, _, factor, _ = problem
    box, rate = np.full(N_INPUTS, 0.1), np.full(N_INPUTS, 0.05)
    bounds = InputBounds(-box, box, -rate, rate)
    outside = np.zeros(N_INPUTS)
    outside[2] = 0.1 + 0.05 * (1 + 1e-6)
    np.testing.assert_array_equal(bounds.reachable_from(outside), np.arange(N_INPUTS) != 2)
    with pytest.raises(np.linalg.LinAlgError, match=r"channel\(s\) \[2\] not reachable"):
        constrained_plan(factor, bounds, s_T, None, None, outside)
    outside[2] = 0.1 + 0.05 * (1 - 1e-6)
    U, _, _ = constrained_plan(factor, bounds, s_T, None, None, outside)
    assert np.all(np.abs(U) <= box) and np.all(np.abs(np.diff(np.vstack([outside, U]), axis=0)) <= rate * (1 + 1e-12))
