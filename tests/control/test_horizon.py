"""Fast pieces of the full-order RTI (vfapipe.control.horizon) against their references.

References: ``scipy.linalg.expm`` of the augmented matrix (the former ZOH), the closed form of a modal oscillator
and the time-varying Riccati recursion (the former QP); the fast RTI against the former path (method="reference")
on a quadratic model far from trim, and the stage reuse on a linear plant (where every shifted stage is exact).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from tests.control.test_internal_models import DT, N_U, N_X, _random_system
from vfapipe.control.horizon import affine_zoh_pade, condensed_tv_solve, expm_pade13
from vfapipe.control.internal_models import affine_zoh
from vfapipe.control.mpc import CondensedSolver, MPCWeights, RelinearisingMPC, riccati_factor
from vfapipe.control.rti import RealTimeIterationMPC
from vfapipe.rom.quadratic import QuadraticROM


def _stiff_modal_jacobian(n_pairs: int = 20, seed: int = 3) -> np.ndarray:
    """A flying-wing-like Jacobian (2 n_pairs + 6): lightly damped modal pairs up to 590 rad/s coupled by a dense
    aerodynamic-like part of a few 1/s (‖J Δt‖₁ ≈ 130 at Δt = 0.2 s, as the flying wing's 363-state Jacobian)."""
    rng = np.random.default_rng(seed)
    omega = np.geomspace(2.0, 590.0, n_pairs)
    n = 2 * n_pairs + 6
    J = 0.3 * rng.standard_normal((n, n))
    for k, w in enumerate(omega):
        J[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] += [[-0.01 * w, w], [-w, -0.01 * w]]
    return J


def test_pade_exponential_is_scipys_on_a_stiff_augmented_matrix():
    """Stiff modal Jacobian with input and affine columns: the top rows of e^M agree with scipy's expm of the
    square augmented matrix to 1e-12 of the largest entry (both backward stable; measured 1.6e-13 here and 3e-14
    on the flying wing's 370-dimensional matrices: the squarings, s = 5, amplify round-off), and the bottom rows are the
    implicit [0 | I]."""
    J = _stiff_modal_jacobian()
    n = J.shape[0]
    rng = np.random.default_rng(1)
    G, r = rng.standard_normal((n, N_U)), 1e3 * rng.standard_normal(n)
    A, B, c = affine_zoh_pade(J, G, r, DT)
    A_ref, B_ref, c_ref = affine_zoh(J, G, r, DT)
    for new, ref in ((A, A_ref), (B, B_ref), (c, c_ref)):
        assert np.abs(new - ref).max() <= 1e-12 * np.abs(ref).max()
    # a small matrix (no scaling) and the closed form of one undamped oscillator with a force column
    small = 0.01 * J[:4, :5]
    square = np.zeros((5, 5))
    square[:4] = small
    np.testing.assert_allclose(expm_pade13(small), expm(square)[:4], rtol=0, atol=1e-15)
    w = 590.0
    top = DT * np.array([[0.0, w, 1.0], [-w, 0.0, 0.0]])
    exact = np.array([[np.cos(w * DT), np.sin(w * DT), np.sin(w * DT) / w],
                      [-np.sin(w * DT), np.cos(w * DT), (np.cos(w * DT) - 1.0) / w]])
    np.testing.assert_allclose(expm_pade13(top), exact, rtol=0, atol=1e-13)


def test_pade_exponential_overflows_where_the_exponential_does():
    """ẋ = x² + u linearised at x = 1e84 (J Δt = 4e83) with a huge affine column: e^{J Δt} overflows, so the result
    is not finite, as scipy's (the RTI's nominal backtracking tests for finiteness); scaling by the affine
    column's norm instead would have returned e^{J Δt} ≈ 1. Non-finite input gives NaN."""
    x = 1.1e84
    top = DT * np.array([[2.0 * x, 1.0, -x * x]])
    assert not np.all(np.isfinite(expm_pade13(top)))
    assert np.all(np.isnan(expm_pade13(np.array([[np.inf, 1.0]]))))


def _time_varying_model(H: int, seed: int = 2, growth: float = 0.06):
    """(A (H, 6, 6), B (H, 6, 6), c (H, 6)): exact ZOH steps of random perturbations of the unstable test plant."""
    S_A, S_B, C, _ = _random_system()
    rng = np.random.default_rng(seed)
    steps = [affine_zoh(S_A + growth * rng.standard_normal(S_A.shape), S_B + 0.1 * rng.standard_normal(S_B.shape),
                        0.1 * rng.standard_normal(N_X), DT) for _ in range(H)]
    return tuple(np.stack([step[j] for step in steps]) for j in range(3)), C


@pytest.mark.parametrize("references", [False, True])
def test_condensed_time_varying_qp_is_the_riccati_optimum(references):
    """The condensed QP of a time-varying affine model (with output and input references and u_{T−1}) gives the
    Riccati recursion's plan and predicted states to 1e-9 relative (the condition bound of RCOND_MIN accepts
    Hessians with cond ≤ 1e9; measured 1e-11 here and 2e-13 on the flying wing's 363-state horizon)."""
    (A, B, c), C = _time_varying_model(15)
    weights = MPCWeights.paper()
    rng = np.random.default_rng(7)
    s_T, u_prev = rng.standard_normal(N_X), 0.1 * rng.standard_normal(N_U)
    Y_ref = 0.2 * rng.standard_normal((15, C.shape[0])) if references else None
    U_ref = 0.1 * rng.standard_normal((15, N_U)) if references else None
    plan, states = condensed_tv_solve(A, B, c, CondensedSolver(C, weights, 15, compiled=False), s_T, Y_ref, U_ref,
                                      u_prev)
    ref_plan, ref_states = riccati_factor(A, B, C, weights, 15).solve(s_T, Y_ref, U_ref, u_prev, c)
    assert np.abs(plan - ref_plan).max() <= 1e-9 * np.abs(ref_plan).max()
    assert np.abs(states - ref_states).max() <= 1e-9 * np.abs(ref_states).max()


def test_condensed_time_varying_qp_declines_a_growing_model():
    """A model whose sensitivities grow by more than GROWTH_MAX over the horizon (A scaled by e^{3.5 Δt}: max |Z| /
    max |B_l| = 3.4e4) is left to the Riccati recursion (None)."""
    (A, B, c), C = _time_varying_model(15)
    A = A * np.exp(3.5 * DT)
    assert condensed_tv_solve(A, B, c, CondensedSolver(C, MPCWeights.paper(), 15, compiled=False), np.ones(N_X)) is None


def _quadratic_rti(method="fast", reuse_tolerance=0.0):
    S_A, S_B, C, Q = _random_system()
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X))
    mpc = RealTimeIterationMPC(rom.rhs, lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s)), C,
                               MPCWeights.paper(), 15, DT, method=method, reuse_tolerance=reuse_tolerance)
    return rom, mpc


def test_fast_rti_is_the_reference_rti_on_a_quadratic_model():
    """Closed loop of 20 steps on a quadratic model from 0.3 off trim (plant: the model's own exact-ZOH rollout of
    the first input): the fast path (Padé exponential, condensed QP) and the former path (scipy expm, Riccati)
    command the same inputs to 1e-9 of their peak at every step (measured 2e-11)."""
    rom, fast = _quadratic_rti("fast")
    _, reference = _quadratic_rti("reference")
    x = 0.3 * np.random.default_rng(4).standard_normal(N_X)
    for _ in range(20):
        u_fast, u_ref = fast.step(x), reference.step(x)
        assert np.abs(u_fast - u_ref).max() <= 1e-9 * max(np.abs(u_ref).max(), 1e-3)
        assert np.abs(fast.last_plan - reference.last_plan).max() <= 1e-9 * np.abs(reference.last_plan).max()
        J, G = rom.jacobian(x, u_ref), rom.input_matrix(x)
        A, B, c = affine_zoh(J, G, rom.rhs(x, u_ref) - J @ x - G @ u_ref, DT)
        x = A @ x + B @ u_ref + c
    assert fast.n_linearisations == reference.n_linearisations == 20 * 15


def test_stage_reuse_on_a_linear_plant_is_the_linear_mpc():
    """On a linear plant every shifted stage linearisation is exact (zero defect), so with a reuse tolerance only
    stage 0 is linearised after the first step, and the inputs are still the linear MPC's to 1e-10."""
    S_A, S_B, C, _ = _random_system()
    A, B, _ = affine_zoh(S_A, S_B, np.zeros(N_X), DT)
    linear = RelinearisingMPC(lambda s: (A, B), C, MPCWeights.paper(), H=15, update=False)
    rti = RealTimeIterationMPC(lambda x, u: S_A @ x + S_B @ u, lambda x, u: (S_A, S_B), C, MPCWeights.paper(), 15,
                               DT, reuse_tolerance=1e-6)
    x = np.ones(N_X)
    for _ in range(10):
        u_lin, u_rti = linear.step(x), rti.step(x)
        assert np.abs(u_rti - u_lin).max() <= 1e-10 * max(np.abs(u_lin).max(), 1e-3)
        x = A @ x + B @ u_lin
    assert rti.n_linearisations == 15 + 9


def _replay_fresh_and_reused(rom, fresh, reused, steps):
    """Step both controllers from the same random state far from trim through ``steps`` exact ZOH steps of the
    quadratic model under the fresh controller's input, asserting the plans within 1e-2 of the fresh peak at
    every step; returns the last state."""
    x = 0.3 * np.random.default_rng(4).standard_normal(N_X)
    for _ in range(steps):
        u = fresh.step(x)
        reused.step(x)
        assert np.abs(reused.last_plan - fresh.last_plan).max() <= 1e-2 * np.abs(fresh.last_plan).max()
        J, G = rom.jacobian(x, u), rom.input_matrix(x)
        A, B, c = affine_zoh(J, G, rom.rhs(x, u) - J @ x - G @ u, DT)
        x = A @ x + B @ u + c
    return x


def test_stage_reuse_tolerance_bounds_the_plan_change_on_a_quadratic_model():
    """Far from trim on the quadratic model a stage is kept only where its linearisation predicts the vector field
    at the new nominal point to the tolerance; at 1e-3 the plans stay within 1e-2 of the fresh ones' peak over
    12 steps (measured 2e-3) with 55 linearisations instead of 180; ``max_linearisations`` caps the fresh stages per
    step; reset() forgets the stages."""
    rom, fresh = _quadratic_rti("fast")
    _, reused = _quadratic_rti("fast", reuse_tolerance=1e-3)
    x = _replay_fresh_and_reused(rom, fresh, reused, 12)
    assert reused.n_linearisations < fresh.n_linearisations
    _, capped = _quadratic_rti("fast", reuse_tolerance=1e-12)  # every shifted stage fails the test ...
    capped.max_linearisations = 3  # ... but at most 3 are linearised per step after the first
    for k in range(4):
        before = capped.n_linearisations
        capped.step(x)
        assert capped.n_linearisations - before == (15 if k == 0 else 3)
    reused.reset()
    assert reused._stages is None
    with pytest.raises(ValueError, match="reuse_tolerance"):
        _quadratic_rti("fast", reuse_tolerance=-1.0)
    with pytest.raises(ValueError, match="method"):
        _quadratic_rti("exact")
    with pytest.raises(ValueError, match="max_linearisations"):
        RealTimeIterationMPC(rom.rhs, lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s)), rom.C_r,
                             MPCWeights.paper(), 15, DT, max_linearisations=0)


def test_projected_rti_stage_reuse():
    """The projected RTI's stage reuse (identity basis, quadratic model, "every" schedule): on a linear plant every
    shifted stage is exact, so after the 3-iteration first step only stage 0 is evaluated and the inputs are the
    linear MPC's to 1e-10; on the quadratic model far from trim the plans stay within 1e-2 of the fresh schedule's
    peak (measured 2e-4) with 72 Jacobians instead of 180."""
    from vfapipe.control.rti import ProjectedRTIMPC

    S_A, S_B, C, Q = _random_system()
    A, B, _ = affine_zoh(S_A, S_B, np.zeros(N_X), DT)
    linear = RelinearisingMPC(lambda s: (A, B), C, MPCWeights.paper(), H=15, update=False)
    rti = ProjectedRTIMPC(lambda x, u: S_A @ x + S_B @ u, lambda x, u: (S_A, S_B), np.eye(N_X), np.eye(N_X), C,
                          MPCWeights.paper(), 15, DT, linear_part=S_A, reuse_tolerance=1e-6)
    x = np.ones(N_X)
    for _ in range(8):
        u_lin, u_rti = linear.step(x), rti.step(x)
        assert np.abs(u_rti - u_lin).max() <= 1e-10 * max(np.abs(u_lin).max(), 1e-3)
        x = A @ x + B @ u_lin
    assert rti.n_jacobians == 3 * 15 + 7
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X))
    jacobian = lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s))  # noqa: E731
    fresh, reused = (ProjectedRTIMPC(rom.rhs, jacobian, np.eye(N_X), np.eye(N_X), C, MPCWeights.paper(), 15, DT,
                                     linear_part=S_A, reuse_tolerance=tol) for tol in (0.0, 1e-3))
    _replay_fresh_and_reused(rom, fresh, reused, 10)
    assert reused.n_jacobians < fresh.n_jacobians


def test_an_overflowing_nominal_is_never_reused():
    """A stage whose new nominal point has a non-finite vector field is linearised afresh (so that the overflow
    reaches the nominal backtracking, as with every stage fresh); a finite, exactly linear one is kept."""
    from vfapipe.control.rti import StageModel, stage_reusable

    J, G = np.eye(2), np.ones((2, 1))
    stage = StageModel(np.zeros(2), np.zeros(1), np.zeros(2), J, G, None, None, None)
    x, u = np.array([1.0, 2.0]), np.array([0.5])
    assert stage_reusable(stage, x, u, J @ x + G @ u, 1e-12)
    assert not stage_reusable(stage, x, u, np.array([np.inf, 1.0]), 1e-4)
    assert not stage_reusable(stage, x, u, np.array([np.nan, 1.0]), 1e-4)
