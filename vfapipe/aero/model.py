"""Aeroelastic full-order model: modal structure + strip aerodynamics + follower thrust (seed eqs. (2), (4), (5),
(9), (10); THEORY §3.4, §4, §5).

Full state (one flat array, blocks in this order)::

    [ q1 (N) | q2 (N_el) | quat (4, free only) | r0 (3, free only) | λ (2 Ns) ]

i.e. the structural state of :class:`~vfapipe.structure.dynamics.StateLayout` followed by the two Jones lag
states of every strip, stored strip-major (λ_{s,1}, λ_{s,2}, ...).

Freestream (THEORY §4.2–4.3, [U4]):

* **free aircraft** — the air is still (apart from an optional gust); the freestream is the structure's own
  velocity, carried by q1, and V∞ = e2·v0 is the forward velocity of the reference node (node-0 frame = body
  axes, e2 forward);
* **clamped wing** — the structure is at rest and the air moves at −V ŷ (inertial axes, V = ``flight_speed``),
  so the strip velocity relative to the air is u = v − T_sᵀ(−V ŷ + gust), with T_s the *deformed* frame at the
  strip (element midpoint, strain integration of q2, eqs. (6)–(8)); elastic twist therefore changes the
  incidence through the rotated air velocity. V∞ = ``flight_speed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfapipe.aero.fused import FusedRhs
from vfapipe.aero.strips import (
    AeroLoads,
    StripSet,
    aero_state_derivative_and_loads,
    generalised_aero_forces,
    make_strip_set,
)
from vfapipe.aero.unsteady import lag_coefficients
from vfapipe.config.schema import ModelConfig
from vfapipe.structure.couplings import ModalBasis
from vfapipe.structure.dynamics import PointLoads, StructuralSystem, build_structural_system
from vfapipe.structure.kinematics import BeamShape, element_midpoint_frames
from vfapipe.structure.mesh import BeamMesh
from vfapipe.structure.model import StructuralModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

E_FORWARD = np.array([0.0, 1.0, 0.0])
FORWARD_COMPONENT = 1  # index of the body forward axis (e2 = ŷ) in the reference-node velocity
_DEGENERATE_NORM = 1e-8


# ---------------------------------------------------------------------------------------------------- strips


def strips_from_config(cfg: ModelConfig, mesh: BeamMesh) -> tuple[StripSet, list[str]]:
    """One strip per element of every segment with an ``aero`` section (THEORY §4.1).

    Strips follow the segment order of the configuration, elements in mesh order inside a segment; the span is
    the element length, directions come from the undeformed element frame ``mesh.elem_frame``. Returns the
    :class:`StripSet` and the ordered flap names (``StripSet.flap`` indexes this list, −1 = no flap).
    """
    flap_names = [seg.aero.flap.name for seg in cfg.structure.segments if seg.aero and seg.aero.flap]
    per_segment = []
    for iseg, seg in enumerate(cfg.structure.segments):  # setup only: one pass over the segments
        if seg.aero is None:
            continue
        aero = seg.aero
        elements = np.flatnonzero(mesh.segment == iseg)
        flap = aero.flap
        values = {
            "element": elements, "span": mesh.length[elements], "chord": aero.chord,
            "elastic_axis": aero.elastic_axis, "aero_centre": aero.aerodynamic_centre,
            "cl_alpha": aero.cl_alpha, "cl0": aero.cl0, "cd0": aero.cd0, "cm0": aero.cm0,
            "cl_delta": flap.cl_delta if flap else 0.0, "cm_delta": flap.cm_delta if flap else 0.0,
            "flap": flap_names.index(flap.name) if flap else -1, "normal_kind": aero.normal,
        }
        per_segment.append({k: np.broadcast_to(np.asarray(v), elements.shape) for k, v in values.items()})
    if not per_segment:
        raise ValueError("the configuration has no segment with an aero section")
    merged = {key: np.concatenate([seg[key] for seg in per_segment]) for key in per_segment[0]}
    normal_kind = [str(kind) for kind in merged.pop("normal_kind")]
    lag = lag_coefficients(cfg.aerodynamics.model, cfg.aerodynamics.n_lag)
    return make_strip_set(mesh.elem_frame, normal_kind=normal_kind, lag=lag, **merged), flap_names


def steady_lag_states(strips: StripSet, w: ArrayLike, V_inf: float) -> FloatArray:
    """Steady lag states λ_k = w b/(β_k V∞), shape (Ns, n_lag), which give w_eff = w (THEORY §4.3)."""
    beta = strips.lag_decay
    return np.asarray(w, dtype=float)[:, None] * strips.semichord[:, None] / (beta * V_inf)


def added_mass_matrix(strips: StripSet, phi1_strip: ArrayLike, rho: float) -> FloatArray:
    """Modal apparent-mass matrix M_a (N, N) of the Theodorsen acceleration terms (THEORY §4.4 [U5]).

    Per strip: the mid-chord normal velocity g = n·v + (x_ea − ½)c a·ω carries πρb² (lift at mid-chord) and
    the pitch rate a·ω the couple πρb⁴/8, i.e. M_s = πρb² u uᵀ + (π/8)ρb⁴ (0; a)(0; a)ᵀ with u = (n; (x_ea − ½)c a)
    (Theodorsen's L = πρb²(ḧ − baα̈), M_EA = πρb²(baḧ − b²(⅛ + a²)α̈)). M_a = Σ_s Δs φ̄1_sᵀ M_s φ̄1_s, linearised
    about the undeformed strip directions. ``phi1_strip`` (N, Ns, 6).
    """
    phi = np.asarray(phi1_strip, dtype=float)
    b = strips.semichord
    midchord_arm = (strips.elastic_axis - 0.5) * strips.chord
    heave = np.concatenate([strips.normal, midchord_arm[:, None] * strips.pitch_axis], axis=1)  # (Ns, 6)
    pitch = np.concatenate([np.zeros_like(strips.pitch_axis), strips.pitch_axis], axis=1)
    heave_modal = np.einsum("isk,sk->is", phi, heave)  # (N, Ns)
    pitch_modal = np.einsum("isk,sk->is", phi, pitch)
    heave_weight = strips.span * np.pi * rho * b**2
    pitch_weight = strips.span * np.pi / 8.0 * rho * b**4
    return (heave_modal * heave_weight) @ heave_modal.T + (pitch_modal * pitch_weight) @ pitch_modal.T


# ---------------------------------------------------------------------------------------------------- engines


@dataclass(frozen=True)
class EngineSet:
    """Follower thrust points (THEORY §3.4, eq. (10)).

    ``names`` (Nk,); ``node`` (Nk,) int; ``direction`` (Nk, 3) unit thrust direction t_k in the local node
    frame (constant: follower); ``offset`` (Nk, 3) thrust-line offset d_k from the node, local node frame [m].
    """

    names: list[str]
    node: IntArray
    direction: FloatArray
    offset: FloatArray

    @property
    def n_engines(self) -> int:
        return len(self.names)


def forward_direction(node_frame: ArrayLike) -> FloatArray:
    """Local forward directions (Nk, 3): C_nᵀ ŷ with its beam-axis (e1) component removed, normalised."""
    forward = np.asarray(node_frame, dtype=float)[:, 1, :].copy()  # row 1 of C_n = C_nᵀ ŷ
    forward[:, 0] = 0.0
    norm = np.linalg.norm(forward, axis=1)
    if np.any(norm < _DEGENERATE_NORM):
        raise ValueError("an engine node frame has its beam axis along the flight direction; give a direction")
    return forward / norm[:, None]


def engines_from_config(cfg: ModelConfig, mesh: BeamMesh) -> EngineSet:
    """Engines of ``cfg.engines`` (config order). Default direction: :func:`forward_direction`; an explicit
    ``direction`` (body axes at rest) is rotated into the node frame, C_nᵀ d/|d|."""
    names = list(cfg.engines)
    node = np.array([mesh.node_names[cfg.engines[k].node] for k in names], dtype=np.int64)
    frames = mesh.node_frame[node]
    direction = forward_direction(frames) if names else np.zeros((0, 3))
    for k, name in enumerate(names):  # setup only
        given = cfg.engines[name].direction
        if given is not None:
            rotated = frames[k].T @ np.asarray(given, dtype=float)
            direction[k] = rotated / np.linalg.norm(rotated)
    offset = np.array([cfg.engines[k].offset_m for k in names], dtype=float).reshape(-1, 3)
    return EngineSet(names=names, node=node, direction=direction, offset=offset)


def thrust_generalised_forces(basis: ModalBasis, engines: EngineSet) -> FloatArray:
    """H_p (N, Nk) with H_p,ik = φ1_{i,n_k}ᵀ (t_k; d_k × t_k): η_p = H_p F (eq. (10), THEORY §3.4; constant)."""
    phi = basis.velocity.reshape(basis.n_modes, -1, 6)[:, engines.node]  # (N, Nk, 6)
    unit_load = np.concatenate([engines.direction, np.cross(engines.offset, engines.direction)], axis=1)
    return np.einsum("ikj,kj->ik", phi, unit_load)


def input_mixing(
    cfg: ModelConfig, flap_names: list[str], engine_names: list[str]
) -> tuple[FloatArray, FloatArray, list[str]]:
    """Channel mixing of seed Table 2 from ``cfg.inputs``: δ = G_delta u, F = G_thrust u.

    Returns G_delta (N_flap, N_in), G_thrust (Nk, N_in) and the channel names (config order).
    """
    input_names = list(cfg.inputs)
    g_delta = np.zeros((len(flap_names), len(input_names)))
    g_thrust = np.zeros((len(engine_names), len(input_names)))
    for col, name in enumerate(input_names):  # setup only
        channel = cfg.inputs[name]
        for flap, gain in channel.flaps.items():
            if flap not in flap_names:
                raise ValueError(f"input '{name}' drives unknown flap '{flap}'")
            g_delta[flap_names.index(flap), col] = gain
        for engine, gain in channel.engines.items():
            if engine not in engine_names:
                raise ValueError(f"input '{name}' drives unknown engine '{engine}'")
            g_thrust[engine_names.index(engine), col] = gain
    return g_delta, g_thrust, input_names


# ---------------------------------------------------------------------------------------------------- system


@dataclass(frozen=True)
class AeroelasticSystem:
    """Structure + strips + engines (THEORY §5); state [structural state | λ (2 Ns)], see the module docstring.

    ``thrust_forces`` = H_p (N, Nk); ``flight_speed`` [m/s] is V∞ of a clamped wing (ignored when free);
    ``noncirculatory`` switches the velocity-level Theodorsen terms of THEORY §4.4; ``q1_mass_inverse``
    (N, N) = (I + M_a)⁻¹ when acceleration-level apparent mass is included (None: off, the seed's eq. (9a)).
    """

    structure: StructuralSystem
    strips: StripSet
    flap_names: list[str]
    engines: EngineSet
    thrust_forces: FloatArray
    rho: float
    flight_speed: float
    noncirculatory: bool = True
    noncirculatory_lift: bool = True  # the velocity-level lift πρb² v_t ω_a (False: carried by the apparent mass)
    q1_mass_inverse: FloatArray | None = None
    fuse: bool = True
    """Whether :meth:`rhs` may take the fused path (False: always term by term, :meth:`rhs_terms`)."""
    phi1_strip: FloatArray = field(init=False, repr=False)
    fused: FusedRhs | None = field(init=False, repr=False, compare=False)
    """The fused right-hand side (:mod:`vfapipe.aero.fused`) of a free aircraft without static point loads, built
    on the first call of :meth:`rhs` (None until then, and for clamped wings)."""

    def __post_init__(self) -> None:
        basis = self.structure.basis
        phi = basis.velocity_mid.reshape(basis.n_modes, -1, 6)[:, self.strips.element]
        object.__setattr__(self, "phi1_strip", np.ascontiguousarray(phi))
        object.__setattr__(self, "fused", None)

    @property
    def fusable(self) -> bool:
        """Whether :meth:`rhs` takes the fused path (still air or gust): a free aircraft without static point loads
        (and ``fuse``)."""
        return self.fuse and self.structure.free and self.structure.loads.node.size == 0

    # ------------------------------------------------------------------ layout
    @property
    def n_structural(self) -> int:
        return self.structure.layout.size

    @property
    def lag(self) -> slice:
        """Slice of the lag states λ (2 Ns) in the full state."""
        return slice(self.n_structural, self.n_structural + self.strips.n_lag * self.strips.n_strips)

    @property
    def size(self) -> int:
        return self.lag.stop

    def initial_state(self, q1=None, q2=None, lam=None, quat=None, r0=None) -> FloatArray:
        """Full state from blocks (zeros / identity attitude / undeformed root position by default)."""
        y = np.zeros(self.size)
        y[: self.n_structural] = self.structure.initial_state(q1=q1, q2=q2, quat=quat, r0=r0)
        if lam is not None:
            y[self.lag] = np.asarray(lam, dtype=float).reshape(-1)
        return y

    def with_speed(self, speed: float) -> AeroelasticSystem:
        """Same system at another clamped-wing flight speed (for speed sweeps)."""
        return replace(self, flight_speed=float(speed))

    # ------------------------------------------------------------------ aerodynamics
    def freestream_speed(self, q1: FloatArray) -> float:
        """V∞: forward velocity e2·v0 of the reference node (free) or ``flight_speed`` (clamped) (THEORY [U4])."""
        if self.structure.free:
            return float(q1 @ self.structure.basis.velocity[:, FORWARD_COMPONENT])
        return self.flight_speed

    def air_velocity_local(
        self, q2: FloatArray, shape: BeamShape, gust: ArrayLike | None, frames: FloatArray | None = None
    ) -> FloatArray | None:
        """Air velocity at the strips (Ns, 3) in the deformed strip frames, or None for still air.

        Inertial air velocity = gust (Ns, 3) or (3,) [m/s], plus −V ŷ for a clamped wing; rotated with the
        element-midpoint frames T_s of the deformed shape: T_sᵀ v_air (``frames`` (Ns, 3, 3): T_s if known).
        """
        if self.structure.free and gust is None:
            return None
        air = np.zeros((self.strips.n_strips, 3))
        if not self.structure.free:
            air -= self.flight_speed * E_FORWARD
        if gust is not None:
            air = air + np.asarray(gust, dtype=float)
        return self._to_strip_frames(self.strip_frames(q2, shape) if frames is None else frames, air)

    def strip_frames(self, q2: FloatArray, shape: BeamShape) -> FloatArray:
        """Deformed element-midpoint frames T_s (Ns, 3, 3) at the strips (local -> inertial)."""
        midpoint = element_midpoint_frames(
            self.structure.topology, self.structure.basis.strains(q2), shape.frames, shape.positions
        )
        return midpoint.frames[self.strips.element]

    def _to_strip_frames(self, frames: FloatArray, vectors: ArrayLike) -> FloatArray:
        """Inertial vectors (Ns, 3) or (3,) in the strip frames ``frames`` (Ns, 3, 3): T_sᵀ v (Ns, 3)."""
        vectors = np.broadcast_to(np.asarray(vectors, dtype=float), (self.strips.n_strips, 3))
        return np.einsum("sji,sj->si", frames, vectors)

    def _aero(
        self, q1: FloatArray, q2: FloatArray, lam: FloatArray, shape: BeamShape, flaps: ArrayLike,
        gust: ArrayLike | None, gust_lagged: ArrayLike | None = None,
    ) -> AeroLoads:
        section = self.structure.basis.element_velocities(q1)[self.strips.element]  # (Ns, 6)
        frames = None if self.structure.free and gust is None and gust_lagged is None else self.strip_frames(q2, shape)
        split = None
        if gust_lagged is not None:  # Küssner route: (g, ĝ) in the strip frames
            split = (self._to_strip_frames(frames, 0.0 if gust is None else gust),
                     self._to_strip_frames(frames, gust_lagged))
        return aero_state_derivative_and_loads(
            self.strips, section[:, :3], section[:, 3:], lam, flaps, self.freestream_speed(q1), self.rho,
            gust_local=self.air_velocity_local(q2, shape, gust, frames), noncirculatory=self.noncirculatory,
            gust_split=split, noncirculatory_lift=self.noncirculatory_lift,
        )

    def strip_loads(
        self, y: ArrayLike, flaps: ArrayLike, gust: ArrayLike | None = None, gust_lagged: ArrayLike | None = None
    ) -> AeroLoads:
        """Strip loads (f, m) (Ns, 3) and lag rates (Ns, n_lag) at state y (THEORY §4.4); ``gust_lagged`` (Ns, 3)
        the Küssner-lagged inertial gust ĝ (docs/theory_gusts.md; None: the gust goes through the motion lag)."""
        y = np.asarray(y, dtype=float)
        q1, q2, t0, r0 = self.structure.split(y[: self.n_structural])
        lam = y[self.lag].reshape(-1, self.strips.n_lag)
        return self._aero(q1, q2, lam, self.structure.shape(q2, t0, r0), flaps, gust, gust_lagged)

    def aero_forces(
        self, y: ArrayLike, flaps: ArrayLike, gust: ArrayLike | None = None, gust_lagged: ArrayLike | None = None
    ) -> FloatArray:
        """Generalised aerodynamic forces η_a (N,) (eq. (9a), THEORY §4.5)."""
        loads = self.strip_loads(y, flaps, gust, gust_lagged)
        return generalised_aero_forces(self.phi1_strip, self.strips.span, loads.force, loads.moment)

    # ------------------------------------------------------------------ right-hand side
    def rhs(
        self,
        y: ArrayLike,
        flaps: ArrayLike,
        thrust: ArrayLike,
        gust: ArrayLike | None = None,
        load_factor: float = 1.0,
        gust_lagged: ArrayLike | None = None,
    ) -> FloatArray:
        """dy/dt (size,) of the full-order model (THEORY §5): eq. (2) with η = η_a + η_g + η_p (+ point loads).

        ``flaps`` (N_flap,) [rad], ``thrust`` (Nk,) [N], ``gust`` inertial air velocity (Ns, 3) or (3,) [m/s];
        ``load_factor`` scales gravity and the static point loads (not aero or thrust); ``gust_lagged`` (Ns, 3)
        the Küssner-lagged gust ĝ (:mod:`vfapipe.aero.gusts`; None: the gust goes through the motion lag).
        """
        y = np.asarray(y, dtype=float)
        if self.fusable:
            if self.fused is None:
                object.__setattr__(self, "fused", FusedRhs.from_system(self))
            assert self.fused is not None
            return self.fused(y, flaps, np.asarray(thrust, dtype=float).reshape(-1), load_factor, gust, gust_lagged)
        return self.rhs_terms(y, flaps, thrust, gust, load_factor, gust_lagged)

    def rhs_terms(
        self,
        y: ArrayLike,
        flaps: ArrayLike,
        thrust: ArrayLike,
        gust: ArrayLike | None = None,
        load_factor: float = 1.0,
        gust_lagged: ArrayLike | None = None,
    ) -> FloatArray:
        """:meth:`rhs` term by term (structure, strain integration, strips; the reference of the fused path and
        the path of clamped wings and point loads)."""
        y = np.asarray(y, dtype=float)
        lam = y[self.lag].reshape(-1, self.strips.n_lag)
        thrust_modal = self.thrust_forces @ np.asarray(thrust, dtype=float).reshape(-1)
        lag_rate: list[FloatArray] = []

        def external(q1: FloatArray, q2: FloatArray, shape: BeamShape) -> FloatArray:
            loads = self._aero(q1, q2, lam, shape, flaps, gust, gust_lagged)
            lag_rate.append(loads.lag_rate)
            return generalised_aero_forces(self.phi1_strip, self.strips.span, loads.force, loads.moment) + (
                thrust_modal
            )

        structural = self.structure.rhs(y[: self.n_structural], load_factor, external=external)
        if self.q1_mass_inverse is not None:
            q1_slice = self.structure.layout.q1
            structural[q1_slice] = self.q1_mass_inverse @ structural[q1_slice]
        return np.concatenate([structural, lag_rate[0].reshape(-1)])

    def jacobian(self, y: ArrayLike, flaps: ArrayLike, thrust: ArrayLike, load_factor: float = 1.0) -> FloatArray:
        """∂rhs/∂y (size, size) at fixed flaps and thrust, still air, closed form (:mod:`vfapipe.aero.jacobians`).

        ``thrust`` is accepted for the signature of :meth:`rhs` (η_p = H_p F does not depend on the state).
        """
        from vfapipe.aero.jacobians import aeroelastic_jacobian

        return aeroelastic_jacobian(self, np.asarray(y, dtype=float), np.asarray(flaps, dtype=float), load_factor)

    def input_jacobian(self, y: ArrayLike, flaps: ArrayLike, thrust: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(∂rhs/∂flaps (size, N_flap), ∂rhs/∂thrust (size, Nk)) at state y, still air, closed form."""
        from vfapipe.aero.jacobians import aeroelastic_input_jacobian

        return aeroelastic_input_jacobian(self, np.asarray(y, dtype=float), np.asarray(flaps, dtype=float))

    def jacobians(self, y: ArrayLike, flaps: ArrayLike, thrust: ArrayLike,
                  load_factor: float = 1.0) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(:meth:`jacobian`, *:meth:`input_jacobian`) in one call (the strip aerodynamics differentiated once)."""
        from vfapipe.aero.jacobians import aeroelastic_jacobians

        return aeroelastic_jacobians(self, np.asarray(y, dtype=float), np.asarray(flaps, dtype=float), load_factor)


def noncirculatory_lift_is_velocity_level(free: bool, apparent_mass: bool) -> bool:
    """Whether the velocity-level non-circulatory lift πρb² v_t ω_a of :func:`~vfapipe.aero.strips.strip_loads`
    belongs in the loads (THEORY §4.4 [U5]). Theodorsen's non-circulatory lift is πρb² dw_mid/dt, w_mid the
    normal velocity relative to the air at mid-chord in the section frame: πρb²(ḧ + Vα̇ − b a α̈). The apparent
    mass (I + M_a) q̇1 applies πρb² times the rate of the section-frame normal velocity of the structure. On a
    clamped wing that velocity is the structure's motion alone (ḧ − b a α̈): the air's V α̇, the section frame
    turning in the oncoming flow, is the velocity-level lift. On a free aircraft the structure's velocity already
    contains the flight speed, so the rate of its normal component is the whole dw_mid/dt and the velocity-level
    lift would count V α̇ twice (measured on the flying wing: 24 spurious unstable roots at 180–440 rad/s, none
    without it). Without apparent mass the velocity-level lift stands for V α̇ in either case."""
    return not (free and apparent_mass)


def build_aeroelastic_system(
    cfg: ModelConfig,
    model: StructuralModel,
    noncirculatory: bool | None = None,
    added_mass: bool | None = None,
) -> AeroelasticSystem:
    """Assemble the aeroelastic system of a configuration and its structural model (THEORY §5).

    Gravity, air density and the clamped-wing speed come from ``cfg.flight``; point loads from ``cfg.loads``.
    ``noncirculatory`` / ``added_mass`` default to ``cfg.aerodynamics``; ``added_mass`` adds the Theodorsen
    apparent mass (I + M_a) q̇1 = ... (THEORY §4.4 [U5]; off in the seed).
    """
    if noncirculatory is None:
        noncirculatory = cfg.aerodynamics.noncirculatory
    if added_mass is None:
        added_mass = cfg.aerodynamics.apparent_mass
    structure = build_structural_system(
        model.mesh, model.modes, gravity=cfg.flight.gravity, loads=PointLoads.from_config(cfg, model.mesh)
    )
    strips, flap_names = strips_from_config(cfg, model.mesh)
    engines = engines_from_config(cfg, model.mesh)
    system = AeroelasticSystem(
        structure=structure,
        strips=strips,
        flap_names=flap_names,
        engines=engines,
        thrust_forces=thrust_generalised_forces(structure.basis, engines),
        rho=cfg.flight.air_density,
        flight_speed=cfg.flight.speed,
        noncirculatory=noncirculatory,
        noncirculatory_lift=noncirculatory_lift_is_velocity_level(structure.free, added_mass),
    )
    if added_mass:
        apparent = added_mass_matrix(strips, system.phi1_strip, system.rho)
        system = replace(system, q1_mass_inverse=np.linalg.inv(np.eye(structure.basis.n_modes) + apparent))
    return system
