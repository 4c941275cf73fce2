"""Tests of strip-theory aerodynamics in intrinsic velocities (vfapipe.aero.strips; THEORY §4, seed eq. (9)).

References: thin-aerofoil steady lift ½ρV²c c_l; Wagner indicial lift 2πα φ(s) and Theodorsen's C(k)
(tests/references/unsteady_aero_functions.yaml, wagner_function.phi_RT_jones and
jones_C_approximation_table); Theodorsen's velocity-level non-circulatory terms L = πρb²Uα̇ at mid-chord and
M_EA = −πρb³U(½ − a_h)α̇ (Theodorsen 1935, NACA Report 496; Bisplinghoff, Ashley & Halfman §5-6).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vfapipe.aero.strips import (
    StripSet,
    aero_state_derivative_and_loads,
    effective_upwash,
    flap_deflection_at_strips,
    generalised_aero_forces,
    lag_state_rates,
    make_strip_set,
    strip_directions,
    strip_kinematics,
    strip_loads,
    upwash,
)
from vfapipe.aero.unsteady import JONES_WAGNER, jones_theodorsen, wagner_jones

RHO = 1.1
BETA = np.array([JONES_WAGNER[1], JONES_WAGNER[3]])
X_HAT, Y_HAT, Z_HAT = np.eye(3)
DIHEDRAL = np.radians(10.0)


def element_frame(axis: np.ndarray) -> np.ndarray:
    """Undeformed element frame per THEORY §1.2: c1 = axis, c2 = ẑ × c1 (ŷ × c1 for vertical members), c3 = c1 × c2."""
    c1 = axis / np.linalg.norm(axis)
    c2 = np.cross(Z_HAT, c1)
    if np.linalg.norm(c2) < 1e-12:
        c2 = np.cross(Y_HAT, c1)
    c2 /= np.linalg.norm(c2)
    return np.column_stack([c1, c2, np.cross(c1, c2)])


RIGHT_WING = element_frame(X_HAT)
LEFT_WING = element_frame(-X_HAT)
DIHEDRAL_PANEL = element_frame(np.array([np.cos(DIHEDRAL), 0.0, np.sin(DIHEDRAL)]))
FIN_DOWN = element_frame(-Z_HAT)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def wing_strips(n_strips: int = 3, **overrides: object) -> StripSet:
    """Right-wing strips (local frame = body frame) with generic section data, overridable per field."""
    data: dict[str, object] = dict(span=0.8, chord=1.3, elastic_axis=0.3, aero_centre=0.3, cl_alpha=6.0)
    data.update(overrides)
    return make_strip_set(np.repeat(RIGHT_WING[None], n_strips, axis=0), np.arange(n_strips), **data)


def steady_velocity(strips: StripSet, speed: float, alpha: float, axial: float = 0.0) -> np.ndarray:
    """Section velocity (Ns, 3) for flight at incidence α: u = V(cos α t − sin α n) + axial e1."""
    beam_axis = np.array([1.0, 0.0, 0.0])  # e1 in local components
    return speed * (np.cos(alpha) * strips.tangent - np.sin(alpha) * strips.normal) + axial * beam_axis


def steady_lag_states(strips: StripSet, w: np.ndarray, speed: float) -> np.ndarray:
    """λ_k = w b / (β_k V) (THEORY §4.3)."""
    return w[:, None] * strips.semichord[:, None] / (BETA[None, :] * speed)


PER_MODEL = ("lag_amplitude", "lag_decay")  # lag-model coefficients are shared by all strips


def subset(strips: StripSet, index: np.ndarray) -> StripSet:
    return StripSet(**{f.name: getattr(strips, f.name) if f.name in PER_MODEL else getattr(strips, f.name)[index]
                       for f in dataclasses.fields(StripSet)})


# --------------------------------------------------------------------------------------------------------------
# geometry
# --------------------------------------------------------------------------------------------------------------


def test_strip_directions_right_and_left_wing() -> None:
    frames = np.stack([RIGHT_WING, LEFT_WING])
    t, n, a = strip_directions(frames, [0, 1], "up")
    np.testing.assert_allclose(t, [[0, 1, 0], [0, -1, 0]], atol=1e-15)
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(a, [[1, 0, 0], [-1, 0, 0]], atol=1e-15)
    # in body axes both wings: t forward, n up, nose-up axis = +x (starboard)
    for frame, t_s, n_s, a_s in zip(frames, t, n, a, strict=True):
        np.testing.assert_allclose(frame @ t_s, Y_HAT, atol=1e-15)
        np.testing.assert_allclose(frame @ n_s, Z_HAT, atol=1e-15)
        np.testing.assert_allclose(frame @ a_s, X_HAT, atol=1e-15)


def test_strip_directions_dihedral_panel_projects_out_axial_component() -> None:
    local_z = DIHEDRAL_PANEL.T @ Z_HAT
    assert local_z[0] == pytest.approx(np.sin(DIHEDRAL), abs=1e-15)  # the trap of THEORY §4.1
    t, n, a = strip_directions(DIHEDRAL_PANEL[None], [0], ["up"])
    assert n[0, 0] == 0.0 and t[0, 0] == 0.0  # no axial components
    assert (DIHEDRAL_PANEL @ n[0]) @ Z_HAT == pytest.approx(np.cos(DIHEDRAL), abs=1e-15)
    np.testing.assert_allclose(DIHEDRAL_PANEL @ t[0], Y_HAT, atol=1e-15)
    np.testing.assert_allclose(a[0], [1, 0, 0], atol=1e-15)


def test_strip_directions_downward_fin() -> None:
    t, n, a = strip_directions(FIN_DOWN[None], [0], "side")
    np.testing.assert_allclose(FIN_DOWN @ t[0], Y_HAT, atol=1e-15)
    np.testing.assert_allclose(np.abs(FIN_DOWN @ n[0]), X_HAT, atol=1e-15)  # side normal (sign irrelevant)
    np.testing.assert_allclose(np.abs(a[0]), [1, 0, 0], atol=1e-15)  # pitch axis = ±e1 = ∓z
    with pytest.raises(ValueError, match="strip direction undefined"):
        strip_directions(FIN_DOWN[None], [0], "up")  # ẑ is the fin axis: no lift normal


def test_strip_directions_orthonormal_for_arbitrary_frames() -> None:
    """Gram–Schmidt makes (t, n, a) orthonormal, ⟂ e1, a = t × n, for swept/dihedral/twisted frames."""
    rng = np.random.default_rng(1)
    frames = np.stack([random_rotation(rng) for _ in range(50)])
    kinds = ["up", "side"] * 25
    t, n, a = strip_directions(frames, np.arange(50), kinds)
    basis = np.stack([t, n, a], axis=1)
    np.testing.assert_allclose(np.einsum("sik,sjk->sij", basis, basis), np.broadcast_to(np.eye(3), (50, 3, 3)),
                               atol=1e-14)
    np.testing.assert_allclose(t[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(n[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(a, np.cross(t, n), atol=1e-15)
    # t is the normalised part of C_eᵀŷ orthogonal to e1, so it has a positive projection on C_eᵀŷ
    assert np.all(np.einsum("sk,sk->s", t, frames[:, 1, :]) > 0)
    with pytest.raises(ValueError, match="strip direction undefined"):
        strip_directions(element_frame(Y_HAT)[None], [0], "up")  # beam along the flight direction


def test_strip_set_validates_directions_and_shapes() -> None:
    strips = wing_strips(2)
    with pytest.raises(ValueError, match="orthonormal"):
        dataclasses.replace(strips, normal=strips.normal + 0.01)
    with pytest.raises(ValueError, match="shape"):
        dataclasses.replace(strips, chord=np.ones(3))
    assert strips.three_quarter_arm == pytest.approx(0.45 * 1.3)
    assert strips.semichord == pytest.approx(0.65)


# --------------------------------------------------------------------------------------------------------------
# steady loads
# --------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.002, 0.25])
def test_steady_lift_magnitude_along_normal_to_relative_wind(alpha: float) -> None:
    """|L| = ½ρV²c c_lα sin α along the normal to the relative wind, exactly, with steady λ_k = w b/(β_k V)."""
    speed = 14.0
    strips = wing_strips(3)
    velocity = steady_velocity(strips, speed, alpha, axial=3.0)  # axial flow must not matter
    v_t, v_n, omega_a = strip_kinematics(strips, velocity, np.zeros((3, 3)))
    w = upwash(strips, v_n, omega_a)
    np.testing.assert_allclose(w, speed * np.sin(alpha), rtol=1e-14)
    lam = steady_lag_states(strips, w, speed)
    loads = aero_state_derivative_and_loads(strips, velocity, np.zeros((3, 3)), lam, [], speed, RHO)
    np.testing.assert_allclose(loads.lag_rate, 0.0, atol=1e-14 * speed)
    np.testing.assert_allclose(effective_upwash(strips, w, lam, speed), w, rtol=1e-13)

    expected = 0.5 * RHO * speed**2 * strips.chord * strips.cl_alpha * np.sin(alpha)
    lift_unit = np.cos(alpha) * strips.normal + np.sin(alpha) * strips.tangent  # ⟂ u, towards the upper side
    np.testing.assert_allclose(np.linalg.norm(loads.force, axis=1), expected, rtol=1e-12)
    np.testing.assert_allclose(np.einsum("sk,sk->s", loads.force, lift_unit), expected, rtol=1e-12)
    np.testing.assert_allclose(np.einsum("sk,sk->s", loads.force, velocity), 0.0, atol=1e-12 * expected.max())


def test_steady_lift_with_cl0_uses_vt_for_speed() -> None:
    """c_l0 lift = ½ρc c_l0 v_t (v_t n − v_n t): exactly ½ρV²c c_l0 at α = 0; |L| = ½ρV²c(c_l0 cos α + c_lα sin α)."""
    speed, cl0 = 11.0, 0.4
    strips = wing_strips(1, cl0=cl0)
    q = 0.5 * RHO * speed**2 * strips.chord[0]
    for alpha in (0.0, 0.002, 0.25):
        velocity = steady_velocity(strips, speed, alpha)
        w = np.array([speed * np.sin(alpha)])
        loads = aero_state_derivative_and_loads(strips, velocity, np.zeros((1, 3)),
                                                steady_lag_states(strips, w, speed), [], speed, RHO)
        lift = np.linalg.norm(loads.force[0])
        assert lift == pytest.approx(q * (cl0 * np.cos(alpha) + 6.0 * np.sin(alpha)), rel=1e-12)
        # the |u| ≈ v_t convention of THEORY §4.4 loses ½ρV²c c_l0 (1 − cos α) against ½ρV²c(c_l0 + c_lα sin α)
        assert lift / q - (cl0 + 6.0 * np.sin(alpha)) == pytest.approx(-cl0 * (1 - np.cos(alpha)), abs=1e-13)
        assert abs(lift / (q * (cl0 + 6.0 * np.sin(alpha))) - 1.0) <= alpha**2 / 2


def test_steady_pitching_moment_uses_in_plane_dynamic_pressure() -> None:
    """m = ½ρ(v_t² + v_n²)c² c_m0 a about the EA when x_ac = x_ea (THEORY §4.4), independent of axial flow."""
    speed, alpha, cm0 = 12.0, 0.3, -0.06
    strips = wing_strips(2, cm0=cm0)
    velocity = steady_velocity(strips, speed, alpha, axial=4.0)
    w = np.full(2, speed * np.sin(alpha))
    loads = aero_state_derivative_and_loads(strips, velocity, np.zeros((2, 3)),
                                            steady_lag_states(strips, w, speed), [], speed, RHO)
    expected = 0.5 * RHO * speed**2 * strips.chord**2 * cm0
    np.testing.assert_allclose(loads.moment, expected[:, None] * strips.pitch_axis, rtol=1e-13)


def test_drag_along_relative_wind_and_lift_does_no_work() -> None:
    speed, alpha, cd0 = 9.0, 0.15, 0.02
    strips = wing_strips(1, cl_alpha=0.0, cd0=cd0)
    velocity = steady_velocity(strips, speed, alpha, axial=-2.0)
    v_t, v_n, omega_a = strip_kinematics(strips, velocity, np.zeros((1, 3)))
    force, moment = strip_loads(strips, v_t, v_n, omega_a, upwash(strips, v_n, omega_a), np.zeros(1), RHO)
    relative_wind = -(v_t[0] * strips.tangent[0] + v_n[0] * strips.normal[0]) / speed  # unit, in the section plane
    drag = 0.5 * RHO * strips.chord[0] * cd0 * speed * np.cos(alpha) * speed  # ½ρc c_d0 v_t |u|
    np.testing.assert_allclose(force[0], drag * relative_wind, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(moment[0], 0.0, atol=1e-16)  # x_ac = x_ea, c_m0 = 0

    # random velocities: circulatory lift (and c_l0, flap lift) never does work on the relative motion,
    # drag power is −½ρc c_d0 v_t (v_t² + v_n²) (THEORY §11 item 11)
    rng = np.random.default_rng(7)
    strips = wing_strips(20, cl0=0.3, cd0=cd0, cl_delta=2.0, flap=0)
    velocity, gust = rng.normal(size=(20, 3)) * 10, rng.normal(size=(20, 3))
    v_t, v_n, omega_a = strip_kinematics(strips, velocity, rng.normal(size=(20, 3)), gust)
    w_eff = rng.normal(size=20)
    force, _ = strip_loads(strips, v_t, v_n, omega_a, w_eff, np.full(20, 0.1), RHO, noncirculatory=False)
    power = np.einsum("sk,sk->s", force, velocity - gust)
    expected = -0.5 * RHO * strips.chord * cd0 * v_t * (v_t**2 + v_n**2)
    np.testing.assert_allclose(power, expected, rtol=1e-10, atol=1e-12 * np.abs(force).max() * 10)


def test_gust_enters_as_relative_velocity() -> None:
    rng = np.random.default_rng(3)
    strips = wing_strips(4, cd0=0.01, cm0=-0.05, cl0=0.2)
    velocity, omega, gust = rng.normal(size=(3, 4, 3))
    lam = rng.normal(size=(4, 2))
    with_gust = aero_state_derivative_and_loads(strips, velocity, omega, lam, [], 10.0, RHO, gust)
    shifted = aero_state_derivative_and_loads(strips, velocity - gust, omega, lam, [], 10.0, RHO)
    for got, want in zip(with_gust, shifted, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-15)
    riding = aero_state_derivative_and_loads(strips, gust, np.zeros((4, 3)), np.zeros((4, 2)), [], 10.0, RHO, gust)
    for array in riding:  # section moving with the air: no loads, no upwash
        np.testing.assert_allclose(array, 0.0, atol=1e-15)


# --------------------------------------------------------------------------------------------------------------
# unsteady (lag states)
# --------------------------------------------------------------------------------------------------------------

# unsteady_aero_functions.yaml wagner_function: s and phi_RT_jones (5 significant digits)
WAGNER_S = np.array([0.5, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 30, 50, 100])
WAGNER_RT_JONES = np.array([0.55037, 0.59417, 0.6655, 0.71985, 0.76156, 0.79383, 0.81904, 0.85495, 0.87864,
                            0.9129, 0.93275, 0.95782, 0.98304, 0.99826])


def test_indicial_step_reproduces_jones_wagner_lift() -> None:
    """Step in upwash on one strip, λ(0) = 0, constant V: c_l(s) = 2π sin α φ_Jones(s) (THEORY §11 item 9)."""
    speed, alpha = 20.0, 0.03
    strips = wing_strips(3, chord=1.6, cl_alpha=2 * np.pi)
    semichord = strips.semichord[0]
    velocity = steady_velocity(strips, speed, 0.0)
    velocity[1] = steady_velocity(subset(strips, np.array([1])), speed, alpha)[0]  # only strip 1 sees the step
    omega = np.zeros((3, 3))

    def rhs(_: float, lam_flat: np.ndarray) -> np.ndarray:
        loads = aero_state_derivative_and_loads(strips, velocity, omega, lam_flat.reshape(3, 2), [], speed, RHO)
        return loads.lag_rate.ravel()

    s_eval = np.concatenate([[0.0], WAGNER_S])
    solution = solve_ivp(rhs, (0.0, s_eval[-1] * semichord / speed), np.zeros(6), method="DOP853",
                         t_eval=s_eval * semichord / speed, rtol=1e-10, atol=1e-13)
    assert solution.success
    q = 0.5 * RHO * speed**2 * strips.chord[1]
    lift_coefficient = np.array([
        np.linalg.norm(aero_state_derivative_and_loads(strips, velocity, omega, lam.reshape(3, 2), [], speed,
                                                       RHO).force, axis=1) / q
        for lam in solution.y.T
    ])  # (n_times, 3)
    np.testing.assert_allclose(lift_coefficient[:, [0, 2]], 0.0, atol=1e-15)
    indicial = lift_coefficient[:, 1] / (2 * np.pi * np.sin(alpha))
    np.testing.assert_allclose(indicial, wagner_jones(s_eval), rtol=1e-6)
    assert indicial[0] == pytest.approx(0.5, abs=1e-14)  # φ(0) = 1 − A1 − A2
    np.testing.assert_allclose(indicial[1:], WAGNER_RT_JONES, atol=1e-5)  # YAML values, 5 digits


@pytest.mark.parametrize("reduced_frequency", [0.05, 0.3, 1.2])
def test_harmonic_plunge_frequency_response_is_jones_theodorsen(reduced_frequency: float) -> None:
    """Plunge h = h0 sin ωt: the lag-state model's w_eff/w at k = ωb/V equals Jones' C(k) (YAML table formula).

    The response of the linear lag model is exactly a harmonic plus the two decaying exponentials e^{−β_k s},
    so a least-squares fit on that basis extracts the transfer function without waiting for the transient.
    """
    speed, h0 = 15.0, 0.05
    strips = wing_strips(1, chord=2.0)
    semichord = strips.semichord[0]
    omega = reduced_frequency * speed / semichord
    base = steady_velocity(strips, speed, 0.0)

    def upwash_at(time: float) -> np.ndarray:
        plunge_rate = h0 * omega * np.cos(omega * time)
        v_t, v_n, omega_a = strip_kinematics(strips, base + plunge_rate * strips.normal, np.zeros((1, 3)))
        return upwash(strips, v_n, omega_a)

    def rhs(time: float, lam_flat: np.ndarray) -> np.ndarray:
        return lag_state_rates(strips, upwash_at(time), lam_flat.reshape(1, 2), speed).ravel()

    times = np.linspace(0.0, 120.0 * semichord / speed, 400)
    solution = solve_ivp(rhs, (0.0, times[-1]), np.zeros(2), method="DOP853", t_eval=times, rtol=1e-12,
                         atol=1e-14)
    w_eff = np.array([effective_upwash(strips, upwash_at(t), lam.reshape(1, 2), speed)[0]
                      for t, lam in zip(times, solution.y.T, strict=True)])
    decay = np.exp(-np.outer(times * speed / semichord, BETA))
    basis = np.column_stack([np.cos(omega * times), np.sin(omega * times), decay])
    coefficients, *_ = np.linalg.lstsq(basis, w_eff, rcond=None)
    upwash_amplitude = -h0 * omega  # w = −ḣ = Re(−h0 ω e^{iωt})
    transfer = (coefficients[0] - 1j * coefficients[1]) / upwash_amplitude
    assert abs(transfer - jones_theodorsen(reduced_frequency)) < 1e-8


def test_lag_model_transfer_function_over_table_frequencies() -> None:
    """State-space form of eq. (9b): dλ = B w − V P2 λ, w_eff = D w + C λ gives D + C(ikV/b − A)⁻¹B = C_Jones(k)."""
    speed = 12.0
    strips = wing_strips(1, chord=0.7)
    b = strips.semichord[0]
    state_matrix = np.column_stack([lag_state_rates(strips, [0.0], [unit], speed)[0] for unit in np.eye(2)])
    input_vector = lag_state_rates(strips, [1.0], np.zeros((1, 2)), speed)[0]
    output_row = np.array([effective_upwash(strips, [0.0], [unit], speed)[0] for unit in np.eye(2)])
    feedthrough = effective_upwash(strips, [1.0], np.zeros((1, 2)), speed)[0]
    np.testing.assert_allclose(state_matrix, -np.diag(BETA) * speed / b, rtol=1e-15)  # P2 = diag(β_k/b)
    k = np.array([0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.5, 2.0, 5.0, 10.0])
    transfer = [feedthrough + output_row @ np.linalg.solve(1j * kk * speed / b * np.eye(2) - state_matrix,
                                                           input_vector) for kk in k]
    np.testing.assert_allclose(transfer, jones_theodorsen(k), rtol=1e-12)


# --------------------------------------------------------------------------------------------------------------
# flaps, moments, non-circulatory terms
# --------------------------------------------------------------------------------------------------------------


def test_flap_increments_at_zero_incidence() -> None:
    speed, cl_delta, cm_delta = 13.0, 1.8, -0.35
    strips = wing_strips(3, cl_delta=cl_delta, cm_delta=cm_delta, flap=[0, 1, -1])
    delta_flap = np.array([0.05, -0.03])
    delta = flap_deflection_at_strips(strips, delta_flap)
    np.testing.assert_array_equal(delta, [0.05, -0.03, 0.0])
    loads = aero_state_derivative_and_loads(strips, steady_velocity(strips, speed, 0.0), np.zeros((3, 3)),
                                            np.zeros((3, 2)), delta_flap, speed, RHO)
    q = 0.5 * RHO * speed**2 * strips.chord
    np.testing.assert_allclose(loads.force @ np.array([0.0, 0.0, 1.0]) / q, cl_delta * delta, rtol=1e-13)
    np.testing.assert_allclose(loads.force[:, :2], 0.0, atol=1e-13)  # no drag (c_d0 = 0), lift ⟂ flow
    np.testing.assert_allclose(np.einsum("sk,sk->s", loads.moment, strips.pitch_axis) / (q * strips.chord),
                               cm_delta * delta, rtol=1e-13)
    with pytest.raises(ValueError, match="flap"):
        flap_deflection_at_strips(strips, [0.1])


def test_aerodynamic_centre_transfer_sign() -> None:
    """x_ac forward of x_ea with lift up gives a nose-up moment (x_ea − x_ac) c L; equals r_ac × F in body axes."""
    speed, x_ea, x_ac, cm_delta = 10.0, 0.35, 0.2, -0.2
    frames = np.stack([RIGHT_WING, LEFT_WING, DIHEDRAL_PANEL])
    strips = make_strip_set(frames, [0, 1, 2], span=1.0, chord=1.5, elastic_axis=x_ea, aero_centre=x_ac,
                            cl_alpha=2 * np.pi, cl_delta=2.0, cm_delta=cm_delta, flap=0)
    delta = 0.04
    velocity = steady_velocity(strips, speed, 0.0)
    force, moment = strip_loads(strips, *strip_kinematics(strips, velocity, np.zeros((3, 3))), np.zeros(3),
                                np.full(3, delta), RHO)
    lift = 0.5 * RHO * speed**2 * strips.chord * 2.0 * delta
    pitch = np.einsum("sk,sk->s", moment, strips.pitch_axis)
    np.testing.assert_allclose(pitch, 0.5 * RHO * speed**2 * strips.chord**2 * cm_delta * delta
                               + (x_ea - x_ac) * strips.chord * lift, rtol=1e-13)
    flap_free = dataclasses.replace(strips, cm_delta=np.zeros(3))
    _, moment_no_cm = strip_loads(flap_free, *strip_kinematics(strips, velocity, np.zeros((3, 3))), np.zeros(3),
                                  np.full(3, delta), RHO)
    for frame, t, f, m in zip(frames, strips.tangent, force, moment_no_cm, strict=True):
        ac_position = (x_ea - x_ac) * 1.5 * (frame @ t)  # body components, relative to the elastic axis
        np.testing.assert_allclose(frame @ m, np.cross(ac_position, frame @ f), atol=1e-13)
        assert (frame @ m) @ X_HAT > 0  # nose up about starboard on both wings and the dihedral panel


@pytest.mark.parametrize("x_ea", [0.25, 0.4])
def test_pitch_rate_terms_match_theodorsen(x_ea: float) -> None:
    """Pitch rate α̇ about the EA: circulatory lift 2πρVb·b(½ − a_h)α̇ (quasi-steady), non-circulatory lift
    πρb²Vα̇ and moment −πρb³V(½ − a_h)α̇ about the EA (= −πρb³Vα̇ for x_ea = 1/4), a_h = 2x_ea − 1."""
    speed, pitch_rate = 18.0, 0.7
    strips = wing_strips(1, chord=1.2, elastic_axis=x_ea, aero_centre=0.25, cl_alpha=2 * np.pi)
    b, a_h = strips.semichord[0], 2 * x_ea - 1
    velocity = steady_velocity(strips, speed, 0.0)
    omega = pitch_rate * strips.pitch_axis
    w = upwash(strips, *strip_kinematics(strips, velocity, omega)[1:])
    assert w[0] == pytest.approx(b * (0.5 - a_h) * pitch_rate, rel=1e-14)
    lam = steady_lag_states(strips, w, speed)
    on = aero_state_derivative_and_loads(strips, velocity, omega, lam, [], speed, RHO, noncirculatory=True)
    off = aero_state_derivative_and_loads(strips, velocity, omega, lam, [], speed, RHO, noncirculatory=False)
    assert off.force[0] @ strips.normal[0] == pytest.approx(
        2 * np.pi * RHO * speed * b * b * (0.5 - a_h) * pitch_rate, rel=1e-13)
    np.testing.assert_allclose(on.force - off.force, np.pi * RHO * b**2 * speed * pitch_rate * strips.normal,
                               rtol=1e-13)
    moment_nc = -np.pi * RHO * b**3 * speed * (0.5 - a_h) * pitch_rate
    np.testing.assert_allclose(on.moment - off.moment, moment_nc * strips.pitch_axis, rtol=1e-13, atol=1e-14)
    if x_ea == 0.25:
        assert moment_nc == pytest.approx(-np.pi * RHO * b**3 * speed * pitch_rate, rel=1e-15)
    np.testing.assert_allclose(on.lag_rate, off.lag_rate, rtol=0)


def test_mirror_symmetric_flight_gives_mirrored_body_loads() -> None:
    """Right and left wing in symmetric flight (with pitch rate, flaps, drag, c_m0): body force (F_y, F_z) equal,
    F_x opposite; the pseudo-vector moment has equal M_x and opposite (M_y, M_z)."""
    frames = np.stack([RIGHT_WING, LEFT_WING])
    strips = make_strip_set(frames, [0, 1], span=1.0, chord=1.1, elastic_axis=0.3, aero_centre=0.22,
                            cl_alpha=5.8, cl0=0.1, cd0=0.015, cm0=-0.04, cl_delta=1.5, cm_delta=-0.3, flap=0)
    velocity_body = np.array([0.0, 16.0 * np.cos(0.08), -16.0 * np.sin(0.08)])
    omega_body = np.array([0.3, 0.0, 0.0])
    velocity = np.einsum("eji,j->ei", frames, velocity_body)  # C_eᵀ v
    omega = np.einsum("eji,j->ei", frames, omega_body)
    lam = np.array([[0.2, 0.5], [0.2, 0.5]])
    loads = aero_state_derivative_and_loads(strips, velocity, omega, lam, [0.03], 16.0, RHO)
    force_body = np.einsum("eij,ej->ei", frames, loads.force)
    moment_body = np.einsum("eij,ej->ei", frames, loads.moment)
    mirror = np.diag([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(force_body[1], mirror @ force_body[0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(moment_body[1], -mirror @ moment_body[0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(loads.lag_rate[0], loads.lag_rate[1], rtol=1e-15)
    assert force_body[0, 2] > 0 and moment_body[0, 0] != 0.0


# --------------------------------------------------------------------------------------------------------------
# structure of eq. (9) and vectorisation
# --------------------------------------------------------------------------------------------------------------


def test_loads_quadratic_in_velocities_and_lag_states_and_affine_in_v_inf() -> None:
    """Eq. (9a): at fixed V∞ the loads are homogeneous quadratic in (v, ω, λ, with δ fixed); the λ term is linear
    in V∞. Eq. (9b): dλ = P1 q_s − V∞ P2 λ is linear in (v, ω, λ)."""
    rng = np.random.default_rng(11)
    strips = wing_strips(6, cl0=0.2, cd0=0.02, cm0=-0.05, cl_delta=1.7, cm_delta=-0.3, flap=0,
                         aero_centre=0.22)
    velocity, omega = rng.normal(size=(2, 6, 3))
    lam = rng.normal(size=(6, 2))
    scale, v_inf = 2.7, 13.0

    def evaluate(factor: float, speed: float) -> tuple[np.ndarray, ...]:
        return aero_state_derivative_and_loads(strips, factor * velocity, factor * omega, factor * lam, [0.04],
                                               speed, RHO)

    base, scaled = evaluate(1.0, v_inf), evaluate(scale, v_inf)
    np.testing.assert_allclose(scaled.force, scale**2 * base.force, rtol=1e-12)
    np.testing.assert_allclose(scaled.moment, scale**2 * base.moment, rtol=1e-12)
    np.testing.assert_allclose(scaled.lag_rate, scale * base.lag_rate, rtol=1e-12)
    at_zero, at_double = evaluate(1.0, 0.0), evaluate(1.0, 2 * v_inf)
    for field in ("force", "moment", "lag_rate"):
        np.testing.assert_allclose(getattr(at_double, field) - getattr(base, field),
                                   getattr(base, field) - getattr(at_zero, field), rtol=1e-11, atol=1e-13)


def test_vectorised_loads_equal_strip_by_strip_evaluation() -> None:
    rng = np.random.default_rng(5)
    n_strips = 12
    frames = np.stack([random_rotation(rng) for _ in range(n_strips)])
    strips = make_strip_set(frames, np.arange(n_strips), span=rng.uniform(0.5, 1.5, n_strips),
                            chord=rng.uniform(0.5, 2.5, n_strips), elastic_axis=rng.uniform(0.2, 0.5, n_strips),
                            aero_centre=rng.uniform(0.2, 0.3, n_strips), cl_alpha=rng.uniform(5, 7, n_strips),
                            cl0=0.1, cd0=0.01, cm0=-0.02, cl_delta=1.0, cm_delta=-0.2,
                            flap=rng.integers(-1, 3, n_strips), normal_kind=["up", "side"] * (n_strips // 2))
    velocity, omega, gust = rng.normal(size=(3, n_strips, 3)) * 5
    lam = rng.normal(size=(n_strips, 2))
    delta_flap = np.array([0.02, -0.05, 0.1])
    together = aero_state_derivative_and_loads(strips, velocity, omega, lam, delta_flap, 12.0, RHO, gust)
    for s in range(n_strips):
        index = np.array([s])
        alone = aero_state_derivative_and_loads(subset(strips, index), velocity[index], omega[index], lam[index],
                                                delta_flap, 12.0, RHO, gust[index])
        for got, want in zip(together, alone, strict=True):
            np.testing.assert_allclose(got[s], want[0], rtol=1e-14, atol=1e-14)


def test_generalised_forces_equal_loop_reference() -> None:
    """η_a,i = Σ_s Δs_s φ̄1_{i,s}ᵀ (f_s; m_s) (THEORY §4.5) against explicit loops."""
    rng = np.random.default_rng(2)
    n_modes, n_strips = 9, 7
    phi1 = rng.normal(size=(n_modes, n_strips, 6))
    span = rng.uniform(0.1, 2.0, n_strips)
    force, moment = rng.normal(size=(2, n_strips, 3))
    reference = np.zeros(n_modes)
    for i in range(n_modes):
        for s in range(n_strips):
            for k in range(3):
                reference[i] += span[s] * (phi1[i, s, k] * force[s, k] + phi1[i, s, 3 + k] * moment[s, k])
    eta = generalised_aero_forces(phi1, span, force, moment)
    assert eta.shape == (n_modes,)
    np.testing.assert_allclose(eta, reference, rtol=1e-12, atol=1e-12)
