"""Strip-theory unsteady aerodynamics in intrinsic velocities (seed Section II.C, eq. (9); THEORY §4).

One strip per lifting beam element, at the element midpoint, span Δs_e. Everything is expressed in the
*deformed local element frame* (intrinsic variables): the structure supplies the inertial velocity of the
section (v; ω) in local components and receives the load per unit span (f; m) at the reference line (the
elastic axis), also in local components. The strip directions are material, hence constant:

* t — chordwise unit vector pointing **forward** (trailing edge → leading edge);
* n — lift normal ("upper side"; for fins the starboard side);
* a = t × n — pitch axis; a rotation about +a is **nose up** (c_m > 0 nose up).

Sign conventions (all of this module):

* section velocity relative to the air u = v − v_gust, with v_t = t·u, v_n = n·u, ω_a = a·ω; in steady
  flight at incidence α, u = V(cos α t − sin α n), so v_t = V cos α and v_n = −V sin α;
* upwash at the 3/4 chord w = −v_n + d_{3/4} ω_a > 0 increases incidence (THEORY §4.2);
* lift acts along (v_t n − v_n t) = |u| × (unit normal to the relative wind, towards the upper side);
* drag acts along −(v_t t + v_n n), i.e. with the relative wind (air velocity seen by the section);
* flap deflection δ > 0 is trailing edge down (Δc_l = c_lδ δ, so normally c_lδ > 0 and c_mδ < 0);
* chordwise positions (elastic axis x_ea, aerodynamic centre x_ac) are chord fractions from the LE, so a
  point at fraction x lies at (x_ea − x) c t from the elastic axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfapipe.aero.unsteady import jones_coefficients

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
NormalKind = Literal["up", "side"]

_DEGENERATE_NORM = 1e-8
_ORTHONORMAL_TOL = 1e-10


@dataclass(frozen=True)
class StripSet:
    """Aerodynamic strips; every array is over strips s = 0..Ns-1 (THEORY §4.1).

    ``element`` (Ns,) int: lifting element of each strip; ``span`` (Ns,): Δs_e [m]; ``chord`` (Ns,) [m];
    ``elastic_axis``, ``aero_centre`` (Ns,): chord fractions from the LE; ``cl_alpha`` [1/rad], ``cl0``,
    ``cd0``, ``cm0`` (c_m0 > 0 nose up), ``cl_delta``, ``cm_delta`` [1/rad] (Ns,); ``flap`` (Ns,) int: index
    into the flap-deflection vector, −1 = no flap; ``tangent`` t, ``normal`` n, ``pitch_axis`` a = t × n
    (Ns, 3): orthonormal, orthogonal to the beam axis e1, in local element components. ``lag_amplitude`` A_k
    and ``lag_decay`` β_k (n_lag,): the circulatory lag model φ(s) = 1 − Σ A_k e^{−β_k s} shared by all strips
    (default R.T. Jones' 2 terms; :func:`vfapipe.aero.unsteady.lag_coefficients`); lag states are stored
    strip-major, (Ns, n_lag).
    """

    element: IntArray
    span: FloatArray
    chord: FloatArray
    elastic_axis: FloatArray
    aero_centre: FloatArray
    cl_alpha: FloatArray
    cl0: FloatArray
    cd0: FloatArray
    cm0: FloatArray
    cl_delta: FloatArray
    cm_delta: FloatArray
    flap: IntArray
    tangent: FloatArray
    normal: FloatArray
    pitch_axis: FloatArray
    lag_amplitude: FloatArray = field(default_factory=lambda: jones_coefficients()[0])
    lag_decay: FloatArray = field(default_factory=lambda: jones_coefficients()[1])

    def __post_init__(self) -> None:
        n_strips = np.asarray(self.element).shape[0]
        for name in ("lag_amplitude", "lag_decay"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float).reshape(-1))
        if self.lag_amplitude.shape != self.lag_decay.shape or np.any(self.lag_decay <= 0.0):
            raise ValueError("StripSet lag_amplitude and lag_decay must have the same length, decay rates > 0")
        for name in ("element", "flap"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.int64))
        scalar_fields = ("span", "chord", "elastic_axis", "aero_centre", "cl_alpha", "cl0", "cd0", "cm0",
                         "cl_delta", "cm_delta")
        for name in scalar_fields:
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        for name in ("tangent", "normal", "pitch_axis"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        for name in ("element", "flap", *scalar_fields):
            if getattr(self, name).shape != (n_strips,):
                raise ValueError(f"StripSet.{name} must have shape ({n_strips},), got {getattr(self, name).shape}")
        for name in ("tangent", "normal", "pitch_axis"):
            if getattr(self, name).shape != (n_strips, 3):
                raise ValueError(f"StripSet.{name} must have shape ({n_strips}, 3)")
        if np.any(self.chord <= 0.0) or np.any(self.span <= 0.0):
            raise ValueError("StripSet chord and span must be positive")
        if np.any(self.flap < -1):
            raise ValueError("StripSet.flap must be -1 (no flap) or a flap index >= 0")
        basis = np.stack([self.tangent, self.normal, self.pitch_axis], axis=1)  # (Ns, 3, 3), rows t, n, a
        gram = np.einsum("sik,sjk->sij", basis, basis)
        if not np.allclose(gram, np.eye(3), atol=_ORTHONORMAL_TOL) or not np.allclose(
            np.cross(self.tangent, self.normal), self.pitch_axis, atol=_ORTHONORMAL_TOL
        ):
            raise ValueError("StripSet (tangent, normal, pitch_axis) must be orthonormal with a = t x n")

    @property
    def n_strips(self) -> int:
        """Number of strips Ns."""
        return int(self.element.shape[0])

    @property
    def n_lag(self) -> int:
        """Lag states per strip."""
        return int(self.lag_decay.shape[0])

    @property
    def semichord(self) -> FloatArray:
        """Semichord b = c/2 (Ns,)."""
        return 0.5 * self.chord

    @property
    def three_quarter_arm(self) -> FloatArray:
        """d_{3/4} = (0.75 − x_ea) c (Ns,): distance from the elastic axis aft to the 3/4 chord (THEORY §4.1)."""
        return (0.75 - self.elastic_axis) * self.chord


class AeroLoads(NamedTuple):
    """Strip loads per unit span at the reference line and lag-state rates (local element frame)."""

    force: FloatArray  # (Ns, 3) f [N/m]
    moment: FloatArray  # (Ns, 3) m [N m/m]
    lag_rate: FloatArray  # (Ns, n_lag) dλ/dt [m/s]


def strip_directions(
    elem_frame: ArrayLike,
    element_indices: ArrayLike,
    normal_kind: NormalKind | Sequence[NormalKind],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Chordwise-forward t, lift normal n and pitch axis a = t × n, each (Ns, 3), local components (THEORY §4.1).

    ``elem_frame`` (Ne, 3, 3): undeformed element frames C_e (columns e1, e2, e3 in body components);
    ``element_indices`` (Ns,); ``normal_kind`` 'up' (wings: n from the body z axis) or 'side' (fins: n from
    the body x axis), one value or one per strip. t is the part of C_eᵀ ŷ orthogonal to e1; n is the part
    of C_eᵀ ẑ (or C_eᵀ x̂) orthogonal to e1 and t (Gram–Schmidt, so n ⟂ t to round-off even on dihedral
    panels, where C_eᵀ ẑ has an axial component). Raises ValueError for strips whose beam axis is (nearly)
    parallel to the flight direction or to the normal source axis.
    """
    frames = np.asarray(elem_frame, dtype=float)[np.asarray(element_indices, dtype=np.int64)]  # (Ns, 3, 3)
    n_strips = frames.shape[0]
    kinds = np.broadcast_to(np.asarray(normal_kind), (n_strips,))
    if not np.all(np.isin(kinds, ("up", "side"))):
        raise ValueError("normal_kind must be 'up' or 'side'")
    # C_eᵀ x̂_j is row j of C_e; zeroing the local e1 component projects out the beam axis.
    axial_free = frames.copy()
    axial_free[:, :, 0] = 0.0
    forward = axial_free[:, 1, :]
    normal_source = np.where((kinds == "up")[:, None], axial_free[:, 2, :], axial_free[:, 0, :])
    tangent = _normalised(forward, "the flight direction is (nearly) along the beam axis")
    normal_raw = normal_source - np.sum(normal_source * tangent, axis=1, keepdims=True) * tangent
    normal = _normalised(normal_raw, "the lift-normal source axis is (nearly) along the beam axis or t")
    # second Gram-Schmidt pass: removes the round-off left by cancellation when the source is close to t
    normal = _normalised(normal - np.sum(normal * tangent, axis=1, keepdims=True) * tangent, "round-off")
    return tangent, normal, np.cross(tangent, normal)


def _normalised(vectors: FloatArray, reason: str) -> FloatArray:
    """Unit vectors of ``vectors`` (Ns, 3); ValueError naming the strips whose norm is degenerate."""
    norm = np.linalg.norm(vectors, axis=1)
    degenerate = np.flatnonzero(norm < _DEGENERATE_NORM)
    if degenerate.size:
        raise ValueError(f"strip direction undefined for strips {degenerate.tolist()}: {reason}")
    return vectors / norm[:, None]


def make_strip_set(
    elem_frame: ArrayLike,
    element: ArrayLike,
    span: ArrayLike,
    chord: ArrayLike,
    elastic_axis: ArrayLike,
    aero_centre: ArrayLike,
    cl_alpha: ArrayLike,
    cl0: ArrayLike = 0.0,
    cd0: ArrayLike = 0.0,
    cm0: ArrayLike = 0.0,
    cl_delta: ArrayLike = 0.0,
    cm_delta: ArrayLike = 0.0,
    flap: ArrayLike = -1,
    normal_kind: NormalKind | Sequence[NormalKind] = "up",
    lag: tuple[ArrayLike, ArrayLike] | None = None,
) -> StripSet:
    """Build a :class:`StripSet` from element frames (Ne, 3, 3); scalars broadcast to the Ns strips.

    ``lag`` = (A (n_lag,), β (n_lag,)) of the lag model, default R.T. Jones'."""
    element_arr = np.asarray(element, dtype=np.int64)
    shape = element_arr.shape

    def per_strip(value: ArrayLike, dtype: type = float) -> NDArray:
        return np.broadcast_to(np.asarray(value, dtype=dtype), shape).copy()

    tangent, normal, pitch_axis = strip_directions(elem_frame, element_arr, normal_kind)
    return StripSet(
        element=element_arr, span=per_strip(span), chord=per_strip(chord),
        elastic_axis=per_strip(elastic_axis), aero_centre=per_strip(aero_centre),
        cl_alpha=per_strip(cl_alpha), cl0=per_strip(cl0), cd0=per_strip(cd0), cm0=per_strip(cm0),
        cl_delta=per_strip(cl_delta), cm_delta=per_strip(cm_delta), flap=per_strip(flap, np.int64),
        tangent=tangent, normal=normal, pitch_axis=pitch_axis,
        **({} if lag is None else {"lag_amplitude": lag[0], "lag_decay": lag[1]}),
    )


def strip_kinematics(
    strips: StripSet,
    v_local: ArrayLike,
    omega_local: ArrayLike,
    gust_local: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Tangential v_t, normal v_n and pitch-rate ω_a (each (Ns,)) of the section relative to the air (THEORY §4.2).

    ``v_local``, ``omega_local`` (Ns, 3): inertial velocity and angular velocity of the section (local
    components, eq. (3) intrinsic variables); ``gust_local`` (Ns, 3): air velocity in local components, or
    None for still air. u = v − v_gust; v_t = t·u, v_n = n·u, ω_a = a·ω.
    """
    velocity = np.asarray(v_local, dtype=float)
    if gust_local is not None:
        velocity = velocity - np.asarray(gust_local, dtype=float)
    omega = np.asarray(omega_local, dtype=float)
    v_t = np.einsum("sk,sk->s", strips.tangent, velocity)
    v_n = np.einsum("sk,sk->s", strips.normal, velocity)
    omega_a = np.einsum("sk,sk->s", strips.pitch_axis, omega)
    return v_t, v_n, omega_a


def upwash(strips: StripSet, v_n: ArrayLike, omega_a: ArrayLike) -> FloatArray:
    """Upwash at the 3/4 chord w = −v_n + d_{3/4} ω_a (Ns,), positive increasing incidence (THEORY §4.2)."""
    return -np.asarray(v_n, dtype=float) + strips.three_quarter_arm * np.asarray(omega_a, dtype=float)


def lag_state_rates(strips: StripSet, w: ArrayLike, lam: ArrayLike, V_inf: float) -> FloatArray:
    """Lag-state rates dλ_k/dt = w − β_k (V∞/b) λ_k, shape (Ns, n_lag) (THEORY §4.3, eq. (9b)).

    ``w`` (Ns,) 3/4-chord upwash [m/s]; ``lam`` (Ns, n_lag) lag states [m]; ``V_inf`` forward speed of the
    reference node [m/s]; β_k = ``strips.lag_decay``. Steady state λ_k = w b/(β_k V∞).
    """
    beta = strips.lag_decay
    decay = (V_inf / strips.semichord)[:, None] * beta  # (Ns, n_lag) β_k V∞ / b
    return np.asarray(w, dtype=float)[:, None] - decay * np.asarray(lam, dtype=float)


def effective_upwash(strips: StripSet, w: ArrayLike, lam: ArrayLike, V_inf: float) -> FloatArray:
    """Circulatory (lagged) upwash w_eff = (1 − Σ A_k) w + (V∞/b) Σ_k A_k β_k λ_k, shape (Ns,) (THEORY §4.3).

    A step in w from λ = 0 gives w_eff = w φ(V∞ t/b), φ(s) = 1 − Σ A_k e^{−β_k s}; the steady state gives
    w_eff = w. A_k, β_k = ``strips.lag_amplitude``, ``strips.lag_decay``.
    """
    amplitude, beta = strips.lag_amplitude, strips.lag_decay
    lagged = np.asarray(lam, dtype=float) @ (amplitude * beta)
    return (1.0 - amplitude.sum()) * np.asarray(w, dtype=float) + V_inf / strips.semichord * lagged


def gust_upwash_split(
    strips: StripSet, w: ArrayLike, lam: ArrayLike, V_inf: float, gust_local: ArrayLike,
    gust_lagged_local: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """(motion upwash w_m (Ns,), circulatory upwash w_eff (Ns,)) with the gust on its own (Küssner) lag
    (docs/theory_gusts.md): the gust's normal component n·g is removed from the 3/4-chord upwash w, which then
    drives the motion (Wagner) lag λ alone, and the lagged gust n·ĝ is added to the circulatory upwash:
    w_m = w − n·g, w_eff = (1 − Σ A) w_m + (V∞/b) Σ A_k β_k λ_k + n·ĝ. ``gust_local``, ``gust_lagged_local``
    (Ns, 3): the gust (without a clamped wing's freestream) and ĝ in the strip frames."""
    gust_normal = np.einsum("sk,sk->s", strips.normal, np.asarray(gust_local, dtype=float))
    w_motion = np.asarray(w, dtype=float) - gust_normal
    lagged_normal = np.einsum("sk,sk->s", strips.normal, np.asarray(gust_lagged_local, dtype=float))
    return w_motion, effective_upwash(strips, w_motion, lam, V_inf) + lagged_normal


def flap_deflection_at_strips(strips: StripSet, delta_flap: ArrayLike) -> FloatArray:
    """Deflection δ of each strip (Ns,) from the flap vector (N_flap,) [rad]; 0 where ``flap`` = −1."""
    deflection = np.asarray(delta_flap, dtype=float).reshape(-1)
    if strips.n_strips and strips.flap.max() >= deflection.size:
        raise ValueError(f"strip flap index {strips.flap.max()} but only {deflection.size} flap deflections")
    return np.append(deflection, 0.0)[strips.flap]  # index −1 picks the appended zero


def strip_loads(
    strips: StripSet,
    v_t: ArrayLike,
    v_n: ArrayLike,
    omega_a: ArrayLike,
    w_eff: ArrayLike,
    delta_strip: ArrayLike,
    rho: float,
    noncirculatory: bool = True,
    noncirculatory_lift: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """Force f and moment m per unit span at the elastic axis, each (Ns, 3), local frame (THEORY §4.4, eq. (9a)).

    Circulatory force (acting at the aerodynamic centre), with |u| ≈ v_t in the c_l0, flap and drag terms
    so that everything stays quadratic in velocities (bilinear in λ through w_eff):
        f_circ = ½ρc [c_lα w_eff + (c_l0 + c_lδ δ) v_t] (v_t n − v_n t) − ½ρc c_d0 v_t (v_t t + v_n n).
    Moment about the elastic axis (c_m > 0 nose up about a; AC at (x_ea − x_ac) c t from the EA):
        m = ½ρc² (c_m0 + c_mδ δ)(v_t² + v_n²) a + (x_ea − x_ac) c t × f_circ.
    Velocity-level non-circulatory (Theodorsen) terms when ``noncirculatory``: lift πρb² v_t ω_a n at mid-chord
    plus the couple −(π/2)ρb³ v_t ω_a a, i.e. m_nc = −πρb³ v_t ω_a (½ − a_h) a with a_h = 2x_ea − 1;
    ``noncirculatory_lift=False`` keeps the couple only: the lift is then carried by the apparent mass of a free
    aircraft (THEORY §4.4 [U5], :func:`~vfapipe.aero.model.noncirculatory_lift_is_velocity_level`).
    ``v_t``, ``v_n``, ``omega_a``, ``w_eff``, ``delta_strip`` (Ns,) from :func:`strip_kinematics`,
    :func:`effective_upwash` and :func:`flap_deflection_at_strips`; ``rho`` air density [kg/m³].
    """
    v_t = np.asarray(v_t, dtype=float)
    v_n = np.asarray(v_n, dtype=float)
    omega_a = np.asarray(omega_a, dtype=float)
    delta = np.asarray(delta_strip, dtype=float)
    chord = strips.chord
    t, n, a = strips.tangent, strips.normal, strips.pitch_axis

    lift_direction = v_t[:, None] * n - v_n[:, None] * t  # |u| × unit normal to the relative wind
    section_velocity = v_t[:, None] * t + v_n[:, None] * n  # in-plane velocity relative to the air
    half_rho_c = 0.5 * rho * chord
    lift_factor = half_rho_c * (strips.cl_alpha * np.asarray(w_eff, dtype=float)
                                + (strips.cl0 + strips.cl_delta * delta) * v_t)
    drag_factor = half_rho_c * strips.cd0 * v_t
    force_circ = lift_factor[:, None] * lift_direction - drag_factor[:, None] * section_velocity

    couple = half_rho_c * chord * (strips.cm0 + strips.cm_delta * delta) * (v_t**2 + v_n**2)
    ac_arm = (strips.elastic_axis - strips.aero_centre) * chord
    moment = couple[:, None] * a + ac_arm[:, None] * np.cross(t, force_circ)
    if not noncirculatory:
        return force_circ, moment

    semichord = strips.semichord
    force_nc = ((np.pi * rho if noncirculatory_lift else 0.0) * semichord**2 * v_t * omega_a)[:, None] * n
    couple_nc = -0.5 * np.pi * rho * semichord**3 * v_t * omega_a
    midchord_arm = (strips.elastic_axis - 0.5) * chord
    moment_nc = couple_nc[:, None] * a + midchord_arm[:, None] * np.cross(t, force_nc)
    return force_circ + force_nc, moment + moment_nc


def aero_state_derivative_and_loads(
    strips: StripSet,
    v_local: ArrayLike,
    omega_local: ArrayLike,
    lam: ArrayLike,
    delta_flap: ArrayLike,
    V_inf: float,
    rho: float,
    gust_local: ArrayLike | None = None,
    noncirculatory: bool = True,
    gust_split: tuple[ArrayLike, ArrayLike] | None = None,
    noncirculatory_lift: bool = True,
) -> AeroLoads:
    """Strip loads (f, m) (Ns, 3) and lag-state rates dλ (Ns, n_lag) in one vectorised pass (THEORY §4.2–4.4).

    ``v_local``, ``omega_local`` (Ns, 3): section velocities (local frame) at the strips; ``lam`` (Ns, n_lag);
    ``delta_flap`` (N_flap,) deflection per flap [rad], δ > 0 TE down; ``V_inf`` [m/s]; ``rho`` [kg/m³];
    ``gust_local`` (Ns, 3) air velocity or None. ``gust_split`` = (g, ĝ) (Ns, 3) each, strip frames: the gust
    part of the air velocity and its Küssner-lagged part (:func:`gust_upwash_split`, docs/theory_gusts.md), or
    None (a gust then goes through the motion lag).
    """
    v_t, v_n, omega_a = strip_kinematics(strips, v_local, omega_local, gust_local)
    w = upwash(strips, v_n, omega_a)
    if gust_split is None:
        w_eff = effective_upwash(strips, w, lam, V_inf)
    else:
        w, w_eff = gust_upwash_split(strips, w, lam, V_inf, *gust_split)
    delta = flap_deflection_at_strips(strips, delta_flap)
    force, moment = strip_loads(strips, v_t, v_n, omega_a, w_eff, delta, rho, noncirculatory, noncirculatory_lift)
    return AeroLoads(force=force, moment=moment, lag_rate=lag_state_rates(strips, w, lam, V_inf))


def generalised_aero_forces(phi1_strip: ArrayLike, span: ArrayLike, f: ArrayLike, m: ArrayLike) -> FloatArray:
    """Generalised aerodynamic forces η_a,i = Σ_s Δs_s φ̄1_{i,s}ᵀ (f_s; m_s), shape (N,) (THEORY §4.5, eq. (9a)).

    ``phi1_strip`` (N, Ns, 6): velocity modes sampled at the strips (local frame, (v; ω) order);
    ``span`` (Ns,); ``f``, ``m`` (Ns, 3).
    """
    weighted_loads = np.asarray(span, dtype=float)[:, None] * np.concatenate(
        [np.asarray(f, dtype=float), np.asarray(m, dtype=float)], axis=1
    )
    return np.tensordot(np.asarray(phi1_strip, dtype=float), weighted_loads, axes=([1, 2], [0, 1]))
