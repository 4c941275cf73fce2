"""Tests of the aeroelastic coupling (vfapipe.aero.model) and the linear-stability tools (vfapipe.aero.stability).

References: THEORY §3.4 (follower thrust, eq. (10)), §4.1–4.5 (strip aerodynamics, eq. (9)), §5 (full model);
steady thin-aerofoil lift L' = ½ρV²c c_lα sin α normal to the wind, moment L' cos α (x_ea − x_ac)c about the
elastic axis and flap lift ½ρV²c c_lδ δ (strip law of THEORY §4.4); Theodorsen apparent mass πρb² per unit span
(Theodorsen 1935, NACA Report 496); Newton's second law for the mass-normalised rigid translation modes
(φ1 = e/√m, THEORY §2.2).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from tests.helpers import shipped
from vfapipe.aero.model import (
    AeroelasticSystem,
    added_mass_matrix,
    build_aeroelastic_system,
    engines_from_config,
    input_mixing,
    steady_lag_states,
    thrust_generalised_forces,
)
from vfapipe.aero.stability import (
    eigen_analysis,
    flutter_search,
    jacobian,
    quadratic_in_speed,
    root_families,
)
from vfapipe.aero.unsteady import JONES_WAGNER
from vfapipe.config.loader import config_from_raw
from vfapipe.config.schema import ModelConfig
from vfapipe.structure.mesh import BeamMesh
from vfapipe.structure.model import build_structural_model
from vfapipe.structure.rotations import quat_normalise

RHO = 1.2
HALF_SPAN = 5.0
CHORD = 0.8
MASS_PER_LENGTH = 2.0
ELASTIC_AXIS = 0.35
CL_ALPHA = 5.9
CL_DELTA = 1.3
CM_DELTA = -0.3


def free_wing_raw(cd0: float = 0.0, cm0: float = 0.0) -> dict:
    """Straight free wing along x (two 5 m halves, 4 elements each), two flaps, engines at centre and tips."""
    aero = {"chord": CHORD, "elastic_axis": ELASTIC_AXIS, "aerodynamic_centre": 0.25, "cl_alpha": CL_ALPHA,
            "cd0": cd0, "cm0": cm0}
    section = {"mass_per_length": MASS_PER_LENGTH, "inertia_per_length": [0.2, 0.01, 0.19],
               "EA": 1e7, "GA2": 1e7, "GA3": 1e7, "GJ": 2e4, "EI2": 5e4, "EI3": 1e6}
    return {
        "name": "free_wing",
        "structure": {
            "root": {"name": "centre"},
            "boundary": {"kind": "free"},
            "sections": {"wing": section},
            "segments": [
                {"name": "right", "start": "centre", "direction": [1.0, 0.0, 0.0], "length": HALF_SPAN,
                 "n_elements": 4, "section": "wing", "end_name": "right_tip",
                 "aero": {**aero, "flap": {"name": "flap_right", "cl_delta": CL_DELTA, "cm_delta": CM_DELTA}}},
                {"name": "left", "start": "centre", "direction": [-1.0, 0.0, 0.0], "length": HALF_SPAN,
                 "n_elements": 4, "section": "wing", "end_name": "left_tip",
                 "aero": {**aero, "flap": {"name": "flap_left", "cl_delta": CL_DELTA, "cm_delta": CM_DELTA}}},
            ],
        },
        "engines": {"engine_left": {"node": "left_tip"}, "engine_centre": {"node": "centre"},
                    "engine_right": {"node": "right_tip"}},
        "inputs": {
            "delta_s": {"unit": "rad", "flaps": {"flap_left": 1.0, "flap_right": 1.0}},
            "delta_a": {"unit": "rad", "flaps": {"flap_left": -1.0, "flap_right": 1.0}},
            "F_s": {"unit": "N", "engines": {"engine_left": 1.0, "engine_centre": 1.0, "engine_right": 1.0}},
        },
        "flight": {"speed": 15.0, "air_density": RHO, "gravity": 0.0},
        "modes": {"n_modes": 24},
    }


Case = tuple[ModelConfig, AeroelasticSystem, BeamMesh]


def build_case(cfg: ModelConfig) -> Case:
    model = build_structural_model(cfg)
    return cfg, build_aeroelastic_system(cfg, model, added_mass=False), model.mesh  # loop reference has none


@pytest.fixture(scope="module")
def free_wing() -> Case:
    return build_case(config_from_raw(free_wing_raw(cd0=0.012, cm0=0.02)))


@pytest.fixture(scope="module")
def flat_plate_wing() -> Case:
    """The free wing with c_d0 = c_m0 = 0 (pure lift)."""
    return build_case(config_from_raw(free_wing_raw()))


@pytest.fixture(scope="module")
def clamped_wing() -> Case:
    """Small version of the clamped HALE wing (8 elements, 10 modes) at 30 m/s."""
    return build_case(shipped("hale_wing", "structure.segments.0.n_elements=8",
                              "structure.segments.0.node_names={}", "modes.n_modes=10"))


def total_mass(system: AeroelasticSystem) -> float:
    return MASS_PER_LENGTH * 2.0 * HALF_SPAN


def random_state(system: AeroelasticSystem, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    """Random full state: q1 with a forward flight component, small q2, λ; random attitude when free."""
    layout = system.structure.layout
    q1 = scale * rng.normal(size=layout.n_modes)
    if system.structure.free:
        q1[0] += 12.0 * np.sqrt(total_mass(system))  # mode 1 = forward translation (V∞ ≈ 12 m/s)
    quat = quat_normalise(rng.normal(size=4)) if system.structure.free else None
    return system.initial_state(q1=q1, q2=0.05 * scale * rng.normal(size=layout.n_elastic),
                                lam=0.1 * scale * rng.normal(size=2 * system.strips.n_strips), quat=quat)


def uniform_translation_q1(system: AeroelasticSystem, mesh: BeamMesh, velocity: np.ndarray) -> np.ndarray:
    """q1 = Σ_n ψ1_nᵀ (C_nᵀ v; 0): projection of a uniform translation (body axes) on the modes (THEORY §6)."""
    nodal = np.zeros((mesh.n_nodes, 6))
    nodal[:, :3] = np.einsum("nji,j->ni", mesh.node_frame, velocity)
    return system.structure.basis.momentum @ nodal.reshape(-1)


# ---------------------------------------------------------------------------------------------- strips, inputs


def test_strips_from_config_cover_every_aero_element(free_wing):
    cfg, system, mesh = free_wing
    strips, flaps = system.strips, system.flap_names
    assert flaps == ["flap_right", "flap_left"]
    assert strips.n_strips == 8
    np.testing.assert_array_equal(strips.flap, [0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(strips.span.sum(), 2 * HALF_SPAN, rtol=1e-14)
    np.testing.assert_allclose(strips.chord, CHORD)
    np.testing.assert_allclose(strips.cl_delta, CL_DELTA)
    # forward tangent t and upward normal n in inertial axes on both halves (left wing: local e2 points aft)
    frames = mesh.elem_frame[strips.element]
    np.testing.assert_allclose(np.einsum("sij,sj->si", frames, strips.tangent), [[0, 1, 0]] * 8, atol=1e-14)
    np.testing.assert_allclose(np.einsum("sij,sj->si", frames, strips.normal), [[0, 0, 1]] * 8, atol=1e-14)


def test_input_mixing_matches_the_channel_table(free_wing):
    cfg, system, mesh = free_wing
    g_delta, g_thrust, names = input_mixing(cfg, system.flap_names, system.engines.names)
    assert names == ["delta_s", "delta_a", "F_s"]
    np.testing.assert_array_equal(g_delta, [[1.0, 1.0, 0.0], [1.0, -1.0, 0.0]])
    np.testing.assert_array_equal(g_thrust, [[0.0, 0.0, 1.0]] * 3)
    with pytest.raises(ValueError, match="unknown flap"):
        input_mixing(cfg, ["flap_right"], system.engines.names)


# ---------------------------------------------------------------------------------------------- aerodynamics


def loop_reference_aero(system: AeroelasticSystem, y: np.ndarray, flaps: np.ndarray, gust: np.ndarray):
    """η_a (N,) and dλ (Ns, 2) strip by strip from the formulas of THEORY §4.2–4.5 (independent of the module)."""
    structure, strips = system.structure, system.strips
    basis, topo = structure.basis, structure.topology
    q1, q2, t0, r0 = structure.split(y[: system.n_structural])
    lam = y[system.lag].reshape(-1, 2)
    node_frames = structure.shape(q2, t0, r0).frames
    strains = basis.strains(q2)
    phi_mid = basis.velocity_mid.reshape(basis.n_modes, -1, 6)
    v0 = (q1 @ basis.velocity).reshape(-1, 6)[0, :3]
    V_inf = v0[1] if structure.free else system.flight_speed
    a1, b1, a2, b2 = JONES_WAGNER
    eta = np.zeros(basis.n_modes)
    lag_rate = np.zeros_like(lam)
    for s in range(strips.n_strips):
        e = strips.element[s]
        kappa = strains[e, 3:]
        skew_kappa = np.array([[0, -kappa[2], kappa[1]], [kappa[2], 0, -kappa[0]], [-kappa[1], kappa[0], 0]])
        frame = node_frames[topo.elem_parent[e]] @ topo.frame_jump[e] @ expm(0.5 * topo.elem_length[e] * skew_kappa)
        air = gust[s] + (np.zeros(3) if structure.free else np.array([0.0, -system.flight_speed, 0.0]))
        section = phi_mid[:, e, :].T @ q1
        u = section[:3] - frame.T @ air
        omega = section[3:]
        t, n, a = strips.tangent[s], strips.normal[s], strips.pitch_axis[s]
        v_t, v_n, w_a = t @ u, n @ u, a @ omega
        c, b = strips.chord[s], 0.5 * strips.chord[s]
        x_ea, x_ac = strips.elastic_axis[s], strips.aero_centre[s]
        w = -v_n + (0.75 - x_ea) * c * w_a
        w_eff = (1 - a1 - a2) * w + V_inf / b * (a1 * b1 * lam[s, 0] + a2 * b2 * lam[s, 1])
        lag_rate[s] = w - np.array([b1, b2]) * V_inf / b * lam[s]
        delta = flaps[strips.flap[s]] if strips.flap[s] >= 0 else 0.0
        f_circ = 0.5 * system.rho * c * (strips.cl_alpha[s] * w_eff + (strips.cl0[s] + strips.cl_delta[s] * delta)
                                            * v_t) * (v_t * n - v_n * t)
        f_circ -= 0.5 * system.rho * c * strips.cd0[s] * v_t * (v_t * t + v_n * n)
        f_nc = np.pi * system.rho * b**2 * v_t * w_a * n
        moment = 0.5 * system.rho * c**2 * (strips.cm0[s] + strips.cm_delta[s] * delta) * (v_t**2 + v_n**2) * a
        moment += (x_ea - x_ac) * c * np.cross(t, f_circ)
        moment += -0.5 * np.pi * system.rho * b**3 * v_t * w_a * a + (x_ea - 0.5) * c * np.cross(t, f_nc)
        eta += strips.span[s] * phi_mid[:, e, :] @ np.concatenate([f_circ + f_nc, moment])
    return eta, lag_rate


@pytest.mark.parametrize("case", ["free_wing", "clamped_wing"])
def test_full_rhs_aero_forces_equal_strip_loop_reference(case, request):
    """η_a = rhs − structural rhs and dλ/dt from the full RHS equal a loop over strips to 1e-12 (THEORY §4–5)."""
    _, system, _ = request.getfixturevalue(case)
    rng = np.random.default_rng(7)
    y = random_state(system, rng, scale=0.5)
    flaps = rng.normal(scale=0.05, size=len(system.flap_names))
    gust = rng.normal(scale=0.8, size=(system.strips.n_strips, 3))
    thrust = np.zeros(system.engines.n_engines)
    full = system.rhs(y, flaps, thrust, gust=gust)
    structural = system.structure.rhs(y[: system.n_structural])
    eta_reference, lag_reference = loop_reference_aero(system, y, flaps, gust)
    eta = (full[: system.n_structural] - structural)[system.structure.layout.q1]
    scale = np.abs(eta_reference).max()
    assert scale > 1.0  # the loads are not trivially zero
    np.testing.assert_allclose(eta, eta_reference, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(system.aero_forces(y, flaps, gust), eta_reference, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(full[system.lag].reshape(-1, 2), lag_reference, rtol=0,
                               atol=1e-12 * np.abs(lag_reference).max())
    # everything else of the structural state is untouched by the aerodynamics (term by term: exactly; the free
    # wing's fused RHS, tests/aero/test_fused_rhs.py, sums in another order)
    terms = system.rhs_terms(y, flaps, thrust, gust)
    np.testing.assert_array_equal(terms[system.structure.layout.q2], structural[system.structure.layout.q2])


@pytest.mark.parametrize("alpha_deg", [2.0, -4.0, 9.0])
def test_steady_lift_of_a_translating_wing(flat_plate_wing, alpha_deg):
    """Uniform translation v = (0, V cos α, −V sin α): lift ½ρV²c c_lα sin α per span normal to the wind,
    moment L' cos α (x_ea − x_ac)c nose up, η on the rigid translation modes = resultant/√m (eq. (9a), §6)."""
    _, system, mesh = flat_plate_wing
    speed, alpha = 15.0, np.radians(alpha_deg)
    velocity = np.array([0.0, speed * np.cos(alpha), -speed * np.sin(alpha)])
    q1 = uniform_translation_q1(system, mesh, velocity)
    strips = system.strips
    w = np.full(strips.n_strips, speed * np.sin(alpha))
    lam = steady_lag_states(strips, w, speed * np.cos(alpha))  # V∞ = e2·v0 = V cos α (THEORY [U4])
    y = system.initial_state(q1=q1, lam=lam)
    mesh_frames = mesh.elem_frame
    # precondition: the projected modal velocity field is the uniform translation at every strip
    section = system.structure.basis.element_velocities(q1)[strips.element]
    np.testing.assert_allclose(np.einsum("sij,sj->si", mesh_frames[strips.element], section[:, :3]),
                               np.broadcast_to(velocity, (strips.n_strips, 3)), atol=1e-12)

    loads = system.strip_loads(y, np.zeros(2))
    lift_per_span = 0.5 * RHO * speed**2 * CHORD * CL_ALPHA * np.sin(alpha)
    lift_direction = np.array([0.0, np.sin(alpha), np.cos(alpha)])  # ⟂ wind, upwards
    force_inertial = np.einsum("sij,sj->si", mesh_frames[strips.element], loads.force)
    np.testing.assert_allclose(force_inertial, np.outer(np.full(strips.n_strips, lift_per_span), lift_direction),
                               rtol=0, atol=1e-12 * abs(lift_per_span))
    pitch_moment = np.einsum("si,si->s", loads.moment, strips.pitch_axis)
    # only the chord-normal lift component L' cos α has an arm (x_ea − x_ac)c along the chord
    np.testing.assert_allclose(pitch_moment, lift_per_span * np.cos(alpha) * (ELASTIC_AXIS - 0.25) * CHORD,
                               rtol=1e-12)
    np.testing.assert_allclose(loads.lag_rate, 0.0, atol=1e-12 * speed)

    eta = system.aero_forces(y, np.zeros(2))
    total = lift_per_span * 2 * HALF_SPAN * lift_direction / np.sqrt(total_mass(system))
    # rigid modes 1..3 = translations along y, x, z normalised with 1/√m (THEORY §2.2 order)
    np.testing.assert_allclose(eta[:3], [total[1], 0.0, total[2]], rtol=0, atol=1e-12 * abs(total).max())


def test_flap_adds_half_rho_v2_c_cl_delta_delta_per_span(flat_plate_wing):
    """δ_s = 3° on both flaps at α = 0: lift ½ρV²c c_lδ δ and moment ½ρV²c² c_mδ δ per span (THEORY §4.4)."""
    cfg, system, mesh = flat_plate_wing
    speed, delta = 15.0, np.radians(3.0)
    g_delta, _, names = input_mixing(cfg, system.flap_names, system.engines.names)
    flaps = g_delta @ (delta * (np.array(names) == "delta_s"))
    y = system.initial_state(q1=uniform_translation_q1(system, mesh, np.array([0.0, speed, 0.0])))
    loads = system.strip_loads(y, flaps)
    dynamic = 0.5 * RHO * speed**2
    np.testing.assert_allclose(np.einsum("si,si->s", loads.force, system.strips.normal),
                               dynamic * CHORD * CL_DELTA * delta, rtol=1e-12)
    couple = dynamic * CHORD**2 * CM_DELTA * delta
    transfer = dynamic * CHORD * CL_DELTA * delta * (ELASTIC_AXIS - 0.25) * CHORD
    np.testing.assert_allclose(np.einsum("si,si->s", loads.moment, system.strips.pitch_axis), couple + transfer,
                               rtol=1e-12)
    eta = system.aero_forces(y, flaps)
    np.testing.assert_allclose(eta[2], dynamic * CHORD * CL_DELTA * delta * 2 * HALF_SPAN
                               / np.sqrt(total_mass(system)), rtol=1e-12)
    # the antisymmetric channel produces no net lift
    flaps_a = g_delta @ (delta * (np.array(names) == "delta_a"))
    assert abs(system.aero_forces(y, flaps_a)[2]) < 1e-12 * abs(eta[2])


def test_lift_does_no_work_only_profile_drag_does(free_wing):
    """Power q1ᵀη_a of a uniformly translating wing = −½ρc c_d0 v_t |u|² × span (THEORY §11.11 power balance)."""
    _, system, mesh = free_wing
    speed, alpha = 15.0, np.radians(5.0)
    q1 = uniform_translation_q1(system, mesh, np.array([0.0, speed * np.cos(alpha), -speed * np.sin(alpha)]))
    w = np.full(system.strips.n_strips, speed * np.sin(alpha))
    y = system.initial_state(q1=q1, lam=steady_lag_states(system.strips, w, speed * np.cos(alpha)))
    power = q1 @ system.aero_forces(y, np.zeros(2))
    expected = -0.5 * RHO * CHORD * 0.012 * speed * np.cos(alpha) * speed**2 * 2 * HALF_SPAN
    np.testing.assert_allclose(power, expected, rtol=1e-12)


def test_added_mass_of_the_heave_mode(flat_plate_wing):
    """Rigid heave (φ1 = ẑ/√m): M_a,33 = πρb² × span / m (Theodorsen apparent mass)."""
    _, system, mesh = flat_plate_wing
    apparent = added_mass_matrix(system.strips, system.phi1_strip, RHO)
    expected = np.pi * RHO * (0.5 * CHORD) ** 2 * 2 * HALF_SPAN / total_mass(system)
    np.testing.assert_allclose(apparent[2, 2], expected, rtol=1e-12)
    np.testing.assert_allclose(apparent, apparent.T, atol=1e-15)
    assert np.linalg.eigvalsh(apparent).min() > -1e-14


def test_apparent_mass_premultiplies_the_modal_accelerations(flat_plate_wing):
    """With added_mass the q1 rows solve (I + M_a) dq1 = (rhs without it, and, this wing being free, without the
    velocity-level non-circulatory lift, which the apparent mass then carries); the other rows are unchanged."""
    cfg, system, _ = flat_plate_wing
    with_mass = build_aeroelastic_system(cfg, build_structural_model(cfg), added_mass=True)
    assert system.structure.free and system.noncirculatory_lift and not with_mass.noncirculatory_lift
    y = random_state(system, np.random.default_rng(11), scale=0.5)
    flaps, thrust = np.array([0.01, 0.03]), np.array([1.0, 2.0, 3.0])
    plain = replace(system, noncirculatory_lift=False).rhs(y, flaps, thrust)
    added = with_mass.rhs(y, flaps, thrust)
    q1 = system.structure.layout.q1
    apparent = added_mass_matrix(system.strips, system.phi1_strip, RHO)
    np.testing.assert_allclose(added[q1] + apparent @ added[q1], plain[q1], rtol=0,
                               atol=1e-12 * np.abs(plain[q1]).max())
    np.testing.assert_array_equal(added[q1.stop:], plain[q1.stop:])


# ---------------------------------------------------------------------------------------------- thrust


def test_thrust_on_the_centre_engine_is_phi1_t_f(free_wing):
    """H_p column of the centre engine = φ1 at node 0 applied to (ŷ; 0) (eq. (10))."""
    cfg, system, mesh = free_wing
    basis = system.structure.basis
    centre = system.engines.names.index("engine_centre")
    phi_root = basis.velocity.reshape(basis.n_modes, -1, 6)[:, 0]
    np.testing.assert_allclose(system.thrust_forces[:, centre], phi_root @ np.array([0, 1, 0, 0, 0, 0.0]),
                               rtol=0, atol=1e-15)
    # the tip engines push forward in inertial axes although local e2 is aft on the left wing
    inertial = np.einsum("kij,kj->ki", mesh.node_frame[system.engines.node], system.engines.direction)
    np.testing.assert_allclose(inertial, [[0.0, 1.0, 0.0]] * 3, atol=1e-15)


def test_thrust_line_offset_adds_the_moment_d_cross_t(free_wing):
    cfg, system, mesh = free_wing
    raw = free_wing_raw()
    raw["engines"]["engine_centre"]["offset_m"] = [0.0, 0.0, 0.4]
    cfg_offset = config_from_raw(raw)
    engines = engines_from_config(cfg_offset, build_structural_model(cfg_offset).mesh)
    h_p = thrust_generalised_forces(system.structure.basis, engines)
    basis = system.structure.basis
    phi_root = basis.velocity.reshape(basis.n_modes, -1, 6)[:, 0]
    moment = np.cross([0.0, 0.0, 0.4], [0.0, 1.0, 0.0])  # = (−0.4, 0, 0): nose down about x
    np.testing.assert_allclose(h_p[:, 1], phi_root @ np.concatenate([[0.0, 1.0, 0.0], moment]), atol=1e-15)


def test_uniform_thrust_accelerates_only_the_forward_rigid_mode(free_wing):
    """F on each of 3 symmetric engines, at rest: dq1_1 = 3F/√m, dq1_2..6 = 0 (Newton; eqs. (2), (10))."""
    cfg, system, mesh = free_wing
    _, g_thrust, names = input_mixing(cfg, system.flap_names, system.engines.names)
    force = 40.0
    thrust = g_thrust @ (force * (np.array(names) == "F_s"))
    dy = system.rhs(system.initial_state(), np.zeros(2), thrust)
    expected = 3 * force / np.sqrt(total_mass(system))
    np.testing.assert_allclose(dy[0], expected, rtol=1e-12)
    np.testing.assert_allclose(dy[1:6], 0.0, atol=1e-12 * expected)
    np.testing.assert_allclose(dy[system.lag], 0.0, atol=1e-15)


# ---------------------------------------------------------------------------------------------- stability tools


def test_jacobian_schemes_agree_on_an_analytic_function():
    def f(x):
        return np.array([np.sin(x[0]) * x[1], x[0] ** 2 * np.exp(x[1]), x[2] ** 3])

    x0 = np.array([0.3, -0.7, 1.4])
    exact = np.array([[np.cos(x0[0]) * x0[1], np.sin(x0[0]), 0.0],
                      [2 * x0[0] * np.exp(x0[1]), x0[0] ** 2 * np.exp(x0[1]), 0.0],
                      [0.0, 0.0, 3 * x0[2] ** 2]])
    np.testing.assert_allclose(jacobian(f, x0), exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(jacobian(f, x0, scheme="richardson"), exact, rtol=0, atol=1e-10)
    np.testing.assert_allclose(jacobian(f, x0, scheme="forward"), exact, rtol=0, atol=1e-6)


def test_aeroelastic_jacobian_central_agrees_with_richardson(free_wing):
    """Central differences vs Richardson-extrapolated differences at a generic flying state: 1e-6 relative."""
    _, system, _ = free_wing
    rng = np.random.default_rng(3)
    y0 = random_state(system, rng, scale=0.3)
    flaps = np.array([0.02, -0.01])
    thrust = np.array([5.0, 10.0, 5.0])

    def f(y):
        return system.rhs(y, flaps, thrust)

    central = jacobian(f, y0)
    second = jacobian(f, y0, scheme="richardson")
    assert np.abs(central - second).max() < 1e-9 * np.abs(central).max()  # measured 3e-12


def test_quadratic_in_speed_is_exact_for_the_clamped_wing(clamped_wing):
    _, system, _ = clamped_wing
    y0 = system.initial_state(q2=0.01 * np.random.default_rng(1).normal(size=system.structure.layout.n_elastic))

    def A_at(speed: float) -> np.ndarray:
        moving = system.with_speed(speed)
        return jacobian(lambda y: moving.rhs(y, np.zeros(0), np.zeros(0)), y0, h=1e-6)

    interpolated = quadratic_in_speed(A_at)
    direct = A_at(37.0)
    assert np.abs(interpolated(37.0) - direct).max() < 1e-8 * np.abs(direct).max()


def test_flutter_search_on_an_analytic_family():
    """A(V) = diag(neutral oscillator, V − 3 ± 7i, V − 5 real, lag −2): flutter 3 m/s at 7 rad/s, divergence 5."""

    def A_at(speed: float) -> np.ndarray:
        A = np.zeros((6, 6))
        A[0:2, 0:2] = [[0.0, -40.0], [40.0, 0.0]]  # undamped, speed-independent: must not count
        A[2:4, 2:4] = [[speed - 3.0, -7.0], [7.0, speed - 3.0]]
        A[4, 4] = speed - 5.0
        A[5, 5] = -2.0
        return A

    result = flutter_search(A_at, np.linspace(0.5, 8.0, 6))
    assert abs(result.flutter_speed - 3.0) < 1e-4
    assert abs(result.flutter_frequency - 7.0) < 1e-9
    assert abs(result.divergence_speed - 5.0) < 1e-4
    eigenvalues = eigen_analysis(A_at(4.0))
    assert eigenvalues[0] == pytest.approx(1.0 + 7.0j)
    families = root_families(eigenvalues)
    assert families.oscillatory_frequency == pytest.approx(7.0)
    assert families.real_growth == pytest.approx(-1.0, abs=1e-6)
    stable = flutter_search(lambda v: A_at(v) - 10.0 * np.eye(6), [1.0, 2.0])
    assert np.isnan(stable.flutter_speed) and np.isnan(stable.divergence_speed)
