"""`vfa disturbance` with estimated feedback on the shipped flying wing, 1-s runs (5 control intervals), two noise
seeds: the JSON contract per run (feedback, estimator, seed, estimation RMS per output) and the spread over seeds
against the full-state reference runs; the per-seed records are reproducible from the seed."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.helpers import CONFIGS
from vfapipe.cli import app
from vfapipe.io.artefacts import read_artefact
from vfapipe.trim.perturbation import OUTPUT_NAMES

CONFIG = str(CONFIGS / "flying_wing.yaml")
ESTIMATED = [
    "--set", "control.duration_s=1.0", "--set", "control.q11_amplitudes=[0.5]",
    "--set", "control.feedback=estimated", "--set", "control.monte_carlo_runs=2", "--set", "sensors.seed=11",
    "--controllers", "nonlinear",
]
runner = CliRunner()


def _json(result) -> dict:
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def estimated(tmp_path_factory):
    out = tmp_path_factory.mktemp("output_feedback_cli")
    return _json(runner.invoke(app, ["disturbance", "--config", CONFIG, "--out", str(out), *ESTIMATED, "--json"],
                               catch_exceptions=False))


def test_estimated_disturbance_json_per_run_and_spread(estimated):
    assert estimated["runs_computed"] == 3  # 2 seeds + the full-state reference
    feedback = estimated["output_feedback"]
    assert feedback["feedback"] == "estimated" and feedback["estimator"] == "ekf" and feedback["seeds"] == [11, 12]
    assert feedback["observability"]["warnings"] == []  # the full Table 3 set misses only the heading
    runs = feedback["runs"]
    assert [(run["feedback"], run["seed"]) for run in runs] == [("estimated", 11), ("estimated", 12), ("state", None)]
    for run in runs[:2]:
        assert run["estimator"] == "ekf" and run["status"] == "completed"
        assert set(run["estimation_rms"]) == set(OUTPUT_NAMES)
        assert all(np.isfinite(value) and value >= 0 for value in run["estimation_rms"].values())
    assert runs[0]["estimation_rms"] != runs[1]["estimation_rms"]  # different noise
    (point,) = feedback["controllers"]["nonlinear"]["points"]
    v2 = point["estimation_rms"]["v2"]
    rms = [run["estimation_rms"]["v2"] for run in runs[:2]]
    assert v2["n"] == 2 and v2["mean"] == pytest.approx(np.mean(rms)) and v2["std"] == pytest.approx(np.std(rms, ddof=1))
    assert point["state_feedback_stable"] is not None


def test_estimated_disturbance_artefact_carries_the_estimation_errors(estimated):
    art = read_artefact(estimated["artefact"])
    errors = art["nonlinear/estimation_error"]
    assert errors.shape == (2, 1, 6, len(OUTPUT_NAMES))  # (seeds, points, samples, outputs)
    rms = np.sqrt(np.mean(errors[0, 0] ** 2, axis=0))
    run = estimated["output_feedback"]["runs"][0]
    np.testing.assert_allclose(rms, [run["estimation_rms"][name] for name in OUTPUT_NAMES], rtol=1e-12)


def test_more_seeds_reuse_the_cached_runs_of_the_first_ones(estimated):
    out = str(read_artefact(estimated["artefact"]).path.parents[1])
    more = _json(runner.invoke(app, ["disturbance", "--config", CONFIG, "--out", out, *ESTIMATED,
                                     "--set", "control.monte_carlo_runs=3", "--json"], catch_exceptions=False))
    assert more["runs_computed"] == 1  # seed 13 only
    runs = more["output_feedback"]["runs"]
    assert [run["seed"] for run in runs] == [11, 12, 13, None]
    assert runs[:2] == estimated["output_feedback"]["runs"][:2]  # read back from the per-seed cache
    assert len(more["output_feedback"]["controllers"]["nonlinear"]["stable_fraction"]["per_seed"]) == 3


def test_estimated_stability_sweep_has_the_spread_over_seeds(estimated):
    out = str(read_artefact(estimated["artefact"]).path.parents[1])  # the case directory (ROM cached)
    result = runner.invoke(app, ["sweep-stability", "--config", CONFIG, "--out", out, *ESTIMATED,
                                 "--set", "control.v2_amplitudes_m_s=[0.3]", "--set", "control.M2_amplitudes_kNm=[2.0]",
                                 "--json"], catch_exceptions=False)
    feedback = _json(result)["output_feedback"]
    assert [(run["v2_m_s"], run["M2_kNm"], run["seed"]) for run in feedback["runs"]] == [
        (0.3, 2.0, 11), (0.3, 2.0, 12), (0.3, 2.0, None)]
    fraction = feedback["controllers"]["nonlinear"]["stable_fraction"]
    assert len(fraction["per_seed"]) == 2 and fraction["state_feedback"] in (0.0, 1.0)
    assert "max_stable_q11" not in feedback["controllers"]["nonlinear"]  # a grid, not a q11 ladder


GUST = [
    "--set", "gusts.duration_s=1.0", "--set", "gusts.start_s=0.0", "--set", "gusts.gradients_m=[6.0]",
    "--set", "gusts.turbulence_seeds=[]", "--controllers", "open,linear", "--no-preview",
    "--set", "control.estimator_process_noise_model=auto",
]


def test_estimated_gust_campaign_carries_the_runs_and_the_spread_over_seeds(estimated):
    """`vfa gust` on estimated states: the open loop once (no feedback), the linear MPC per seed and with full-state
    feedback; per run the contract fields, the spread over seeds against the full-state run; the estimators' process
    noise from the `gusts` turbulence ('auto' in the gust campaign)."""
    out = str(read_artefact(estimated["artefact"]).path.parents[1])
    options = [item for item in ESTIMATED if item not in ("--controllers", "nonlinear")]
    payload = _json(runner.invoke(app, ["gust", "--config", CONFIG, "--out", out, *options, *GUST, "--json"],
                                  catch_exceptions=False))
    assert payload["runs_computed"] == 4  # open, linear x 2 seeds, linear full state
    feedback = payload["output_feedback"]
    assert feedback["estimator"] == "ekf" and feedback["seeds"] == [11, 12]
    assert feedback["process_noise_model"] == "turbulence"
    runs = feedback["runs"]
    assert [(run["controller"], run["feedback"], run["seed"]) for run in runs] == [
        ("linear", "estimated", 11), ("linear", "estimated", 12), ("open", "state", None), ("linear", "state", None)]
    for run in runs[:2]:
        assert run["status"] == "completed" and set(run["estimation_rms"]) == set(OUTPUT_NAMES)
        assert all(np.isfinite(value) and value >= 0 for value in run["estimation_rms"].values())
    (point,) = feedback["controllers"]["linear"]
    moments = [run["incremental_root_moment_kNm"] for run in runs[:2]]
    spread = point["incremental_root_moment_kNm"]
    assert spread["estimated"]["mean"] == pytest.approx(np.mean(moments))
    assert spread["estimated"]["std"] == pytest.approx(np.std(moments, ddof=1))
    assert spread["state_feedback"] == pytest.approx(runs[3]["incremental_root_moment_kNm"])
    assert point["completed_fraction"] == 1.0 and point["estimation_rms"]["M2"]["n"] == 2
    # the artefact's main runs: the open loop and the first seed's estimated run
    assert [run["controller"] for run in payload["runs"]] == ["open", "linear"]
    assert payload["runs"][1]["incremental_root_moment_kNm"] == pytest.approx(moments[0])


def test_estimated_gust_campaign_refuses_the_rti_controller_in_one_line(estimated):
    out = str(read_artefact(estimated["artefact"]).path.parents[1])
    options = [item for item in ESTIMATED if item not in ("--controllers", "nonlinear")]
    result = runner.invoke(app, ["gust", "--config", CONFIG, "--out", out, *options, *GUST[:8],
                                 "--controllers", "open,rti"])
    assert result.exit_code == 2 and "control.feedback" in result.output and "Traceback" not in result.output


def test_report_has_the_output_feedback_section_generated_from_the_artefacts(estimated):
    """REPORT.md of the case: the output-feedback section of every campaign run on estimated states, its numbers
    those of the artefact (formatted as the report formats numbers), and the estimation-error figure."""
    from vfapipe.reports.seed_figures import fmt

    art = read_artefact(estimated["artefact"])
    out = art.path.parents[1]
    summary = _json(runner.invoke(app, ["report", "--config", CONFIG, "--out", str(out), "--json"],
                                  catch_exceptions=False))
    text = (out / "REPORT.md").read_text(encoding="utf-8")
    assert "## Output feedback (estimated states)" in text and "### Disturbance ladder on estimated states" in text
    feedback = art.attrs["output_feedback"]
    entry = feedback["controllers"]["nonlinear"]
    (point,) = entry["points"]
    v2 = point["estimation_rms"]["v2"]
    assert "| nonlinear, q11(0) = 0.5 | " in text and f"{fmt(v2['mean'])} ± {fmt(v2['std'])}" in text
    q11 = entry["max_stable_q11"]
    assert (f"| nonlinear | largest stabilised q11(0) | {fmt(q11['spread']['mean'])} ± {fmt(q11['spread']['std'])} |"
            in text)
    assert "(estimated feedback, noise seed 11)" in text  # the Closed loop rows are the first seed's runs
    assert (out / "figures" / "estimation_error_disturbance.png").stat().st_size > 0
    assert "estimation_error_disturbance" in summary["figures"]
    regions = out / "closed_loop" / "stability_regions.h5"
    if regions.exists():  # the stability test ran first: its stable-area fraction per seed
        assert "### Stability regions on estimated states" in text and "| nonlinear | " in text
    if (out / "closed_loop" / "gust.h5").exists():
        gust = read_artefact(out / "closed_loop" / "gust.h5").attrs["output_feedback"]
        (row,) = gust["controllers"]["linear"]
        moment = row["incremental_root_moment_kNm"]
        assert (f"| linear | 1-cos H 6 m, 1 m/s | 2 of 2 | {fmt(moment['estimated']['mean'])} ± "
                f"{fmt(moment['estimated']['std'])} / {fmt(moment['state_feedback'])} |") in text


@pytest.mark.parametrize("command", ["gust", "disturbance"])
def test_estimated_feedback_with_the_rti_is_refused_before_any_stage(tmp_path, command):
    """The refusal needs no model: nothing is computed (the output directory stays empty)."""
    result = runner.invoke(app, [command, "--config", CONFIG, "--out", str(tmp_path), "--set",
                                 "control.feedback=estimated", "--controllers", "rti"])
    assert result.exit_code == 2 and "control.feedback" in result.output and "Traceback" not in result.output
    assert not any(tmp_path.iterdir())
