"""Closed-loop MPC campaigns of seed Section IV.C.2 as cached, parallel sweeps: the q11(0) disturbance campaign
(Figs. 9–10) and the (v2, M2) stability-region sweep (Fig. 11).

Every full-order closed-loop run (:func:`~vfapipe.campaigns.closed_loop.closed_loop`, 363-state nonlinear plant,
~1 min per 25-s run) is one point of :func:`vfapipe.trim.sweep.run_sweep`. A point's override list is the user's
``--set`` overrides followed by point tokens ``@name=value`` (:class:`ClosedLoopPoint`: controller and initial
condition, plus the content digest of ``rom.h5``), so the per-point JSON cache key changes with any of them and a
killed campaign resumes where it stopped. The tokens are stripped before the config is loaded.

Units of the records: t [s]; outputs (T, n_y) in the units of the configured `outputs` (the seed's Table 3 for
configs/flying_wing.yaml); signals (T, 2) v2 [m/s], M2 [kNm]; inputs (T, n_u) in channel units (rad for flap
channels, N per engine for thrust channels), increments w.r.t. trim.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfapipe.campaigns.closed_loop import (
    M2,
    V2,
    VELOCITY_PER_Q11,
    ClosedLoopResult,
    closed_loop,
    combined_initial_condition,
    is_stable,
    linear_closed_loop,
    phugoid_initial_condition,
)
from vfapipe.campaigns.controllers import builtin_controllers
from vfapipe.campaigns.output_feedback import monte_carlo_seeds, observer_for
from vfapipe.campaigns.validity import (
    AeroValidity,
    finite_or_none,
    max_stable_amplitude,
    stable_outside_message,
)
from vfapipe.config.errors import ConfigError
from vfapipe.config.schema import ControlConfig, IntegratorConfig, ModelConfig, SensorsConfig
from vfapipe.control.constraints import InputBounds
from vfapipe.control.mpc import MPCWeights
from vfapipe.io.artefacts import Dataset
from vfapipe.rom.quadratic import QuadraticROM
from vfapipe.trim.perturbation import PerturbationModel

FloatArray = NDArray[np.float64]
Log = Callable[[str], None]

CONTROLLERS = builtin_controllers("disturbance")
"""Built-in controllers of the disturbance campaigns (from the one registry,
:data:`vfapipe.campaigns.controllers.CONTROLLERS`); ``module:factory`` entries are accepted too."""
LINEAR_SYSTEM = "linear_system"
"""Label of the reference run: linear plant (S_A, S_B) under the linear MPC (seed Figs. 9–10 normalisation)."""
POINT_PREFIX = "@"
POINT_UNRELATED_SECTIONS = ("name", "description", "paper")
"""Config sections no closed-loop run depends on (:func:`closed_loop_point_key`)."""
NOISY_SETTLED_FRACTION = 0.1
"""``settled_fraction`` of :func:`~vfapipe.campaigns.closed_loop.is_stable` for runs on estimated states: sensor
noise keeps |v2| at the noise level (~0.02 m/s with the default sensors), so a run whose last-quarter peak |v2|
is below 10 % of its peak counts as regulated (comparing quarters at the noise level would be a coin toss)."""
RESPONSE_OUTPUTS = ("v2", "v3", "psi1", "M2")  # seed Fig. 9 (velocities and pitch at the centre, root moment)
LONGITUDINAL_INPUTS = ("delta_s", "delta_d", "F_s", "F_d")  # seed Fig. 10


# ---------------------------------------------------------------------------------------------- configuration
PAPER_OUTPUTS = 10
PAPER_INPUTS = 6
"""The layout the seed's weights are for: the 10 outputs of Table 3 and the 6 channels of Table 2."""

DEFAULT_OUTPUT_SCALES = {"linear_velocity": 1.0, "angular_velocity": 0.1, "attitude": 0.1, "strain": 1e-3}
"""Bryson scales of outputs not listed in `control.output_scales`, by quantity (m/s, rad/s, rad, -)."""
DEFAULT_FLAP_SCALE = float(np.radians(10.0))
"""Bryson scale of a flap channel not listed in `control.input_scales` [rad]."""


def weight_layout(cfg: ModelConfig) -> tuple[list[str], list[str], list[str], list[str]]:
    """(output names, output quantities, input names, input units) of a config, without a mesh."""
    from vfapipe.trim.outputs import DEFAULT_OUTPUTS

    outputs = cfg.outputs or list(DEFAULT_OUTPUTS)
    return ([o.name for o in outputs], [o.quantity for o in outputs], list(cfg.inputs),
            [channel.unit for channel in cfg.inputs.values()])


def check_weights(cfg: ModelConfig) -> None:
    """The `inputs` and `control.weights` fit the case: at least one channel; 'paper' only for 6 channels x 10
    outputs; Bryson scales for every output and channel without a default; explicit diagonals of the right
    lengths. Raises ConfigError naming the field."""
    names, quantities, inputs, units = weight_layout(cfg)
    if not inputs:
        raise ConfigError("inputs", "the case has no input channels, and a controller needs at least one",
                          "define channels under `inputs` (flaps and engines they drive)")
    control = cfg.control
    if control.weights == "paper":
        if (len(names), len(inputs)) != (PAPER_OUTPUTS, PAPER_INPUTS):
            raise ConfigError("control.weights", f"'paper' weights are the seed's for 6 channels x 10 outputs, the case "
                              f"has {len(inputs)} channels x {len(names)} outputs",
                              "use bryson (with control.output_scales / control.input_scales) or explicit diagonals")
    elif control.weights == "bryson":
        for field, known, given, needed in (
            ("control.output_scales", names, control.output_scales,
             [n for n, q in zip(names, quantities, strict=True) if q not in DEFAULT_OUTPUT_SCALES]),
            ("control.input_scales", inputs, control.input_scales,
             [n for n, u in zip(inputs, units, strict=True) if u != "rad"]),
        ):
            unknown = sorted(set(given) - set(known))
            if unknown:
                raise ConfigError(field, f"unknown name(s) {unknown}", f"use names of {', '.join(known)}")
            missing = [n for n in needed if n not in given]
            if missing:
                raise ConfigError(field, f"Bryson's rule needs a scale for {missing} (no default for their kind)",
                                  "give the largest acceptable deviation of each")
    else:
        for diagonal, size in (("W1", len(names)), ("W4", len(names)), ("W2", len(inputs)), ("W3", len(inputs))):
            values = getattr(control.weights, diagonal)
            if len(values) != size:
                what = "outputs" if diagonal in ("W1", "W4") else "input channels"
                raise ConfigError(f"control.weights.{diagonal}", f"{len(values)} values for {size} {what}",
                                  f"give one value per entry of `{'outputs' if what == 'outputs' else 'inputs'}`")


def mpc_weights(control: ControlConfig, output_names: Sequence[str] | None = None,
                input_names: Sequence[str] | None = None, output_quantities: Sequence[str] | None = None,
                input_units: Sequence[str] | None = None) -> MPCWeights:
    """Weights of eq. (21a) from the config: the seed's (:meth:`MPCWeights.paper`), Bryson's rule (W1 = diag
    1/y_max², W2 = W3 = diag 1/u_max², W4 = 10 W1; scales from `control.output_scales` / `input_scales`, else the
    defaults by output quantity and channel unit) or explicit diagonals, for the given outputs and channels
    (checked by :func:`check_weights` first)."""
    if control.weights == "paper":
        if output_names is not None and (len(output_names), len(input_names or ())) != (PAPER_OUTPUTS, PAPER_INPUTS):
            raise ConfigError("control.weights", f"'paper' weights are for 6 channels x 10 outputs, got "
                              f"{len(input_names or ())} x {len(output_names)}", "use bryson or explicit diagonals")
        return MPCWeights.paper()
    if control.weights == "bryson":
        if output_names is None or input_names is None:
            raise ValueError("Bryson weights need the output and input names")
        quantities = output_quantities or ["linear_velocity"] * len(output_names)
        units = input_units or ["rad"] * len(input_names)
        y_max = [control.output_scales.get(n, DEFAULT_OUTPUT_SCALES.get(q, 1.0))
                 for n, q in zip(output_names, quantities, strict=True)]
        u_max = [control.input_scales.get(n, DEFAULT_FLAP_SCALE if u == "rad" else 1.0)
                 for n, u in zip(input_names, units, strict=True)]
        return MPCWeights.bryson(y_max, u_max)
    w = control.weights
    return MPCWeights(W1=np.diag(w.W1), W2=np.diag(w.W2), W3=np.diag(w.W3), W4=np.diag(w.W4))


def input_bounds(control: ControlConfig, input_names: Sequence[str]) -> InputBounds | None:
    """Box constraints of the MPC from `control.input_bounds` / `control.rate_bounds` (rates per second times
    dt_s: bounds per control interval); None when both are empty (the seed's unconstrained MPC)."""
    if not control.input_bounds and not control.rate_bounds:
        return None
    bounds = InputBounds.unbounded(len(input_names))
    for k, name in enumerate(input_names):
        if name in control.input_bounds:
            bounds.lower[k], bounds.upper[k] = control.input_bounds[name].lower, control.input_bounds[name].upper
        if name in control.rate_bounds:
            bounds.rate_lower[k], bounds.rate_upper[k] = -control.rate_bounds[name] * control.dt_s, (
                control.rate_bounds[name] * control.dt_s
            )
    return bounds


def check_control(cfg: ModelConfig, amplitudes: str) -> None:
    """Cross-field checks of the `control` section for a campaign over ``amplitudes`` (a ControlConfig list
    field name); raises ConfigError naming the field."""
    control = cfg.control
    sizes = sorted(spec.size for spec in cfg.reduction.roms)
    if control.rom_size not in sizes:
        raise ConfigError(
            "control.rom_size",
            f"no ROM of size {control.rom_size} is built (reduction.roms has sizes {sizes})",
            f"use one of {sizes} or add a RomSpec of that size to reduction.roms",
        )
    if round(control.duration_s / control.dt_s) < 3:
        raise ConfigError(
            "control.duration_s",
            f"{control.duration_s:g} s is fewer than 3 control intervals of {control.dt_s:g} s",
            f"use at least {3 * control.dt_s:g} s (the stability criterion compares quarters of the run)",
        )
    if not getattr(control, amplitudes):
        raise ConfigError(f"control.{amplitudes}", "the list is empty", "give at least one amplitude")
    check_weights(cfg)
    for field in ("input_bounds", "rate_bounds"):
        unknown = sorted(set(getattr(control, field)) - set(cfg.inputs))
        if unknown:
            raise ConfigError(f"control.{field}", f"unknown input channel(s) {unknown}",
                              f"use channels of `inputs`: {', '.join(cfg.inputs)}")


def check_rti(cfg: ModelConfig) -> None:
    """`control.rti_basis_size` must be a built ROM (the "rti" controller's basis); raises ConfigError."""
    sizes = sorted(spec.size for spec in cfg.reduction.roms)
    if cfg.control.rti_basis_size not in sizes:
        raise ConfigError(
            "control.rti_basis_size",
            f"no ROM of size {cfg.control.rti_basis_size} is built (reduction.roms has sizes {sizes})",
            f"use one of {sizes} or add a RomSpec of that size to reduction.roms",
        )


def parse_controllers(text: str) -> list[str]:
    """'nonlinear,linear' -> ['nonlinear', 'linear'] (validated, order kept, duplicates removed; ``module:factory``
    entries allowed, :func:`vfapipe.campaigns.controllers.parse_controllers`)."""
    from vfapipe.campaigns.controllers import parse_controllers as parse

    return parse(text, "disturbance")


# ---------------------------------------------------------------------------------------------- sweep points
@dataclass(frozen=True)
class ClosedLoopPoint:
    """One closed-loop run: ``controller`` and the initial condition, either the phugoid amplitude ``q11``
    (Figs. 9–10) or the combined v2(0) [m/s], M2(0) [kNm] (Fig. 11) of
    :func:`~vfapipe.campaigns.closed_loop.combined_initial_condition`."""

    controller: str
    q11: float | None = None
    v2_m_s: float | None = None
    M2_kNm: float | None = None
    seed: int | None = None
    """Noise seed of an estimated-feedback run (None: full-state feedback)."""

    def tokens(self) -> list[str]:
        """Point tokens appended to the sweep overrides (stripped by :func:`split_point_tokens`)."""
        values = {"controller": self.controller, "q11": self.q11, "v2_m_s": self.v2_m_s, "M2_kNm": self.M2_kNm,
                  "seed": self.seed}
        return [f"{POINT_PREFIX}{name}={value}" for name, value in values.items() if value is not None]

    def initial_state(
        self, perturbation: PerturbationModel, S_A: FloatArray, velocity_per_q11: float = VELOCITY_PER_Q11
    ) -> FloatArray:
        """Perturbation state q0 (N_q,) of this point ([U15]); v2(0) = ``velocity_per_q11`` q11 for a q11 point."""
        if self.q11 is not None:
            return phugoid_initial_condition(perturbation, S_A, self.q11, velocity_per_q11)
        return combined_initial_condition(perturbation, S_A, float(self.v2_m_s or 0.0), float(self.M2_kNm or 0.0))


def check_initial_conditions(perturbation: PerturbationModel, S_A: FloatArray,
                             points: Sequence[ClosedLoopPoint], velocity_per_q11: float = VELOCITY_PER_Q11) -> None:
    """The aircraft has the modes the campaign's disturbances are built from (a phugoid; for the Fig. 11 grid a
    symmetric elastic mode); raises ConfigError naming the amplitude list otherwise (checked before any run)."""
    kinds = {point.q11 is not None: point for point in points}
    for is_q11, point in kinds.items():
        try:
            point.initial_state(perturbation, S_A, velocity_per_q11)
        except (ValueError, np.linalg.LinAlgError) as error:
            field = "control.q11_amplitudes" if is_q11 else "control.M2_amplitudes_kNm"
            raise ConfigError(field, f"the disturbance cannot be built for this aircraft: {error}",
                              "the campaign needs an oscillatory phugoid (and a symmetric elastic mode for the "
                              "v2 x M2 grid)") from None


def split_point_tokens(overrides: Sequence[str]) -> tuple[list[str], ClosedLoopPoint, str]:
    """(config overrides, point, rom.h5 content digest) of a sweep point's override list."""
    config_overrides, fields = [], {}
    for item in overrides:
        if not item.startswith(POINT_PREFIX):
            config_overrides.append(item)
            continue
        name, _, value = item[len(POINT_PREFIX) :].partition("=")
        fields[name] = value
    controller = fields.pop("controller")
    numbers = {name: float(value) for name, value in fields.items() if name in ("q11", "v2_m_s", "M2_kNm")}
    seed = int(fields["seed"]) if "seed" in fields else None
    return config_overrides, ClosedLoopPoint(controller, **numbers, seed=seed), fields.get("rom", "")


def monte_carlo_points(points: Sequence[ClosedLoopPoint], control: ControlConfig, sensors: SensorsConfig
                       ) -> list[ClosedLoopPoint]:
    """With `control.feedback: estimated`, every point once per noise seed (seed-major: the first len(points)
    are the first seed's), then the full-state references (seed None); else ``points`` unchanged."""
    if control.feedback != "estimated":
        return list(points)
    seeds = monte_carlo_seeds(control, sensors)
    return [dataclasses.replace(point, seed=seed) for seed in seeds for point in points] + list(points)


def disturbance_points(control: ControlConfig, controllers: Sequence[str]) -> list[ClosedLoopPoint]:
    """Figs. 9–10: every q11(0) amplitude x controller (controller-major order)."""
    return [ClosedLoopPoint(name, q11=q11) for name in controllers for q11 in control.q11_amplitudes]


def stability_points(control: ControlConfig, controllers: Sequence[str]) -> list[ClosedLoopPoint]:
    """Fig. 11: the (M2 row, v2 column) grid x controller (controller-major, then row-major order)."""
    return [
        ClosedLoopPoint(name, v2_m_s=v2, M2_kNm=m2)
        for name in controllers
        for m2 in control.M2_amplitudes_kNm
        for v2 in control.v2_amplitudes_m_s
    ]


# ---------------------------------------------------------------------------------------------- one run
@dataclass(frozen=True, eq=False)
class ClosedLoopCase:
    """What every run of a campaign shares: the perturbation model at trim, the MPC's ROM, the full linear model
    (S_A (N_q, N_q), S_B (N_q, 6), S_C (10, N_q)) and the control settings."""

    perturbation: PerturbationModel
    rom: QuadraticROM
    S_A: FloatArray
    S_B: FloatArray
    S_C: FloatArray
    control: ControlConfig
    integrator: IntegratorConfig = IntegratorConfig()  # the plant integrator: the config's `integrator` section
    rti_basis: QuadraticROM | None = None  # the "rti" controller's ROM (`control.rti_basis_size`; None: ``rom``)
    sensors: SensorsConfig = SensorsConfig()  # output feedback (a point with a seed): the `sensors` section
    process_noise: FloatArray | None = None  # output feedback: the turbulence's process noise (Ns, Ns), or None

    def run(self, point: ClosedLoopPoint) -> ClosedLoopResult:
        """Full nonlinear plant under the point's controller (:func:`closed_loop`)."""
        c = self.control
        q0 = point.initial_state(self.perturbation, self.S_A, c.v2_per_q11_m_s)
        rti = point.controller == "rti"
        return closed_loop(
            self.perturbation, self.rti_basis if rti and self.rti_basis is not None else self.rom, q0,
            point.controller,
            duration=c.duration_s, dt=c.dt_s, H=c.horizon_steps, weights=self.weights, integrator=self.integrator,
            bounds=input_bounds(c, self.perturbation.input_names),
            rti_model=c.rti_model if rti else None, linear_model=(self.S_A, self.S_B, self.S_C),
            observer=None if point.seed is None else observer_for(self.perturbation, self.rom, c, self.sensors,
                                                                  point.seed, self.process_noise),
        )

    @property
    def weights(self) -> MPCWeights:
        """The configured MPC weights (:func:`mpc_weights`) for this case's outputs and channels."""
        p = self.perturbation
        return mpc_weights(self.control, p.output_names, p.input_names, p.output_set.quantities, p.input_units)

    def run_linear_system(self, point: ClosedLoopPoint) -> ClosedLoopResult:
        """Linear plant under the linear MPC from the point's initial condition (:func:`linear_closed_loop`)."""
        c = self.control
        q0 = point.initial_state(self.perturbation, self.S_A, c.v2_per_q11_m_s)
        return linear_closed_loop(
            self.S_A, self.S_B, self.S_C, self.rom, q0, c.duration_s, c.dt_s, c.horizon_steps, self.weights,
            self.perturbation.signals_matrix(),
        )


def run_record(result: ClosedLoopResult) -> dict[str, Any]:
    """JSON-able record of one run (the per-point cache content)."""
    return {
        "controller": result.controller,
        "status": result.status,
        "stable": is_stable(result, NOISY_SETTLED_FRACTION if result.estimation else 1e-3),
        "t": result.t.tolist(),
        "outputs": result.outputs.tolist(),
        "signals": result.signals.tolist(),
        "inputs": result.inputs.tolist(),
        "n_rhs": int(result.n_rhs),
        "bounds_reached": None if result.bounds_active is None else bool(result.bounds_active.any()),
        "n_steps_bounds_active": None if result.bounds_active is None else int(result.bounds_active.sum()),
        "wall_time_s": float(result.wall_time_s),
        **(result.estimation or {}),
    }


CaseBuilder = Callable[[str, tuple[str, ...], str, str], "ClosedLoopCase"]
"""``build_case(config_path, config_overrides, out_dir, rom_digest) -> ClosedLoopCase``: given by the pipeline
(which owns the cached stages) to the sweep workers; picklable (a module-level function)."""


def case_from_artefact(
    perturbation: PerturbationModel,
    rom: QuadraticROM,
    rom_artefact,
    control: ControlConfig,
    integrator: IntegratorConfig | None = None,
    rti_basis: QuadraticROM | None = None,
    sensors: SensorsConfig | None = None,
    process_noise: FloatArray | None = None,
) -> ClosedLoopCase:
    """ClosedLoopCase from the perturbation model, the MPC's ROM and the ``rom.h5`` artefact (full linear
    model S_A, S_B, S_C), with the plant ``integrator`` (default: the `integrator` section's defaults) and the
    "rti" controller's ROM ``rti_basis`` (default: the MPC's ROM); ``sensors`` and the estimators' added
    ``process_noise`` (Ns, Ns) of the output feedback."""
    return ClosedLoopCase(
        perturbation=perturbation,
        rom=rom,
        S_A=rom_artefact["S_A"],
        S_B=rom_artefact["S_B"],
        S_C=rom_artefact["S_C"],
        control=control,
        integrator=integrator or IntegratorConfig(),
        rti_basis=rti_basis,
        sensors=sensors or SensorsConfig(),
        process_noise=process_noise,
    )


def closed_loop_point(
    config_path: str, overrides: list[str], out_dir: str, build_case: CaseBuilder
) -> dict[str, Any]:
    """Sweep worker: one closed-loop run from a config path and its override list with point tokens; the case
    comes from ``build_case`` (cached per process by the pipeline)."""
    from threadpoolctl import threadpool_limits

    config_overrides, point, rom_digest = split_point_tokens(overrides)
    with threadpool_limits(1, "blas"):
        case = build_case(config_path, tuple(config_overrides), out_dir, rom_digest)
        result = case.run(point)
    record = run_record(result)
    sys.stderr.write(
        f"closed loop {' '.join(point.tokens())}: {result.status}, {'stable' if record['stable'] else 'unstable'},"
        f" {result.wall_time_s:.0f} s\n"
    )
    return record


def run_points(
    config_path: str | Path,
    overrides: Sequence[str],
    out_dir: Path,
    points: Sequence[ClosedLoopPoint],
    sweep_dir: Path,
    build_case: CaseBuilder,
    n_jobs: int = 2,
    backend: str | None = None,
    force: bool = False,
    log: Log = print,
    code: str | None = None,
    point_worker: Callable[..., dict[str, Any]] | None = None,
    label: str = "closed loop",
) -> tuple[list[dict[str, Any]], int]:
    """Records of every point (cached ones read back, the others run in parallel) and the number computed.
    ``point_worker`` (default :func:`closed_loop_point`) runs one point as ``worker(overrides, out_dir=...,
    build_case=...)``; ``label`` names the campaign in the log line.

    The point overrides are ``[*overrides, @rom=<rom.h5 content digest>, *point.tokens()]`` (plus
    ``@source=<digest>`` of a user controller's module file); the point keys are :func:`closed_loop_point_key`;
    ``force`` discards the cached records of these points first; ``build_case`` rebuilds the case in the workers;
    ``code``: the campaign's code version in the point keys (default: every source).
    """
    from vfapipe.control.interface import controller_sources
    from vfapipe.io.artefacts import read_content_digest
    from vfapipe.trim.sweep import run_sweep

    rom_token = f"{POINT_PREFIX}rom={read_content_digest(out_dir / 'rom.h5')}"
    sources = controller_sources(sorted({point.controller for point in points}))  # a user controller's code
    point_tokens = [[rom_token, *point.tokens(),
                     *([f"{POINT_PREFIX}source={sources[point.controller]}"] if point.controller in sources else [])]
                    for point in points]
    point_overrides = [[*overrides, *tokens] for tokens in point_tokens]
    keys = closed_loop_point_keys(config_path, overrides, point_tokens, code)
    cached_files = [sweep_dir / f"{key}.json" for key in keys]
    if force:
        for path in cached_files:
            path.unlink(missing_ok=True)
    n_cached = sum(path.exists() for path in cached_files)
    log(f"{label}: {len(points)} runs, {n_cached} cached, {len(points) - n_cached} to compute on {n_jobs} workers")
    worker = functools.partial(point_worker or closed_loop_point, out_dir=str(out_dir), build_case=build_case)
    records = run_sweep(worker, config_path, point_overrides, sweep_dir, n_jobs, backend=backend, keys=keys)
    return records, len(points) - n_cached


def closed_loop_point_keys(config_path: str | Path, overrides: Sequence[str], point_tokens: Sequence[Sequence[str]],
                           code: str | None = None) -> list[str]:
    """Cache keys (16 hex) of closed-loop runs: the loaded config (with ``overrides``) without
    :data:`POINT_UNRELATED_SECTIONS` and without `control.monte_carlo_runs` (a run does not depend on the number
    of seeds, so more seeds reuse the runs of the first ones), each run's tokens (point, upstream digests) and the
    code version (``code``, default every source)."""
    from vfapipe.config.loader import config_section_dict, load_config
    from vfapipe.io.hashing import code_version, stable_hash

    sections = config_section_dict(load_config(config_path, list(overrides)))
    for name in POINT_UNRELATED_SECTIONS:
        sections.pop(name, None)
    sections["control"] = {k: v for k, v in sections["control"].items() if k != "monte_carlo_runs"}
    code = code or code_version()
    return [stable_hash({"sections": sections, "tokens": list(tokens), "code": code})[:16] for tokens in point_tokens]


# ---------------------------------------------------------------------------------------------- assembly
def padded(records: Sequence[dict[str, Any]], name: str, n_samples: int, width: int) -> FloatArray:
    """(len(records), n_samples, width) array of the records' ``name`` histories, NaN after a divergence (and for a
    record without that history, e.g. cached by an older version without "signals")."""
    stacked = np.full((len(records), n_samples, width), np.nan)
    for k, record in enumerate(records):
        values = np.asarray(record.get(name, []), dtype=float).reshape(-1, width)  # absent: all NaN
        stacked[k, : values.shape[0]] = values
    return stacked


def channel_units(input_names: Sequence[str], input_units: Sequence[str] | None = None) -> list[str]:
    """'rad' or 'N' per channel: ``input_units`` when given, else by the seed's naming (F_* thrust channels)."""
    return list(input_units) if input_units is not None else ["N" if n.startswith("F_") else "rad" for n in input_names]


def input_ranges(inputs: FloatArray, input_names: Sequence[str],
                 input_units: Sequence[str] | None = None) -> dict[str, list[float]]:
    """{"delta_s_deg": [min, max], ..., "F_s_N": [min, max], ...} of an (T, n_u) input history (NaN-safe);
    flap channels in deg, thrust channels in N per engine (increments w.r.t. trim)."""
    ranges = {}
    for k, (name, channel_unit) in enumerate(zip(input_names, channel_units(input_names, input_units), strict=True)):
        values = inputs[:, k]
        values = values[np.isfinite(values)]
        scale, unit = (1.0, "N") if channel_unit == "N" else (np.degrees(1.0), "deg")
        ranges[f"{name}_{unit}"] = [float(scale * values.min()), float(scale * values.max())] if values.size else [None, None]
    return ranges


def output_peaks(outputs: FloatArray, names: Sequence[str], units: Sequence[str]) -> dict[str, float | None]:
    """Peak |y| of every output of an (T, n_y) history, keyed ``<name>_<unit>`` (unit '/' as '_': v2_m_s)."""
    peaks = {}
    for k, (name, unit) in enumerate(zip(names, units, strict=True)):
        values = np.abs(outputs[:, k])
        values = values[np.isfinite(values)]
        key = f"{name}_{unit.replace('/', '_')}" if unit else name
        peaks[key] = float(values.max()) if values.size else None
    return peaks


def inputs_at(
    group: Sequence[dict[str, Any]], amplitudes: Sequence[float], amplitude: float, n_samples: int, width: int
) -> FloatArray:
    """(T, width) input history of the run at ``amplitude`` (NaN after a divergence)."""
    return padded([group[list(amplitudes).index(amplitude)]], "inputs", n_samples, width)[0]


def disturbance_artefact(
    case: ClosedLoopCase, controllers: Sequence[str], records: Sequence[dict[str, Any]]
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """(datasets, attrs) of ``closed_loop/disturbance.h5`` from the records in :func:`disturbance_points` order,
    plus the linear-system reference runs (computed here: exact ZOH steps, ~0.1 s each)."""
    control = case.control
    amplitudes = list(control.q11_amplitudes)
    n_samples = int(round(control.duration_s / control.dt_s)) + 1
    input_names = list(case.perturbation.input_names)
    output_names, output_units = list(case.perturbation.output_names), list(case.perturbation.output_units)
    n_y = len(output_names)
    reference = [run_record(case.run_linear_system(ClosedLoopPoint("linear", q11=q11))) for q11 in amplitudes]
    runs = {name: list(records[k * len(amplitudes) : (k + 1) * len(amplitudes)]) for k, name in enumerate(controllers)}
    runs[LINEAR_SYSTEM] = reference
    datasets: dict[str, Dataset] = {
        "t": Dataset(control.dt_s * np.arange(n_samples), "s", "(T,) sample times t_k = k dt"),
        "q11_amplitudes": Dataset(np.array(amplitudes), "", f"(A,) phugoid amplitudes q11(0); v2(0) = {control.v2_per_q11_m_s:g} q11(0) m/s"),
    }
    summary: dict[str, list[dict[str, Any]]] = {}
    for name, group in runs.items():
        outputs = padded(group, "outputs", n_samples, n_y)
        inputs = padded(group, "inputs", n_samples, len(input_names))
        doc = "linear plant + linear MPC" if name == LINEAR_SYSTEM else f"full nonlinear plant, {name} controller"
        datasets[f"{name}/outputs"] = Dataset(outputs, "output units", f"(A, T, n_y) outputs, {doc}; NaN after divergence")
        datasets[f"{name}/signals"] = Dataset(padded(group, "signals", n_samples, 2), "m/s | kNm",
                                              f"(A, T, 2) v2, M2, {doc}")
        datasets[f"{name}/inputs"] = Dataset(inputs, "channel units", f"(A, T, n_u) input increments (rad, N), {doc}")
        datasets[f"{name}/stable"] = Dataset(np.array([r["stable"] for r in group]), "", "(A,) is_stable of each run")
        scale = np.array([np.degrees(1.0) if unit == "rad" else 1.0 for unit in case.perturbation.input_units])
        datasets[f"{name}/input_peaks"] = Dataset(
            scale * np.nanmax(np.abs(inputs), axis=1), "deg | N", "(A, 6) peak |input|: deg for flaps, N for thrust"
        )
        summary[name] = [
            {
                "q11": q11,
                "v2_0_m_s": float(record["signals"][0][V2]) if record.get("signals") else None,
                "status": record["status"],
                "stable": bool(record["stable"]),
                "final_time_s": float(record["t"][-1]) if record["t"] else 0.0,
                "bounds_reached": record.get("bounds_reached"),
                **input_ranges(inputs[k], input_names, case.perturbation.input_units),
                "peak_abs": output_peaks(outputs[k], output_names, output_units),
            }
            for k, (q11, record) in enumerate(zip(amplitudes, group, strict=True))
        ]
    stable_by_controller = {name: [bool(r["stable"]) for r in group] for name, group in runs.items()}
    validity = AeroValidity.of(case.perturbation, control.validity_flap_deg, control.validity_min_speed_ratio)
    checks = {
        name: validity.check(padded(group, "inputs", n_samples, len(input_names)),
                             padded(group, "signals", n_samples, 2))
        for name, group in runs.items()
    }
    for name in controllers:
        message = stable_outside_message("disturbance", name, stable_by_controller[name], checks[name]["outside"],
                                         validity)
        if message:
            warnings.warn(message, stacklevel=2)
    attrs = {
        "controllers": list(runs),
        "max_stable_q11": {name: max_stable_amplitude(amplitudes, flags) for name, flags in stable_by_controller.items()},
        "max_stable_q11_within_validity": {
            name: max_stable_amplitude(amplitudes, [f and not o for f, o in zip(flags, checks[name]["outside"],
                                                                                 strict=True)])
            for name, flags in stable_by_controller.items()
        },
        "validity": {"limits": validity.limits(), **checks},
        "input_ranges_at_q11_1": {
            name: input_ranges(inputs_at(group, amplitudes, 1.0, n_samples, len(input_names)), input_names,
                               case.perturbation.input_units)
            if 1.0 in amplitudes else None
            for name, group in runs.items()
        },
        "output_names": output_names,
        "output_units": output_units,
        "input_names": input_names,
        "status": {name: [r["status"] for r in group] for name, group in runs.items()},
        "summary": summary,
        "wall_time_s": {name: [r["wall_time_s"] for r in group] for name, group in runs.items()},
    }
    return datasets, attrs


def largest_stable_v2(stable: NDArray[np.bool_], v2_amplitudes: Sequence[float]) -> list[float | None]:
    """Per M2 row of the (n_M2, n_v2) stable map: the largest grid v2(0) whose run is stable (None: none)."""
    values = np.asarray(v2_amplitudes, dtype=float)
    return [float(values[row].max()) if row.any() else None for row in np.asarray(stable, dtype=bool)]


def grid_cell_areas(v2_grid: Sequence[float], m2_grid: Sequence[float]) -> FloatArray:
    """(n_M2, n_v2) area of each grid point's cell on the rectangle spanned by the grid: the product of the
    half-distances to the neighbouring grid values along each axis (the trapezoidal-rule weights; equal
    weights for a uniform grid; a single value gets weight 1), so that the stable area fraction is
    Σ w·stable / Σ w."""

    def widths(values: Sequence[float]) -> FloatArray:
        x = np.sort(np.asarray(values, dtype=float))
        if x.size == 1:
            return np.ones(1)
        edges = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
        ordered = np.diff(edges)
        result = np.empty_like(ordered)
        result[np.argsort(np.asarray(values, dtype=float))] = ordered
        return result

    return np.outer(widths(m2_grid), widths(v2_grid))


def area_ratio(fractions: dict[str, float], name: str, reference: str) -> float | None:
    """Stable-area fraction of controller ``name`` over that of ``reference`` (None when either was not run or the
    reference has no stable area)."""
    if name not in fractions or reference not in fractions or fractions[reference] <= 0:
        return None
    return fractions[name] / fractions[reference]


def boundary_bracketed(stable: NDArray[np.bool_]) -> bool:
    """Whether a (n_M2, n_v2) stable map brackets its stability boundary: it has stable points, and its largest
    v2 column and largest M2 row (grids ascending) are not entirely stable."""
    return bool(stable.any() and not stable[:, -1].all() and not stable[-1, :].all())


def stability_artefact(
    control: ControlConfig, controllers: Sequence[str], records: Sequence[dict[str, Any]], input_names: Sequence[str],
    validity: AeroValidity | None = None, input_units: Sequence[str] | None = None,
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """(datasets, attrs) of ``closed_loop/stability_regions.h5`` from the records in :func:`stability_points`
    order: stable maps (n_M2, n_v2) per controller, v2 and M2 histories, peak |flap| [deg] and |thrust| [N]
    commands, and the largest stable v2 per row. With ``validity``, the (n_M2, n_v2) maps of runs outside the
    aerodynamic model's validity and the stable area fraction of the runs inside it (``validity`` attrs)."""
    v2_grid, m2_grid = list(control.v2_amplitudes_m_s), list(control.M2_amplitudes_kNm)
    shape = (len(m2_grid), len(v2_grid))
    n_points = shape[0] * shape[1]
    n_samples = int(round(control.duration_s / control.dt_s)) + 1
    datasets: dict[str, Dataset] = {
        "t": Dataset(control.dt_s * np.arange(n_samples), "s", "(T,) sample times"),
        "v2_amplitudes_m_s": Dataset(np.array(v2_grid), "m/s", "(n_v2,) initial forward-velocity changes v2(0)"),
        "M2_amplitudes_kNm": Dataset(np.array(m2_grid), "kNm", "(n_M2,) initial root-bending-moment changes M2(0)"),
    }
    units = channel_units(input_names, input_units)
    flap_channels = [k for k, unit in enumerate(units) if unit == "rad"]
    thrust_channels = [k for k, unit in enumerate(units) if unit == "N"]
    stable_maps, status_maps, boundaries, flap_peaks, thrust_peaks, bounds_maps = {}, {}, {}, {}, {}, {}
    validity_maps: dict[str, dict[str, list]] = {}
    for k, name in enumerate(controllers):
        group = records[k * n_points : (k + 1) * n_points]
        outputs = padded(group, "signals", n_samples, 2)
        stable = np.array([r["stable"] for r in group], dtype=bool).reshape(shape)
        datasets[f"{name}/stable"] = Dataset(stable, "", "(n_M2, n_v2) is_stable of each run (Fig. 11)")
        datasets[f"{name}/v2"] = Dataset(outputs[:, :, V2].reshape(*shape, n_samples), "m/s", "(n_M2, n_v2, T) v2")
        datasets[f"{name}/M2"] = Dataset(outputs[:, :, M2].reshape(*shape, n_samples), "kNm", "(n_M2, n_v2, T) M2")
        inputs = np.abs(padded(group, "inputs", n_samples, len(input_names)))
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: a run that failed at t = 0
            flap_peak = np.degrees(np.nanmax(inputs[:, :, flap_channels], axis=(1, 2))).reshape(shape)
            thrust_peak = np.nanmax(inputs[:, :, thrust_channels], axis=(1, 2)).reshape(shape)
        datasets[f"{name}/peak_flap_deg"] = Dataset(flap_peak, "deg", "(n_M2, n_v2) peak |flap channel command|")
        datasets[f"{name}/peak_thrust_N"] = Dataset(thrust_peak, "N", "(n_M2, n_v2) peak |thrust channel command|")
        flap_peaks[name], thrust_peaks[name] = finite_or_none(flap_peak), finite_or_none(thrust_peak)
        stable_maps[name] = stable.tolist()
        status_maps[name] = np.array([r["status"] for r in group]).reshape(shape).tolist()
        bounds_maps[name] = np.array([r.get("bounds_reached") for r in group], dtype=object).reshape(shape).tolist()
        boundaries[name] = largest_stable_v2(stable, v2_grid)
        if validity is not None:
            check = validity.check(padded(group, "inputs", n_samples, len(input_names)), outputs)
            outside = np.array(check["outside"], dtype=bool).reshape(shape)
            datasets[f"{name}/outside_validity"] = Dataset(
                outside, "", "(n_M2, n_v2) run leaves the aerodynamic model's validity (campaigns.validity)")
            validity_maps[name] = {"outside": outside.tolist(),
                                   "peak_flap_deg": np.array(check["peak_flap_deg"], dtype=object).reshape(shape).tolist(),
                                   "min_speed_fraction": np.array(check["min_speed_fraction"],
                                                                  dtype=object).reshape(shape).tolist()}
            message = stable_outside_message("stability sweep", name, stable.ravel().tolist(), outside.ravel().tolist(),
                                             validity)
            if message:
                warnings.warn(message, stacklevel=2)
    weights = grid_cell_areas(v2_grid, m2_grid)
    fractions = {name: float((weights * np.array(stable_maps[name], dtype=float)).sum() / weights.sum())
                 for name in controllers}
    has_both = "linear" in fractions and "nonlinear" in fractions
    unbracketed = [name for name in controllers if not boundary_bracketed(np.array(stable_maps[name], dtype=bool))]
    for name in unbracketed:
        warnings.warn(f"stability sweep: the {name} MPC's stable region is not bracketed by the (v2, M2) grid "
                      "(all points stable, none stable, or the outer row and column stable): widen "
                      "control.v2_amplitudes_m_s / control.M2_amplitudes_kNm", stacklevel=2)
    attrs = {
        "controllers": list(controllers),
        "stable_area_fraction": fractions,
        "area_ratio_nonlinear_to_linear": (
            fractions["nonlinear"] / fractions["linear"] if has_both and fractions["linear"] > 0 else None
        ),
        "area_ratio_rti_to_linear": area_ratio(fractions, "rti", "linear"),
        "unbracketed": unbracketed,
        "stable": stable_maps,
        "status": status_maps,
        "largest_stable_v2_m_s": boundaries,
        "peak_flap_deg": flap_peaks,
        "peak_thrust_N": thrust_peaks,
        "bounds_reached": bounds_maps,
    }
    if validity is not None:
        inside = {name: weights * (np.array(stable_maps[name], dtype=bool)
                                   & ~np.array(validity_maps[name]["outside"], dtype=bool)) for name in controllers}
        attrs["validity"] = {"limits": validity.limits(), **validity_maps}
        attrs["stable_area_fraction_within_validity"] = {name: float(inside[name].sum() / weights.sum())
                                                         for name in controllers}
    return datasets, attrs


# ---------------------------------------------------------------------------------------------- output feedback
def output_feedback_artefact(
    case: ClosedLoopCase, points: Sequence[ClosedLoopPoint], records: Sequence[dict[str, Any]],
    datasets: dict[str, Dataset], attrs: dict[str, Any],
) -> None:
    """Add the Monte Carlo results of an estimated-feedback campaign (:func:`monte_carlo_points` order) to a
    campaign artefact's ``datasets`` / ``attrs``: ``attrs["output_feedback"]`` (seeds, sensors, observability of the
    sensor set, :func:`~vfapipe.campaigns.output_feedback.monte_carlo_summary`) and ``<controller>/estimation_error``
    (S, A, T, P) output estimation errors."""
    from vfapipe.campaigns.output_feedback import (
        estimation_errors,
        monte_carlo_summary,
        output_feedback_header,
    )

    control, names = case.control, list(case.perturbation.output_names)
    campaign = "disturbance" if points and points[0].q11 is not None else "stability_regions"
    header = output_feedback_header(case.perturbation, case.rom, control, case.sensors, case.weights.W1, campaign)
    n_samples = int(round(control.duration_s / control.dt_s)) + 1
    for name, errors in estimation_errors(points, records, n_samples, len(names)).items():
        datasets[f"{name}/estimation_error"] = Dataset(
            errors, "output units", "(S, A, T, P) output estimation errors S_rC s_hat - S_C q per noise seed, point "
            "and sample; NaN after a divergence")
    attrs["output_feedback"] = {
        **header,
        **monte_carlo_summary(points, records, case.perturbation.input_names),
        "runs": [{"controller": point.controller, **{key: value for key, value in
                                                     (("q11", point.q11), ("v2_m_s", point.v2_m_s),
                                                      ("M2_kNm", point.M2_kNm)) if value is not None},
                  "feedback": record.get("feedback", "state"), "estimator": record.get("estimator"),
                  "seed": record.get("seed"), "status": record["status"], "stable": bool(record["stable"]),
                  "estimation_rms": record.get("estimation_rms")}
                 for point, record in zip(points, records, strict=True)],
    }
