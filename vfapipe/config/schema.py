"""Typed model configuration (the schema).

Every option is a dataclass field declared with :func:`option`, which records its
description, unit and bounds.  The generic loader in :mod:`vfapipe.config.loader`
validates raw YAML into these objects (naming the YAML path of any bad value) and
:mod:`vfapipe.config.docs` renders ``docs/config.md`` from the same metadata, so the
documentation cannot drift from the code.

Axes and signs (used by every stage):
  * config / body axes: x = starboard (right wing), y = forward (flight direction),
    z = up.  Gravity acts along -z.
  * sectional quantities are in the local element frame: e1 along the beam (from the
    start node to the end node of a segment), e2 = normalised (z_up x e1) -- i.e. the
    chordwise direction -- and e3 = e1 x e2 (for a vertical member e2 = y x e1).
  * flap deflection > 0 is trailing edge down; thrust > 0 pushes along the local
    forward (chordwise, leading-edge) direction.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field
from typing import Any, Literal


def option(
    doc: str,
    default: Any = MISSING,
    *,
    unit: str = "",
    min: float | None = None,
    max: float | None = None,
    exclusive_min: bool = False,
    length: int | None = None,
    default_factory: Any = MISSING,
) -> Any:
    """Declare a config option with its documentation and bounds."""
    meta = {
        "doc": doc,
        "unit": unit,
        "min": min,
        "max": max,
        "exclusive_min": exclusive_min,
        "length": length,
    }
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=meta)
    if default is MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------------------
# Structure
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SectionConfig:
    """Cross-sectional properties of a beam segment (local element frame).

    Give either the six engineering constants (EA ... EI3) or a full symmetric 6x6
    ``stiffness_matrix`` or ``compliance_matrix`` ordered (gamma1, gamma2, gamma3,
    kappa1, kappa2, kappa3) <-> (f1, f2, f3, m1, m2, m3).
    """

    mass_per_length: float = option("Mass per unit length of the section.", unit="kg/m", min=0.0)
    inertia_per_length: list[float] = option(
        "Sectional mass moments of inertia per unit length about the reference axis, "
        "(I11 torsional, I22 about e2, I33 about e3).",
        unit="kg m",
        length=3,
        min=0.0,
        default_factory=lambda: [0.0, 0.0, 0.0],
    )
    cg_offset: list[float] = option(
        "Offset of the sectional centre of mass from the reference axis, local frame (0, d2, d3).",
        unit="m",
        length=3,
        default_factory=lambda: [0.0, 0.0, 0.0],
    )
    EA: float | None = option("Axial stiffness.", None, unit="N", min=0.0, exclusive_min=True)
    GA2: float | None = option("Shear stiffness along e2.", None, unit="N", min=0.0, exclusive_min=True)
    GA3: float | None = option("Shear stiffness along e3.", None, unit="N", min=0.0, exclusive_min=True)
    GJ: float | None = option("Torsional stiffness.", None, unit="N m^2", min=0.0, exclusive_min=True)
    EI2: float | None = option(
        "Bending stiffness about e2 (out-of-plane / flap bending for a wing).",
        None,
        unit="N m^2",
        min=0.0,
        exclusive_min=True,
    )
    EI3: float | None = option(
        "Bending stiffness about e3 (in-plane / chordwise bending for a wing).",
        None,
        unit="N m^2",
        min=0.0,
        exclusive_min=True,
    )
    stiffness_matrix: list[list[float]] | None = option(
        "Full symmetric positive-definite 6x6 sectional stiffness (alternative to EA..EI3).",
        None,
        unit="N, N m, N m^2",
        length=6,
    )
    compliance_matrix: list[list[float]] | None = option(
        "Full symmetric positive-definite 6x6 sectional compliance (alternative to EA..EI3).",
        None,
        unit="1/N, 1/(N m), 1/(N m^2)",
        length=6,
    )


@dataclass(frozen=True)
class ArcConfig:
    """A circular arc discretised into straight chords.

    The arc starts tangent to the segment direction and turns about ``axis``
    (right-hand rule) by ``angle_deg``; its length is ``radius * angle``.
    """

    radius: float = option("Arc radius.", unit="m", min=0.0, exclusive_min=True)
    angle_deg: float = option("Swept angle of the arc.", unit="deg", min=0.0, exclusive_min=True, max=360.0)
    axis: list[float] = option("Rotation axis of the arc (body axes).", length=3)


@dataclass(frozen=True)
class FlapConfig:
    """A trailing-edge control surface on a lifting segment (quasi-steady, docs/theory.md §4.4)."""

    name: str = option("Control-surface name (referenced by the input channels).")
    cl_delta: float = option("Lift-coefficient slope with deflection.", 1.0, unit="1/rad")
    cm_delta: float = option(
        "Pitching-moment-coefficient slope with deflection (nose up > 0).", -0.25, unit="1/rad"
    )


@dataclass(frozen=True)
class AeroSurfaceConfig:
    """Strip-theory lifting-surface data on a segment (one strip per element)."""

    chord: float = option("Chord length.", unit="m", min=0.0, exclusive_min=True)
    elastic_axis: float = option(
        "Reference (elastic) axis position as a fraction of the chord from the leading edge.",
        0.25,
        min=0.0,
        max=1.0,
    )
    aerodynamic_centre: float = option(
        "Aerodynamic-centre position as a fraction of the chord from the leading edge.",
        0.25,
        min=0.0,
        max=1.0,
    )
    cl_alpha: float = option("Lift-curve slope.", 6.283185307179586, unit="1/rad", min=0.0)
    cl0: float = option("Lift coefficient at zero incidence.", 0.0)
    cd0: float = option("Profile-drag coefficient.", 0.0, min=0.0)
    cm0: float = option("Pitching-moment coefficient about the aerodynamic centre (nose up > 0).", 0.0)
    normal: Literal["up", "side"] = option(
        "Which body axis the lift normal follows: 'up' (z, wings) or 'side' (x, vertical fins).",
        "up",
    )
    flap: FlapConfig | None = option("Trailing-edge flap on this segment.", None)


@dataclass(frozen=True)
class SpringConfig:
    """A linear spring (lumped stiffness) between the start node of a segment and its end node (to ground when
    the start node is the clamped root), realised as one massless element of the segment's length l with
    sectional stiffness diag(k_t, k_r) l: its end compliance is exactly 1/k_t, 1/k_r plus bending terms of order
    l^2/(3 k_r), negligible for a short segment (docs/theory.md §2.1)."""

    translational_N_m: list[float] = option(
        "Translational stiffness along the local e1 (segment direction), e2, e3.", unit="N/m", length=3,
        min=0.0, exclusive_min=True,
    )
    rotational_Nm_rad: list[float] = option(
        "Rotational stiffness about the local e1, e2, e3.", unit="N m/rad", length=3, min=0.0, exclusive_min=True
    )


@dataclass(frozen=True)
class SegmentConfig:
    """A straight (or arc) run of beam elements starting at an existing node.

    Exactly one of ``direction``, ``end`` or ``dihedral_deg``/``sweep_deg`` (with
    ``side``) fixes the direction.  Nodes are created along the segment; the end node is
    named ``end_name`` (default ``<segment>_end``) and intermediate nodes may be named
    through ``node_names`` ({index along the segment, 1..n_elements: name}).
    """

    name: str = option("Segment name (unique).")
    start: str = option("Name of the node the segment starts from (branches may start at any node).")
    n_elements: int = option("Number of straight beam elements.", min=1)
    section: str | SectionConfig | None = option(
        "Name of an entry of `structure.sections` or an inline section (required unless `spring`).", None
    )
    length: float | None = option(
        "Length along the reference line.", None, unit="m", min=0.0, exclusive_min=True
    )
    direction: list[float] | None = option("Direction vector (body axes); normalised.", None, length=3)
    end: list[float] | None = option(
        "End point (body axes); gives direction and length.", None, unit="m", length=3
    )
    side: Literal["right", "left"] | None = option(
        "With dihedral_deg/sweep_deg: which wing the angles refer to.", None
    )
    dihedral_deg: float | None = option("Dihedral angle (tip up > 0).", None, unit="deg", min=-90.0, max=90.0)
    sweep_deg: float | None = option("Sweep angle (aft > 0).", None, unit="deg", min=-90.0, max=90.0)
    twist_deg: float = option(
        "Rotation of the local frame about the beam axis (nose up > 0 on a right wing).", 0.0, unit="deg"
    )
    arc: ArcConfig | None = option("Make the segment a circular arc instead of a straight line.", None)
    rigid: bool = option(
        "Rigid segment: its nodes are slaved to the start node by an exact rigid-link "
        "transformation (no penalty stiffness, docs/theory.md §2.1).",
        False,
    )
    end_name: str | None = option("Name of the end node.", None)
    node_names: dict[int, str] = option(
        "Names of intermediate nodes by index along the segment (1..n_elements).", default_factory=dict
    )
    aero: AeroSurfaceConfig | None = option("Aerodynamic surface carried by this segment.", None)
    spring: SpringConfig | None = option(
        "Make the segment a massless linear spring (one element; no section) between its start and end nodes.",
        None,
    )


@dataclass(frozen=True)
class BoundaryConfig:
    """Boundary condition of the airframe."""

    kind: Literal["free", "clamped"] = option("'free' (free-flying aircraft) or 'clamped' (cantilever).")
    node: str | None = option(
        "Reference node (free: origin of s and of the body axes; clamped: the clamped node). "
        "Defaults to the root node.",
        None,
    )


@dataclass(frozen=True)
class RootConfig:
    """The first node of the structure (reference node for a free airframe)."""

    name: str = option("Name of the root node.", "root")
    position: list[float] = option("Position in body axes.", unit="m", length=3, default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass(frozen=True)
class StructureConfig:
    """Beam tree definition."""

    boundary: BoundaryConfig = option("Boundary condition.")
    segments: list[SegmentConfig] = option("Beam segments, each starting at an already defined node.")
    sections: dict[str, SectionConfig] = option(
        "Named sections referenced by segments.", default_factory=dict
    )
    root: RootConfig = option("Root node.", default_factory=RootConfig)


@dataclass(frozen=True)
class LumpedMassConfig:
    """A rigid lumped mass attached to a node (pods, payload, engines)."""

    node: str = option("Node the mass is attached to.")
    mass_kg: float = option("Mass.", unit="kg", min=0.0)
    offset_m: list[float] = option(
        "Offset of its centre of mass from the node (body axes).", unit="m", length=3, default_factory=lambda: [0.0, 0.0, 0.0]
    )
    inertia_kgm2: list[list[float]] | list[float] = option(
        "Inertia about its own centre of mass, body axes: 3 principal values or a 3x3 tensor.",
        unit="kg m^2",
        length=3,
        default_factory=lambda: [0.0, 0.0, 0.0],
    )


@dataclass(frozen=True)
class LoadHistoryConfig:
    """Time history f(t) of a point load, F(t) = f(t) force_N (and moment): used by the dynamic stages
    (`vfa vibrate`); static stages apply the load at its full value (f = 1)."""

    kind: Literal["constant", "step", "ramp", "one_minus_cos", "table"] = option(
        "'constant' (f = 1), 'step' (0 before start_s, then 1), 'ramp' (0 -> 1 linearly over duration_s from "
        "start_s), 'one_minus_cos' (pulse (1 - cos(2 pi (t - start_s)/duration_s))/2 during duration_s, peak 1, "
        "0 outside), 'table' (linear interpolation of factors at times_s, held outside).", "constant"
    )
    start_s: float = option("Start time of step, ramp and pulse.", 0.0, unit="s", min=0.0)
    duration_s: float = option("Rise time of the ramp, length of the 1-cos pulse.", 0.0, unit="s", min=0.0)
    times_s: list[float] = option("Times of the 'table' history (increasing).", default_factory=list, unit="s")
    factors: list[float] = option("Load factors at times_s ('table').", default_factory=list)


@dataclass(frozen=True)
class PointLoadConfig:
    """A point force/moment at a node (static, or with a time history for the dynamic stages)."""

    node: str = option("Node where the load acts.")
    kind: Literal["dead", "follower"] = option(
        "'dead': fixed in inertial (body-at-rest) axes; 'follower': fixed in the deformed local node frame.",
        "dead",
    )
    force_N: list[float] = option(
        "Force; dead loads in body axes, follower loads in the local node frame (e1 along the beam).",
        unit="N",
        length=3,
        default_factory=lambda: [0.0, 0.0, 0.0],
    )
    moment_Nm: list[float] = option(
        "Moment, in the same axes as the force.",
        unit="N m",
        length=3,
        default_factory=lambda: [0.0, 0.0, 0.0],
    )
    history: LoadHistoryConfig | None = option(
        "Time history of the load in dynamic stages (null: constant, the static load).", None
    )


@dataclass(frozen=True)
class EngineConfig:
    """A propeller/engine: a follower point force along the local forward direction (eq. 10)."""

    node: str = option("Node carrying the engine.")
    offset_m: list[float] = option(
        "Thrust-line offset from the node, local node frame.", unit="m", length=3, default_factory=lambda: [0.0, 0.0, 0.0]
    )
    direction: list[float] | None = option(
        "Thrust direction, body axes at rest (default: forward, +y).", None, length=3
    )


@dataclass(frozen=True)
class FlightConfig:
    """Flight condition and environment."""

    speed: float = option("Flight speed V_inf.", 0.0, unit="m/s", min=0.0)
    air_density: float = option("Air density.", 1.225, unit="kg/m^3", min=0.0)
    gravity: float = option("Gravitational acceleration (acts along -z).", 0.0, unit="m/s^2", min=0.0)


@dataclass(frozen=True)
class ChannelConfig:
    """An input channel (seed Table 2) as a linear mixture of flaps and engines."""

    unit: Literal["rad", "N"] = option("'rad' for flap channels, 'N' for thrust channels.")
    flaps: dict[str, float] = option(
        "Flap name -> gain (rad of flap per rad of channel).", default_factory=dict
    )
    engines: dict[str, float] = option("Engine name -> gain (N per N of channel).", default_factory=dict)


OUTPUT_QUANTITIES = ("linear_velocity", "angular_velocity", "attitude", "internal_force", "internal_moment",
                     "strain", "position", "acceleration")


@dataclass(frozen=True)
class OutputConfig:
    """A named measurement / controlled output y_i = scale * (row of S_C) q, linear in the perturbation state
    (seed eq. (14)); docs/guides/controllers.md lists what each quantity measures. 'position' and
    'acceleration' are refused (r0 is not a perturbation state; an acceleration needs an input feed-through)."""

    name: str = option("Output name (unique), e.g. v2 or M2.")
    quantity: Literal[
        "linear_velocity", "angular_velocity", "attitude", "internal_force", "internal_moment", "strain",
        "position", "acceleration",
    ] = option(
        "'linear_velocity' / 'angular_velocity' of `node` (node frame; at the reference node the body axes), "
        "'attitude' (Euler angle psi_component of the reference node, THEORY §7.1), 'internal_force' / "
        "'internal_moment' / 'strain' (components 1-3, strain 1-6 = gamma1..3, kappa1..3) of the element(s) "
        "next to `node`, local element frame."
    )
    component: int = option("Component: 1, 2, 3 (axes of `frame`); 1..6 for strain.", min=1, max=6)
    node: str | None = option("Node the output is measured at (default: the reference node).", None)
    segments: list[str] = option(
        "Element quantities: the segments whose element next to `node` is measured; several are averaged (e.g. "
        "the right and left inner wings for a symmetric root moment). Empty: the element ending at `node`.",
        default_factory=list,
    )
    frame: Literal["local", "body"] = option(
        "Axes of velocities: 'local' (the deformed node frame; exact at any node) or 'body' (only at the "
        "reference node, where the two coincide).", "local",
    )
    scale: float = option("Factor applied to the SI value (e.g. 0.001 for kN m).", 1.0)
    unit: str = option("Unit label of the scaled value (reports and plots).", "")


@dataclass(frozen=True)
class ModesConfig:
    """Normal-mode analysis settings."""

    n_modes: int = option(
        "Number of modes kept (rigid ones included); capped at the FE DOF count.", 60, min=1
    )


@dataclass(frozen=True)
class ModelConfig:
    """A complete model/case configuration."""

    name: str = option("Case name; results go to results/<name>/ by default.")
    structure: StructureConfig = option("Beam structure.")
    description: str = option("Free text.", "")
    masses: dict[str, LumpedMassConfig] = option("Lumped masses by name.", default_factory=dict)
    loads: list[PointLoadConfig] = option("Static point loads.", default_factory=list)
    engines: dict[str, EngineConfig] = option("Engines by name.", default_factory=dict)
    flight: FlightConfig = option("Flight condition.", default_factory=FlightConfig)
    inputs: dict[str, ChannelConfig] = option(
        "Control input channels by name (Table 2).", default_factory=dict
    )
    outputs: list[OutputConfig] = option(
        "Named measurement / controlled outputs (rows of S_C, seed eq. (14)) used by `vfa reduce`, `vfa simulate`, "
        "the MPC weights and the reports. Empty (default): the reference node's linear velocities v1, v2, v3 "
        "[m/s], angular velocities omega1, omega2, omega3 [rad/s] and attitude angles psi1 (pitch), psi2 (roll) "
        "[rad]. configs/flying_wing.yaml states the seed's Table 3 set.",
        default_factory=list,
    )
    modes: ModesConfig = option("Normal-mode settings.", default_factory=ModesConfig)
    static: StaticSolverConfig = option("Static nonlinear solver.", default_factory=lambda: StaticSolverConfig())
    integrator: IntegratorConfig = option(
        "Time integrator of every full-order simulation: the plant of `vfa simulate --model full`, `vfa disturbance` "
        "and `vfa sweep-stability`, and `vfa vibrate`.",
        default_factory=lambda: IntegratorConfig(),
    )
    vibration: VibrationConfig = option("Free-vibration case.", default_factory=lambda: VibrationConfig())
    trim: TrimConfig = option("Trim solver.", default_factory=lambda: TrimConfig())
    aerodynamics: AerodynamicsConfig = option("Strip-theory options.", default_factory=lambda: AerodynamicsConfig())
    reduction: ReductionConfig = option("Model reduction.", default_factory=lambda: ReductionConfig())
    simulation: SimulationConfig = option("Open-loop simulations.", default_factory=lambda: SimulationConfig())
    control: ControlConfig = option(
        "Closed-loop MPC campaigns (`vfa disturbance`, `vfa sweep-stability`).", default_factory=lambda: ControlConfig()
    )
    sensors: SensorsConfig = option(
        "Sensors of the output feedback (`control.feedback: estimated`).", default_factory=lambda: SensorsConfig()
    )
    turns: TurnsConfig = option("Steady-turn trim library (`vfa turns`).", default_factory=lambda: TurnsConfig())
    tracking: TrackingConfig = option(
        "Trajectory-tracking flights (`vfa track`).", default_factory=lambda: TrackingConfig()
    )
    gusts: GustsConfig = option("Atmospheric gusts and turbulence (`vfa gust`).", default_factory=lambda: GustsConfig())
    paper: PaperConfig = option(
        "What `vfa paper` runs and reports beyond each stage's own section: whether the case is the seed's, its "
        "stability sweep, the tracking flights of seed Figs. 13–16.",
        default_factory=lambda: PaperConfig(),
    )


# --------------------------------------------------------------------------------------
# Solver settings (structural stages)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StaticSolverConfig:
    """Nonlinear static solver (Newton on all modal unknowns with load stepping)."""

    load_steps: int = option("Initial number of equal load increments (halved on failure).", 10, min=1)
    tolerance: float = option(
        "Convergence tolerance on max|R| relative to the unloaded residual scale.", 1e-10, min=0.0, exclusive_min=True
    )
    max_iterations: int = option("Newton iterations per load step.", 30, min=1)
    jacobian: Literal["analytic", "finite_difference"] = option(
        "Newton Jacobian: 'analytic' (closed form, exact) or 'finite_difference' (forward differences, the old path).",
        "analytic",
    )


@dataclass(frozen=True)
class IntegratorConfig:
    """Time integration of the full-order state."""

    method: Literal["auto", "exponential", "DOP853", "RK45", "Radau", "BDF", "LSODA", "rk4"] = option(
        "'exponential': exponential Runge–Kutta (ETDRK4) propagating the dynamics linearised at the initial state "
        "(trim) exactly, with embedded error control (docs/studies/plant_integrator.md); a scipy solve_ivp method "
        "(DOP853: explicit, limited to ~3-ms steps by the stiff structural modes of the full aircraft); 'rk4' "
        "for the classical fixed-step Runge–Kutta; 'auto': 'exponential' for the full aeroelastic plant "
        "(`vfa simulate --model full`, `vfa disturbance`, `vfa sweep-stability`); for `vfa vibrate`, 'exponential' "
        "with the exact modal linear part (each elastic mode rotates at its own frequency: no Jacobian, steps not "
        "limited by the highest retained frequency) when the highest elastic frequency exceeds the lowest 1000-fold, "
        "else 'DOP853' (non-stiff, energy-conserving to its tolerance).",
        "auto",
    )
    rtol: float | None = option(
        "Relative tolerance (adaptive methods); None: the method's default, 1e-3 for 'exponential' (on the error "
        "estimate of its second-order companion; the propagated fourth-order solution is ~100x more accurate, see "
        "docs/studies/plant_integrator.md), 1e-8 for the scipy methods.",
        None, min=0.0, exclusive_min=True,
    )
    atol: float | None = option(
        "Absolute tolerance (adaptive methods); None: the method's default, 1e-5 for 'exponential', 1e-10 for the "
        "scipy methods.",
        None, min=0.0, exclusive_min=True,
    )
    max_step_s: float | None = option("Largest step (adaptive methods).", None, unit="s", min=0.0, exclusive_min=True)
    fixed_step_s: float = option("Step of the fixed-step 'rk4' method.", 1e-3, unit="s", min=0.0, exclusive_min=True)


@dataclass(frozen=True)
class VibrationConfig:
    """Free-vibration case run by `vfa vibrate` (no damping)."""

    duration_s: float = option("Simulated time.", 10.0, unit="s", min=0.0, exclusive_min=True)
    output_dt_s: float = option("Output sampling interval.", 0.01, unit="s", min=0.0, exclusive_min=True)
    initial_q1: dict[int, float] = option(
        "Initial velocity-mode amplitudes {mode number (1-based): value}.", default_factory=dict, unit="sqrt(kg) m/s"
    )
    initial_q2: dict[int, float] = option(
        "Initial force-mode amplitudes {mode number (1-based, elastic modes only): value}.",
        default_factory=dict,
        unit="sqrt(kg) m/s",
    )
    release_from_static: bool = option(
        "Start from the static solution under the configured loads, then remove the loads (clamped only).", False
    )


@dataclass(frozen=True)
class TrimConfig:
    """Straight, level trim at ``flight.speed`` (seed Section III.A; docs/theory.md §6)."""

    flap_channel: str | None = option(
        "Input channel whose amplitude is the trim flap unknown (None: all flaps deflect equally).", "delta_s"
    )
    thrust_channel: str | None = option(
        "Input channel whose amplitude is the trim thrust unknown (None: all engines equal).", "F_s"
    )
    gravity_steps: list[float] = option(
        "Continuation in the gravity (load-factor) scale; each step is solved by Newton's method.",
        default_factory=lambda: [0.5, 1.0],
        min=0.0,
        max=1.0,
    )
    tolerance: float = option("Convergence tolerance on max|R| (SI units).", 1e-8, min=0.0, exclusive_min=True)
    max_iterations: int = option("Newton iterations per continuation step.", 40, min=1)
    tip_node: str | None = option(
        "Node whose vertical deflection is reported as the tip deflection (default: the farthest named node).", None
    )
    payload_mass: str | None = option("Name of the lumped mass reported as the payload.", "payload")
    max_alpha_deg: float = option(
        "Largest root angle of attack accepted (attached flow, linear lift); beyond it the trim is infeasible.",
        15.0,
        unit="deg",
        min=0.0,
        exclusive_min=True,
        max=90.0,
    )
    max_thrust_per_engine_N: float | None = option(
        "Thrust an engine can deliver; a trim needing more is infeasible (exit 1).", None, unit="N", min=0.0
    )
    jacobian: Literal["analytic", "finite_difference"] = option(
        "Jacobian of the trim Newton and of the linearisation S_A, S_B at trim: 'analytic' (closed form, exact) or "
        "'finite_difference' (forward differences in Newton, central differences for S_A, S_B; the old path).",
        "analytic",
    )


@dataclass(frozen=True)
class AerodynamicsConfig:
    """Strip-theory model options (docs/theory.md §4.3–4.4, [U5]).

    The defaults are the physically complete strip model for flutter: velocity-level non-circulatory terms and
    the apparent mass on, Jones' 2-state lag. The seed's eq. (9a) has no q̇1 term, so the flying-wing paper case
    (configs/flying_wing.yaml) sets ``apparent_mass: false`` explicitly to reproduce the seed's model.
    """

    noncirculatory: bool = option(
        "Velocity-level non-circulatory (Theodorsen) lift and pitch-damping terms (fit the form of eq. (9a)).", True
    )
    apparent_mass: bool = option(
        "Acceleration-level apparent mass, (I + M_a) dq1/dt = ... (Theodorsen's non-circulatory inertia; not in "
        "the seed's eq. (9a), whose flying-wing case turns it off). On a free aircraft it carries the whole "
        "non-circulatory lift, so the velocity-level lift of `noncirculatory` is then left out (its pitch couple "
        "stays); on a clamped wing both apply (docs/theory.md §4.4).", True
    )
    model: Literal["jones", "rational"] = option(
        "Circulatory lag model, eq. (9b): 'jones' (R.T. Jones' 2-state Wagner approximation, the seed's) or "
        "'rational' (an aerodynamics.lag_states-term least-squares rational fit of Theodorsen's C(k), same "
        "eq. (9b) structure; converges to the exact-Theodorsen strip result as states are added).", "jones"
    )
    lag_states: int | None = option(
        "Lag states per strip of model 'rational' (2..8; null: 6). Model 'jones' always has 2.", None, min=2, max=8
    )

    @property
    def n_lag(self) -> int:
        """Lag states per strip of the chosen model."""
        if self.model == "jones":
            return 2
        return 6 if self.lag_states is None else self.lag_states


@dataclass(frozen=True)
class RomSpec:
    """One reduced-order model: its size and the band its balancing targets."""

    size: int = option("Total ROM states (the unstable/marginal ones included).", min=1)
    frequency_limit_rad_s: float | None = option(
        "Balance with the controllability gramian limited to |omega| <= this value (stability-preserving "
        "one-sided frequency-limited balancing); null: classical infinite-band balanced truncation.",
        None,
        unit="rad/s",
        min=0.0,
        exclusive_min=True,
    )
    selection: Literal["hankel", "nonlinear"] = option(
        "Which balanced states are kept (the unstable/marginal modes always are): 'hankel', the largest Hankel "
        "singular values (the seed's balanced truncation); 'nonlinear' (beyond the seed), three quarters of them by "
        "Hankel singular value, the rest chosen so that the ROM's quadratic term reproduces the full model's "
        "forcing of the phugoid motion in every output (vfapipe.rom.nonlinear_basis, docs/studies/rom_basis.md).",
        "hankel",
    )
    gust_weight: float | None = option(
        "Also balance on the uniform gust inputs of gust_directions (inertial and Kussner-lagged parts), scaled so "
        "that their controllability gramian's trace is this many times the control inputs' (a gust-aware ROM for "
        "`vfa gust` with preview, gusts.rom_size; docs/theory_gusts.md). null: the control inputs only (the seed's).",
        None, min=0.0, exclusive_min=True,
    )
    gust_directions: list[Literal["vertical", "lateral"]] = option(
        "Gust directions whose uniform gust inputs the balancing sees when gust_weight is set.",
        default_factory=lambda: ["vertical"],
    )


@dataclass(frozen=True)
class ReductionConfig:
    """Quadratic model around trim and balanced nonlinear ROMs (seed eqs. (12)–(18); `vfa reduce`)."""

    roms: list[RomSpec] = option(
        "ROMs to build. Default: the seed's recipe, a 15-state control model and a 50-state simulation model, "
        "both by classical balanced truncation (states ranked by Hankel singular values). A frequency_limit_rad_s "
        "on a ROM balances it over a band instead (docs/theory_choices.md, \"ROM balancing\": better Bode "
        "accuracy, different closed-loop behaviour).",
        default_factory=lambda: [RomSpec(15, None), RomSpec(50, None)],
    )
    unstable_margin: float = option(
        "Modes with Re(lambda) >= -margin are kept exactly (phugoid, heading zero).", 1e-3, unit="1/s", min=0.0
    )
    polarisation_step: float = option(
        "Relative step of the polarisation that computes the reduced quadratic tensor (eq. (18)).",
        1e-3,
        min=0.0,
        exclusive_min=True,
    )
    control_coupling: bool = option(
        "Keep the bilinear state-input term N(s) u of eq. (9a) (flap forces scale with the local dynamic "
        "pressure and incidence) in the ROMs and the full quadratic model. The seed drops it (Section II.D) so "
        "that the control acts linearly; without it the antisymmetric-flap roll-pitch coupling is missed "
        "(docs/theory_choices.md, \"control coupling\").",
        False,
    )
    bode_max_frequency_rad_s: float = option(
        "Upper end of the band where ROM Bode errors are reported (seed Fig. 4: 1 rad/s).",
        1.0,
        unit="rad/s",
        min=0.0,
        exclusive_min=True,
    )


@dataclass(frozen=True)
class SimulationConfig:
    """Open-loop simulations of `vfa simulate` (seed Figs. 6–8)."""

    duration_s: float = option("Simulated time.", 25.0, unit="s", min=0.0, exclusive_min=True)
    output_dt_s: float = option("Output sampling interval.", 0.05, unit="s", min=0.0, exclusive_min=True)
    pulse_start_s: float = option("Start of the 1-cos input pulse (seed Fig. 6 stand-in, [U14]).", 1.0, unit="s", min=0.0)
    pulse_duration_s: float = option("Length of the 1-cos input pulse.", 4.0, unit="s", min=0.0, exclusive_min=True)


@dataclass(frozen=True)
class ChannelBoundsConfig:
    """Saturation of one input channel (Table 2) as bounds on its increment w.r.t. trim."""

    lower: float = option("Lower bound of the channel increment w.r.t. trim (Table 2 units: rad, N per engine); "
                          "<= 0.", max=0.0)
    upper: float = option("Upper bound of the channel increment w.r.t. trim (Table 2 units); >= 0.", min=0.0)


@dataclass(frozen=True)
class MPCWeightDiagonals:
    """Explicit diagonal weights of the MPC cost (seed eq. (21a)): outputs in the order of `outputs`, inputs in the
    order of `inputs`."""

    W1: list[float] = option("Output weights, steps T+1..T+H-1 (one per output).", min=0.0)
    W2: list[float] = option(
        "Input weights (one per channel); > 0 keeps the QP Hessian positive definite.", min=0.0, exclusive_min=True
    )
    W3: list[float] = option("Input-rate weights (one per channel).", min=0.0)
    W4: list[float] = option("Terminal output weights, step T+H (one per output).", min=0.0)


@dataclass(frozen=True)
class ControlConfig:
    """Closed-loop disturbance rejection with the re-linearising MPC (seed Section IV.C.1–2, Figs. 9–11).

    The plant is the full nonlinear model, the MPC's internal model the ROM of size ``rom_size`` built by
    `vfa reduce` (it must be one of `reduction.roms`). The disturbance is an initial condition ([U15]): a phugoid
    amplitude q11(0), v2(0) = `v2_per_q11_m_s` q11(0) (Figs. 9–10), or combined phugoid + first symmetric bending shapes
    with the given v2(0) and M2(0) (Fig. 11).
    """

    rom_size: int = option("Size of the ROM used as the MPC internal model (one of `reduction.roms`).", 15, min=1)
    dt_s: float = option("Control interval = internal-model time step (zero-order hold).", 0.2, unit="s", min=0.0,
                         exclusive_min=True)
    horizon_steps: int = option("Prediction horizon H (steps of dt_s).", 15, min=1)
    duration_s: float = option(
        "Simulated time of every closed-loop run (seed: 25 s; at least 4 control intervals).", 25.0, unit="s",
        min=0.0, exclusive_min=True,
    )
    weights: Literal["paper", "bryson"] | MPCWeightDiagonals = option(
        "MPC weights: 'bryson' (default; Bryson's rule: W1 = diag(1/y_max^2) from `control.output_scales`, "
        "W2 = W3 = diag(1/u_max^2) from `control.input_scales`, W4 = 10 W1), 'paper' (seed Section IV.C.1, only "
        "for its 6 channels x 10 outputs of Table 3: W1 = 20 diag(1,1,1,1,10,1,1,1,1,10), W2 = diag(1,1,.1,.1,1,.1)/3, "
        "W3 = 3 diag(20,20,.05,.05,20,.05), W4 = 300 W1) or explicit diagonals (one value per output / channel).",
        "bryson",
    )
    output_scales: dict[str, float] = option(
        "Bryson's rule: largest acceptable deviation of each output (output name -> value in its units). Outputs "
        "not listed take 1 m/s (linear_velocity), 0.1 rad/s (angular_velocity), 0.1 rad (attitude), 1e-3 (strain); "
        "internal forces and moments must be listed.",
        default_factory=dict, min=0.0, exclusive_min=True,
    )
    input_scales: dict[str, float] = option(
        "Bryson's rule: largest acceptable increment of each input channel (channel name -> rad or N per engine). "
        "Channels not listed take 0.1745 rad (10 deg) for flap channels; thrust channels must be listed.",
        default_factory=dict, min=0.0, exclusive_min=True,
    )
    controllers: list[str] = option(
        "Controllers of `vfa disturbance`, `vfa sweep-stability` and `vfa track` when --controllers is not given: "
        "built-in names (nonlinear, linear, rti, open; 6dof for tracking) or user controllers as 'module:factory' "
        "(docs/guides/controllers.md). Empty: each command's default.",
        default_factory=list,
    )
    v2_per_q11_m_s: float = option(
        "Initial forward-velocity change per unit phugoid amplitude q11(0) of `vfa disturbance` ([U15]): "
        "v2(0) = v2_per_q11_m_s q11(0). Default -1.0 (a speed loss; '16.4 % of the reference velocity' at q11 = 2 "
        "read as 2.0 m/s): the only sign for which the MPC commands the seed's mostly negative flap and positive "
        "thrust at q11(0) = 1 (measured: delta_s -16.9...7.1 deg against the seed's -16.0...0.4 deg; +0.6, the "
        "seed's '2.0 <-> 1.2 m/s' with a speed gain, gives -1.6...3.3 deg).",
        -1.0,
        unit="m/s",
    )
    q11_amplitudes: list[float] = option(
        "Phugoid initial amplitudes q11(0) of `vfa disturbance` (v2(0) = v2_per_q11_m_s q11(0), [U15]).",
        default_factory=lambda: [0.2, 0.4, 0.6, 0.8, 1.0, 1.5, 2.0],
        min=0.0,
        exclusive_min=True,
    )
    v2_amplitudes_m_s: list[float] = option(
        "Initial forward-velocity changes v2(0) of the `vfa sweep-stability` grid (Fig. 11), ascending. The default "
        "(8 values) brackets the boundaries measured on a 4 x 4 grid (nonlinear MPC: between 3 and 5 m/s at "
        "M2(0) = 0; linear: between 5 and 7 m/s); the sweep warns when a boundary is not bracketed.",
        unit="m/s",
        default_factory=lambda: [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
        min=0.0,
    )
    M2_amplitudes_kNm: list[float] = option(
        "Initial root-bending-moment changes M2(0) of the `vfa sweep-stability` grid (Fig. 11), ascending. The "
        "default (8 values) brackets the boundaries measured at v2(0) = 1 m/s on a 4 x 4 grid (nonlinear MPC: "
        "20-40 kNm; linear: 40-60 kNm).",
        unit="kNm",
        default_factory=lambda: [0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0],
        min=0.0,
    )
    input_bounds: dict[str, ChannelBoundsConfig] = option(
        "Input saturation (beyond the seed, which has none): channel name (Table 2) -> {lower, upper} bounds of the "
        "commanded increment w.r.t. trim (rad, N per engine), enforced in the MPC's QP (OSQP). Empty (default): "
        "unconstrained, as the seed. A physically sensible set for the flying wing (docs/studies/saturation_regions.md): "
        "delta_s +-18 deg, delta_d +-9 deg, delta_a +-3 deg (so that every flap segment, delta_s +- delta_d +- "
        "delta_a, stays within +-30 deg), F_s -25...+35 N, F_d +-11 N, F_a +-1 N (every engine between 0.2 and "
        "84 N around its 37.2-N trim thrust); these admit the seed's Fig. 10 commands at q11(0) = 1.",
        default_factory=dict,
    )
    validity_flap_deg: float = option(
        "Largest |flap segment deflection| (trim + commanded increment, every flap of the mixing) for which the "
        "strip theory's linear flap effectiveness is trusted; a closed-loop run beyond it is flagged 'outside' in "
        "the campaign JSON ('validity') and a stable one is warned about. 30 deg: thin-airfoil flap theory "
        "over-predicts the lift of a plain flap from ~15-20 deg and separated flow dominates beyond ~30 deg; the "
        "same per-segment limit as the saturation set of docs/studies/saturation_regions.md.",
        30.0, unit="deg", min=0.0, exclusive_min=True,
    )
    validity_min_speed_ratio: float = option(
        "Smallest freestream speed of the reference node, V + v2(t), as a fraction of the trim speed V, for "
        "which a closed-loop run is inside the model's validity (the strip aerodynamics is linearised about a "
        "small angle of attack; at half the speed the trim lift needs 4x the lift coefficient, far beyond the "
        "linear range). Runs below it are flagged as above.",
        0.5, min=0.0, max=1.0,
    )
    rate_bounds: dict[str, float] = option(
        "Input rate limits: channel name -> largest |rate| of the commanded input (rad/s, N/s per engine), enforced "
        "on the change per control interval (|nu_i - nu_(i-1)| <= rate dt_s). Empty (default): none. Used with the "
        "bounds above (docs/studies/saturation_regions.md): 60 deg/s (1.047 rad/s) on the flap channels, 50 N/s on the "
        "thrust channels.",
        default_factory=dict,
        min=0.0,
        exclusive_min=True,
    )
    rti_model: Literal["projected", "full", "rom"] = option(
        "Internal model of the 'rti' controller (`--controllers rti`; beyond the seed: an SQP real-time iteration "
        "linearised along its predicted trajectory at every horizon step; docs/studies/mpc_error_budget.md). 'full' "
        "(default): the exact full-order model (analytic Jacobian and exact ZOH at the horizon stages, a stage of "
        "the previous step kept where its linearisation still reproduces the model there; condensed QP; median "
        "0.08 s per step over a 25-s transient, but up to 0.8 s while every stage is relinearised: not real time "
        "at the start of a strong transient): stable on the speed-loss ladder to "
        "q11(0) = 10 (linear MPC: >= 12) and at the Fig. 11 points where 'projected' fails. 'projected': the "
        "full-order nominal trajectory with its Jacobians projected on the basis of the `rti_basis_size` ROM "
        "(median 16 ms, at most 0.05 s per step: real time at a 0.2-s control interval): stable on the ladder to 6, but on the Fig. 11 grid no better than the seed's scheme "
        "(the 15-state projection of the sensitivities far from trim is its weak point). 'rom': the quadratic ROM "
        "(fails far from trim, where its Jacobian is 20-30 % off; kept for the record). The seed's scheme is the "
        "'nonlinear' controller.",
        "full",
    )
    rti_basis_size: int = option(
        "Size of the ROM (one of `reduction.roms`) whose balanced basis the 'projected' RTI projects the full-order "
        "Jacobians on ('rom': the ROM it runs on). Default 15 (the seed's ROM size): stable on the q11(0) ladder to "
        "6. The 50-state basis predicts better near trim (horizon errors ~12 % of the peaks "
        "against ~45 % in v3 at q11(0) = 2) but its Petrov-Galerkin projection of the Jacobian far from trim has "
        "spurious unstable eigenvalues (Re 1.7 1/s where the full-order one has 0.03): it fails at q11(0) = 6 "
        "(docs/studies/mpc_error_budget.md, section 9).",
        15,
        min=1,
    )
    feedback: Literal["state", "estimated"] = option(
        "What the MPC is fed: 'state' (default, the seed's full-state feedback s = R q) or 'estimated' (output "
        "feedback: the estimator `control.estimator` on the ROM, from the noisy outputs of the `sensors` section; "
        "the campaigns then repeat every run over `control.monte_carlo_runs` noise seeds).",
        "state",
    )
    estimator: Literal["kf", "ekf"] = option(
        "State estimator of the 'estimated' feedback: 'ekf' (default: extended Kalman filter on the re-linearised "
        "ROM, its prediction the MPC's eq. (19) ZOH step) or 'kf' (steady-state Kalman filter on the ROM at trim, "
        "gain from the discrete Riccati equation).",
        "ekf",
    )
    estimator_initial_error: float = option(
        "Initial estimation error as the fraction of the initial disturbance the estimator does not know: the "
        "estimate starts at (1 - e) R q0 with the covariance diag((e R q0)^2) + Q. 1 (default): the estimator "
        "starts at trim; 0: exact.",
        1.0, min=0.0,
    )
    estimator_process_noise: float = option(
        "Process-noise intensity of the estimators: white noise of spectral density sigma^2 on every balanced ROM "
        "state (discretised over dt_s), the allowance for the ROM's error against the plant. 0.05 (default): on "
        "the flying wing's q11(0) = 1 run (25 s, nonlinear MPC, default sensors) the EKF's v2 estimation RMS is "
        "0.038 m/s (0.01: 0.16 m/s, the filter trusts the ROM too much; 0.2: the loop diverges on the noise passed "
        "to the MPC).",
        0.05, min=0.0, exclusive_min=True,
    )
    estimator_process_noise_model: Literal["white", "turbulence", "auto"] = option(
        "Process noise of the estimators besides the white `estimator_process_noise`: 'turbulence' adds the "
        "covariance of the ROM-state increment over dt_s caused by the continuous turbulence of the `gusts` section "
        "(its spectrum, sigma_w and L_w, direction, Kussner lag and penetration delays) through the ROM's gust-input "
        "matrix, as white noise; 'auto': 'turbulence' in `vfa gust` only; 'white' (default) adds nothing. On the "
        "flying wing's 12 m 1-cos gust (nonlinear MPC, 5 seeds) 'turbulence' lowers the v3 estimation RMS from 0.18 "
        "to 0.10 m/s but raises the root-moment increment from 1.19 to 1.54 kNm and the tip deflection from 0.14 to "
        "0.51 m (the filter trusts the noisy sensors more and the MPC acts on that noise): hence the default.",
        "white",
    )
    monte_carlo_runs: int = option(
        "Noise realisations (seeds `sensors.seed` + 0, 1, ...) of every closed-loop run with 'estimated' feedback.",
        5, min=1,
    )


@dataclass(frozen=True)
class SensorConfig:
    """One measured output: white Gaussian noise and a constant bias, in the output's units."""

    noise_std: float = option("Standard deviation of the measurement noise (output units: kNm, m/s, rad/s, rad).",
                              min=0.0)
    bias: float = option("Constant measurement bias (output units); the estimators do not know it.", 0.0)


@dataclass(frozen=True)
class SensorsConfig:
    """Sensors of the output feedback (`control.feedback: estimated`): measured outputs of the model by name,
    y = S_C q + bias + noise, with the noise drawn reproducibly from `seed`."""

    outputs: dict[str, SensorConfig] = option(
        "Measured outputs by name (the model's outputs, e.g. M2, v2, v3, omega1, psi1, M1, v1, omega2, omega3, psi2 "
        "of seed Table 3) -> {noise_std, bias}. Empty (default): every output, noise_std by unit 0.01 kNm, "
        "0.05 m/s, 0.002 rad/s, 0.002 rad, no bias.",
        default_factory=dict,
    )
    sample_s: float | None = option(
        "Sample interval of the sensors, an integer multiple of `control.dt_s` (the estimator predicts in "
        "between). Default: the control interval.",
        None, unit="s", min=0.0, exclusive_min=True,
    )
    seed: int = option("Seed of the noise of the first Monte Carlo run (run i uses seed + i).", 0, min=0)


@dataclass(frozen=True)
class TurnsConfig:
    """Library of steady coordinated climbing-turn trims for the tracking guidance (seed Section IV.C.3;
    docs/theory.md §9.5). Newton tolerance and iteration limit are those of `trim`."""

    omega_T_rad_s: list[float] = option(
        "Turn-rate grid (increasing, must contain 0; > 0 turns left, counter-clockwise seen from above).",
        unit="rad/s",
        default_factory=lambda: [round(-0.1 + 0.01 * k, 2) for k in range(21)],
    )
    v_T_m_s: list[float] = option(
        "Climb-rate grid (increasing, must contain 0).", unit="m/s",
        default_factory=lambda: [-1.0, -0.5, 0.0, 0.5, 1.0],
    )
    channels: list[str] = option(
        "The four input channels solved for (symmetric flap, antisymmetric flap, symmetric thrust, antisymmetric "
        "thrust); the others stay at their level-trim values.",
        default_factory=lambda: ["delta_s", "delta_a", "F_s", "F_a"],
        length=4,
    )


@dataclass(frozen=True)
class TrackingConfig:
    """Trajectory-tracking flights of the full plant under the MPC (seed Section IV.C.3, Figs. 13–16). MPC
    interval, horizon and weights are those of `control`; the plant integrator is the `integrator` section."""

    guidance_radius_m: float = option("Guidance circle radius R_g (seed: 200 m).", 200.0, unit="m", min=0.0,
                                      exclusive_min=True)
    omega_limit_rad_s: float = option("Largest commanded turn rate |omega_T| (seed: 0.1 rad/s).", 0.1,
                                      unit="rad/s", min=0.0, exclusive_min=True)
    laps: float = option("Flight length in laps of the path (circle or closed polyline).", 1.0, min=0.0,
                         exclusive_min=True)
    max_duration_s: float | None = option("Cap on the simulated time of a flight (None: laps of the path).", None,
                                          unit="s", min=0.0, exclusive_min=True)
    six_dof_rom_size: int | None = option(
        "Balanced size of the 6-DOF MPC model (None: control.rom_size, the size of the nonlinear MPC's ROM).", None,
        min=1,
    )
    internal_model: Literal["seed", "offset", "turn", "projected"] = option(
        "Internal model of the nonlinear MPC along the path: 'seed' (eq. (19) re-linearised at s_T), 'offset' (the "
        "same minus the ROM's own rate at the reference library turn, which becomes an equilibrium of the model), "
        "'turn' (the ROM linearised about the reference turn, its equilibrium) or 'projected' (the full-order "
        "Jacobian at the reference turn projected on the ROM: gain scheduling on the library); docs/studies/tracking.md.",
        "seed",
    )


@dataclass(frozen=True)
class PaperConfig:
    """What `vfa paper` runs and reports: whether the case is the seed's (`seed_case`), its stability sweep, and the
    tracking campaign (seed Section IV.C.3, Figs. 13–16): one `vfa track` run of every
    circle and square under every controller, all in ``closed_loop/tracking.h5``. Empty circle and square lists
    leave the turn library and the tracking flights out of `vfa paper`. Flight length: `tracking.laps`, capped by
    `tracking.max_duration_s`."""

    seed_case: Literal["none", "smoke", "reproduction"] = option(
        "Is this the seed paper's case? 'reproduction' (configs/flying_wing.yaml): REPORT.md draws the seed figures "
        "with their verdicts; 'smoke' (the seed's aircraft on a coarse model and short runs, "
        "configs/flying_wing_quick.yaml): the seed figures are drawn under a smoke-run title, not as the "
        "reproduction; 'none' (an aircraft or wing of one's own): its own results (modes, static, flutter, trim, "
        "flight modes, ROM, closed loop), no seed figures and no verdicts.", "none",
    )
    stability_sweep: str | None = option(
        "The `vfa stability --sweep` of `vfa paper`, e.g. 'payload=0:225:25' or 'speed=20:40:2' ('' or null: none; "
        "a clamped wing with none given sweeps speed from flight.speed / 2 to 2 flight.speed in 30 steps, "
        "the flutter and divergence search).", None,
    )
    tracking_circles_m: list[float] = option(
        "Circle radii flown (seed Fig. 13); each must be >= tracking.guidance_radius_m / 2.", unit="m", min=0.0,
        exclusive_min=True, default_factory=lambda: [1000.0, 600.0, 400.0, 300.0, 250.0, 200.0, 150.0],
    )
    tracking_squares_m: list[float] = option(
        "Square sides flown (seed Fig. 14: 1500 m; Figs. 15-16 show its first turn).", unit="m", min=0.0,
        exclusive_min=True, default_factory=lambda: [1500.0],
    )
    tracking_controllers: list[str] = option(
        "Controllers that fly every path (docs/theory.md §9.3): the built-in MPCs nonlinear, linear and 6dof, or "
        "user controllers as 'module:factory' (docs/guides/controllers.md).",
        default_factory=lambda: ["nonlinear", "linear", "6dof"],
    )


@dataclass(frozen=True)
class GustsConfig:
    """Atmospheric disturbances and the gust-load-alleviation campaign `vfa gust` (docs/theory_gusts.md).

    Frozen field met on the trim flight path: every strip sees the field at its own leading edge (penetration
    delay). The campaign runs every discrete gust of `gradients_m` x `amplitudes_m_s` and every turbulence seed
    under each controller, with and without preview. Defaults are scaled to the 12.2 m/s flying wing (chord
    2.44 m): gradients of 2.5-10 chords and an amplitude of 1 m/s (a 4.7 deg gust angle; the CS-25.341 design
    gust, 11-17 m/s, is close to the flight speed of this aircraft: `design_amplitude: cs25` gives it anyway).
    """

    direction: Literal["vertical", "lateral"] = option(
        "Gust direction: 'vertical' (inertial up) or 'lateral' (inertial starboard).", "vertical")
    gradients_m: list[float] = option(
        "Gradient distances H of the discrete 1-cos gusts (the gust is 2H long), ascending. Default 6, 12, 24 m: "
        "half wavelengths of 0.5-2 s at 12.2 m/s, around the coupled short-period / first-bending mode (~2.6 rad/s).",
        unit="m", min=0.0, exclusive_min=True, default_factory=lambda: [6.0, 12.0, 24.0],
    )
    amplitudes_m_s: list[float] = option(
        "Peak velocities U of the discrete gusts (design_amplitude: fixed).", unit="m/s", min=0.0, exclusive_min=True,
        default_factory=lambda: [1.0],
    )
    design_amplitude: Literal["fixed", "cs25"] = option(
        "'fixed': the amplitudes_m_s; 'cs25': U_ds = U_ref F_g (H/107)^(1/6) of CS-25.341 for every gradient.",
        "fixed",
    )
    cs25_reference_m_s: float = option("U_ref of the CS-25.341 formula (17.07 m/s EAS at sea level).", 17.07,
                                       unit="m/s", min=0.0, exclusive_min=True)
    cs25_alleviation_factor: float = option("Flight profile alleviation factor F_g of CS-25.341.", 1.0, min=0.0,
                                            max=1.0, exclusive_min=True)
    start_s: float = option("Time at which the gust front reaches the most forward leading edge.", 1.0, unit="s",
                            min=0.0)
    duration_s: float = option("Simulated time of every gust run.", 10.0, unit="s", min=0.0, exclusive_min=True)
    sample_dt_s: float = option(
        "Sampling step of the gust inputs (interpolated linearly in between; the Küssner filter is exact for that "
        "piecewise-linear input). 0.01 s is a tenth of b/V for the flying wing.",
        0.01, unit="s", min=0.0, exclusive_min=True,
    )
    aerodynamics: Literal["kussner", "motion_lag"] = option(
        "Gust lift: 'kussner' (the gust's own indicial lag, Sears' function in frequency) or 'motion_lag' (the gust "
        "upwash enters the motion's Wagner lag, Theodorsen's function: for comparison).", "kussner",
    )
    kussner: Literal["fitted", "sears_sparks"] = option(
        "Küssner approximation: 'fitted' (kussner_terms exponentials fitted to Sears' function, 3 terms: 1.8 % / "
        "1.3 deg over k = 0.05-1) or 'sears_sparks' (1 - 0.5 exp(-0.13 s) - 0.5 exp(-s): 5.2 % / 12 deg).", "fitted",
    )
    kussner_terms: int = option("Terms of the fitted Küssner approximation.", 3, min=2, max=6)
    span_profile: Literal["uniform", "cosine"] = option(
        "Spanwise variation of the discrete gust: 'uniform', or 'cosine' cos^2(pi (eta - span_centre_m)/span_width_m) "
        "inside |eta - span_centre_m| <= span_width_m / 2.", "uniform",
    )
    span_centre_m: float = option("Centre of the cosine spanwise profile (starboard > 0).", 0.0, unit="m")
    span_width_m: float = option("Width of the cosine spanwise profile.", 36.0, unit="m", min=0.0, exclusive_min=True)
    turbulence_seeds: list[int] = option(
        "Seeds of the continuous-turbulence runs of the campaign (one run per seed; empty: none).",
        default_factory=lambda: [1],
    )
    turbulence_spectrum: Literal["von_karman", "dryden"] = option(
        "Turbulence spectrum (MIL-F-8785C / MIL-HDBK-1797).", "von_karman")
    turbulence_altitude_m: float = option(
        "Altitude of the low-altitude turbulence model (MIL-F-8785C: L_w = h below 1000 ft).", 30.48, unit="m",
        min=0.0, max=304.8, exclusive_min=True,
    )
    turbulence_wind_20ft_m_s: float = option(
        "Wind speed at 20 ft of the low-altitude model, sigma_w = 0.1 W20 (15 kt light, 30 kt moderate, 45 kt "
        "severe).", 7.72, unit="m/s", min=0.0, exclusive_min=True,
    )
    turbulence_intensity_m_s: float | None = option(
        "sigma_w overriding the low-altitude model (None: 0.1 W20).", None, unit="m/s", min=0.0, exclusive_min=True)
    turbulence_length_m: float | None = option(
        "L_w overriding the low-altitude model (None: the altitude).", None, unit="m", min=0.0, exclusive_min=True)
    sinusoid_wavelength_m: float = option("Wavelength of the verification sinusoidal gust.", 24.0, unit="m", min=0.0,
                                          exclusive_min=True)
    table_distances_m: list[float] = option("Penetration distances of a tabulated gust profile (ascending).",
                                            unit="m", default_factory=list)
    table_velocities_m_s: list[float] = option("Gust velocities at table_distances_m.", unit="m/s",
                                               default_factory=list)
    preview_steps: int | None = option(
        "Preview horizon of the MPC with preview, in control intervals (None: the whole horizon control.horizon_steps;"
        " 0 equals no preview).", None, min=0,
    )
    rom_size: int | None = option(
        "ROM of the campaign's MPCs and preview (a size of reduction.roms, e.g. a gust-aware one with gust_weight; "
        "None: control.rom_size).", None, min=1,
    )
