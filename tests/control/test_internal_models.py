"""Error-budget internal models of the MPC (vfapipe.control.internal_models; issue 11 (a)–(e)).

Oracle checks: (c) the full-order quadratic model in eq. (19) form equals the eq. (19) model of a QuadraticROM
holding the same tensor with an identity projection (the ROM code path, THEORY §9.1), and its coefficients
reproduce the quadratic right-hand side; (d) the successive-linearisation (Jacobian + affine term, exact ZOH)
MPC on a linear plant is exactly the linear MPC (same plan to 1e-10); (e) the ROM's Jacobian form agrees with
central differences and with the eq. (19) form in the first step.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from vfapipe.control.internal_models import (
    affine_zoh,
    central_jacobian,
    held_then_trim,
    jacobian_model,
    quadratic_eq19_model,
    quadratic_eq19_model_from_jacobian,
    quadratic_matrix,
    rom_eq19_model,
    rom_jacobian_model,
)
from vfapipe.control.mpc import MPCWeights, RelinearisingMPC
from vfapipe.rom.quadratic import QuadraticROM

DT = 0.2
N_X, N_U, N_Y = 6, 6, 10


def _random_system(seed: int = 5):
    """Continuous (S_A (6, 6) with an unstable pair 0.06 ± 0.56i, S_B (6, 6), C (10, 6), Q (6, 6, 6) symmetric
    in j, k)."""
    rng = np.random.default_rng(seed)
    modal = np.diag([-0.3, -0.45, -1.0, -2.0, 0.0, 0.0])
    modal[4:6, 4:6] = [[0.06, 0.56], [-0.56, 0.06]]
    similarity = rng.standard_normal((N_X, N_X)) + 3.0 * np.eye(N_X)
    S_A = similarity @ modal @ np.linalg.inv(similarity)
    Q = 0.1 * rng.standard_normal((N_X, N_X, N_X))
    Q = 0.5 * (Q + Q.transpose(0, 2, 1))
    return S_A, rng.standard_normal((N_X, N_U)), rng.standard_normal((N_Y, N_X)), Q


def test_affine_zoh_is_the_exact_step_of_the_affine_ode():
    S_A, S_B, _, _ = _random_system()
    r = np.linspace(-1.0, 1.0, N_X)
    A, B, c = affine_zoh(S_A, S_B, r, DT)
    np.testing.assert_allclose(A, expm(DT * S_A), rtol=0, atol=1e-13)
    # ∫₀^Δt e^{τA} dτ (B u + r) by a fine composite Simpson rule
    tau = np.linspace(0.0, DT, 201)
    values = np.array([expm(t * S_A) for t in tau])
    weights = np.ones(tau.size)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    Phi1 = np.tensordot(weights, values, axes=1) * (tau[1] - tau[0]) / 3.0
    np.testing.assert_allclose(B, Phi1 @ S_B, rtol=0, atol=1e-10)
    np.testing.assert_allclose(c, Phi1 @ r, rtol=0, atol=1e-10)


def test_c_full_quadratic_eq19_equals_the_rom_code_path_with_identity_projection():
    S_A, S_B, C, Q = _random_system()

    def g(q, u):  # eq. (13) without projection: S_A q + Q(q, q) + S_B u
        return S_A @ q + np.einsum("ijk,j,k->i", Q, q, q) + S_B @ u

    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X))
    x = np.random.default_rng(1).standard_normal(N_X)
    np.testing.assert_allclose(quadratic_matrix(lambda q, _u: g(q, np.zeros(N_U)), S_A, x),
                               np.einsum("ijk,j->ik", Q, x), rtol=1e-12, atol=1e-12)
    A_c, B_c = quadratic_eq19_model(g, S_A, S_B, DT)(x)
    A_r, B_r = rom_eq19_model(rom, DT)(x)
    np.testing.assert_allclose(A_c, A_r, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B_c, B_r, rtol=1e-12, atol=1e-12)
    # the eq. (19) coefficients reproduce the quadratic RHS: (Ā − I) x = Φ1 g(x, 0) with Φ1 on the Jacobian
    J = S_A + 2.0 * np.einsum("ijk,j->ik", Q, x)
    Phi1_g = affine_zoh(J, S_B, g(x, np.zeros(N_U)), DT)[2]
    np.testing.assert_allclose((A_c - np.eye(N_X)) @ x, Phi1_g, rtol=1e-12, atol=1e-12)


def test_d_successive_linearisation_on_a_linear_plant_is_the_linear_mpc():
    """(d) on f(x, u) = S_A x + S_B u: J = S_A, G = S_B and the affine term f(x, 0) − J x = 0, so the
    model-updating MPC is the linear MPC; closed loops on the exact ZOH linear plant agree to 1e-10 with the
    analytic Jacobian, and to 1e-8 with central-difference Jacobians (the QP's condition number, ~1e7 with
    the paper weights, amplifies their 1e-16 round-off)."""
    S_A, S_B, C, _ = _random_system()
    A, B, _ = affine_zoh(S_A, S_B, np.zeros(N_X), DT)
    weights = MPCWeights.paper()

    def f(x, u):
        return S_A @ x + S_B @ u

    for jacobian, tolerance in (((lambda x, u: (S_A, S_B)), 1e-10), (None, 1e-8)):
        linear = RelinearisingMPC(lambda s: (A, B), C, weights, H=15, update=False)
        # central differences: state steps h·scale = 1 (exact for a linear f; a unit step minimises round-off)
        oracle = RelinearisingMPC(jacobian_model(f, N_U, DT, jacobian=jacobian, scale=np.full(N_X, 1e6)),
                                  C, weights, H=15, update=True)
        x_lin = x_orc = np.ones(N_X)
        for _ in range(50):  # 10 s
            u_lin, u_orc = linear.step(x_lin), oracle.step(x_orc)
            assert np.abs(u_orc - u_lin).max() <= tolerance * max(np.abs(u_lin).max(), 1e-3)
            np.testing.assert_allclose(oracle.last_prediction, linear.last_prediction, rtol=0,
                                       atol=tolerance * np.abs(linear.last_prediction).max())
            x_lin, x_orc = A @ x_lin + B @ u_lin, A @ x_orc + B @ u_orc
        assert np.abs(x_orc - x_lin).max() <= tolerance


def test_e_rom_jacobian_form_agrees_with_central_differences_and_eq19_in_the_first_step():
    S_A, S_B, C, Q = _random_system()
    N = 0.05 * np.random.default_rng(2).standard_normal((N_X, N_X, N_U))
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X), N_r=N)
    s = 0.5 * np.random.default_rng(3).standard_normal(N_X)
    J, G = central_jacobian(rom.rhs, s, np.zeros(N_U), h=1e-5)
    np.testing.assert_allclose(J, rom.jacobian(s, np.zeros(N_U)), rtol=0, atol=1e-8)
    np.testing.assert_allclose(G, rom.input_matrix(s), rtol=0, atol=1e-8)
    A_j, B_j, c_j = rom_jacobian_model(rom, DT)(s)
    A_19, B_19 = rom_eq19_model(rom, DT)(s)
    u = np.linspace(-0.2, 0.3, N_U)
    # at ξ_T = s_T both forms are the exact ZOH step of the linearisation about s_T (THEORY §9.1)
    np.testing.assert_allclose(A_j @ s + B_j @ u + c_j, A_19 @ s + B_19 @ u, rtol=1e-12, atol=1e-12)
    # away from s_T they differ (state-dependent coefficient vs Jacobian): the reason (e) is a separate oracle
    other = s + 0.3
    assert np.abs((A_j @ other + c_j) - A_19 @ other).max() > 1e-3


def test_held_then_trim_spans_the_frozen_and_the_linear_mpc():
    """held_then_trim with N = H is the seed's frozen eq. (19) MPC, with N = 0 the linear (trim) MPC: same plans
    to 1e-10; in between the plan differs from both (the mechanism experiment is not a no-op)."""
    S_A, S_B, C, Q = _random_system()
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=Q, R=np.eye(N_X), R_pinv=np.eye(N_X))
    model_at, weights = rom_eq19_model(rom, DT), MPCWeights.paper()
    s = 0.4 * np.random.default_rng(6).standard_normal(N_X)

    def plan(model, update):
        mpc = RelinearisingMPC(model, C, weights, H=15, update=update)
        mpc.step(s)
        return mpc.last_plan

    frozen, linear = plan(model_at, True), plan(model_at, False)
    scale = np.abs(frozen).max()
    np.testing.assert_allclose(plan(held_then_trim(model_at, 15, 15), True), frozen, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(plan(held_then_trim(model_at, 0, 15), True), linear, rtol=0, atol=1e-10 * scale)
    middle = plan(held_then_trim(model_at, 5, 15), True)
    assert min(np.abs(middle - frozen).max(), np.abs(middle - linear).max()) > 1e-4 * scale


def test_c_from_jacobians_equals_the_rhs_polarisation_on_a_quadratic_model():
    """(c) from two Jacobians, Q(x) = |x| [J(h x̂) − J(−h x̂)] / (4h), is exact for a quadratic model: the same
    (Ā, B̄) as the right-hand-side path of :func:`quadratic_eq19_model` to 1e-10."""
    S_A, S_B, _, Q = _random_system()

    def g(q, u):
        return S_A @ q + np.einsum("ijk,j,k->i", Q, q, q) + S_B @ u

    x = np.random.default_rng(7).standard_normal(N_X)
    scale = np.linspace(0.5, 2.0, N_X)
    A_j, B_j = quadratic_eq19_model_from_jacobian(lambda q: S_A + 2.0 * np.einsum("ijk,j->ik", Q, q), S_A, S_B,
                                                  DT, scale=scale)(x)
    A_r, B_r = quadratic_eq19_model(g, S_A, S_B, DT)(x)
    np.testing.assert_allclose(A_j, A_r, rtol=0, atol=1e-10)
    np.testing.assert_allclose(B_j, B_r, rtol=0, atol=1e-10)


def test_perturbation_jacobian_agrees_with_central_differences_away_from_trim():
    """(d) / full-order RTI: the closed-form Jacobian of the exact perturbation model at a state far from the
    (pitched, gravity-on) reference — elastic, lag and attitude perturbations, flaps and thrust on — against
    central differences of PerturbationModel.rhs (round-off / O(h²): 6e-11 relative measured); FullOrderModel hands the RTI the same
    pair."""
    from tests.helpers import shipped
    from tests.trim.test_perturbation import CLEAN_AERO, N_MODES, PITCH, perturbation_model
    from vfapipe.aero.model import build_aeroelastic_system
    from vfapipe.control.internal_models import FullOrderModel, perturbation_jacobian
    from vfapipe.structure.model import build_structural_model
    from vfapipe.structure.rotations import elementary_rotation

    cfg = shipped("flying_wing", f"modes.n_modes={N_MODES}", *CLEAN_AERO)
    model = build_structural_model(cfg)
    pm = perturbation_model(cfg, build_aeroelastic_system(cfg, model), model, elementary_rotation("x", PITCH))
    rng = np.random.default_rng(8)
    scale = pm.state_scales()
    q = 1e-2 * scale * rng.standard_normal(pm.size)
    q[pm.psi] = [0.1, -0.2, 0.3]
    u = np.array([0.05, -0.03, 2.0, 1.0, 0.02, -0.5])
    J, G = perturbation_jacobian(pm, q, u)
    J_fd, G_fd = central_jacobian(lambda x, v: pm.rhs(x, v), q, u, scale=scale, h=1e-6)
    for block in (np.s_[:, :], np.s_[:, pm.psi], np.s_[pm.psi, :]):  # measured: 6e-11 relative in each
        np.testing.assert_allclose(J[block], J_fd[block], rtol=0, atol=1e-8 * np.abs(J_fd[block]).max())
    np.testing.assert_allclose(G, G_fd, rtol=0, atol=1e-8 * np.abs(G_fd).max())
    assert np.abs(J[pm.psi][:, pm.psi]).max() > 1e-3  # the attitude block is exercised
    full = FullOrderModel.of(pm)
    np.testing.assert_array_equal(full.jacobian(q, u), J)
    np.testing.assert_array_equal(full.input_matrix(q), G)


def test_held_then_trim_on_a_linear_plant_is_the_linear_mpc():
    """The offered variant (re-linearised model for the first step, trim model after) on a linear model
    (Q = 0): every re-linearisation is the trim model, so the closed loop on the exact ZOH plant is the linear
    MPC's to 1e-10."""
    S_A, S_B, C, _ = _random_system()
    rom = QuadraticROM(A_r=S_A, B_r=S_B, C_r=C, Q_r=np.zeros((N_X, N_X, N_X)), R=np.eye(N_X), R_pinv=np.eye(N_X))
    A, B, _ = affine_zoh(S_A, S_B, np.zeros(N_X), DT)
    weights = MPCWeights.paper()
    linear = RelinearisingMPC(rom_eq19_model(rom, DT), C, weights, H=15, update=False)
    held = RelinearisingMPC(held_then_trim(rom_eq19_model(rom, DT), 1, 15), C, weights, H=15, update=True)
    x_lin = x_held = np.ones(N_X)
    for _ in range(50):
        u_lin, u_held = linear.step(x_lin), held.step(x_held)
        assert np.abs(u_held - u_lin).max() <= 1e-10 * max(np.abs(u_lin).max(), 1e-3)
        x_lin, x_held = A @ x_lin + B @ u_lin, A @ x_held + B @ u_held
    assert np.abs(x_held - x_lin).max() <= 1e-10


def _pitched_model_and_state():
    """(perturbation model of the 30-mode flying wing about its pitched trivial trim, a state far from it with
    elastic, lag and attitude perturbations, inputs with flaps and thrust on)."""
    from tests.helpers import shipped
    from tests.trim.test_perturbation import CLEAN_AERO, N_MODES, PITCH, perturbation_model
    from vfapipe.aero.model import build_aeroelastic_system
    from vfapipe.structure.model import build_structural_model
    from vfapipe.structure.rotations import elementary_rotation

    cfg = shipped("flying_wing", f"modes.n_modes={N_MODES}", *CLEAN_AERO)
    model = build_structural_model(cfg)
    pm = perturbation_model(cfg, build_aeroelastic_system(cfg, model), model, elementary_rotation("x", PITCH))
    rng = np.random.default_rng(8)
    q = 1e-2 * pm.state_scales() * rng.standard_normal(pm.size)
    q[pm.psi] = [0.1, -0.2, 0.3]
    return pm, q, np.array([0.05, -0.03, 2.0, 1.0, 0.02, -0.5])


def _former_psi_columns(pm, q, u, h=1e-6):
    """The ψ columns and the ψ-ψ block of the former perturbation_jacobian: ∂ζ/∂ψ through to_full and ∂B⁻¹/∂ψ
    by central differences with step h (O(h²))."""
    from vfapipe.structure.rotations import euler_rate_matrix

    system, psi = pm.system, pm.psi
    layout = system.structure.layout
    y = pm.to_full(q)
    flaps, thrust = pm.inputs_to_full(u)
    full = system.jacobian(y, flaps, thrust)
    rows = np.r_[layout.q1, layout.q2, system.lag]
    steps = h * np.eye(pm.size)[psi]
    d_quat = ((pm.to_full(q + steps)[:, layout.quat] - pm.to_full(q - steps)[:, layout.quat]) / (2.0 * h)).T
    body_rate = pm.attitude_trim @ system.structure.basis.velocity[:, 3:6].T @ y[layout.q1]
    d_euler = np.stack([(euler_rate_matrix(q[psi] + h * e) - euler_rate_matrix(q[psi] - h * e)) @ body_rate
                        for e in np.eye(3)], axis=1) / (2.0 * h)
    return full[rows, layout.quat] @ d_quat, d_euler


def test_perturbation_jacobian_closed_form_attitude_terms_match_the_former_differences():
    """The ψ columns (∂ζ/∂ψ of the quaternion map) and the ψ-ψ block (∂B⁻¹/∂ψ) are now closed form; the former
    central differences (step 1e-6, O(h²) ≈ 1e-12 plus round-off ε/h ≈ 1e-10 relative) agree to 1e-9 of their
    scale (measured 2e-11); the rest of the Jacobian is unchanged (the full-order blocks are the same calls,
    the aerodynamics now differentiated once for both)."""
    from vfapipe.control.internal_models import perturbation_jacobian

    pm, q, u = _pitched_model_and_state()
    J, G = perturbation_jacobian(pm, q, u)
    columns, block = _former_psi_columns(pm, q, u)
    np.testing.assert_allclose(J[:-3, pm.psi], columns, rtol=0, atol=1e-9 * np.abs(columns).max())
    np.testing.assert_allclose(J[pm.psi, pm.psi], block, rtol=0, atol=1e-9 * np.abs(block).max())
    y = pm.to_full(q)
    flaps, thrust = pm.inputs_to_full(u)
    full, d_flaps, d_thrust = pm.system.jacobians(y, flaps, thrust)
    np.testing.assert_array_equal(full, pm.system.jacobian(y, flaps, thrust))
    separate = pm.system.input_jacobian(y, flaps, thrust)
    np.testing.assert_array_equal(d_flaps, separate[0])
    np.testing.assert_array_equal(d_thrust, separate[1])
    assert np.abs(G).max() > 0.0


def test_fused_perturbation_rhs_and_tangent_are_the_perturbation_model():
    """The lean RHS (fused kernel, quaternion ζ_r(ψ) ⊗ ζ_e, no per-call conversions) equals
    PerturbationModel.rhs to 1e-13 of its scale; the forward-mode tangent J v + G w along random directions equals
    the closed-form Jacobian's products to 1e-11 (round-off; measured 1e-15), and its ψ columns central
    differences of the RHS (step 1e-6 rad: O(h²) + ε/h, 1e-8); the projected Jacobian along the columns of a
    random basis R⁺ (R R⁺ = I) is R J R⁺, R G to 1e-11, compiled and numpy alike."""
    from vfapipe.control.fused_perturbation import FusedPerturbation
    from vfapipe.control.internal_models import perturbation_jacobian

    pm, q, u = _pitched_model_and_state()
    fused = FusedPerturbation.of(pm)
    assert fused is not None
    reference = pm.rhs(q, u)
    scale = np.abs(reference).max()
    np.testing.assert_allclose(fused.rhs(q, u), reference, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(fused.rhs(q, np.zeros(6)), pm.rhs(q, np.zeros(6)), rtol=0, atol=1e-13 * scale)
    J, G = perturbation_jacobian(pm, q, u)
    rng = np.random.default_rng(9)
    V = pm.state_scales() * rng.standard_normal((5, pm.size))
    W = rng.standard_normal((5, 6))
    expected = V @ J.T + W @ G.T
    np.testing.assert_allclose(fused.tangent(q, u, V, W), expected, rtol=0, atol=1e-11 * np.abs(expected).max())
    h = 1e-6
    steps = h * np.eye(pm.size)[pm.psi]
    differences = np.array([(pm.rhs(q + e, u) - pm.rhs(q - e, u)) / (2.0 * h) for e in steps])
    psi_columns = fused.tangent(q, u, np.eye(pm.size)[pm.psi], np.zeros((3, 6)))
    np.testing.assert_allclose(psi_columns, differences, rtol=0, atol=1e-8 * np.abs(differences).max())
    basis, _ = np.linalg.qr(pm.state_scales()[:, None] * rng.standard_normal((pm.size, 7)))
    R_pinv = basis * 2.0
    R = np.linalg.pinv(R_pinv)
    projected = fused.projected(R, R_pinv)
    J_r, G_r = R @ J @ R_pinv, R @ G
    for jacobians in (projected(q, u), projected.numpy_call(q, u)):
        np.testing.assert_allclose(jacobians[0], J_r, rtol=0, atol=1e-11 * np.abs(J_r).max())
        np.testing.assert_allclose(jacobians[1], G_r, rtol=0, atol=1e-11 * np.abs(G_r).max())
