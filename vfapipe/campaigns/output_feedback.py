"""Closed loops on estimated states (output feedback): the estimator set-up from the config, a fast ROM-plant
loop, and the Monte Carlo summaries over noise seeds.

The full-order loop is :func:`~vfapipe.campaigns.closed_loop.closed_loop` with its ``observer`` argument (an
:class:`~vfapipe.estimation.sensors.EstimatedFeedback`); :func:`rom_closed_loop` runs the same controller and
feedback on the ROM itself as the plant (the eq. (19) ZOH step), where an EKF's model is exact: with zero
noise and an exact initial estimate its loop equals the full-state loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfapipe.campaigns.validity import max_stable_amplitude
from vfapipe.config.errors import ConfigError
from vfapipe.config.schema import ControlConfig, GustsConfig, SensorsConfig
from vfapipe.estimation.ekf import rom_prediction
from vfapipe.estimation.kalman import measurement_covariance
from vfapipe.estimation.observability import ObservabilityReport, observability_report
from vfapipe.estimation.sensors import (
    DEFAULT_NOISE_STD_BY_UNIT,
    MEASUREMENT_STD_FLOOR,
    EstimatedFeedback,
    SensorSet,
    make_estimator,
)
from vfapipe.rom.discrete import DiscreteModelBuilder
from vfapipe.rom.quadratic import QuadraticROM
from vfapipe.trim.perturbation import OUTPUT_NAMES, OUTPUT_UNITS, PerturbationModel

FloatArray = NDArray[np.float64]


def rom_closed_loop(
    builder: DiscreteModelBuilder,
    s0: FloatArray,
    controller: Callable[[FloatArray], FloatArray],
    n_steps: int,
    observer: EstimatedFeedback | None = None,
) -> tuple[FloatArray, FloatArray]:
    """(states (n_steps + 1, Ns), inputs (n_steps + 1, m)) of the ROM plant s_{k+1} = eq. (19) step from s0
    (Ns,) under ``controller`` (ŝ (Ns,) → u (m,)), fed s_k (``observer`` None) or the observer's estimate
    (the observer's plant is the ROM: C_plant = S_rC, R = I)."""
    s = np.asarray(s0, dtype=float)
    states, inputs = [], []
    u_prev = None
    for k in range(n_steps + 1):
        feedback = s if observer is None else observer(s, u_prev)
        u = np.asarray(controller(feedback), dtype=float)
        states.append(s)
        inputs.append(u)
        if k < n_steps:
            s, _ = rom_prediction(builder, s, u)
        u_prev = u
    return np.array(states), np.array(inputs)


def spread(values: Sequence[float | None]) -> dict[str, Any]:
    """{"mean", "std", "min", "max", "n"} of the finite values (None entries skipped; std with ddof=1)."""
    finite = np.array([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if finite.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": float(finite.mean()), "std": float(finite.std(ddof=1)) if finite.size > 1 else 0.0,
            "min": float(finite.min()), "max": float(finite.max()), "n": int(finite.size)}


def estimation_rms_spread(runs: Sequence[dict[str, float]]) -> dict[str, dict[str, Any]]:
    """{output: spread over runs} of the per-run ``estimation_rms`` dictionaries."""
    names = list(runs[0]) if runs else []
    return {name: spread([run.get(name) for run in runs]) for name in names}


def output_error_envelope(errors: FloatArray) -> dict[str, FloatArray]:
    """Over seeds of the output estimation errors ``errors`` (S, T, P): {"rms" (T, P) root mean square over
    seeds, "p05", "p95" (T, P) percentiles} — the estimation-error-versus-time figure's data."""
    return {"rms": np.sqrt(np.nanmean(errors**2, axis=0)), "p05": np.nanpercentile(errors, 5, axis=0),
            "p95": np.nanpercentile(errors, 95, axis=0)}


# ---------------------------------------------------------------------------------------------- from the config
def sensor_set(sensors: SensorsConfig, output_names: Sequence[str], output_units: dict[str, str], dt: float
               ) -> SensorSet:
    """The :class:`~vfapipe.estimation.sensors.SensorSet` of the `sensors` section for a model with outputs
    ``output_names`` (units ``output_units`` by name, for the defaults) and control interval ``dt`` [s];
    raises ConfigError naming the field."""
    names = list(output_names)
    if sensors.outputs:
        unknown = sorted(set(sensors.outputs) - set(names))
        if unknown:
            raise ConfigError("sensors.outputs", f"unknown output(s) {unknown}", f"use outputs of the model: "
                              f"{', '.join(names)}")
        noise = {name: entry.noise_std for name, entry in sensors.outputs.items()}
        bias = {name: entry.bias for name, entry in sensors.outputs.items()}
    else:
        missing = [name for name in names if output_units.get(name) not in DEFAULT_NOISE_STD_BY_UNIT]
        if missing:
            raise ConfigError("sensors.outputs", f"no default noise for the output(s) {missing}",
                              "list the measured outputs with their noise_std")
        noise, bias = {name: DEFAULT_NOISE_STD_BY_UNIT[output_units[name]] for name in names}, {}
    sample = dt if sensors.sample_s is None else sensors.sample_s
    steps = int(round(sample / dt))
    if steps < 1 or abs(steps * dt - sample) > 1e-9 * sample:
        raise ConfigError("sensors.sample_s", f"{sample:g} s is not an integer multiple of control.dt_s = {dt:g} s",
                          f"use {dt:g} s or a multiple of it")
    return SensorSet.of(names, noise, bias, steps)


def monte_carlo_seeds(control: ControlConfig, sensors: SensorsConfig) -> list[int]:
    """Noise seeds of the Monte Carlo runs: ``sensors.seed + i``, i < ``control.monte_carlo_runs``."""
    return [sensors.seed + i for i in range(control.monte_carlo_runs)]


def check_output_feedback(control: ControlConfig, sensors: SensorsConfig, output_names: Sequence[str],
                          output_units: dict[str, str], controllers: Sequence[str]) -> None:
    """Cross-field checks of estimated feedback (ConfigError naming the field): the sensors and an MPC that
    runs on the ROM's state (not 'rti', whose internal model has its own state)."""
    if control.feedback != "estimated":
        return
    check_feedback_controllers(control, controllers)
    sensor_set(sensors, output_names, output_units, control.dt_s)


def check_feedback_controllers(control: ControlConfig, controllers: Sequence[str]) -> None:
    """The controller part of :func:`check_output_feedback`, which needs no model (checked before any stage)."""
    if control.feedback == "estimated" and "rti" in controllers:
        raise ConfigError("control.feedback", "estimated feedback is not available for the 'rti' controller",
                          "use --controllers nonlinear,linear or control.feedback=state")


def observer_for(perturbation: PerturbationModel, rom: QuadraticROM, control: ControlConfig, sensors: SensorsConfig,
                 seed: int, extra_process_noise: FloatArray | None = None) -> EstimatedFeedback:
    """The estimated-state feedback of a closed-loop run from the config, with the noise seed ``seed`` and the
    process-noise covariance ``extra_process_noise`` (Ns, Ns) added to the white allowance (the turbulence's,
    :func:`rom_turbulence_process_noise`; None: none)."""
    names = list(perturbation.output_names)
    sensed = sensor_set(sensors, names, output_units(names), control.dt_s)
    estimator = make_estimator(control.estimator, rom, control.dt_s, sensed, control.estimator_process_noise,
                               extra_process_noise)
    return EstimatedFeedback(estimator, sensed, perturbation.outputs_matrix(), rom.C_r, rom.R, names,
                             control.estimator_initial_error, seed, control.estimator, lift=rom.R_pinv)


def uses_turbulence_noise(control: ControlConfig, campaign: str) -> bool:
    """Whether the estimators of ``campaign`` ("disturbance", "stability_regions", "gust") add the turbulence's
    process noise (`control.estimator_process_noise_model`; 'auto': only in the gust campaign)."""
    model = control.estimator_process_noise_model
    return control.feedback == "estimated" and (model == "turbulence" or (model == "auto" and campaign == "gust"))


def rom_turbulence_process_noise(perturbation: PerturbationModel, rom: QuadraticROM, gusts: GustsConfig, dt: float,
                                 S_E: FloatArray | None = None) -> FloatArray:
    """Q (Ns, Ns): covariance of the ROM-state increment over ``dt`` caused by the continuous turbulence of the
    ``gusts`` section (σ_w, L_w of :func:`~vfapipe.aero.gusts.turbulence_parameters`, its spectrum and direction, the
    Küssner lag with ``aerodynamics: kussner``) met on the trim path, entering the ROM at trim through R S_E
    (:func:`vfapipe.estimation.turbulence.turbulence_process_noise_of`). ``S_E`` (N_q, 6 Ns): the perturbation
    model's gust-input matrix (computed when None)."""
    from vfapipe.aero.gusts import gust_direction, kussner_coefficients, strip_geometry, turbulence_parameters
    from vfapipe.estimation.turbulence import turbulence_process_noise_of

    kussner = gusts.aerodynamics == "kussner"
    if S_E is None:
        S_E = perturbation.gust_input_matrix(kussner=kussner)
    sigma, length = turbulence_parameters(gusts)
    geometry = strip_geometry(perturbation.system, perturbation.trim.state)
    lag = kussner_coefficients(gusts.kussner, gusts.kussner_terms) if kussner else None
    return turbulence_process_noise_of(rom.A_r, rom.R @ S_E, geometry, gust_direction(gusts.direction), sigma,
                                       length, gusts.turbulence_spectrum, dt, lag)


def output_units(names: Sequence[str]) -> dict[str, str]:
    """{output name: unit} for the outputs of seed Table 3 (others have no default unit)."""
    known = dict(zip(OUTPUT_NAMES, OUTPUT_UNITS, strict=True))
    return {name: known[name] for name in names if name in known}


def sensor_observability(perturbation: PerturbationModel, rom: QuadraticROM, control: ControlConfig,
                         sensors: SensorsConfig, W1: FloatArray) -> ObservabilityReport:
    """Observability report of the configured sensor set on the ROM (Gramian over the MPC horizon)."""
    names = list(perturbation.output_names)
    sensed = sensor_set(sensors, names, output_units(names), control.dt_s)
    rows = list(sensed.rows)
    R = measurement_covariance(sensed.noise_std, MEASUREMENT_STD_FLOOR)
    return observability_report(rom.A_r, rom.C_r[rows], rom.C_r, W1, R, control.dt_s, control.horizon_steps,
                                sensed.names)


def output_feedback_header(perturbation: PerturbationModel, rom: QuadraticROM, control: ControlConfig,
                           sensors: SensorsConfig, W1: FloatArray, campaign: str) -> dict[str, Any]:
    """The campaign-independent part of an artefact's ``output_feedback`` attrs: feedback, estimator, sensors (noise
    and bias per output), sample interval, initial error, process noise (white intensity and model) and the
    observability report of the sensor set (its warnings also issued as Python warnings); ``W1`` the MPC's output
    weight (the controlled outputs of the report)."""
    import warnings

    names = list(perturbation.output_names)
    sensed = sensor_set(sensors, names, output_units(names), control.dt_s)
    report = sensor_observability(perturbation, rom, control, sensors, W1)
    for message in report.warnings:
        warnings.warn(message, stacklevel=3)
    return {
        "feedback": "estimated",
        "estimator": control.estimator,
        "sensors": {name: {"noise_std": float(std), "bias": float(bias)}
                    for name, std, bias in zip(sensed.names, sensed.noise_std, sensed.bias, strict=True)},
        "sample_s": sensed.sample_steps * control.dt_s,
        "initial_error": control.estimator_initial_error,
        "process_noise": control.estimator_process_noise,
        "process_noise_model": "turbulence" if uses_turbulence_noise(control, campaign) else "white",
        "observability": report.as_dict(),
    }


# ---------------------------------------------------------------------------------------------- Monte Carlo summary
def _point_label(point: Any) -> dict[str, Any]:
    return {key: value for key, value in (("q11", point.q11), ("v2_m_s", point.v2_m_s), ("M2_kNm", point.M2_kNm))
            if value is not None}


def _peak_inputs(record: dict[str, Any], input_names: Sequence[str]) -> dict[str, float | None]:
    inputs = np.asarray(record["inputs"], dtype=float).reshape(-1, len(input_names))
    peaks = {}
    for k, name in enumerate(input_names):
        values = np.abs(inputs[:, k][np.isfinite(inputs[:, k])])
        scale, unit = (1.0, "N") if name.startswith("F_") else (np.degrees(1.0), "deg")
        peaks[f"{name}_{unit}"] = float(scale * values.max()) if values.size else None
    return peaks


def monte_carlo_summary(points: Sequence[Any], records: Sequence[dict[str, Any]], input_names: Sequence[str]
                        ) -> dict[str, Any]:
    """Per controller, over the noise seeds of the estimated-feedback runs (``points`` with a seed) against the
    full-state reference runs (``points`` with feedback 'state'): per point the stable fraction, the spread of
    the estimation RMS per output and of the peak inputs; per seed the largest stabilised q11(0) (q11 points)
    and the fraction of stable points, with their spread."""
    by_controller: dict[str, Any] = {}
    seeds = sorted({point.seed for point in points if point.seed is not None})
    for point, record in zip(points, records, strict=True):
        entry = by_controller.setdefault(point.controller, {"points": {}, "reference": {}})
        key = tuple(sorted(_point_label(point).items()))
        if point.seed is None:
            entry["reference"][key] = record
        else:
            entry["points"].setdefault(key, {})[point.seed] = record
    summary: dict[str, Any] = {}
    for controller, entry in by_controller.items():
        keys = list(entry["points"])
        rows = []
        for key in keys:
            runs = [entry["points"][key][seed] for seed in seeds if seed in entry["points"][key]]
            reference = entry["reference"].get(key)
            peaks = [_peak_inputs(run, input_names) for run in runs]
            rows.append({
                "point": dict(key),
                "stable_fraction": float(np.mean([bool(run["stable"]) for run in runs])),
                "state_feedback_stable": None if reference is None else bool(reference["stable"]),
                "estimation_rms": estimation_rms_spread([run["estimation_rms"] for run in runs]),
                "peak_inputs": {name: spread([p[name] for p in peaks]) for name in (peaks[0] if peaks else {})},
                "state_feedback_peak_inputs": None if reference is None else _peak_inputs(reference, input_names),
            })
        stable_by_seed = [[bool(entry["points"][key][seed]["stable"]) for key in keys] for seed in seeds]
        reference_stable = [bool(entry["reference"][key]["stable"]) for key in keys if key in entry["reference"]]
        result: dict[str, Any] = {
            "points": rows,
            "stable_fraction": {"per_seed": [float(np.mean(flags)) for flags in stable_by_seed],
                                "spread": spread([float(np.mean(flags)) for flags in stable_by_seed]),
                                "state_feedback": float(np.mean(reference_stable)) if reference_stable else None},
        }
        if keys and all(dict(key).keys() == {"q11"} for key in keys):
            amplitudes = [dict(key)["q11"] for key in keys]
            per_seed = [max_stable_amplitude(amplitudes, flags) for flags in stable_by_seed]
            result["max_stable_q11"] = {
                "per_seed": per_seed, "spread": spread(per_seed),
                "state_feedback": max_stable_amplitude(amplitudes, reference_stable)
                if len(reference_stable) == len(keys) else None,
            }
        summary[controller] = result
    return {"seeds": seeds, "controllers": summary}


def estimation_errors(points: Sequence[Any], records: Sequence[dict[str, Any]], n_samples: int, n_outputs: int
                      ) -> dict[str, FloatArray]:
    """{controller: (S, A, T, P) output estimation errors} of the estimated-feedback runs (seed-major, points in
    campaign order; NaN after a divergence)."""
    groups: dict[str, dict[int, list[FloatArray]]] = {}
    for point, record in zip(points, records, strict=True):
        if point.seed is None:
            continue
        errors = np.full((n_samples, n_outputs), np.nan)
        values = np.asarray(record.get("output_errors", []), dtype=float).reshape(-1, n_outputs)
        errors[: values.shape[0]] = values
        groups.setdefault(point.controller, {}).setdefault(point.seed, []).append(errors)
    return {name: np.array([runs[seed] for seed in sorted(runs)]) for name, runs in groups.items()}


# ---------------------------------------------------------------------------------------------- gust campaign
GUST_METRICS = ("incremental_root_moment_kNm", "peak_root_moment_kNm", "peak_tip_deflection_m", "peak_load_factor",
                "peak_pitch_deg", "alleviation_ratio")
"""Metrics of a gust run (:func:`~vfapipe.campaigns.gust.run_record`) spread over the noise seeds."""


def monte_carlo_gust_points(points: Sequence[Any], control: ControlConfig, sensors: SensorsConfig) -> list[Any]:
    """With `control.feedback: estimated`, every MPC point of a gust campaign (:class:`~vfapipe.campaigns.gust.GustPoint`)
    once per noise seed (seed-major), then the campaign's points themselves (full-state feedback; the open loop,
    whose runs do not depend on any feedback, only there); else ``points`` unchanged."""
    if control.feedback != "estimated":
        return list(points)
    return [dataclasses.replace(point, noise_seed=seed) for seed in monte_carlo_seeds(control, sensors)
            for point in points if point.controller != "open"] + list(points)


def first_seed_records(points: Sequence[Any], all_points: Sequence[Any], records: Sequence[dict[str, Any]],
                       seed: int) -> list[dict[str, Any]]:
    """The records of the campaign ``points`` on estimated states with the noise seed ``seed`` (the open loop's
    own), from the records of ``all_points`` (:func:`monte_carlo_gust_points` order)."""
    by_point = dict(zip(all_points, records, strict=True))
    return [by_point[point if point.controller == "open" else dataclasses.replace(point, noise_seed=seed)]
            for point in points]


def _gust_label(point: Any) -> str:
    return f"{point.controller}{' +preview' if point.preview else ''}"


def gust_monte_carlo_summary(all_points: Sequence[Any], records: Sequence[dict[str, Any]],
                             ratios: Sequence[float | None]) -> dict[str, Any]:
    """Over the noise seeds of an estimated-feedback gust campaign (``all_points`` of :func:`monte_carlo_gust_points`
    with their ``records`` and alleviation ``ratios``): per controller (+preview) and gust the completed fraction,
    the spread of every :data:`GUST_METRICS` and of the estimation RMS per output, against the full-state run;
    and ``runs`` (per run: controller, preview, gust, feedback, estimator, seed, status, estimation RMS, metrics)."""
    seeds = sorted({point.noise_seed for point in all_points if point.noise_seed is not None})
    values = [{**record, "alleviation_ratio": ratio} for record, ratio in zip(records, ratios, strict=True)]
    groups: dict[tuple, dict[str, Any]] = {}
    for point, record in zip(all_points, values, strict=True):
        if point.controller == "open":
            continue
        entry = groups.setdefault((_gust_label(point), point.gust), {"runs": [], "reference": None})
        if point.noise_seed is None:
            entry["reference"] = record
        else:
            entry["runs"].append(record)
    controllers: dict[str, list[dict[str, Any]]] = {}
    for (label, gust), entry in groups.items():
        runs, reference = entry["runs"], entry["reference"]
        controllers.setdefault(label, []).append({
            "gust": gust.record(),
            "completed_fraction": float(np.mean([run["status"] == "completed" for run in runs])) if runs else None,
            "state_feedback_status": None if reference is None else reference["status"],
            "estimation_rms": estimation_rms_spread([run["estimation_rms"] for run in runs]),
            **{name: {"estimated": spread([run.get(name) for run in runs]),
                      "state_feedback": None if reference is None else reference.get(name)} for name in GUST_METRICS},
        })
    return {
        "seeds": seeds,
        "controllers": controllers,
        "runs": [{"controller": point.controller, "preview": point.preview, "gust": point.gust.record(),
                  "feedback": record.get("feedback", "state"), "estimator": record.get("estimator"),
                  "seed": record.get("seed"), "status": record["status"], "estimation_rms": record.get("estimation_rms"),
                  **{name: record.get(name) for name in GUST_METRICS}}
                 for point, record in zip(all_points, values, strict=True)],
    }
