"""Real-time-iteration MPC linearised along the predicted trajectory (vfapipe.control.rti; issue 11).

References: on a linear plant the trajectory linearisation is the plant itself, so the RTI MPC is the linear
MPC (exact ZOH, same plan to 1e-10); on a quadratic model the time-varying affine model is exact along its
nominal trajectory (it reproduces the nominal rollout) and its Jacobians agree with central differences.
"""

from __future__ import annotations

import numpy as np

from tests.control.test_internal_models import DT, N_U, N_X, _random_system
from vfapipe.control.internal_models import affine_zoh, central_jacobian
from vfapipe.control.mpc import MPCWeights, RelinearisingMPC
from vfapipe.control.rti import ProjectedRTIMPC, RealTimeIterationMPC
from vfapipe.rom.quadratic import QuadraticROM


def test_rti_on_a_linear_plant_is_the_linear_mpc():
    S_A, S_B, C, _ = _random_system()
    A, B, _ = affine_zoh(S_A, S_B, np.zeros(N_X), DT)
    weights = MPCWeights.paper()
    linear = RelinearisingMPC(lambda s: (A, B), C, weights, H=15, update=False)
    rti = RealTimeIterationMPC(lambda x, u: S_A @ x + S_B @ u, lambda x, u: (S_A, S_B), C, weights, 15, DT)
    x_lin = x_rti = np.ones(N_X)
    for _ in range(40):
        u_lin, u_rti = linear.step(x_lin), rti.step(x_rti)
        assert np.abs(u_rti - u_lin).max() <= 1e-10 * max(np.abs(u_lin).max(), 1e-3)
        x_lin, x_rti = A @ x_lin + B @ u_lin, A @ x_rti + B @ u_rti
    rti.reset()
    assert rti.last_plan is None and np.all(rti.u_prev == 0.0)


def test_trajectory_linearisation_is_exact_along_the_nominal():
    S_A, S_B, C, Q = _random_system()
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X))
    rti = RealTimeIterationMPC(rom.rhs, lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s)), C,
                               MPCWeights.paper(), 15, DT)
    rng = np.random.default_rng(4)
    s_T, nominal = 0.3 * rng.standard_normal(N_X), 0.1 * rng.standard_normal((15, N_U))
    A, B, c, states = rti.linearise_along(s_T, nominal)
    previous = np.vstack([s_T, states[:-1]])
    np.testing.assert_allclose(np.einsum("hij,hj->hi", A, previous) + np.einsum("hij,hj->hi", B, nominal) + c,
                               states, rtol=1e-13, atol=1e-13)
    J, G = central_jacobian(rom.rhs, states[3], nominal[4], h=1e-5)
    np.testing.assert_allclose(J, rom.jacobian(states[3]), rtol=0, atol=1e-8)
    np.testing.assert_allclose(G, S_B, rtol=0, atol=1e-8)
    # the step from the nominal state is the exact ZOH step of the linearisation there (first order in dt)
    u = rti.step(s_T)
    assert u.shape == (N_U,) and rti.last_prediction.shape == (15, N_X)


# ---------------------------------------------------------------------------------------------- projected RTI
def _linear_projected(R, R_pinv, S_A, S_B, C, jacobians, stride=1):
    return ProjectedRTIMPC(lambda x, u: S_A @ x + S_B @ u, lambda x, u: (S_A, S_B), R, R_pinv, C,
                           MPCWeights.paper(), 15, DT, jacobians=jacobians, linear_part=S_A, stride=stride)


def test_projected_rti_on_a_linear_plant_is_the_linear_mpc():
    """Identity basis: the fixed-L exponential-Euler nominal is the exact ZOH step and every projected
    Jacobian the plant's, so both Jacobian schedules give the linear MPC's inputs to 1e-10 over 40 steps."""
    S_A, S_B, C, _ = _random_system()
    A, B, _ = affine_zoh(S_A, S_B, np.zeros(N_X), DT)
    for jacobians, stride in (("shifted", 1), ("every", 1), ("every", 3)):
        linear = RelinearisingMPC(lambda s: (A, B), C, MPCWeights.paper(), H=15, update=False)
        rti = _linear_projected(np.eye(N_X), np.eye(N_X), S_A, S_B, C, jacobians, stride)
        x = np.ones(N_X)
        for _ in range(40):
            u_lin, u_rti = linear.step(x), rti.step(x)
            assert np.abs(u_rti - u_lin).max() <= 1e-10 * max(np.abs(u_lin).max(), 1e-3)
            x = A @ x + B @ u_lin


def test_projected_rti_with_an_exact_basis_is_the_reduced_linear_mpc():
    """A 9-state linear plant whose 3 extra states are stable, uncontrolled and unobserved (mixed with the 6
    others by an orthogonal V): the 6-state basis reproduces its input-output map exactly, so the projected RTI
    fed the full state is the linear MPC of the 6-state model fed s = R q, to 1e-10 (the held truncated part
    enters neither the dynamics of s nor the outputs)."""
    S_A6, S_B6, C6, _ = _random_system()
    n = N_X + 3
    rng = np.random.default_rng(11)
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    modal_A = np.zeros((n, n))
    modal_A[:N_X, :N_X], modal_A[N_X:, N_X:] = S_A6, np.diag([-3.0, -5.0, -8.0])
    S_A, S_B = V @ modal_A @ V.T, V @ np.vstack([S_B6, np.zeros((3, N_U))])
    C = np.hstack([C6, np.zeros((C6.shape[0], 3))]) @ V.T
    R, R_pinv = V[:, :N_X].T, V[:, :N_X]
    A6, B6, _ = affine_zoh(S_A6, S_B6, np.zeros(N_X), DT)
    A, B, _ = affine_zoh(S_A, S_B, np.zeros(n), DT)
    linear = RelinearisingMPC(lambda s: (A6, B6), C6, MPCWeights.paper(), H=15, update=False)
    rti = _linear_projected(R, R_pinv, S_A, S_B, C, "shifted")
    q = rng.standard_normal(n)
    for _ in range(30):
        u_lin, u_rti = linear.step(R @ q), rti.step(q)
        assert np.abs(u_rti - u_lin).max() <= 1e-10 * max(np.abs(u_lin).max(), 1e-3)
        q = A @ q + B @ u_lin


def _quadratic_flow(rom, x, plan):
    """States (H, n) of the quadratic model's exact flow (DOP853, rtol 1e-11) under ``plan`` (H, n_u), ZOH."""
    from scipy.integrate import solve_ivp

    states = []
    for u in plan:
        x = solve_ivp(lambda _t, z, u=u: rom.rhs(z, u), (0.0, DT), x, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        states.append(x)
    return np.array(states)


def test_projected_rti_with_identity_basis_follows_the_exact_rti_on_a_quadratic_model():
    """Identity basis on a quadratic model far from trim: only the nominal differs from the exact RTI (4
    exponential-Euler substeps on the fixed trim part L instead of one step on the local Jacobian). Along
    6 closed-loop steps the plans agree to 1.5e-2 of their peak (measured 5.6e-3) and the horizon prediction
    against the exact flow under each one's own plan is as good as the exact RTI's (measured: 0.35e-2…0.94e-2
    against 0.43e-2…0.63e-2 of the output peak after the first step)."""
    S_A, S_B, C, Q = _random_system()
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X))
    jacobian = lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s))  # noqa: E731
    exact = RealTimeIterationMPC(rom.rhs, jacobian, C, MPCWeights.paper(), 15, DT)
    fast = ProjectedRTIMPC(rom.rhs, jacobian, np.eye(N_X), np.eye(N_X), C, MPCWeights.paper(), 15, DT,
                           jacobians="every", linear_part=S_A, substeps=4, first_iterations=1)
    x = 0.3 * np.random.default_rng(4).standard_normal(N_X)
    for k in range(6):
        exact.step(x), fast.step(x)
        plant = _quadratic_flow(rom, x, exact.last_plan) @ C.T
        scale = np.abs(plant).max()
        assert np.abs(fast.last_plan - exact.last_plan).max() <= 1.5e-2 * np.abs(exact.last_plan).max()
        if k > 0:  # k = 0: both start from zero nominal inputs (13 % error each)
            fast_error = np.abs(fast.last_prediction @ C.T - _quadratic_flow(rom, x, fast.last_plan) @ C.T).max()
            exact_error = np.abs(exact.last_prediction @ C.T - plant).max()
            assert fast_error <= 2.0 * exact_error + 2e-3 * scale
        x = _quadratic_flow(rom, x, exact.last_plan[:1])[0]


def test_projected_rti_first_iterations_and_shifted_jacobians():
    """The first control step iterates the SQP (``first_iterations``) from zero inputs, which removes the zero
    nominal's prediction error at t = 0 (exact flow: 13.8 % of the peak with one iteration); the "shifted"
    schedule then evaluates two Jacobians per step and reuses stage i + 1 of the previous step as stage i; the
    "every" schedule with stride 3 evaluates 5 and holds each over 3 stages."""
    S_A, S_B, C, Q = _random_system()
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X))
    jacobian = lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s))  # noqa: E731
    x = 0.3 * np.random.default_rng(4).standard_normal(N_X)
    errors = []
    for iterations in (1, 3):
        mpc = ProjectedRTIMPC(rom.rhs, jacobian, np.eye(N_X), np.eye(N_X), C, MPCWeights.paper(), 15, DT,
                              jacobians="shifted", linear_part=S_A, first_iterations=iterations)
        mpc.step(x)
        flow = _quadratic_flow(rom, x, mpc.last_plan) @ C.T
        errors.append(np.abs(mpc.last_prediction @ C.T - flow).max() / np.abs(flow).max())
        assert mpc.n_jacobians == 15 * iterations
    assert errors[0] > 0.1 and errors[1] < 0.1 * errors[0]
    stages = mpc._stages
    mpc.step(_quadratic_flow(rom, x, mpc.last_plan[:1])[0])
    assert mpc.n_jacobians == 15 * 3 + 2
    for i in range(1, 14):
        assert mpc._stages[i] is stages[i + 1]
    strided = ProjectedRTIMPC(rom.rhs, jacobian, np.eye(N_X), np.eye(N_X), C, MPCWeights.paper(), 15, DT,
                              linear_part=S_A, first_iterations=1, stride=3)
    strided.step(x)
    strided.step(x)  # after the first step (every stage): stages 0, 3, …, 12 fresh, each held for 3 stages
    assert strided.n_jacobians == 15 + 5
    assert all(strided._stages[i] is strided._stages[3 * (i // 3)] for i in range(15))


def test_rti_backtracks_a_nominal_that_overflows():
    """ẋ = x² + u from x = 0.1: under a shifted plan of u = 50 the nominal blows up in finite time (x ~ 1/(t* − t)
    within 0.3 s), so its exact ZOH overflows; the zero-input nominal x = 0.1/(1 − 0.1 t) stays finite over the
    3-s horizon. The step backtracks the nominal inputs (here to α = 0) instead of failing, and its input is the
    one of a fresh controller whose nominal is zero; a finite nominal is used unscaled."""
    weights = MPCWeights(W1=np.eye(1), W2=np.eye(1), W3=np.eye(1), W4=np.eye(1))

    def rhs(x, u):
        return x**2 + u

    def jacobian(x, u):
        return np.array([[2.0 * x[0]]]), np.eye(1)

    controller = RealTimeIterationMPC(rhs, jacobian, np.eye(1), weights, 15, 0.2)
    controller.last_plan = np.full((15, 1), 50.0)
    u = controller.step(np.array([0.1]))
    fresh = RealTimeIterationMPC(rhs, jacobian, np.eye(1), weights, 15, 0.2)
    assert controller.nominal_scale == 0.0 and np.isfinite(u).all()
    np.testing.assert_allclose(u, fresh.step(np.array([0.1])), rtol=1e-12)
    assert fresh.nominal_scale == 1.0
    controller.step(np.array([0.1]))  # its own (finite) plan shifted: no backtracking
    assert controller.nominal_scale == 1.0


def test_projected_rti_with_directional_jacobians_is_the_dense_projection():
    """On the 30-mode flying wing about its pitched trim with a random 7-state basis: the projected RTI with the
    lean fused RHS and the directional projected Jacobians (no full J; the stage-reuse defect from the tangent)
    gives the plans of the dense path (PerturbationModel.rhs, R J R⁺ of perturbation_jacobian) to 1e-9 of their
    peak over 4 steps, without and with stage reuse (tolerance 1e-2: 3 of 60 stages reused, the same ones)."""
    from tests.control.test_internal_models import _pitched_model_and_state
    from vfapipe.control.fused_perturbation import FusedPerturbation
    from vfapipe.control.internal_models import perturbation_jacobian

    pm, q, _ = _pitched_model_and_state()
    fused = FusedPerturbation.of(pm)
    rng = np.random.default_rng(12)
    R_pinv, _ = np.linalg.qr(pm.state_scales()[:, None] * rng.standard_normal((pm.size, 7)))
    R = R_pinv.T
    C = pm.outputs_matrix()
    L = perturbation_jacobian(pm, np.zeros(pm.size))[0]
    dense_jacobian = lambda x, u: perturbation_jacobian(pm, x, u)  # noqa: E731
    weights = MPCWeights(W1=np.eye(C.shape[0]), W2=np.eye(6), W3=np.eye(6), W4=np.eye(C.shape[0]))
    for tolerance in (0.0, 1e-2):
        dense = ProjectedRTIMPC(pm.rhs, dense_jacobian, R, R_pinv, C, weights, 15, DT, linear_part=L,
                                first_iterations=1, reuse_tolerance=tolerance)
        lean = ProjectedRTIMPC(fused.rhs, dense_jacobian, R, R_pinv, C, weights, 15, DT, linear_part=L,
                               first_iterations=1, reuse_tolerance=tolerance,
                               projected_jacobian=fused.projected(R, R_pinv),
                               directional=lambda x, u, dx, du: fused.tangent(x, u, dx[None], du[None])[0])
        state = 0.1 * q
        for _ in range(4):  # the next state: the predicted one (the nominal then follows the shifted plan)
            dense.step(state), lean.step(state)
            peak = np.abs(dense.last_plan).max()
            assert peak > 0.0
            np.testing.assert_allclose(lean.last_plan, dense.last_plan, rtol=0, atol=1e-9 * peak)
            state = dense.last_prediction[0]
        assert lean.n_jacobians == dense.n_jacobians and (tolerance == 0.0) == (lean.n_jacobians == 60)
