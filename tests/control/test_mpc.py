"""Tests of the condensed MPC of eq. (21) (THEORY §9.2–§9.3).

References: the literal forward-simulated cost (21a), the discrete algebraic Riccati equation (scipy's
``solve_discrete_are``), and closed-loop eigenvalues of the linear-MPC feedback law.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

from vfapipe.control.mpc import (
    MPCWeights,
    RelinearisingMPC,
    condensed_qp,
    mpc_cost,
    prediction_matrices,
    riccati_factor,
)

DT = 0.2  # control step of the seed, Section IV.C.2 [s]
N_INPUTS = 6  # Table 2
N_OUTPUTS = 10  # Table 3


def _unstable_plant(seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH-discretised 6-state plant: unstable 'phugoid' pair 0.06 ± 0.56i, an integrator, a stable oscillator
    −0.3 ± 1.2i and a stable real pole −0.45 s⁻¹ (values of THEORY §7.3), mixed by a random similarity;
    6 inputs and 10 outputs as in Tables 2–3. Returns (A_bar, B_bar, C)."""
    rng = np.random.default_rng(seed)
    modal = np.zeros((6, 6))
    modal[0:2, 0:2] = [[0.06, 0.56], [-0.56, 0.06]]
    modal[3:5, 3:5] = [[-0.3, 1.2], [-1.2, -0.3]]
    modal[5, 5] = -0.45
    similarity = rng.standard_normal((6, 6)) + 3.0 * np.eye(6)
    A_cont = similarity @ modal @ np.linalg.inv(similarity)
    B_cont = rng.standard_normal((6, N_INPUTS))
    C = rng.standard_normal((N_OUTPUTS, 6))
    augmented = np.zeros((6 + N_INPUTS, 6 + N_INPUTS))
    augmented[:6, :6] = A_cont
    augmented[:6, 6:] = B_cont
    exponential = expm(DT * augmented)
    return exponential[:6, :6], exponential[:6, 6:], C


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    factor = rng.standard_normal((n, n))
    return factor @ factor.T + n * np.eye(n)


def test_paper_weights_match_seed_section_iv_c2() -> None:
    weights = MPCWeights.paper()
    np.testing.assert_allclose(
        np.diag(weights.W1), 20 * np.array([1, 1, 1, 1, 10, 1, 1, 1, 1, 10]), rtol=1e-15
    )
    np.testing.assert_allclose(np.diag(weights.W2), np.array([1, 1, 0.1, 0.1, 1, 0.1]) / 3, rtol=1e-15)
    np.testing.assert_allclose(np.diag(weights.W3), 3 * np.array([20, 20, 0.05, 0.05, 20, 0.05]), rtol=1e-15)
    np.testing.assert_allclose(weights.W4, 300 * weights.W1, rtol=1e-15)
    assert weights.n_outputs == N_OUTPUTS and weights.n_inputs == N_INPUTS


def test_prediction_matrices_reproduce_forward_simulation() -> None:
    """calA s + calB U must equal the recursion ξ_{i+1} = A ξ_i + B ν_i of (21b) for i = T..T+H-1."""
    rng = np.random.default_rng(0)
    A, B, _ = _unstable_plant()
    H = 9
    s_T = rng.standard_normal(6)
    U = rng.standard_normal((H, N_INPUTS))
    calA, calB = prediction_matrices(A, B, H)
    assert calA.shape == (H * 6, 6) and calB.shape == (H * 6, H * N_INPUTS)
    states = []
    state = s_T
    for nu in U:
        state = A @ state + B @ nu
        states.append(state)
    np.testing.assert_allclose(calA @ s_T + calB @ U.ravel(), np.concatenate(states), rtol=1e-12, atol=1e-12)
    # block (k, l) above the diagonal is zero (causality) and block (1, 1) is B
    assert np.all(calB[:6, N_INPUTS:] == 0.0)
    np.testing.assert_array_equal(calB[:6, :N_INPUTS], B)


@pytest.fixture(scope="module")
def random_problem() -> dict:
    rng = np.random.default_rng(1)
    A, B, C = _unstable_plant()
    H = 15
    weights = MPCWeights(
        W1=_random_spd(rng, N_OUTPUTS),
        W2=_random_spd(rng, N_INPUTS),
        W3=_random_spd(rng, N_INPUTS),
        W4=50.0 * _random_spd(rng, N_OUTPUTS),
    )
    return {
        "qp": condensed_qp(A, B, C, weights, H),
        "s_T": rng.standard_normal(6),
        "Y_ref": rng.standard_normal((H, N_OUTPUTS)),
        "U_ref": rng.standard_normal((H, N_INPUTS)),
        "u_prev": rng.standard_normal(N_INPUTS),
        "rng": rng,
    }


def _finite_difference_gradient(problem: dict, U: np.ndarray, step: float = 1e-3) -> np.ndarray:
    """Central differences of the literal cost (21a); exact for a quadratic up to round-off."""
    qp = problem["qp"]
    args = (problem["s_T"], problem["Y_ref"], problem["U_ref"], problem["u_prev"])
    gradient = np.empty(U.size)
    for index in range(U.size):
        offset = np.zeros(U.size)
        offset[index] = step
        plus = qp.cost((U.ravel() + offset).reshape(U.shape), *args)
        minus = qp.cost((U.ravel() - offset).reshape(U.shape), *args)
        gradient[index] = (plus - minus) / (2 * step)
    return gradient


def test_condensed_gradient_matches_literal_cost(random_problem: dict) -> None:
    """∇J(U) = 2(𝓗U + g) of the condensed form equals central differences of the literal cost (21a).

    Tolerance 1e-6 relative (central differences are exact for a quadratic up to round-off).
    """
    qp = random_problem["qp"]
    U = random_problem["rng"].standard_normal((qp.horizon, N_INPUTS))
    g = qp.gradient(
        random_problem["s_T"], random_problem["Y_ref"], random_problem["U_ref"], random_problem["u_prev"]
    )
    analytic = 2.0 * (qp.hessian @ U.ravel() + g)
    numeric = _finite_difference_gradient(random_problem, U)
    assert np.linalg.norm(numeric - analytic) <= 1e-6 * np.linalg.norm(analytic)


def test_optimum_has_vanishing_gradient_and_is_a_minimum(random_problem: dict) -> None:
    qp = random_problem["qp"]
    args = (random_problem["s_T"], random_problem["Y_ref"], random_problem["U_ref"], random_problem["u_prev"])
    U_star = qp.solve(*args)
    assert U_star.shape == (qp.horizon, N_INPUTS)
    gradient_at_optimum = _finite_difference_gradient(random_problem, U_star)
    gradient_at_zero = _finite_difference_gradient(random_problem, np.zeros_like(U_star))
    assert np.linalg.norm(gradient_at_optimum) <= 1e-6 * np.linalg.norm(gradient_at_zero)
    # J(U* + δ) − J(U*) = δᵀ𝓗δ > 0 for every δ (quadratic with an SPD Hessian)
    optimal_cost = qp.cost(U_star, *args)
    rng = random_problem["rng"]
    for scale in (1e-2, 1.0):
        for _ in range(50):
            delta = scale * rng.standard_normal(U_star.shape)
            increase = qp.cost(U_star + delta, *args) - optimal_cost
            expected = delta.ravel() @ qp.hessian @ delta.ravel()
            assert increase > 0.0
            assert increase == pytest.approx(expected, rel=1e-6)


def test_constant_references_broadcast_and_default_to_zero(random_problem: dict) -> None:
    qp = random_problem["qp"]
    y_ref = random_problem["Y_ref"][0]
    u_ref = random_problem["U_ref"][0]
    held = qp.solve(random_problem["s_T"], y_ref, u_ref, None)
    tiled = qp.solve(
        random_problem["s_T"],
        np.tile(y_ref, (qp.horizon, 1)),
        np.tile(u_ref, (qp.horizon, 1)),
        np.zeros(N_INPUTS),
    )
    np.testing.assert_allclose(held, tiled, rtol=1e-14, atol=1e-14)
    with pytest.raises(ValueError):
        qp.solve(random_problem["s_T"], np.zeros((qp.horizon - 1, N_OUTPUTS)))


@pytest.mark.parametrize("H", [1, 4, 200])
def test_first_step_gain_equals_discrete_lqr_with_riccati_terminal_weight(H: int) -> None:
    """With C = I, W3 = 0, no reference and W4 = P (the DARE solution for Q = W1, R = W2), the cost-to-go at
    every stage is exactly xᵀPx, so ν_T* = −(R + BᵀPB)⁻¹BᵀPA s_T for any H."""
    rng = np.random.default_rng(2)
    A, B, _ = _unstable_plant()
    Q = _random_spd(rng, 6)
    R = _random_spd(rng, N_INPUTS)
    P = solve_discrete_are(A, B, Q, R)
    K_lqr = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    weights = MPCWeights(W1=Q, W2=R, W3=np.zeros((N_INPUTS, N_INPUTS)), W4=P)
    qp = condensed_qp(A, B, np.eye(6), weights, H)
    state_gain, previous_input_gain = qp.first_step_gains()
    assert np.linalg.norm(state_gain + K_lqr) <= 1e-8 * np.linalg.norm(K_lqr)
    assert np.all(previous_input_gain == 0.0)
    riccati_state_gain, riccati_input_gain = riccati_factor(A, B, np.eye(6), weights, H).first_step_gains()
    assert np.linalg.norm(riccati_state_gain + K_lqr) <= 1e-8 * np.linalg.norm(K_lqr)
    assert np.abs(riccati_input_gain).max() <= 1e-12 * np.abs(K_lqr).max()
    s_T = rng.standard_normal(6)
    np.testing.assert_allclose(
        qp.solve(s_T)[0], -K_lqr @ s_T, rtol=1e-8, atol=1e-8 * np.abs(K_lqr @ s_T).max()
    )


def test_linear_mpc_with_paper_weights_stabilises_unstable_plant() -> None:
    """Closed loop of the linear MPC (H = 15, Δt = 0.2 s, paper weights) on the open-loop-unstable plant.

    The MPC law is linear, ν_T = K_s s_T + K_u u_{T-1}, so the closed loop on (s, u_prev) has the transition
    matrix [[A + B K_s, B K_u], [K_s, K_u]]; its spectral radius must be < 1 and the controller object must
    reproduce it.
    """
    A, B, C = _unstable_plant()
    assert np.max(np.abs(np.linalg.eigvals(A))) > 1.01  # open loop unstable: exp(0.06 Δt) = 1.012
    calls: list[np.ndarray] = []

    def model_at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calls.append(np.array(s))
        return A, B

    controller = RelinearisingMPC(model_at, C, MPCWeights.paper(), H=15, update=False)
    state_gain, previous_input_gain = controller.qp.first_step_gains()
    closed_loop = np.block([[A + B @ state_gain, B @ previous_input_gain], [state_gain, previous_input_gain]])
    spectral_radius = np.max(np.abs(np.linalg.eigvals(closed_loop)))
    assert spectral_radius < 0.99

    state = np.ones(6)
    augmented = np.concatenate([state, np.zeros(N_INPUTS)])
    for _ in range(200):  # 40 s
        u = controller.step(state)
        state = A @ state + B @ u
        augmented = closed_loop @ augmented
    np.testing.assert_allclose(np.concatenate([state, controller.u_prev]), augmented, rtol=1e-9, atol=1e-12)
    assert np.linalg.norm(state) < 1e-10 * np.linalg.norm(
        np.ones(6)
    )  # ρ = 0.76 for this plant: 0.76^200 ≈ 1e-23
    assert len(calls) == 1 and np.all(calls[0] == 0.0)  # linear MPC: model built once, at trim


def test_model_updating_mpc_relinearises_every_step() -> None:
    """update=True calls model_at(s_T) once per step and solves that model's QP with u_{T-1} = last input."""
    A, B, C = _unstable_plant()
    weights = MPCWeights.paper()
    calls: list[np.ndarray] = []

    def model_at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # a state-dependent internal model
        calls.append(np.array(s))
        return A + 0.01 * np.outer(s, s), B

    controller = RelinearisingMPC(model_at, C, weights, H=15, update=True)
    assert not calls
    rng = np.random.default_rng(4)
    y_ref = rng.standard_normal(N_OUTPUTS)
    u_prev = np.zeros(N_INPUTS)
    state = 0.3 * rng.standard_normal(6)
    for step in range(5):
        u = controller.step(state, y_ref)
        assert len(calls) == step + 1
        np.testing.assert_array_equal(calls[-1], state)
        expected = condensed_qp(A + 0.01 * np.outer(state, state), B, C, weights, 15).solve(
            state, y_ref, None, u_prev
        )[0]
        # the condensed Hessian has a condition number ~1e7 here: agreement to ~1e-9 is round-off
        np.testing.assert_allclose(u, expected, rtol=1e-8, atol=1e-10)
        u_prev = u
        state = A @ state + B @ u
    controller.reset()
    assert np.all(controller.u_prev == 0.0)


def test_mpc_cost_counts_terminal_and_rate_terms() -> None:
    """Hand-checkable scalar case: A = B = C = 1, H = 2, s_T = 0, U = (1, 2), u_prev = 0.5.

    With (W1, W2, W3, W4) = (2, 3, 7, 5): ξ = (1, 3) and
    J = W1·1² + W4·3² + W2(1² + 2²) + W3(0.5² + 1²) = 2 + 45 + 15 + 8.75 = 70.75.
    """
    weights = MPCWeights(W1=[[2.0]], W2=[[3.0]], W3=[[7.0]], W4=[[5.0]])
    J = mpc_cost([[1.0]], [[1.0]], [[1.0]], weights, [[1.0], [2.0]], [0.0], None, None, [0.5])
    assert J == pytest.approx(70.75, rel=1e-15)


# ---------------------------------------------------------------------------------------------- Riccati solver
def _fast_unstable_plant(sigma: float, n_x: int = 15, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH-discretised n_x-state plant (Δt = 0.2 s) with the unstable pair σ ± 0.56i s⁻¹ (a ROM re-linearised
    far from trim) and stable real poles in (−1.5, −0.5) s⁻¹, mixed by a random similarity; 6 inputs, 10
    outputs. Returns (A_bar, B_bar, C)."""
    rng = np.random.default_rng(seed)
    modal = np.diag(-0.5 - rng.random(n_x))
    modal[0:2, 0:2] = [[sigma, 0.56], [-0.56, sigma]]
    similarity = rng.standard_normal((n_x, n_x)) + 3.0 * np.eye(n_x)
    A_cont = similarity @ modal @ np.linalg.inv(similarity)
    augmented = np.zeros((n_x + N_INPUTS, n_x + N_INPUTS))
    augmented[:n_x, :n_x] = A_cont
    augmented[:n_x, n_x:] = rng.standard_normal((n_x, N_INPUTS))
    exponential = expm(DT * augmented)
    return exponential[:n_x, :n_x], exponential[:n_x, n_x:], rng.standard_normal((N_OUTPUTS, n_x))


def _sparse_kkt_solution(A, B, C, weights, H, s_T, Y_ref, U_ref, u_prev, affine) -> np.ndarray:
    """Reference U* (H, n_u) of eq. (21) from the KKT system of the *sparse* form: variables (ν_0, ξ_1, ν_1, ξ_2,
    …), the dynamics (21b) as equality constraints with multipliers, one dense LU solve. No power of A is
    formed, so its accuracy does not depend on the instability of A (an independent formulation). A, B, affine
    may be per-step stacks (H, ...) of a time-varying model."""
    n_x, n_u = B.shape[-2:]
    A_steps, B_steps = np.broadcast_to(A, (H, n_x, n_x)), np.broadcast_to(B, (H, n_x, n_u))
    affine = np.broadcast_to(affine, (H, n_x))
    block = n_u + n_x
    N = H * block
    u_index = [slice(i * block, i * block + n_u) for i in range(H)]
    x_index = [slice(i * block + n_u, (i + 1) * block) for i in range(H)]  # ξ_{i+1}
    G, g = np.zeros((N, N)), np.zeros(N)
    for i in range(H):
        G[u_index[i], u_index[i]] += weights.W2 + weights.W3
        g[u_index[i]] -= weights.W2 @ U_ref[i]
        if i > 0:
            G[u_index[i - 1], u_index[i - 1]] += weights.W3
            G[u_index[i], u_index[i - 1]] -= weights.W3
            G[u_index[i - 1], u_index[i]] -= weights.W3
        W = weights.W4 if i == H - 1 else weights.W1
        G[x_index[i], x_index[i]] += C.T @ W @ C
        g[x_index[i]] -= C.T @ W @ Y_ref[i]
    g[u_index[0]] -= weights.W3 @ u_prev
    E, b = np.zeros((H * n_x, N)), np.zeros(H * n_x)
    for i in range(H):
        rows = slice(i * n_x, (i + 1) * n_x)
        E[rows, x_index[i]] = np.eye(n_x)
        E[rows, u_index[i]] = -B_steps[i]
        b[rows] = affine[i]
        if i == 0:
            b[rows] += A_steps[0] @ s_T
        else:
            E[rows, x_index[i - 1]] = -A_steps[i]
    kkt = np.block([[G, E.T], [E, np.zeros((H * n_x, H * n_x))]])
    solution = np.linalg.solve(kkt, np.concatenate([-g, b]))
    return np.array([solution[index] for index in u_index])


def _random_qp_data(H: int) -> tuple[np.ndarray, ...]:
    """(s_T (15,), Y_ref (H, n_y), U_ref (H, n_u), u_prev (n_u,), affine (15,)): the issue-11 QP test's data."""
    rng = np.random.default_rng(7)
    s_T = rng.standard_normal(15)
    Y_ref, U_ref = 0.1 * rng.standard_normal((H, N_OUTPUTS)), 0.1 * rng.standard_normal((H, N_INPUTS))
    return s_T, Y_ref, U_ref, 0.1 * rng.standard_normal(N_INPUTS), 0.1 * rng.standard_normal(15)


@pytest.mark.parametrize("sigma", [0.06, 5.0])
def test_riccati_solver_matches_sparse_kkt_where_condensed_fails(sigma: float) -> None:
    """H = 15, 15 states, paper weights, references, u_{T-1} and an affine term. σ = 0.06 s⁻¹ is the trim
    phugoid (THEORY §7.3); σ = 5 s⁻¹ gives |eig A|^H = 3e6, where the condensed Hessian (condition number
    > 1e16) is not positive definite in floating point. The Riccati optimum must equal the sparse-KKT
    reference to 1e-8 in both cases; the condensed form fails at σ = 5."""
    A, B, C = _fast_unstable_plant(sigma)
    H, weights = 15, MPCWeights.paper()
    s_T, Y_ref, U_ref, u_prev, affine = _random_qp_data(H)
    reference = _sparse_kkt_solution(A, B, C, weights, H, s_T, Y_ref, U_ref, u_prev, affine)
    U, X = riccati_factor(A, B, C, weights, H).solve(s_T, Y_ref, U_ref, u_prev, affine)
    assert np.abs(U - reference).max() <= 1e-8 * np.abs(reference).max()
    predicted, state = [], s_T
    for nu in U:
        state = A @ state + B @ nu + affine
        predicted.append(state)
    # re-simulating U open loop amplifies its round-off by up to |eig A|^H (3e6 at σ = 5)
    np.testing.assert_allclose(X, predicted, rtol=0, atol=1e-7 * np.abs(predicted).max())
    if sigma > 1.0:
        with pytest.raises(np.linalg.LinAlgError):
            condensed_qp(A, B, C, weights, H)
    else:  # a well-conditioned case: condensed and Riccati agree (zero affine term, condensed has none)
        condensed = condensed_qp(A, B, C, weights, H).solve(s_T, Y_ref, U_ref, u_prev)
        riccati, _ = riccati_factor(A, B, C, weights, H).solve(s_T, Y_ref, U_ref, u_prev)
        assert np.abs(condensed - riccati).max() <= 1e-8 * np.abs(riccati).max()


def test_relinearising_mpc_solvers_and_affine_model() -> None:
    """RelinearisingMPC with solver='riccati' (default) and 'condensed' apply the same input on a
    well-conditioned model; an affine model (A, B, c) is accepted by the Riccati solver only."""
    A, B, C = _unstable_plant()
    weights = MPCWeights.paper()
    state = np.ones(6)
    riccati = RelinearisingMPC(lambda s: (A, B), C, weights, H=15, update=True)
    condensed = RelinearisingMPC(lambda s: (A, B), C, weights, H=15, update=True, solver="condensed")
    np.testing.assert_allclose(riccati.step(state), condensed.step(state), rtol=1e-8, atol=1e-10)
    assert riccati.last_prediction is not None and riccati.last_prediction.shape == (15, 6)
    affine = RelinearisingMPC(lambda s: (A, B, np.zeros(6)), C, weights, H=15, update=True)
    np.testing.assert_allclose(affine.step(state), condensed.u_prev, rtol=1e-8, atol=1e-10)
    with pytest.raises(ValueError, match="affine"):
        RelinearisingMPC(lambda s: (A, B, np.zeros(6)), C, weights, H=15, update=False, solver="condensed")
    with pytest.raises(ValueError, match="solver"):
        RelinearisingMPC(lambda s: (A, B), C, weights, H=15, update=False, solver="osqp")  # type: ignore[arg-type]


def test_time_varying_riccati_matches_sparse_kkt() -> None:
    """A time-varying affine model (A_i, B_i, c_i), i = 0..H-1 (as linearised along a trajectory): the Riccati
    optimum equals the sparse-KKT reference to 1e-8."""
    H, weights = 15, MPCWeights.paper()
    models = [_fast_unstable_plant(sigma, seed=seed) for seed, sigma in enumerate(np.linspace(0.06, 2.0, H))]
    A = np.array([m[0] for m in models])
    B = np.array([m[1] for m in models])
    C = models[0][2]
    rng = np.random.default_rng(8)
    s_T, u_prev = rng.standard_normal(15), 0.1 * rng.standard_normal(N_INPUTS)
    Y_ref, U_ref = 0.1 * rng.standard_normal((H, N_OUTPUTS)), 0.1 * rng.standard_normal((H, N_INPUTS))
    affine = 0.1 * rng.standard_normal((H, 15))
    reference = _sparse_kkt_solution(A, B, C, weights, H, s_T, Y_ref, U_ref, u_prev, affine)
    U, X = riccati_factor(A, B, C, weights, H).solve(s_T, Y_ref, U_ref, u_prev, affine)
    assert np.abs(U - reference).max() <= 1e-8 * np.abs(reference).max()
    state = s_T
    for i in range(H):
        state = A[i] @ state + B[i] @ U[i] + affine[i]
        np.testing.assert_allclose(X[i], state, rtol=0, atol=1e-7 * np.abs(X).max())


# ---------------------------------------------------------------------------------------------- condensed fast path
@pytest.mark.parametrize("sigma", [0.06, 0.6, 1.0, 5.0])
def test_condensed_fast_path_matches_sparse_kkt_or_falls_back(sigma: float) -> None:
    """CondensedSolver on the H = 15 unstable pair (outputs scaled by 0.1) with references, u_{T-1} and an affine
    term: at σ = 0.06 (trim phugoid) and 0.6 s⁻¹ the condition bound λ_min(W2)/‖𝓗‖₁ is ≥ RCOND_MIN and it keeps
    the condensed optimum, equal to the sparse-KKT reference to 1e-8; at σ = 1 (bound 4e-10) and 5 s⁻¹
    (|eig A|^H = 3e6) it declines and the MPC's default solver ('auto') falls back to the Riccati recursion,
    again equal to the reference."""
    from vfapipe.control.mpc import CondensedFactor, CondensedSolver

    A, B, C = _fast_unstable_plant(sigma)
    C = 0.1 * C
    H, weights = 15, MPCWeights.paper()
    s_T, Y_ref, U_ref, u_prev, affine = _random_qp_data(H)
    reference = _sparse_kkt_solution(A, B, C, weights, H, s_T, Y_ref, U_ref, u_prev, affine)
    factor = CondensedSolver(C, weights, H).factor(A, B)
    assert (factor is not None) == (sigma < 1.0)
    mpc = RelinearisingMPC(lambda s: (A, B, affine), C, weights, H=H, update=True)
    mpc.u_prev = u_prev
    mpc.step(s_T, Y_ref, U_ref)
    assert isinstance(mpc.qp, CondensedFactor) == (sigma < 1.0)
    assert np.abs(mpc.last_plan - reference).max() <= 1e-8 * np.abs(reference).max()
    state = s_T
    for i in range(H):
        state = A @ state + B @ mpc.last_plan[i] + affine
        np.testing.assert_allclose(mpc.last_prediction[i], state, rtol=0, atol=1e-7 * np.abs(mpc.last_prediction).max())
    if factor is not None:  # first-step gains (zero references) agree with the Riccati recursion's
        for fast, riccati in zip(factor.first_step_gains(), riccati_factor(A, B, C, weights, H).first_step_gains(),
                                 strict=True):
            assert np.abs(fast - riccati).max() <= 1e-8 * np.abs(riccati).max()
