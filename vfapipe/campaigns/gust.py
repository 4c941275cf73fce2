"""Gust encounters of the full nonlinear aircraft, open loop and under the MPCs, with and without gust preview
(`vfa gust`; docs/theory_gusts.md).

The plant is the full-order model (:meth:`~vfapipe.aero.model.AeroelasticSystem.rhs`) with the gust of a
:class:`~vfapipe.aero.gusts.GustEncounter` (frozen field on the trim path, Küssner lag by default), integrated
over every control interval Δt with the input held (ZOH), sampled ``SUBSTEPS`` times per interval for the
metrics. The controllers are those of :func:`~vfapipe.campaigns.closed_loop.closed_loop` ("open", "linear",
"nonlinear" = the seed's re-linearising MPC, "rti"); with preview the MPC knows the gust over the first P steps
of its horizon (a forward-looking sensor) and adds it to its model as a measured disturbance
e_i = Ē d̄_i, Ē = ∫₀^Δt e^{A_r τ} dτ R S_E (the ZOH of the ROM's gust input at trim), d̄_i the gust inputs
averaged over stage i. The RTI has no preview.

Array conventions: outputs (T, 10) Table 3 units, inputs (T, 6) Table 2 units (increments w.r.t. trim).
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from vfapipe.aero.gusts import GustEncounter, GustSpec, StripGeometry, campaign_gusts, encounter_from_config
from vfapipe.campaigns.closed_loop import M2, V2, mpc_controller
from vfapipe.campaigns.mpc_campaigns import input_bounds, mpc_weights, run_points
from vfapipe.campaigns.open_loop import PLANT_METHOD, plant_linearisation
from vfapipe.campaigns.validity import AeroValidity
from vfapipe.config.errors import ConfigError
from vfapipe.config.schema import (
    ChannelBoundsConfig,
    ControlConfig,
    GustsConfig,
    IntegratorConfig,
    SensorsConfig,
)
from vfapipe.control.constraints import InputBounds
from vfapipe.control.rti import rti_controller
from vfapipe.estimation.sensors import EstimatedFeedback
from vfapipe.rom.quadratic import QuadraticROM
from vfapipe.structure.rotations import quat_normalise, quat_to_matrix
from vfapipe.structure.solvers import integrate_with
from vfapipe.trim.perturbation import OUTPUT_NAMES, PerturbationModel

FloatArray = NDArray[np.float64]
Log = Callable[[str], None]

CONTROLLERS = ("open", "linear", "nonlinear", "rti")
DEFAULT_CONTROLLERS = ("open", "linear", "nonlinear")
PREVIEW_CONTROLLERS = ("linear", "nonlinear")
SUBSTEPS = 4
"""Plant samples per control interval for the metrics (0.05 s at Δt = 0.2 s)."""
POINT_PREFIX = "@"
PSI1 = OUTPUT_NAMES.index("psi1")  # pitch row of the seed's Table 3 outputs (when configured)
_KILO = 1000.0

DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "delta_s": (-np.radians(18.0), np.radians(18.0)), "delta_d": (-np.radians(9.0), np.radians(9.0)),
    "delta_a": (-np.radians(3.0), np.radians(3.0)), "F_s": (-25.0, 35.0), "F_d": (-11.0, 11.0), "F_a": (-1.0, 1.0),
}
"""Input saturation of the gust campaign when `control.input_bounds` is empty: the physically sensible set of
docs/saturation_regions.md (every flap segment within ±30 deg, every engine between 0.2 and 84 N)."""
DEFAULT_RATES: dict[str, float] = {"delta_s": 1.047, "delta_d": 1.047, "delta_a": 1.047, "F_s": 50.0, "F_d": 50.0,
                                   "F_a": 50.0}
"""Rate limits with :data:`DEFAULT_BOUNDS` (60 deg/s flaps, 50 N/s thrust; docs/saturation_regions.md)."""


def campaign_bounds(control: ControlConfig, input_names: Sequence[str]) -> InputBounds:
    """The campaign's input saturation: `control.input_bounds` / `rate_bounds` when given, else
    :data:`DEFAULT_BOUNDS` and :data:`DEFAULT_RATES` on the channels that exist."""
    from dataclasses import replace

    if not control.input_bounds and not control.rate_bounds:
        control = replace(
            control,
            input_bounds={n: ChannelBoundsConfig(*DEFAULT_BOUNDS[n]) for n in input_names if n in DEFAULT_BOUNDS},
            rate_bounds={n: DEFAULT_RATES[n] for n in input_names if n in DEFAULT_RATES},
        )
    bounds = input_bounds(control, input_names)
    assert bounds is not None
    return bounds


# ---------------------------------------------------------------------------------------------- one run
@dataclass(frozen=True, eq=False)
class GustRun:
    """One gust encounter: control samples ``t`` (T,), ``outputs`` (T, 10), ``inputs`` (T, 6); plant samples
    ``t_fine`` (F,) with ``outputs_fine`` (F, 10), ``tip_deflection_m`` (F,) (body-axes vertical tip
    displacement relative to trim), ``load_factor`` (F,) (1 + vertical inertial acceleration of the reference node
    / g); ``status`` "completed", "diverged" or "mpc_failed"; ``bounds_active`` (T,) or None."""

    t: FloatArray
    outputs: FloatArray
    inputs: FloatArray
    t_fine: FloatArray
    outputs_fine: FloatArray
    signals_fine: FloatArray
    """(F, 2) v2 [m/s] and M2 [kNm] (:data:`~vfapipe.trim.perturbation.SIGNAL_NAMES`) at the plant samples."""
    pitch_fine: FloatArray
    """(F,) pitch ψ1 [rad] (NaN unless the configured outputs start with the seed's Table 3 up to ψ1)."""
    tip_deflection_m: FloatArray
    load_factor: FloatArray
    status: str
    controller: str
    wall_time_s: float
    bounds_active: NDArray[np.bool_] | None = None
    estimation: dict | None = None
    """Output feedback only: :meth:`~vfapipe.estimation.sensors.EstimatedFeedback.summary` of the run."""


def preview_matrix(rom: QuadraticROM, S_E: FloatArray, dt: float) -> FloatArray:
    """Ē (n_r, n_d) = ∫₀^Δt e^{A_r τ} dτ R S_E: the ZOH gust input of the ROM at trim (S_E (N_q, n_d) of
    :meth:`~vfapipe.trim.perturbation.PerturbationModel.gust_input_matrix`)."""
    n = rom.A_r.shape[0]
    augmented = np.zeros((2 * n, 2 * n))
    augmented[:n, :n], augmented[:n, n:] = rom.A_r, np.eye(n)
    integral = sla.expm(dt * augmented)[:n, n:]
    return integral @ (rom.R @ S_E)


def tip_node(perturbation: PerturbationModel) -> int:
    """The starboard tip: the node of largest undeformed x (body axes)."""
    structure = perturbation.system.structure
    shape = structure.shape(np.zeros(structure.layout.n_elastic), np.eye(3), np.zeros(3))
    return int(np.argmax(shape.positions[:, 0]))


def tip_and_vertical_velocity(perturbation: PerturbationModel, states: FloatArray, node: int) -> tuple[FloatArray, FloatArray]:
    """(tip height in body axes relative to the reference node (F,) [m], inertial vertical velocity of the
    reference node (F,) [m/s]) of full states (F, n)."""
    structure = perturbation.system.structure
    layout = structure.layout
    heights, vertical = np.empty(states.shape[0]), np.empty(states.shape[0])
    for k, y in enumerate(states):  # per plant sample: one strain integration
        q1, q2, t0, r0 = structure.split(y[: perturbation.system.n_structural])
        shape = structure.shape(q2, t0, r0)
        heights[k] = (t0.T @ (shape.positions[node] - r0))[2]
        attitude = quat_to_matrix(quat_normalise(y[layout.quat]))
        vertical[k] = (attitude @ (structure.basis.velocity[:, :3].T @ q1))[2]
    return heights, vertical


def gust_closed_loop(
    perturbation: PerturbationModel,
    rom: QuadraticROM,
    encounter: GustEncounter | None,
    controller: str,
    control: ControlConfig,
    bounds: InputBounds | None,
    preview_steps: int = 0,
    E_bar: FloatArray | None = None,
    integrator: IntegratorConfig | None = None,
    rti_basis: QuadraticROM | None = None,
    duration: float | None = None,
    substeps: int = SUBSTEPS,
    observer: EstimatedFeedback | None = None,
) -> GustRun:
    """Full nonlinear plant through ``encounter`` under ``controller`` (:data:`CONTROLLERS`) over ``duration``
    (default: the encounter's time span), in control intervals of `control.dt_s` (horizon `control.horizon_steps`).

    At t_k the MPC sees s_k = R q(t_k) (the RTI its own feedback) and, with ``preview_steps`` P > 0 and
    ``E_bar`` (:func:`preview_matrix`), the disturbance e_i = Ē d̄_i of the first min(P, H) stages (zero beyond);
    P = 0 is exactly no preview. ``encounter`` None: still air (then ``duration`` is needed); ``substeps``
    plant samples per interval (1: the sampling of :func:`~vfapipe.campaigns.closed_loop.closed_loop`, whose
    still-air runs this one then reproduces bit for bit). ``bounds`` saturate the linear and nonlinear MPCs (the RTI has none). A
    non-finite state or |v2| > V∞ ends the run "diverged", an unsolvable QP "mpc_failed": both are results.
    ``observer`` (:class:`~vfapipe.estimation.sensors.EstimatedFeedback`, reset here at trim): the MPC gets the
    estimate ŝ from the noisy sensed outputs instead of s_k = R q(t_k) (output feedback; not with the RTI).
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    dt, H = control.dt_s, control.horizon_steps
    p = perturbation
    weights = mpc_weights(control, p.output_names, p.input_names, p.output_set.quantities, p.input_units)
    feedback = rom.R
    if controller == "open":
        mpc = None
    elif controller == "rti":
        mpc, feedback, _ = rti_controller(control.rti_model, perturbation, rti_basis or rom, weights, H, dt)
    else:
        mpc = mpc_controller(rom, dt, H, weights, update=controller == "nonlinear", bounds=bounds)
    previewing = (mpc is not None and controller != "rti" and preview_steps > 0 and E_bar is not None
                  and encounter is not None)
    system = perturbation.system
    settings = integrator or IntegratorConfig()
    linearisation = plant_linearisation(system, perturbation.trim)
    S_C = perturbation.outputs_matrix()
    S_signals = perturbation.signals_matrix()  # v2, M2 rows whatever the configured outputs
    speed_limit = abs(perturbation.trim_speed)
    span = encounter.t[-1] - encounter.t[0] if duration is None else duration  # type: ignore[union-attr]
    gravity = float(np.linalg.norm(system.structure.gravity_vector)) or 9.80665
    n_steps = int(np.floor(span / dt + 1e-9))
    node = tip_node(perturbation)
    started = time.perf_counter()
    state = perturbation.to_full(np.zeros(perturbation.size))
    times, outputs, inputs, active = [], [], [], []
    fine_t, fine_states = [0.0], [state]
    status = "completed"
    if observer is not None:
        observer.reset(np.zeros(perturbation.size))
    for k in range(n_steps + 1):
        t_k = k * dt
        q = perturbation.from_full(state)
        y = S_C @ q
        if not (np.all(np.isfinite(q)) and abs(S_signals[V2] @ q) <= speed_limit):
            status = "diverged"
            break
        disturbance = None
        if previewing:
            stages = min(preview_steps, H)
            means = encounter.interval_means(t_k, dt, stages)
            disturbance = np.zeros((H, E_bar.shape[0]))
            disturbance[:stages] = means @ E_bar.T
        try:
            s = feedback @ q if observer is None else observer(q, inputs[-1] if inputs else None)
            if mpc is None:
                u = np.zeros(perturbation.n_inputs)
            elif controller == "rti":
                u = mpc.step(s)
            else:
                u = mpc.step(s, disturbance=disturbance)
        except (np.linalg.LinAlgError, ValueError):
            status = "mpc_failed"
            break
        if not np.all(np.isfinite(u)):
            status = "mpc_failed"
            break
        times.append(t_k)
        outputs.append(y)
        inputs.append(u)
        active.append(bool(mpc is not None and getattr(mpc, "bounds_active", False)))
        if k == n_steps:
            break
        flaps, thrust = perturbation.inputs_to_full(u)

        def rhs(t: float, x: FloatArray, flaps=flaps, thrust=thrust, t_k=t_k) -> FloatArray:
            g, lagged = (None, None) if encounter is None else encounter.at(t_k + t)
            return system.rhs(x, flaps, thrust, gust=g, gust_lagged=lagged)

        samples = dt * np.arange(1, substeps + 1) / substeps
        history = integrate_with(settings, rhs, state, dt, samples, jacobian=linearisation, auto=PLANT_METHOD)
        if not history.success:
            status = "diverged"
            break
        fine_t += list(t_k + history.t)
        fine_states += list(history.y)
        state = history.y_end
    fine = np.array(fine_states)
    fine_q = perturbation.from_full(fine)
    heights, vertical = tip_and_vertical_velocity(perturbation, fine, node)
    t_fine = np.array(fine_t)
    acceleration = np.gradient(vertical, t_fine) if t_fine.size > 1 else np.zeros(1)
    return GustRun(
        t=np.array(times), outputs=np.array(outputs).reshape(-1, S_C.shape[0]),
        inputs=np.array(inputs).reshape(-1, perturbation.n_inputs), t_fine=t_fine, outputs_fine=fine_q @ S_C.T,
        signals_fine=fine_q @ S_signals.T,
        pitch_fine=(fine_q @ S_C[PSI1] if tuple(perturbation.output_names[:PSI1 + 1]) == OUTPUT_NAMES[:PSI1 + 1]
                    else np.full(t_fine.shape, np.nan)),
        tip_deflection_m=heights - heights[0], load_factor=1.0 + acceleration / gravity, status=status,
        controller=controller, wall_time_s=time.perf_counter() - started,
        bounds_active=None if bounds is None or controller in ("open", "rti") else np.array(active, dtype=bool),
        estimation=None if observer is None else observer.summary(),
    )


# ---------------------------------------------------------------------------------------------- campaign
@dataclass(frozen=True)
class GustPoint:
    """One run of the campaign: ``controller``, ``gust`` and ``preview``."""

    controller: str
    gust: GustSpec
    preview: bool = False
    noise_seed: int | None = None
    """Sensor-noise seed of an estimated-feedback run (None: full-state feedback)."""

    def tokens(self) -> list[str]:
        """Point tokens appended to the sweep overrides (stripped by :func:`split_gust_tokens`)."""
        values = {"controller": self.controller, "kind": self.gust.kind, "H_m": self.gust.H_m,
                  "amplitude_m_s": self.gust.amplitude_m_s, "seed": self.gust.seed, "preview": int(self.preview),
                  "noise_seed": self.noise_seed}
        return [f"{POINT_PREFIX}{name}={value}" for name, value in values.items() if value is not None]


def split_gust_tokens(overrides: Sequence[str]) -> tuple[list[str], GustPoint, str]:
    """(config overrides, point, rom.h5 digest) of a sweep point's override list."""
    config_overrides, fields = [], {}
    for item in overrides:
        if item.startswith(POINT_PREFIX):
            name, _, value = item[len(POINT_PREFIX) :].partition("=")
            fields[name] = value
        else:
            config_overrides.append(item)
    spec = GustSpec(fields["kind"], float(fields["H_m"]) if "H_m" in fields else None,
                    float(fields["amplitude_m_s"]) if "amplitude_m_s" in fields else None,
                    int(fields["seed"]) if "seed" in fields else None)
    noise_seed = int(fields["noise_seed"]) if "noise_seed" in fields else None
    return (config_overrides, GustPoint(fields["controller"], spec, fields.get("preview") == "1", noise_seed),
            fields.get("rom", ""))


def gust_points(gusts: GustsConfig, controllers: Sequence[str], preview: bool) -> list[GustPoint]:
    """Every campaign gust x controller (the open loop first, it is every alleviation ratio's reference), each MPC
    without preview and, with ``preview``, with it (:data:`PREVIEW_CONTROLLERS`)."""
    names = ["open", *[name for name in controllers if name != "open"]]
    points = []
    for spec in campaign_gusts(gusts):
        for name in names:
            points.append(GustPoint(name, spec, False))
            if preview and name in PREVIEW_CONTROLLERS:
                points.append(GustPoint(name, spec, True))
    return points


def parse_gust_controllers(text: str) -> list[str]:
    """'open,linear' -> ['open', 'linear'] (validated; order kept)."""
    names = list(dict.fromkeys(name.strip() for name in text.split(",") if name.strip()))
    unknown = [name for name in names if name not in CONTROLLERS]
    if not names or unknown:
        raise ConfigError("--controllers", f"unknown controller(s) {unknown or [text]}",
                          f"use a comma list of {', '.join(CONTROLLERS)}")
    return names


def check_gusts(gusts: GustsConfig, control: ControlConfig) -> None:
    """Cross-field checks of the `gusts` section; ConfigError naming the field."""
    if not gusts.gradients_m and not gusts.turbulence_seeds:
        raise ConfigError("gusts.gradients_m", "no discrete gust and no turbulence seed",
                          "give gradients_m or turbulence_seeds")
    if gusts.duration_s < 3 * control.dt_s:
        raise ConfigError("gusts.duration_s", f"{gusts.duration_s:g} s is fewer than 3 control intervals",
                          f"use at least {3 * control.dt_s:g} s")
    if gusts.sample_dt_s > control.dt_s:
        raise ConfigError("gusts.sample_dt_s", "coarser than the control interval", f"use at most {control.dt_s:g} s")


@dataclass(frozen=True, eq=False)
class GustCase:
    """What every run shares: the perturbation model at trim, the MPC's ROM, the strip geometry on the trim path,
    the gust input matrix S_E (N_q, 6 Ns), the config sections."""

    perturbation: PerturbationModel
    rom: QuadraticROM
    geometry: StripGeometry
    S_E: FloatArray
    control: ControlConfig
    gusts: GustsConfig
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    rti_basis: QuadraticROM | None = None
    saturation: bool = True
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    """Output feedback (a point with a noise seed): the `sensors` section."""

    @classmethod
    def build(cls, perturbation: PerturbationModel, rom: QuadraticROM, control: ControlConfig, gusts: GustsConfig,
              integrator: IntegratorConfig | None = None, rti_basis: QuadraticROM | None = None,
              sensors: SensorsConfig | None = None) -> GustCase:
        from vfapipe.aero.gusts import strip_geometry

        return cls(perturbation, rom, strip_geometry(perturbation.system, perturbation.trim.state),
                   perturbation.gust_input_matrix(kussner=gusts.aerodynamics == "kussner"), control, gusts,
                   integrator or IntegratorConfig(), rti_basis, sensors=sensors or SensorsConfig())

    @functools.cached_property
    def process_noise(self) -> FloatArray | None:
        """The estimators' added turbulence process noise (Ns, Ns), or None (`control.estimator_process_noise_model`)."""
        from vfapipe.campaigns.output_feedback import rom_turbulence_process_noise, uses_turbulence_noise

        if not uses_turbulence_noise(self.control, "gust"):
            return None
        return rom_turbulence_process_noise(self.perturbation, self.rom, self.gusts, self.control.dt_s, self.S_E)

    def observer(self, point: GustPoint) -> EstimatedFeedback | None:
        """The estimated-state feedback of a point with a noise seed (None: full-state feedback)."""
        from vfapipe.campaigns.output_feedback import observer_for

        if point.noise_seed is None:
            return None
        return observer_for(self.perturbation, self.rom, self.control, self.sensors, point.noise_seed,
                            self.process_noise)

    @property
    def preview_steps(self) -> int:
        return self.control.horizon_steps if self.gusts.preview_steps is None else self.gusts.preview_steps

    def encounter(self, spec: GustSpec) -> GustEncounter:
        return encounter_from_config(self.gusts, spec, self.geometry)

    def run(self, point: GustPoint) -> GustRun:
        bounds = campaign_bounds(self.control, self.perturbation.input_names) if self.saturation else None
        E_bar = preview_matrix(self.rom, self.S_E, self.control.dt_s) if point.preview else None
        return gust_closed_loop(
            self.perturbation, self.rom, self.encounter(point.gust), point.controller, self.control, bounds,
            self.preview_steps if point.preview else 0, E_bar, self.integrator, self.rti_basis,
            duration=self.gusts.duration_s, observer=self.observer(point),
        )


def trim_root_moment_kNm(perturbation: PerturbationModel) -> float:
    """M2 at trim [kNm]: the root-moment row of S_C applied to the trim strains (m = φ2m q2 is linear in q2)."""
    rows = perturbation.signals_matrix()
    q2 = np.asarray(perturbation.trim.state, dtype=float)[perturbation.system.structure.layout.q2]
    return float(rows[M2, perturbation.q2] @ q2)


def run_record(run: GustRun, point: GustPoint, validity: AeroValidity, trim_moment_kNm: float) -> dict[str, Any]:
    """JSON-able record of one run (the per-point cache content): metrics and the histories."""
    moment = run.signals_fine[:, M2]
    finite = np.isfinite(moment)
    incremental = float(np.max(np.abs(moment[finite]))) if finite.any() else None
    peak = float(np.max(np.abs(trim_moment_kNm + moment[finite]))) if finite.any() else None
    increment_n = run.load_factor - 1.0
    k_n = int(np.argmax(np.abs(increment_n))) if increment_n.size else 0
    check = validity.check(run.inputs[None], run.outputs[None])
    return {
        "controller": point.controller,
        "gust": point.gust.record(),
        "preview": point.preview,
        "status": run.status,
        "peak_root_moment_kNm": peak,
        "incremental_root_moment_kNm": incremental,
        "trim_root_moment_kNm": trim_moment_kNm,
        "peak_tip_deflection_m": float(np.max(np.abs(run.tip_deflection_m))),
        "peak_load_factor": float(run.load_factor[k_n]) if increment_n.size else 1.0,
        "peak_pitch_deg": float(np.degrees(np.max(np.abs(run.pitch_fine)))),
        "bounds_reached": None if run.bounds_active is None else bool(run.bounds_active.any()),
        "validity": {"outside": check["outside"][0], "peak_flap_deg": check["peak_flap_deg"][0],
                     "min_speed_fraction": check["min_speed_fraction"][0]},
        "wall_time_s": run.wall_time_s,
        "t": run.t.tolist(), "outputs": run.outputs.tolist(), "inputs": run.inputs.tolist(),
        "t_fine": run.t_fine.tolist(), "M2_fine": moment.tolist(), "tip_deflection_fine": run.tip_deflection_m.tolist(),
        **(run.estimation or {}),
    }


CaseBuilder = Callable[[str, tuple[str, ...], str, str], GustCase]
"""``build_case(config_path, config_overrides, out_dir, rom_digest) -> GustCase`` (from the pipeline)."""


def gust_point(config_path: str, overrides: list[str], out_dir: str, build_case: CaseBuilder) -> dict[str, Any]:
    """Sweep worker: one gust run from a config path and its override list with point tokens."""
    from threadpoolctl import threadpool_limits

    config_overrides, point, rom_digest = split_gust_tokens(overrides)
    with threadpool_limits(1, "blas"):
        case = build_case(config_path, tuple(config_overrides), out_dir, rom_digest)
        run = case.run(point)
        validity = AeroValidity.of(case.perturbation, case.control.validity_flap_deg,
                                   case.control.validity_min_speed_ratio)
        record = run_record(run, point, validity, trim_root_moment_kNm(case.perturbation))
    sys.stderr.write(f"gust {' '.join(point.tokens())}: {run.status}, {run.wall_time_s:.0f} s\n")
    return record


def run_gust_points(
    config_path: str | Path, overrides: Sequence[str], out_dir: Path, points: Sequence[GustPoint], sweep_dir: Path,
    build_case: CaseBuilder, n_jobs: int = 2, backend: str | None = None, force: bool = False, log: Log = print,
    code: str | None = None,
) -> tuple[list[dict[str, Any]], int]:
    """Records of every point (cached ones read back, the others run in parallel) and the number computed: the
    closed-loop sweep machinery (:func:`~vfapipe.campaigns.mpc_campaigns.run_points`) with :func:`gust_point`."""
    return run_points(config_path, overrides, out_dir, points, sweep_dir, build_case, n_jobs, backend, force, log,
                      code=code, point_worker=gust_point, label="gust")


def _gust_key(gust: dict[str, Any]) -> tuple:
    return (gust["kind"], gust["H_m"], gust["amplitude_m_s"], gust["seed"])


def alleviation_ratios(records: Sequence[dict[str, Any]]) -> list[float | None]:
    """1 − incremental closed / incremental open root moment for every record (None for the open loop itself, a
    run without a completed open-loop reference, or a failed run)."""
    reference = {_gust_key(r["gust"]): r for r in records if r["controller"] == "open" and r["status"] == "completed"}
    ratios: list[float | None] = []
    for record in records:
        open_run = reference.get(_gust_key(record["gust"]))
        if (record["controller"] == "open" or open_run is None or record["status"] != "completed"
                or not open_run["incremental_root_moment_kNm"]):
            ratios.append(None)
            continue
        ratios.append(1.0 - record["incremental_root_moment_kNm"] / open_run["incremental_root_moment_kNm"])
    return ratios


SUMMARY_FIELDS = ("controller", "gust", "preview", "status", "peak_root_moment_kNm", "incremental_root_moment_kNm",
                  "peak_tip_deflection_m", "peak_load_factor", "peak_pitch_deg", "alleviation_ratio",
                  "bounds_reached", "validity")


def gust_artefact(case: GustCase, records: Sequence[dict[str, Any]]) -> tuple[dict, dict[str, Any]]:
    """(datasets, attrs) of ``closed_loop/gust.h5``: per run the M2 and tip-deflection histories (plant samples,
    NaN after a failure) and the summary rows of the `vfa gust` JSON contract."""
    from vfapipe.io.artefacts import Dataset

    ratios = alleviation_ratios(records)
    runs = [{**{key: record.get(key) for key in SUMMARY_FIELDS if key != "alleviation_ratio"},
             "alleviation_ratio": ratio} for record, ratio in zip(records, ratios, strict=True)]
    n_fine = max(len(r["t_fine"]) for r in records)
    moment = np.full((len(records), n_fine), np.nan)
    tip = np.full((len(records), n_fine), np.nan)
    for k, record in enumerate(records):
        moment[k, : len(record["M2_fine"])] = record["M2_fine"]
        tip[k, : len(record["tip_deflection_fine"])] = record["tip_deflection_fine"]
    dt_fine = case.control.dt_s / SUBSTEPS
    datasets = {
        "t": Dataset(dt_fine * np.arange(n_fine), "s", "(F,) plant sample times"),
        "M2": Dataset(moment, "kNm", "(R, F) root bending moment increment of every run (runs in attrs order)"),
        "tip_deflection": Dataset(tip, "m", "(R, F) body-axes vertical tip deflection relative to trim"),
    }
    attrs = {
        "runs": runs,
        "aerodynamics": case.gusts.aerodynamics,
        "kussner": case.gusts.kussner,
        "preview_steps": case.preview_steps,
        "saturation": case.saturation,
        "rom_size": int(case.rom.A_r.shape[0]),
        "wall_time_s": [r["wall_time_s"] for r in records],
    }
    return datasets, attrs
