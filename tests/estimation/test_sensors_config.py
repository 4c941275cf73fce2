"""The `sensors` section and the estimated-feedback campaign plumbing: sensor sets by output name, reproducible
noise, Monte Carlo points and their summary, and one-line config errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe.campaigns.mpc_campaigns import (
    ClosedLoopPoint,
    disturbance_points,
    monte_carlo_points,
    split_point_tokens,
)
from vfapipe.campaigns.output_feedback import (
    check_output_feedback,
    monte_carlo_summary,
    output_units,
    sensor_set,
    spread,
)
from vfapipe.config.errors import ConfigError
from vfapipe.estimation.sensors import EstimatedFeedback, SensorSet, make_estimator
from vfapipe.rom.quadratic import QuadraticROM
from vfapipe.trim.perturbation import OUTPUT_NAMES

NAMES = list(OUTPUT_NAMES)


def test_default_sensors_are_every_output_with_the_noise_of_its_unit():
    cfg = shipped("flying_wing")
    sensed = sensor_set(cfg.sensors, NAMES, output_units(NAMES), cfg.control.dt_s)
    assert sensed.names == tuple(NAMES) and sensed.sample_steps == 1
    assert sensed.noise_std[NAMES.index("M2")] == 0.01 and sensed.noise_std[NAMES.index("v2")] == 0.05
    assert sensed.noise_std[NAMES.index("omega1")] == 0.002 and np.all(sensed.bias == 0.0)


def test_configured_sensors_by_output_name_with_bias_and_sample_interval():
    cfg = shipped("flying_wing", "sensors.outputs={psi1: {noise_std: 0.001, bias: 0.01}, v2: {noise_std: 0.1}}",
                  "sensors.sample_s=0.4")
    sensed = sensor_set(cfg.sensors, NAMES, output_units(NAMES), cfg.control.dt_s)
    assert sensed.names == ("v2", "psi1")  # in the model's output order
    assert sensed.rows == (NAMES.index("v2"), NAMES.index("psi1"))
    np.testing.assert_array_equal(sensed.noise_std, [0.1, 0.001])
    np.testing.assert_array_equal(sensed.bias, [0.0, 0.01])
    assert sensed.sample_steps == 2


@pytest.mark.parametrize(("override", "field"), [
    ("sensors.outputs={q7: {noise_std: 0.1}}", "sensors.outputs"),
    ("sensors.sample_s=0.3", "sensors.sample_s"),
])
def test_bad_sensors_name_the_field(override, field):
    cfg = shipped("flying_wing", override, "control.feedback=estimated")
    with pytest.raises(ConfigError) as error:
        check_output_feedback(cfg.control, cfg.sensors, NAMES, output_units(NAMES), ["nonlinear"])
    assert error.value.path == field


def test_estimated_feedback_refuses_the_rti_controller():
    cfg = shipped("flying_wing", "control.feedback=estimated")
    with pytest.raises(ConfigError) as error:
        check_output_feedback(cfg.control, cfg.sensors, NAMES, output_units(NAMES), ["rti"])
    assert error.value.path == "control.feedback"


def test_monte_carlo_points_are_seed_major_then_the_state_references_and_round_trip_as_tokens():
    cfg = shipped("flying_wing", "control.feedback=estimated", "control.monte_carlo_runs=3", "sensors.seed=7",
                  "control.q11_amplitudes=[0.5, 1.0]")
    base = disturbance_points(cfg.control, ["nonlinear"])
    points = monte_carlo_points(base, cfg.control, cfg.sensors)
    assert [p.seed for p in points] == [7, 7, 8, 8, 9, 9, None, None]
    assert points[: len(base)] == [ClosedLoopPoint("nonlinear", q11=q, seed=7) for q in (0.5, 1.0)]
    _, parsed, _ = split_point_tokens(["x=1", *points[3].tokens()])
    assert parsed == points[3]
    state = shipped("flying_wing")
    assert monte_carlo_points(base, state.control, state.sensors) == base


def _rom(n=4, p=3):
    rng = np.random.default_rng(0)
    return QuadraticROM(A_r=-np.eye(n), B_r=rng.standard_normal((n, 1)), C_r=rng.standard_normal((p, n)),
                        Q_r=np.zeros((n, n, n)), R=np.eye(n), R_pinv=np.eye(n))


def test_noise_is_reproducible_from_the_seed_and_has_the_configured_statistics():
    rom, names = _rom(), ["a", "b", "c"]
    sensors = SensorSet.of(names, {"a": 0.1, "c": 2.0}, {"c": 0.5})
    feedback = EstimatedFeedback(make_estimator("kf", rom, 0.2, sensors, 0.1), sensors, rom.C_r, rom.C_r,
                                 np.eye(4), names, seed=3)
    q = np.zeros(4)
    first = np.array([feedback.measure(q) for _ in range(20000)])
    feedback.reset(q)
    np.testing.assert_array_equal([feedback.measure(q) for _ in range(5)], first[:5])  # same seed, same noise
    feedback.reset(q, seed=4)
    assert not np.allclose(feedback.measure(q), first[0])
    # sample mean within 5 standard errors σ / sqrt(N) of the bias, sample std within 5 sqrt(1 / (2N)) relative
    n = first.shape[0]
    assert np.all(np.abs(first.mean(axis=0) - [0.0, 0.5]) < 5 * np.array([0.1, 2.0]) / np.sqrt(n))
    assert np.all(np.abs(first.std(axis=0) / [0.1, 2.0] - 1.0) < 5 / np.sqrt(2 * n))


def _record(stable, rms, peak):
    return {"stable": stable, "estimation_rms": {"v2": rms}, "inputs": [[peak], [-peak]]}


def test_monte_carlo_summary_spreads_over_seeds_against_the_state_references():
    base = [ClosedLoopPoint("nonlinear", q11=q) for q in (0.5, 1.0, 2.0)]
    points = [ClosedLoopPoint(p.controller, q11=p.q11, seed=s) for s in (0, 1) for p in base] + base
    records = [_record(True, 0.1, 0.1), _record(True, 0.2, 0.2), _record(False, 0.3, 0.3),   # seed 0
               _record(True, 0.3, 0.1), _record(False, 0.4, 0.2), _record(False, 0.5, 0.3),  # seed 1
               _record(True, 0.0, 0.1), _record(True, 0.0, 0.2), _record(True, 0.0, 0.3)]    # full state
    summary = monte_carlo_summary(points, records, ["delta_s"])
    entry = summary["controllers"]["nonlinear"]
    assert summary["seeds"] == [0, 1]
    assert entry["max_stable_q11"]["per_seed"] == [1.0, 0.5] and entry["max_stable_q11"]["state_feedback"] == 2.0
    assert entry["stable_fraction"]["per_seed"] == pytest.approx([2 / 3, 1 / 3])
    first = entry["points"][0]
    assert first["stable_fraction"] == 1.0 and first["state_feedback_stable"] is True
    assert first["estimation_rms"]["v2"]["mean"] == pytest.approx(0.2)
    assert first["estimation_rms"]["v2"]["std"] == pytest.approx(np.std([0.1, 0.3], ddof=1))
    assert first["peak_inputs"]["delta_s_deg"]["mean"] == pytest.approx(np.degrees(0.1))
    from vfapipe.io.artefacts import Artefact
    from vfapipe.reports.estimation_figures import output_feedback_section

    feedback = {"estimator": "ekf", "sensors": {"v2": {"noise_std": 0.05, "bias": 0.0}}, "sample_s": 0.2,
                "initial_error": 1.0, "process_noise": 0.05, **summary, "observability": {"warnings": ["w"]}}
    art = Artefact(datasets={}, units={}, attrs={"output_feedback": feedback}, provenance=None, digest="",
                   path=Path("disturbance.h5"))
    text = "\n".join(output_feedback_section({"closed_loop/disturbance.h5": art}, [], Path(".")))
    # largest stabilised q11(0) per seed 1.0 and 0.5: mean 0.75, std 0.3536; full state 2.0
    assert "| nonlinear | largest stabilised q11(0) | 0.75 ± 0.3536 | 0.5–1 | 2 |" in text
    assert "| nonlinear | fraction of stable runs | 0.5 ± 0.2357 | 0.3333–0.6667 | 1 |" in text
    assert "| nonlinear | 1 | 1 of 2 | yes | delta_s 11.46 ± 0 / 11.46 deg |" in text  # q11(0) = 1, 0.2 rad
    assert "| nonlinear, q11(0) = 0.5 | 0.2 ± 0.1414 |" in text and "Observability warning: w" in text
    assert output_feedback_section({"closed_loop/disturbance.h5": None}, [], Path(".")) == []


def test_spread_skips_missing_values():
    assert spread([1.0, None, 3.0, float("nan")]) == {"mean": 2.0, "std": pytest.approx(np.sqrt(2.0)), "min": 1.0,
                                                       "max": 3.0, "n": 2}
    assert spread([None])["n"] == 0


def test_estimation_error_figure_from_a_campaign_artefact(tmp_path):
    from pathlib import Path

    from vfapipe.campaigns.output_feedback import output_error_envelope
    from vfapipe.io.artefacts import Artefact
    from vfapipe.reports.estimation_figures import plot_estimation_error

    errors = np.random.default_rng(1).standard_normal((4, 2, 11, len(NAMES)))  # (S, A, T, P)
    envelope = output_error_envelope(errors[:, 0])
    np.testing.assert_allclose(envelope["rms"], np.sqrt(np.mean(errors[:, 0] ** 2, axis=0)))
    assert np.all(envelope["p05"] <= envelope["p95"])
    campaign = Artefact(datasets={"t": 0.2 * np.arange(11), "nonlinear/estimation_error": errors}, units={},
                        attrs={"controllers": ["nonlinear", "linear_system"], "output_names": NAMES},
                        provenance=None, digest="", path=Path("disturbance.h5"))
    assert plot_estimation_error(campaign, tmp_path / "error.png", point=1).stat().st_size > 0
    campaign.datasets.pop("nonlinear/estimation_error")
    assert plot_estimation_error(campaign, tmp_path / "none.png") is None


def test_process_noise_model_adds_the_turbulence_only_where_configured():
    from vfapipe.campaigns.output_feedback import uses_turbulence_noise
    from vfapipe.estimation.kalman import balanced_process_noise

    default = shipped("flying_wing", "control.feedback=estimated").control
    assert default.estimator_process_noise_model == "white" and not uses_turbulence_noise(default, "gust")
    auto = shipped("flying_wing", "control.feedback=estimated", "control.estimator_process_noise_model=auto").control
    assert uses_turbulence_noise(auto, "gust") and not uses_turbulence_noise(auto, "disturbance")
    forced = shipped("flying_wing", "control.feedback=estimated",
                     "control.estimator_process_noise_model=turbulence").control
    assert uses_turbulence_noise(forced, "disturbance") and uses_turbulence_noise(forced, "stability_regions")
    white = shipped("flying_wing", "control.feedback=estimated", "control.estimator_process_noise_model=white").control
    assert not uses_turbulence_noise(white, "gust")
    assert not uses_turbulence_noise(shipped("flying_wing").control, "gust")  # full-state feedback: no estimator
    rom, names = _rom(), ["a", "b", "c"]
    sensors = SensorSet.of(names, {"a": 0.1, "c": 2.0})
    extra = np.diag([1.0, 2.0, 3.0, 4.0])
    for kind in ("kf", "ekf"):
        estimator = make_estimator(kind, rom, 0.2, sensors, 0.1, extra)
        np.testing.assert_allclose(estimator.Q, balanced_process_noise(rom.A_r, 0.1, 0.2) + extra, rtol=1e-14)
