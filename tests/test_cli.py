"""Command-line contract (issue 2): exit codes, JSON last line, cache reuse and invalidation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from tests.config.malformed_cases import MALFORMED_CASES, apply_case
from tests.helpers import CONFIGS
from vfapipe.cli import app
from vfapipe.config.loader import load_raw

runner = CliRunner()


def run(*args: str) -> tuple[int, dict | None, str]:
    result = runner.invoke(app, list(args))
    lines = [ln for ln in result.stdout.strip().splitlines() if ln.strip()]
    payload = json.loads(lines[-1]) if lines and lines[-1].startswith("{") else None
    return result.exit_code, payload, result.stderr


@pytest.mark.parametrize("case_id, mutation, expected_path", MALFORMED_CASES, ids=[c[0] for c in MALFORMED_CASES])
def test_malformed_config_exits_2_with_one_line_naming_the_field(tmp_path, case_id, mutation, expected_path):
    raw, overrides = apply_case(load_raw(CONFIGS / "cantilever.yaml"), mutation)
    path = tmp_path / "case.yaml"
    path.write_text(yaml.safe_dump(raw))
    args = ["build-model", "--config", str(path), "--out", str(tmp_path / "out")]
    for override in overrides:
        args += ["--set", override]
    code, _, stderr = run(*args)
    assert code == 2, stderr
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr
    assert expected_path in lines[0]


def test_missing_config_file_is_a_usage_error(tmp_path):
    code, _, stderr = run("build-model", "--config", str(tmp_path / "nope.yaml"))
    assert code == 2 and "nope.yaml" in stderr and "Traceback" not in stderr


def test_build_model_json_contract_and_cache(tmp_path):
    out = str(tmp_path / "fw")
    code, first, _ = run("build-model", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", out, "--json")
    assert code == 0 and first["recomputed"] is True
    assert first["n_modes"] == 120 and len(first["frequencies_hz"]) == 120
    assert np.all(np.diff(first["frequencies_hz"]) >= 0) and first["frequencies_hz"][:6] == [0.0] * 6
    assert first["mass_kg"] == pytest.approx(952.749, abs=1e-3)  # 725.749 + 227 kg payload
    assert len(first["center_of_mass_m"]) == 3 and Path(first["artefact"]).name == "modes.h5"
    # unchanged inputs: reused
    code, again, _ = run("build-model", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", out, "--json")
    assert code == 0 and again["recomputed"] is False
    assert again["frequencies_hz"] == pytest.approx(first["frequencies_hz"], rel=1e-12)
    # one stiffness changed: recomputed, and the first elastic frequency moves as sqrt(EI)
    code, stiffer, _ = run(
        "build-model", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", out, "--json",
        "--set", "structure.sections.wing.EI2=2.0662e6",
    )
    assert code == 0 and stiffer["recomputed"] is True
    assert stiffer["frequencies_hz"][6] / first["frequencies_hz"][6] == pytest.approx(np.sqrt(2.0), rel=0.05)
    # the payload change (masses section) also invalidates the cache
    code, light, _ = run(
        "build-model", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", out, "--json",
        "--set", "masses.payload.mass_kg=0",
    )
    assert code == 0 and light["recomputed"] is True and light["mass_kg"] == pytest.approx(725.749, abs=1e-3)
    # --force recomputes
    code, forced, _ = run(
        "build-model", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", out, "--json", "--force",
        "--set", "masses.payload.mass_kg=0",
    )
    assert forced["recomputed"] is True


def test_corrupt_artefact_is_recomputed(tmp_path):
    out = tmp_path / "c"
    args = ("build-model", "--config", str(CONFIGS / "cantilever.yaml"), "--out", str(out), "--json")
    assert run(*args)[0] == 0
    path = out / "modes.h5"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])  # truncated, e.g. by a full disk
    code, payload, stderr = run(*args)
    assert code == 0 and payload["recomputed"] is True and "corrupt" in stderr


def test_static_json_contract(tmp_path):
    code, payload, _ = run(
        "static", "--config", str(CONFIGS / "cantilever.yaml"), "--out", str(tmp_path), "--json",
        "--set", "loads.0.force_N=[0,0,-10]", "--set", "modes.n_modes=40",
    )
    assert code == 0 and payload["converged"] is True and payload["iterations"] >= 1
    assert set(payload["displacements_m"]) == {"root", "mid", "tip"}
    assert payload["displacements_m"]["tip"][2] == pytest.approx(-10 * 1000 / 3e4, rel=2e-3)  # P L^3 / 3 EI
    assert payload["rotations_rad"]["tip"][1] == pytest.approx(10 * 100 / 2e4, rel=2e-3)  # P L^2 / 2 EI


def test_static_on_a_free_aircraft_is_a_clear_error(tmp_path):
    code, _, stderr = run("static", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", str(tmp_path))
    assert code == 2 and "clamped" in stderr


def test_vibrate_conserves_energy(tmp_path):
    code, payload, _ = run(
        "vibrate", "--config", str(CONFIGS / "cantilever.yaml"), "--out", str(tmp_path), "--json",
        "--set", "modes.n_modes=8", "--set", "vibration.initial_q2={1: 2.0, 3: 1.0}",
        "--set", "vibration.duration_s=3", "--set", "integrator.rtol=1e-11", "--set", "integrator.atol=1e-12",
    )
    assert code == 0 and payload["status"] == "completed"
    assert payload["energy_initial_J"] == pytest.approx(0.5 * (4.0 + 1.0))
    assert payload["energy_relative_drift"] < 1e-8


def test_console_script_runs_in_a_subprocess(tmp_path):
    """The installed entry point (with the BLAS thread cap) and its exit code."""
    result = subprocess.run(
        [sys.executable, "-m", "vfapipe.cli", "build-model", "--config", str(CONFIGS / "cantilever.yaml"),
         "--out", str(tmp_path), "--json", "--set", "structure.sections.uniform.GJ=-1"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 2 and "structure.sections.uniform.GJ" in result.stderr


def test_downstream_stage_recomputes_when_upstream_changes(tmp_path):
    """assemble (intrinsic.h5) depends on modes.h5: a stiffness change recomputes both; nothing changed, neither."""
    base = ("--config", str(CONFIGS / "cantilever.yaml"), "--out", str(tmp_path), "--json", "--set", "modes.n_modes=12")
    assert run("assemble", *base)[1]["recomputed"] is True
    assert run("assemble", *base)[1]["recomputed"] is False
    code, payload, stderr = run("assemble", *base, "--set", "structure.sections.uniform.EI2=2e4")
    assert code == 0 and payload["recomputed"] is True
    assert "build-model: recomputing (config changed)" in stderr and "upstream modes.h5 changed" in stderr


def test_benchmark_runner_quick_smoke(tmp_path):
    """`make bench` must keep working (figures are not asserted here: speed is never a unit test)."""
    out = tmp_path / "bench.json"
    result = subprocess.run(
        [sys.executable, str(CONFIGS.parent / "benchmarks" / "run_benchmarks.py"), "--quick", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["quadratic_terms"] and data["criterion"]["status"] in {"SKIP", "PASS"}
    for key in ("static_newton_45deg_bend_s", "trim_wall_s"):  # issue 10 contract: both Jacobians, machine
        assert {"analytic", "finite_difference", "speedup", "machine"} <= data[key].keys()
