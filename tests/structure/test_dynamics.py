"""Geometrically-nonlinear modal structural dynamics (issue 3 verification; seed eqs. (2), (4), (5);
THEORY §2.5, §3 and §11 items 4–8).

Independent references used here:
  * the dense coupling tensors Gamma1, Gamma2 (einsum over the THEORY §2.5 definitions) for the nodal
    evaluation;
  * algebraic identities: x1.L1(x1) y = 0 (Gamma1 antisymmetric in its first two indices) and the cancellation
    of the two Gamma2 terms, so that dE/dt = q1.eta exactly (THEORY §2.5);
  * the exact linear modal solution q1 = a cos(wt) + b sin(wt), q2 = b cos(wt) - a sin(wt);
  * free fall r0 = r0(0) + g t^2 / 2 with an undeformed structure (THEORY §11.8, equivalence principle);
  * conservation of inertial linear and angular momentum of the free structure, computed from the state only;
  * torque-free rigid-body motion: Euler's equations I w' + w x I w = 0 about the CG with the FE inertia
    tensor, and steady rotation about a principal axis (T0 = T0(0) exp(t skew(w)), CG fixed).
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests.helpers import shipped
from vfapipe.structure import couplings
from vfapipe.structure.dynamics import PointLoads, StructuralSystem, build_structural_system
from vfapipe.structure.model import StructuralModel, build_structural_model
from vfapipe.structure.modes import IntrinsicModes
from vfapipe.structure.rotations import exp_so3, quat_normalise, quat_to_matrix
from vfapipe.structure.solvers import integrate

G = 9.80665
E3 = np.array([0.0, 0.0, 1.0])
# coarse flying wing (4 + 2 elements per side) whose *complete* modal basis (78 modes) is cheap to integrate
COARSE_WING = (
    "structure.segments.0.n_elements=4",
    "structure.segments.2.n_elements=4",
    "structure.segments.1.n_elements=2",
    "structure.segments.3.n_elements=2",
    "structure.segments.0.node_names={}",
    "structure.segments.2.node_names={}",
    "engines={}",
    "inputs={}",
    "modes.n_modes=1000",
)


@cache
def _model(name: str, *overrides: str) -> StructuralModel:
    return build_structural_model(shipped(name, *overrides))


def _cantilever(n_modes: int) -> StructuralModel:
    return _model("cantilever", f"modes.n_modes={n_modes}")


def _wing(n_modes: int) -> StructuralModel:
    return _model("flying_wing", f"modes.n_modes={n_modes}")


def _unforced(model: StructuralModel, modes: IntrinsicModes | None = None) -> StructuralSystem:
    """No gravity, no point loads."""
    return build_structural_system(
        model.mesh, model.modes if modes is None else modes, 0.0, PointLoads.empty()
    )


def _rigid_only(modes: IntrinsicModes) -> IntrinsicModes:
    """The six rigid-body modes of a free structure alone (a rigid body described by eq. (2))."""
    r = modes.n_rigid
    sliced = {
        f.name: getattr(modes, f.name)[:r]
        for f in dataclasses.fields(modes)
        if isinstance(getattr(modes, f.name), np.ndarray)
    }
    return dataclasses.replace(modes, **sliced)


def _random_state(
    rng: np.random.Generator, modes: IntrinsicModes, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    return scale * rng.standard_normal(modes.n_modes), scale * rng.standard_normal(modes.n_elastic)


def _linear_solution(
    modes: IntrinsicModes, q1_0: np.ndarray, q2_0: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact solution of dq1 = w q2, dq2 = -w q1 (elastic), dq1 = 0 (rigid): (T, N), (T, N_el)."""
    r = modes.n_rigid
    w = modes.omega[r:]
    cos, sin = np.cos(np.outer(t, w)), np.sin(np.outer(t, w))
    q1 = np.tile(q1_0, (t.size, 1))
    q1[:, r:] = q1_0[r:] * cos + q2_0 * sin
    q2 = q2_0 * cos - q1_0[r:] * sin
    return q1, q2


def _integrate(system: StructuralSystem, y0: np.ndarray, t_end: float, n_out: int, tol: float):
    t_eval = np.linspace(0.0, t_end, n_out)
    sol = integrate(lambda t, y: system.rhs(y), y0, t_end, t_eval, method="DOP853", rtol=tol, atol=tol)
    assert sol.success, sol.message
    return sol


def _inertial_momenta(system: StructuralSystem, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inertial linear momentum sum_n T_n p_n and angular momentum about the inertial origin
    sum_n (r_n x T_n p_n + T_n h_n), with (p_n; h_n) = psi1_n q1 (node frame, h_n about node n)."""
    q1, q2, t0, r0 = system.split(y)
    shape = system.shape(q2, t0, r0)
    nodal = (q1 @ system.basis.momentum).reshape(-1, 6)
    linear = np.einsum("nij,nj->ni", shape.frames, nodal[:, :3])
    angular = np.einsum("nij,nj->ni", shape.frames, nodal[:, 3:])
    return linear.sum(axis=0), (np.cross(shape.positions, linear) + angular).sum(axis=0)


def _momentum_drift(system: StructuralSystem, states: np.ndarray) -> tuple[float, float]:
    """max_t |P(t) - P(0)| / |P(0)| and the same for H."""
    history = [_inertial_momenta(system, y) for y in states]
    p0, h0 = history[0]
    drift_p = max(np.linalg.norm(p - p0) for p, _ in history) / np.linalg.norm(p0)
    drift_h = max(np.linalg.norm(h - h0) for _, h in history) / np.linalg.norm(h0)
    return float(drift_p), float(drift_h)


# ------------------------------------------------------------------------------------------------------------
# 1–2. coupling terms: nodal evaluation, dense tensors, identities (THEORY §2.5, §11.4)

CASES = {"cantilever": lambda: _cantilever(60), "flying_wing": lambda: _wing(40)}


@pytest.fixture(scope="module", params=sorted(CASES))
def tensors(request):
    model = CASES[request.param]()
    modes = model.modes
    basis = couplings.ModalBasis.from_modes(modes, model.mesh.length)
    return model, basis, couplings.gamma1(modes), couplings.gamma2(modes, model.mesh.length)


def test_nodal_terms_equal_dense_tensors(tensors):
    """Branch-aware nodal evaluation == Gamma1 q1 q1, Gamma2 q2 q2, Gamma2_jik q1_j q2_k to 1e-10."""
    model, basis, gamma1, gamma2 = tensors
    rng = np.random.default_rng(11)
    for _ in range(5):
        q1, q2 = _random_state(rng, model.modes, 1.0)
        nodal = couplings.nonlinear_terms(basis, q1, q2)
        dense = couplings.nonlinear_terms_dense(gamma1, gamma2, model.modes.n_rigid, q1, q2)
        for a, b in zip(nodal, dense, strict=True):
            assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b))
    # the terms are not trivially zero, and Gamma2 vanishes on rigid j, k as it must
    assert np.max(np.abs(gamma1)) > 1e-3 and np.max(np.abs(gamma2)) > 1e-3
    r = model.modes.n_rigid
    assert np.all(gamma2[:, :r] == 0.0) and np.all(gamma2[:, :, :r] == 0.0)


def test_gamma1_is_antisymmetric_and_its_cubic_form_vanishes(tensors):
    """x1.L1(x1) y = 0  =>  Gamma1_ijk = -Gamma1_jik and Gamma1_ijk q_i q_j q_k = 0 (THEORY §1.1, §11.4)."""
    model, _, gamma1, _ = tensors
    scale = np.max(np.abs(gamma1))
    assert np.max(np.abs(gamma1 + gamma1.transpose(1, 0, 2))) <= 1e-13 * scale
    rng = np.random.default_rng(12)
    for _ in range(5):
        q = rng.standard_normal(model.modes.n_modes)
        cubic = np.einsum("ijk,i,j,k->", gamma1, q, q, q)
        bound = np.einsum("ijk,i,j,k->", np.abs(gamma1), np.abs(q), np.abs(q), np.abs(q))
        assert abs(cubic) <= 1e-13 * bound


def test_quadratic_terms_do_no_work(tensors):
    """q1.(dq1)_nl + q2.(dq2)_nl = 0: the Gamma1 term vanishes node by node, the two Gamma2 terms cancel."""
    model, basis, _, _ = tensors
    rng = np.random.default_rng(13)
    for _ in range(5):
        q1, q2 = _random_state(rng, model.modes, 1.0)
        dq1, dq2 = couplings.nonlinear_terms(basis, q1, q2)
        power = q1 @ dq1 + q2 @ dq2
        assert abs(power) <= 1e-13 * (np.abs(q1 * dq1).sum() + np.abs(q2 * dq2).sum())
        assert np.abs(q2 * dq2).sum() > 1e-3  # the Gamma2 exchange is active


@pytest.mark.parametrize("kind", ["dead", "follower"])
def test_power_balance_with_gravity_and_tip_load(kind):
    """dE/dt from the full right-hand side equals q1.(eta_g + eta_p) (THEORY §2.5), random deformed state."""
    cfg = shipped(
        "cantilever",
        "modes.n_modes=20",
        "loads.0.force_N=[30,-20,-100]",
        "loads.0.moment_Nm=[5,10,-8]",
        f"loads.0.kind={kind}",
    )
    model = _cantilever(20)
    system = build_structural_system(model.mesh, model.modes, 9.81, PointLoads.from_config(cfg, model.mesh))
    rng = np.random.default_rng(14)
    q1, q2 = _random_state(rng, model.modes, 2.0)
    y = system.initial_state(q1=q1, q2=q2)
    rate = system.rhs(y)
    power = q1 @ rate[system.layout.q1] + q2 @ rate[system.layout.q2]
    frames = system.shape(q2, np.eye(3), system.root_position).frames
    eta = system.gravity_forces(frames) + system.point_load_forces(frames)
    assert abs(q1 @ eta) > 10.0
    assert power == pytest.approx(q1 @ eta, rel=1e-12, abs=1e-12 * np.abs(q1 * rate[system.layout.q1]).sum())


# ------------------------------------------------------------------------------------------------------------
# 3–4. unforced motion: energy conservation and the small-amplitude (linear) limit (THEORY §11.4–5)

ENERGY_CASES = {
    # name: (model, amplitude, periods of the first elastic mode, seed)
    "cantilever_8_modes": (lambda: _cantilever(8), 1.5, 2.0, 21),
    "flying_wing_12_modes": (lambda: _wing(12), 4.0, 3.0, 22),
}


@pytest.mark.parametrize("case", sorted(ENERGY_CASES))
def test_unforced_energy_is_conserved_at_large_amplitude(case):
    """1/2(|q1|^2 + |q2|^2) is constant (drift < 1e-9; brief: 1e-6) while the motion is clearly nonlinear (> 1 %).

    DOP853, rtol = atol = 1e-12, over 2 / 3 periods of the first elastic mode (3.6 s cantilever, 16 s flying
    wing): 100 periods do not fit the time budget (1.2e4 right-hand sides per period for the cantilever's
    8 modes). Measured: drift 3.6e-12 / 3.0e-12, nonlinear-vs-linear deviation 12 % / 103 % (cantilever /
    wing)."""
    build, amplitude, periods, seed = ENERGY_CASES[case]
    model = build()
    system = _unforced(model)
    q1_0, q2_0 = _random_state(np.random.default_rng(seed), model.modes, amplitude)
    y0 = system.initial_state(q1=q1_0, q2=q2_0)
    t_end = periods * 2 * np.pi / model.modes.omega[model.modes.n_rigid]
    sol = _integrate(system, y0, t_end, 301, 1e-12)
    energy = np.array([system.energy(y) for y in sol.y])
    drift = np.max(np.abs(energy / energy[0] - 1.0))
    assert drift < 1e-9
    q1_lin, q2_lin = _linear_solution(model.modes, q1_0, q2_0, sol.t)
    q_lin = np.hstack([q1_lin, q2_lin])
    q_nl = np.hstack([sol.y[:, system.layout.q1], sol.y[:, system.layout.q2]])
    assert np.max(np.abs(q_nl - q_lin)) > 0.01 * np.max(np.abs(q_lin))


def _linear_deviation(model: StructuralModel, q1_0: np.ndarray, q2_0: np.ndarray) -> float:
    """max_t |q(t) - q_linear(t)| / max_t |q_linear(t)| over one period of the first elastic mode."""
    system = _unforced(model)
    y0 = system.initial_state(q1=q1_0, q2=q2_0)
    t_end = 2 * np.pi / model.modes.omega[model.modes.n_rigid]
    t_eval = np.linspace(0.0, t_end, 101)
    sol = integrate(lambda t, y: system.rhs(y), y0, t_end, t_eval, rtol=1e-11, atol=1e-20)
    assert sol.success
    q1_lin, q2_lin = _linear_solution(model.modes, q1_0, q2_0, sol.t)
    q_lin = np.hstack([q1_lin, q2_lin])
    q_nl = np.hstack([sol.y[:, system.layout.q1], sol.y[:, system.layout.q2]])
    return float(np.max(np.abs(q_nl - q_lin)) / np.max(np.abs(q_lin)))


@pytest.mark.parametrize("case", sorted(ENERGY_CASES))
def test_small_amplitude_motion_is_the_linear_modal_solution(case):
    """The large initial condition of the energy test scaled by 1e-4 (and 1e-5) follows the exact linear
    modal solution: deviation < 1e-4 (THEORY §11.5) and exactly first order in the scale (quadratic terms
    only), so the linear part itself is exact to < 1e-9.

    A deviation of 1e-6 at scale 1e-4 is not a valid target: it is first order in the amplitude, so it is
    1e-4 x the O(10 %) nonlinear deviation of the large case. Measured (one period): 1.25e-5 (cantilever,
    8 modes) and 8.7e-5 (flying wing, 12 modes) at scale 1e-4.
    """
    build, amplitude, _, seed = ENERGY_CASES[case]
    model = build()
    q1_0, q2_0 = _random_state(np.random.default_rng(seed), model.modes, amplitude)
    deviation = {scale: _linear_deviation(model, scale * q1_0, scale * q2_0) for scale in (1e-4, 1e-5)}
    assert deviation[1e-4] < 1e-4
    assert deviation[1e-4] / deviation[1e-5] == pytest.approx(10.0, rel=1e-3)
    linear_part_error = abs(10.0 * deviation[1e-5] - deviation[1e-4]) / 9.0
    assert linear_part_error < 1e-9


# ------------------------------------------------------------------------------------------------------------
# 5. free flight (THEORY §11.8): free fall and momentum conservation

ATTITUDES = {
    "level": None,
    "rotated": quat_normalise(np.array([0.9, 0.2, -0.3, 0.25])),
}


@pytest.mark.parametrize("attitude", sorted(ATTITUDES))
def test_free_fall_is_rigid_translation(attitude):
    """Released at rest under gravity only: r0 = r0(0) - g t^2/2 e3, q2 = 0, no rotation, for any attitude.

    Kept to 2 s (fall speed 20 m/s): with 12 modes a uniform vertical body velocity above ~35 m/s makes the
    truncated system unstable (Galilean invariance holds only in the complete basis), which would amplify
    round-off.
    """
    model = _model("flying_wing", "modes.n_modes=12", f"flight.gravity={G}")
    system = build_structural_system(model.mesh, model.modes, G, PointLoads.empty())
    y0 = system.initial_state(quat=ATTITUDES[attitude], r0=[1.0, -2.0, 3.0])
    t_end = 2.0
    sol = _integrate(system, y0, t_end, 21, 1e-12)
    lay = system.layout
    expected = y0[lay.r0] - 0.5 * G * np.outer(sol.t**2, E3)
    assert np.max(np.abs(sol.y[:, lay.r0] - expected)) < 1e-9 * 0.5 * G * t_end**2
    assert np.max(np.abs(sol.y[:, lay.q2])) < 1e-9
    assert np.max(np.abs(sol.y[:, model.modes.n_rigid : lay.q1.stop])) < 1e-9  # elastic q1
    assert np.max(np.abs(sol.y[:, 3:6])) < 1e-9  # rigid rotations
    assert np.max(np.abs(sol.y[:, lay.quat] - y0[lay.quat])) < 1e-12
    # the translation amplitude itself: |q1_trans| = sqrt(mass) g t
    speed = np.linalg.norm(sol.y[-1, :3]) / np.sqrt(model.mass_properties.mass)
    assert speed == pytest.approx(G * t_end, rel=1e-12)


def _spinning_state(system: StructuralSystem, model: StructuralModel) -> np.ndarray:
    """Forward flight at 5 m/s, rigid rotation rates (0.5, 0.5, 0.3) rad/s about the CG axes, undeformed: the
    centrifugal loads then excite the elastic modes. Physically the same state for every mode count."""
    mass, inertia = model.mass_properties.mass, model.mass_properties.inertia_cg
    q1 = np.zeros(model.modes.n_modes)
    q1[0] = 5.0 * np.sqrt(mass)  # rigid modes: translations y, x, z, rotations x, y, z (modes.py)
    q1[3:6] = np.array([0.5, 0.5, 0.3]) * np.sqrt(np.diag(inertia))
    return system.initial_state(q1=q1)


@pytest.fixture(scope="module")
def momentum_drifts() -> dict[int, tuple[float, float, float]]:
    """(P drift, H drift, max|q2|) over 0.3 s for 12, 60 and 120 modes."""
    out = {}
    for n_modes in (12, 60, 120):
        model = _wing(n_modes)
        system = _unforced(model)
        sol = _integrate(system, _spinning_state(system, model), 0.3, 31, 1e-11)
        out[n_modes] = (*_momentum_drift(system, sol.y), float(np.max(np.abs(sol.y[:, system.layout.q2]))))
    return out


def test_momentum_drift_of_truncated_free_wing_is_small_and_decreases_with_modes(momentum_drifts):
    """Spin + centrifugal elastic response without gravity. Measured (0.3 s): P drift 1.1e-3 / 3.7e-4 /
    6.8e-5 and H drift 1.9e-3 / 1.8e-3 / 1.7e-4 for 12 / 60 / 120 modes."""
    drift_p = {n: d[0] for n, d in momentum_drifts.items()}
    drift_h = {n: d[1] for n, d in momentum_drifts.items()}
    assert all(d[2] > 1.0 for d in momentum_drifts.values())  # the elastic response is not negligible
    assert drift_p[12] < 3e-3 and drift_h[12] < 5e-3
    assert drift_p[120] < 1e-4 and drift_h[120] < 3e-4
    assert drift_p[120] < drift_p[60] < drift_p[12]
    assert drift_p[120] < 0.2 * drift_p[12] and drift_h[120] < 0.2 * drift_h[12]


def test_momentum_is_conserved_with_the_complete_modal_basis():
    """With all 78 modes of a coarse flying wing (6 m elements) the truncation error is gone: P is conserved
    to round-off, H to the O(ds^2) spatial discretisation of the nonlinear kinematics (strain integration vs
    nodal velocities), >1000x better than 12 modes on the same mesh. Measured (0.5 s): complete basis
    P 7e-10, H 5.9e-7; 12 modes P 3.6e-3, H 6.7e-3 (on the 64-node wing the complete 366-mode basis gives
    P 2e-11, H 1.1e-8 over 0.3 s)."""
    drifts = {}
    for n_modes in (12, 1000):
        model = _model("flying_wing", *COARSE_WING[:-1], f"modes.n_modes={n_modes}")
        system = _unforced(model)
        sol = _integrate(system, _spinning_state(system, model), 0.5, 26, 1e-11)
        assert np.max(np.abs(sol.y[:, system.layout.q2])) > 1.0
        drifts[model.modes.n_modes] = _momentum_drift(system, sol.y)
    model = _model("flying_wing", *COARSE_WING)
    assert model.modes.n_modes == 6 * model.mesh.n_nodes - 18 == 78  # the three rigid pods remove 6 dofs each
    drift_p, drift_h = drifts[78]
    assert drift_p < 5e-9 and drift_h < 3e-6
    assert drift_p < 1e-3 * drifts[12][0] and drift_h < 1e-3 * drifts[12][1]


# ------------------------------------------------------------------------------------------------------------
# 6. reference-node kinematics and the rigid block of Gamma1 (eq. (4); THEORY §3.1, §11.6)


@pytest.fixture(scope="module")
def rigid_wing():
    model = _wing(12)
    return model, _unforced(model, _rigid_only(model.modes))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_rigid_rotation_about_principal_axis_rotates_t0_as_exponential(rigid_wing, axis):
    """q1 on one rigid rotation mode (principal axis through the CG): q1 stays constant,
    T0 = T0(0) exp(t skew(w0)), node 0 circles the CG, and the quaternion keeps unit norm to 1e-10."""
    model, system = rigid_wing
    inertia = model.mass_properties.inertia_cg
    assert np.max(np.abs(inertia - np.diag(np.diag(inertia)))) < 1e-9 * np.max(inertia)  # principal body axes
    rate = 0.7  # rad/s
    q1 = np.zeros(6)
    q1[3 + axis] = rate * np.sqrt(inertia[axis, axis])
    quat0 = quat_normalise(np.array([0.8, -0.1, 0.4, 0.3]))
    y0 = system.initial_state(q1=q1, quat=quat0, r0=np.zeros(3))
    x0 = system.basis.nodal_velocities(q1)[0]
    omega0 = x0[3:]
    assert omega0 == pytest.approx(rate * np.eye(3)[axis], abs=1e-12)
    t_end = 2 * 2 * np.pi / rate  # two revolutions
    sol = _integrate(system, y0, t_end, 41, 1e-12)
    lay = system.layout
    assert np.max(np.abs(sol.y[:, lay.q1] - q1)) < 1e-10 * np.linalg.norm(q1)
    t0_0 = quat_to_matrix(quat0)
    t0_exact = t0_0 @ exp_so3(np.outer(sol.t, omega0))
    t0 = quat_to_matrix(sol.y[:, lay.quat])  # not renormalised: tests the norm as well
    assert np.max(np.abs(t0 - t0_exact)) < 1e-9
    assert np.max(np.abs(np.linalg.norm(sol.y[:, lay.quat], axis=1) - 1.0)) < 1e-10
    # node 0 rotates rigidly about the CG: r0 = c + T0 (X0 - X_cg), c = r0(0) - T0(0) (X0 - X_cg)
    arm = model.mesh.node_xyz[0] - model.mass_properties.centre_of_mass
    centre = -t0_0 @ arm
    assert np.max(np.abs(sol.y[:, lay.r0] - (centre + t0_exact @ arm))) < 1e-9


def test_torque_free_rigid_block_is_euler_equations(rigid_wing):
    """Rigid block of eq. (2) (Gamma1 on the six rigid modes) vs an independent integration of Euler's
    equations I w' = -w x I w about the CG with the FE inertia tensor; P, H and E are conserved, the CG
    moves uniformly (THEORY §11.6)."""
    model, system = rigid_wing
    inertia = model.mass_properties.inertia_cg
    # I_yy ~ I_zz >> I_xx (a near-symmetric top about the span): (w_y, w_z) precess about x at ~w_x
    omega_start = np.array([0.3, 0.4, 0.2])
    cg_velocity = np.array([0.3, 5.0, -0.2])  # body axes at t = 0
    basis = system.basis
    phi0 = basis.velocity.reshape(6, -1, 6)[:, 0]  # (6 modes, 6) node 0 = body axes
    arm = model.mass_properties.centre_of_mass - model.mesh.node_xyz[0]
    v0 = cg_velocity - np.cross(omega_start, arm)
    q1 = np.linalg.solve(phi0.T, np.concatenate([v0, omega_start]))
    y0 = system.initial_state(q1=q1)
    t_end = 20.0
    sol = _integrate(system, y0, t_end, 81, 1e-12)
    lay = system.layout
    omega_modal = sol.y[:, lay.q1] @ phi0[:, 3:]

    def euler(t, w):
        return np.linalg.solve(inertia, -np.cross(w, inertia @ w))

    ref = solve_ivp(euler, (0.0, t_end), omega_start, method="DOP853", t_eval=sol.t, rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(omega_modal - ref.y.T)) < 1e-8 * np.linalg.norm(omega_start)
    assert np.ptp(omega_modal[:, 1]) > 0.5  # not a steady spin: w_y swings through about +-0.45 rad/s
    drift_p, drift_h = _momentum_drift(system, sol.y)
    assert drift_p < 1e-10 and drift_h < 1e-10
    energy = np.array([system.energy(y) for y in sol.y])
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-10
    # inertial CG velocity T0 (v0 + w0 x arm) is constant
    x0 = np.einsum("tm,mi->ti", sol.y[:, lay.q1], phi0)
    frames = quat_to_matrix(quat_normalise(sol.y[:, lay.quat]))
    cg_inertial = np.einsum("tij,tj->ti", frames, x0[:, :3] + np.cross(x0[:, 3:], arm))
    assert np.max(np.abs(cg_inertial - cg_velocity)) < 1e-9 * np.linalg.norm(cg_velocity)


@pytest.mark.slow
def test_energy_drift_over_100_periods_of_the_first_elastic_mode():
    """Issue 3: unforced, undamped free flying wing (12 modes), DOP853 rtol = atol = 1e-12, 100 periods of
    the first elastic mode (535 s): drift of 1/2(|q1|^2 + |q2|^2) below 1e-6 (measured 1.4e-11)."""
    from vfapipe.structure.solvers import integrate

    model = build_structural_model(shipped("flying_wing", "modes.n_modes=12"))
    system = build_structural_system(model.mesh, model.modes, 0.0)
    period = 2 * np.pi / model.modes.omega[6]
    rng = np.random.default_rng(0)
    y0 = system.initial_state(q1=np.r_[np.zeros(6), 3 * rng.normal(size=6)], q2=3 * rng.normal(size=6))
    t_eval = np.linspace(0.0, 100 * period, 201)
    history = integrate(lambda t, y: system.rhs(y), y0, 100 * period, t_eval, rtol=1e-12, atol=1e-12)
    assert history.success
    energy = np.array([system.energy(y) for y in history.y])
    assert np.max(np.abs(energy - energy[0])) / energy[0] < 1e-6
    # the motion is nonlinear: the rigid-body modes (zero in the linear solution) are excited
    rigid = history.y[:, system.layout.q1][:, :6]
    assert np.max(np.abs(rigid)) > 1e-2 * np.linalg.norm(y0)
