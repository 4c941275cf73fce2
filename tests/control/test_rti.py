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
from vfapipe.control.rti import RealTimeIterationMPC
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
