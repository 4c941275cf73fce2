"""Closed-form Jacobians of the strip aerodynamics and of the full-order aeroelastic right-hand side
(seed eqs. (9a)–(9b); THEORY §4.2–4.5, §5).

Per strip the loads (f; m) and the lag rates λ̇ are polynomials in the relative velocities (v_t, v_n, ω_a), the
circulatory upwash w_eff, the flap deflection δ, the lag states λ and V∞ (:mod:`vfapipe.aero.strips`), so their
derivatives are written out term by term (:func:`strip_load_derivatives`); the chain to the section velocities
is v_t = t·u, v_n = n·u, ω_a = a·ω with u = v − v_air. Modal projection: (v; ω)_s = φ̄1_sᵀ q1 and
η_a = Σ_s Δs φ̄1_sᵀ (f; m)_s, so ∂η_a/∂q1 = Σ_s Δs φ̄1_s J_s φ̄1_sᵀ (one batched product). For a free aircraft
V∞ = e2·v0 is linear in q1 (one outer product). For a clamped wing the air velocity seen by a strip is T_sᵀ v_air
with T_s the deformed midpoint frame, which turns with q2: ∂/∂θ_s = −(∂/∂v) T_sᵀ ṽ_air, chained through the strain
integration by :func:`~vfapipe.structure.jacobians.element_frame_sensitivity`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vfapipe.aero.strips import (
    StripSet,
    effective_upwash,
    flap_deflection_at_strips,
    strip_kinematics,
    upwash,
)
from vfapipe.structure.couplings import cross
from vfapipe.structure.jacobians import curvature_to_modal, element_frame_sensitivity, scatter_rows
from vfapipe.structure.kinematics import element_midpoint_frames
from vfapipe.structure.rotations import skew

if TYPE_CHECKING:
    from vfapipe.aero.model import AeroelasticSystem

E_FORWARD = np.array([0.0, 1.0, 0.0])
FORWARD_COMPONENT = 1  # e2: the forward body axis (as in vfapipe.aero.model)

FloatArray = NDArray[np.float64]


class StripDerivatives(NamedTuple):
    """Derivatives of the strip outputs o = (f (3), m (3), λ̇ (K)) (Ns, 6 + K, ...) of one strip each, K = n_lag.

    ``section`` (Ns, 6 + K, 6): ∂o/∂(v; ω) (local section velocities, relative to the air for v);
    ``lag`` (Ns, 6 + K, K): ∂o/∂λ; ``speed`` (Ns, 6 + K): ∂o/∂V∞; ``flap`` (Ns, 6 + K): ∂o/∂δ_strip.
    """

    section: FloatArray
    lag: FloatArray
    speed: FloatArray
    flap: FloatArray


def strip_load_derivatives(
    strips: StripSet,
    v_t: FloatArray,
    v_n: FloatArray,
    omega_a: FloatArray,
    w_eff: FloatArray,
    delta: FloatArray,
    rho: float,
    noncirculatory: bool = True,
    noncirculatory_lift: bool = True,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """∂(f; m)/∂(v_t, v_n, ω_a, w_eff, δ), each (Ns, 6), of :func:`~vfapipe.aero.strips.strip_loads`, exact.

    w_eff is held fixed here (its dependence on v_n, ω_a, λ, V∞ is chained in :func:`strip_derivatives`).
    """
    t, n, a = strips.tangent, strips.normal, strips.pitch_axis
    chord = strips.chord
    half_rho_c = 0.5 * rho * chord
    flap_lift = strips.cl0 + strips.cl_delta * delta
    lift = half_rho_c * (strips.cl_alpha * w_eff + flap_lift * v_t)
    drag = half_rho_c * strips.cd0 * v_t
    lift_direction = v_t[:, None] * n - v_n[:, None] * t
    section_velocity = v_t[:, None] * t + v_n[:, None] * n

    def col(per_strip: FloatArray) -> FloatArray:
        """(Ns,) -> (Ns, 1): a per-strip scalar that multiplies per-strip vectors."""
        return per_strip[:, None]


    df_vt = col(half_rho_c * flap_lift) * lift_direction + col(lift) * n
    df_vt -= col(half_rho_c * strips.cd0) * section_velocity + col(drag) * t
    df_vn = -col(lift) * t - col(drag) * n
    df_weff = col(half_rho_c * strips.cl_alpha) * lift_direction
    df_delta = col(half_rho_c * strips.cl_delta * v_t) * lift_direction
    df_omega = np.zeros_like(df_vt)

    couple_scale = half_rho_c * chord
    pitch_coefficient = strips.cm0 + strips.cm_delta * delta
    ac_arm = col((strips.elastic_axis - strips.aero_centre) * chord)
    dm_vt = col(2.0 * couple_scale * pitch_coefficient * v_t) * a + ac_arm * cross(t, df_vt)
    dm_vn = col(2.0 * couple_scale * pitch_coefficient * v_n) * a + ac_arm * cross(t, df_vn)
    dm_weff = ac_arm * cross(t, df_weff)
    dm_delta = col(couple_scale * strips.cm_delta * (v_t**2 + v_n**2)) * a + ac_arm * cross(t, df_delta)
    dm_omega = np.zeros_like(dm_vt)

    if noncirculatory:
        b = strips.semichord
        midchord_arm = col((strips.elastic_axis - 0.5) * chord)
        lift_nc = np.pi * rho * b**2 if noncirculatory_lift else 0.0 * b
        couple_nc = -0.5 * np.pi * rho * b**3
        for df, dm, factor in ((df_vt, dm_vt, omega_a), (df_omega, dm_omega, v_t)):  # the two bilinear factors
            force = col(lift_nc * factor) * n
            df += force
            dm += col(couple_nc * factor) * a + midchord_arm * cross(t, force)

    def join(force: FloatArray, moment: FloatArray) -> FloatArray:
        return np.concatenate([force, moment], axis=1)

    return (join(df_vt, dm_vt), join(df_vn, dm_vn), join(df_omega, dm_omega), join(df_weff, dm_weff),
            join(df_delta, dm_delta))


def strip_derivatives(
    strips: StripSet,
    v_local: FloatArray,
    omega_local: FloatArray,
    lam: FloatArray,
    delta_flap: FloatArray,
    V_inf: float,
    rho: float,
    gust_local: FloatArray | None = None,
    noncirculatory: bool = True,
    noncirculatory_lift: bool = True,
) -> StripDerivatives:
    """All first derivatives of :func:`~vfapipe.aero.strips.aero_state_derivative_and_loads` per strip.

    Arguments as there; lam (Ns, K). Chain: w = −v_n + d_{3/4} ω_a, w_eff = (1 − ΣA) w + (V∞/b) Σ A_k β_k λ_k,
    λ̇_k = w − β_k (V∞/b) λ_k (THEORY §4.2–4.3).
    """
    amplitude, beta = strips.lag_amplitude, strips.lag_decay
    n_lag = strips.n_lag
    lam = np.asarray(lam, dtype=float)
    v_t, v_n, omega_a = strip_kinematics(strips, v_local, omega_local, gust_local)
    w = upwash(strips, v_n, omega_a)
    w_eff = effective_upwash(strips, w, lam, V_inf)
    delta = flap_deflection_at_strips(strips, delta_flap)
    d_vt, d_vn, d_omega, d_weff, d_delta = strip_load_derivatives(
        strips, v_t, v_n, omega_a, w_eff, delta, rho, noncirculatory, noncirculatory_lift
    )
    b = strips.semichord
    arm = strips.three_quarter_arm
    direct = 1.0 - amplitude.sum()
    n_strips = strips.n_strips
    # loads (rows 0-5) and lag rates (rows 6-7) with respect to (v_t, v_n, ω_a)
    d_scalar = np.zeros((n_strips, 6 + n_lag, 3))
    d_scalar[:, :6, 0] = d_vt
    d_scalar[:, :6, 1] = d_vn - direct * d_weff
    d_scalar[:, :6, 2] = d_omega + direct * arm[:, None] * d_weff
    d_scalar[:, 6:, 1] = -1.0
    d_scalar[:, 6:, 2] = arm[:, None]
    directions = np.zeros((n_strips, 3, 6))
    directions[:, 0, :3] = strips.tangent
    directions[:, 1, :3] = strips.normal
    directions[:, 2, 3:] = strips.pitch_axis
    section = d_scalar @ directions

    lag = np.zeros((n_strips, 6 + n_lag, n_lag))
    lag[:, :6, :] = d_weff[:, :, None] * (V_inf / b)[:, None, None] * (amplitude * beta)
    lag[:, 6:, :] = -np.eye(n_lag) * (V_inf / b)[:, None, None] * beta
    speed = np.zeros((n_strips, 6 + n_lag))
    speed[:, :6] = d_weff * (lam @ (amplitude * beta) / b)[:, None]
    speed[:, 6:] = -beta * lam / b[:, None]
    flap = np.zeros((n_strips, 6 + n_lag))
    flap[:, :6] = d_delta
    return StripDerivatives(section, lag, speed, flap)


class AeroJacobian(NamedTuple):
    """Aerodynamic blocks of the full Jacobian; η rows (N) and λ̇ rows (K Ns, strip-major, K = n_lag).

    q1, q2, lag: ∂(η_a; λ̇)/∂(q1, q2, λ), shapes (N + K Ns, N), (N + K Ns, N_el), (N + K Ns, K Ns);
    flaps: ∂(η_a; λ̇)/∂δ (N + K Ns, N_flap).
    """

    q1: FloatArray
    q2: FloatArray
    lag: FloatArray
    flaps: FloatArray


def aero_jacobian(system: AeroelasticSystem, y: FloatArray, flaps: FloatArray) -> AeroJacobian:
    """∂(η_a; λ̇)/∂(q1, q2, λ, δ) of the strip aerodynamics at state y (still air for a free aircraft)."""
    structure = system.structure
    strips = system.strips
    basis = structure.basis
    n, n_strips = basis.n_modes, strips.n_strips
    q1, q2, t0, r0 = structure.split(y[: system.n_structural])
    n_lag = strips.n_lag
    lam = y[system.lag].reshape(-1, n_lag)
    section = basis.element_velocities(q1)[strips.element]
    shape = structure.shape(q2, t0, r0) if not structure.free else None
    air_local = system.air_velocity_local(q2, shape, None) if shape is not None else None
    deriv = strip_derivatives(strips, section[:, :3], section[:, 3:], lam, flaps, system.freestream_speed(q1),
                              system.rho, gust_local=air_local, noncirculatory=system.noncirculatory,
                              noncirculatory_lift=system.noncirculatory_lift)
    phi = system.phi1_strip.transpose(1, 0, 2)  # (Ns, N, 6): φ̄1 at each strip
    weighted = phi * strips.span[:, None, None]  # Δs φ̄1
    phi_columns = system.phi1_strip.reshape(n, -1).T  # (Ns*6, N)

    def eta_rows(per_strip: FloatArray) -> FloatArray:
        """Σ_s Δs φ̄1_s ∂(f; m)_s/∂(·) as (Ns, N, K) for per-strip derivatives (Ns, 6, K)."""
        return weighted @ per_strip

    def strip_columns(per_strip_rows: FloatArray) -> FloatArray:
        """(Ns, R, K) -> (R, Ns*K): strip-major columns."""
        return per_strip_rows.transpose(1, 0, 2).reshape(per_strip_rows.shape[1], -1)

    section_eta = eta_rows(deriv.section[:, :6])  # (Ns, N, 6)
    n_rows = n + n_lag * n_strips
    d_q1 = np.empty((n_rows, n))
    d_q1[:n] = strip_columns(section_eta) @ phi_columns
    d_q1[n:] = (deriv.section[:, 6:] @ phi.transpose(0, 2, 1)).reshape(n_lag * n_strips, n)
    if structure.free:  # V∞ = e2·v0 (THEORY [U4])
        speed = np.concatenate([np.einsum("snk,sk->n", weighted, deriv.speed[:, :6]), deriv.speed[:, 6:].ravel()])
        d_q1 += np.outer(speed, basis.velocity[:, FORWARD_COMPONENT])
    d_lag = np.zeros((n_rows, n_lag * n_strips))
    d_lag[:n] = strip_columns(eta_rows(deriv.lag[:, :6]))
    lag_index = np.arange(n_lag * n_strips).reshape(n_strips, n_lag)
    d_lag[n + lag_index[:, :, None], lag_index[:, None, :]] = deriv.lag[:, 6:]

    flap_index = np.flatnonzero(strips.flap >= 0)
    selector = np.zeros((n_strips, len(system.flap_names)))
    selector[flap_index, strips.flap[flap_index]] = 1.0
    d_flaps = np.zeros((n_rows, len(system.flap_names)))  # λ̇ does not depend on δ
    d_flaps[:n] = np.einsum("snk,sk->ns", weighted, deriv.flap[:, :6]) @ selector

    d_q2 = np.zeros((n_rows, structure.layout.n_elastic))
    if air_local is not None:
        d_q2 = _air_rotation_columns(system, q2, shape, section_eta, deriv.section[:, 6:])
    return AeroJacobian(d_q1, d_q2, d_lag, d_flaps)


def _air_rotation_columns(
    system: AeroelasticSystem, q2: FloatArray, shape, section_eta: FloatArray, section_lag: FloatArray
) -> FloatArray:
    """∂(η_a; λ̇)/∂q2 (N + 2Ns, N_el) of a clamped wing through the air velocity T_sᵀ v_air in the deformed
    midpoint frames: ∂/∂θ_s = −(∂/∂v_s) T_sᵀ ṽ_air (u = v − v_air), then the strain integration.
    ``section_eta`` (Ns, N, 6), ``section_lag`` (Ns, K, 6): derivatives with respect to the section (v; ω)."""
    structure = system.structure
    strips = system.strips
    topology = structure.topology
    n, n_strips = structure.basis.n_modes, strips.n_strips
    strain = structure.basis.strains(q2)
    midpoint = element_midpoint_frames(topology, strain, shape.frames, shape.positions).frames[strips.element]
    air = np.broadcast_to(-system.flight_speed * E_FORWARD, (n_strips, 3))
    rotated = np.swapaxes(midpoint, -1, -2) @ skew(air)  # T_sᵀ ṽ_air (Ns, 3, 3)
    n_lag = strips.n_lag
    per_strip = np.zeros((n_strips, n + n_lag * n_strips, 3))
    per_strip[:, :n] = -section_eta[..., :3] @ rotated
    lag_rows = -section_lag[..., :3] @ rotated  # (Ns, K, 3), rows K s .. K s + K - 1 of strip s
    strip_index = np.arange(n_strips)
    per_strip[strip_index[:, None], n + n_lag * strip_index[:, None] + np.arange(n_lag)] = lag_rows
    per_element = scatter_rows(strips.element, topology.n_elements, per_strip)
    d_kappa, _ = element_frame_sensitivity(topology, strain, shape.frames, per_element, 0.5)
    return curvature_to_modal(structure.basis, d_kappa)


def aeroelastic_jacobian(
    system: AeroelasticSystem, y: FloatArray, flaps: FloatArray, load_factor: float = 1.0
) -> FloatArray:
    """∂rhs/∂y (n, n) of :meth:`AeroelasticSystem.rhs` at fixed inputs, no gust (thrust is constant, H_p)."""
    y = np.asarray(y, dtype=float)
    return _state_jacobian(system, y, aero_jacobian(system, y, np.asarray(flaps, dtype=float)), load_factor)


def _state_jacobian(system: AeroelasticSystem, y: FloatArray, aero: AeroJacobian, load_factor: float) -> FloatArray:
    """∂rhs/∂y (n, n) from the aerodynamic blocks ``aero`` (:func:`aero_jacobian` at y) and the structure's."""
    structure = system.structure
    lay = structure.layout
    jac = np.zeros((system.size, system.size))
    ns = system.n_structural
    jac[:ns, :ns] = structure.jacobian(y[:ns], load_factor)
    n = lay.n_modes
    rows = {"eta": lay.q1, "lag": system.lag}
    for name, row_slice in rows.items():
        part = slice(0, n) if name == "eta" else slice(n, None)
        jac[row_slice, lay.q1] += aero.q1[part]
        jac[row_slice, lay.q2] += aero.q2[part]
        jac[row_slice, system.lag] += aero.lag[part]
    if system.q1_mass_inverse is not None:
        jac[lay.q1] = system.q1_mass_inverse @ jac[lay.q1]
    return jac


def aeroelastic_input_jacobian(
    system: AeroelasticSystem, y: FloatArray, flaps: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(∂rhs/∂flaps (n, N_flap), ∂rhs/∂thrust (n, Nk)) of :meth:`AeroelasticSystem.rhs`, no gust."""
    y = np.asarray(y, dtype=float)
    return _input_jacobian(system, aero_jacobian(system, y, np.asarray(flaps, dtype=float)))


def _input_jacobian(system: AeroelasticSystem, aero: AeroJacobian) -> tuple[FloatArray, FloatArray]:
    """(∂rhs/∂flaps, ∂rhs/∂thrust) from the aerodynamic blocks ``aero`` (:func:`aero_jacobian`)."""
    lay = system.structure.layout
    n = lay.n_modes
    d_flaps = np.zeros((system.size, aero.flaps.shape[1]))
    d_flaps[lay.q1] = aero.flaps[:n]
    d_flaps[system.lag] = aero.flaps[n:]
    d_thrust = np.zeros((system.size, system.thrust_forces.shape[1]))
    d_thrust[lay.q1] = system.thrust_forces
    if system.q1_mass_inverse is not None:
        d_flaps[lay.q1] = system.q1_mass_inverse @ d_flaps[lay.q1]
        d_thrust[lay.q1] = system.q1_mass_inverse @ d_thrust[lay.q1]
    return d_flaps, d_thrust


def aeroelastic_jacobians(
    system: AeroelasticSystem, y: FloatArray, flaps: FloatArray, load_factor: float = 1.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(∂rhs/∂y (n, n), ∂rhs/∂flaps (n, N_flap), ∂rhs/∂thrust (n, Nk)): :func:`aeroelastic_jacobian` and
    :func:`aeroelastic_input_jacobian` with the strip aerodynamics differentiated once."""
    y = np.asarray(y, dtype=float)
    aero = aero_jacobian(system, y, np.asarray(flaps, dtype=float))
    return (_state_jacobian(system, y, aero, load_factor), *_input_jacobian(system, aero))
