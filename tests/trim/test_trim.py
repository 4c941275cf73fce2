"""Trim of the Patil–Hodges flying wing vs the published curves (issue 4).

Reference: tests/references/patil_hodges_flying_wing.yaml — Patil & Hodges (2006) trim curves
digitised by the AeroBeams authors (trust: digitised_from_figure), flexible and rigid, and the thrust
per motor (37 N, coarse) / profile-drag estimate 37.35 N.  Tolerances follow the file's suggested checks.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tests.helpers import CONFIGS, REFERENCES
from vfapipe.trim.sweep import run_sweep, trim_point

LB = 0.45359237
PAYLOADS_LB = [0.0, 100.0, 200.0, 300.0, 400.0, 500.0]
RIGID = [
    "structure.sections.wing.GJ=1.653e7",
    "structure.sections.wing.EI2=1.0331e8",
    "structure.sections.wing.EI3=1.2398e9",
]


@pytest.fixture(scope="module")
def reference():
    with open(REFERENCES / "patil_hodges_flying_wing.yaml") as fh:
        return yaml.safe_load(fh)["published_results"]


def _sweep(extra: list[str], tmp_path_factory) -> list[dict]:
    points = [[f"masses.payload.mass_kg={lb * LB}", *extra] for lb in PAYLOADS_LB]
    return run_sweep(trim_point, CONFIGS / "flying_wing.yaml", points, tmp_path_factory.mktemp("sweep"), n_jobs=2)


@pytest.fixture(scope="module")
def flexible(tmp_path_factory):
    return _sweep([], tmp_path_factory)


@pytest.fixture(scope="module")
def rigid(tmp_path_factory):
    return _sweep(RIGID, tmp_path_factory)


def _table(name, results, reference_kg, reference_value, key):
    rows = [
        (r["payload_kg"], r[key], float(np.interp(r["payload_kg"], reference_kg, reference_value))) for r in results
    ]
    print(f"\n{name}: payload [kg]  vfapipe  Patil-Hodges (digitised)\n" + "\n".join(
        f"  {p:8.2f}  {v:8.4f}  {ref:8.4f}" for p, v, ref in rows))
    return rows


def test_flexible_trim_angle_of_attack_matches_patil_hodges(flexible, reference):
    ref = reference["trim_flexible_PH2006"]
    for payload, value, published in _table("flexible AoA [deg]", flexible, ref["payload_kg"], ref["root_aoa_deg"], "alpha_deg"):
        tolerance = 0.15 if payload < 450 * LB else 0.25
        assert value == pytest.approx(published, abs=tolerance), payload


def test_flexible_trim_flap_matches_patil_hodges(flexible, reference):
    ref = reference["trim_flap_flexible_PH2006"]
    for payload, value, published in _table("flexible flap [deg]", flexible, ref["payload_kg"], ref["flap_deg"], "flap_deg"):
        tolerance = 0.5 if payload <= 300 * LB else 1.0
        assert value == pytest.approx(published, abs=tolerance), payload


def test_rigid_trim_matches_patil_hodges(rigid, reference):
    aoa, flap = reference["trim_rigid_PH2006"], reference["trim_flap_rigid_PH2006"]
    for payload, value, published in _table("rigid AoA [deg]", rigid, aoa["payload_kg"], aoa["root_aoa_deg"], "alpha_deg"):
        assert value == pytest.approx(published, abs=0.1), payload
    for payload, value, published in _table("rigid flap [deg]", rigid, flap["payload_kg"], flap["flap_deg"], "flap_deg"):
        assert value == pytest.approx(published, abs=0.4), payload


def test_trim_thrust_power_balance_and_residual(flexible, rigid):
    for r in flexible + rigid:
        assert r["thrust_per_engine_N"] == pytest.approx(37.4, rel=0.02)  # profile drag only (reference 37.35 N)
        assert r["residual"] < 1e-8
        power = r["power_W"]
        assert abs(power["total"]) < 1e-6 * power["thrust"]  # q1 . eta = 0 at an equilibrium
        # [U8]: with EA = 1e8 N and 120 modes the truncated basis represents the rigid translation: the
        # spurious gravity power stays below 0.2 % of the thrust power (it is ~8 % with EA = 1e10)
        assert abs(power["gravity"]) < 2e-3 * power["thrust"]


def test_flexible_wing_bends_up_more_with_payload(flexible):
    tips = [r["tip_deflection_m"] for r in flexible]
    assert all(b > a for a, b in zip(tips, tips[1:], strict=False))
    # THEORY §7.3 prototype (0 kg): tip rise 2.42 m above the centre = 2.117 m dihedral height + 0.30 m deflection
    assert tips[0] + 2.1171 == pytest.approx(2.42, abs=0.05)
    assert 8.0 < tips[-1] < 13.0


@pytest.mark.parametrize(
    "overrides, code, message",
    [
        (["flight.speed=0"], 2, "flight.speed"),
        (["flight.air_density=0"], 2, "flight.air_density"),
        (["flight.speed=2.0"], 1, "infeasible trim"),
        (["masses.payload.mass_kg=20000"], 1, "infeasible trim"),
        (["trim.max_thrust_per_engine_N=30"], 1, "more than trim.max_thrust_per_engine_N"),
        (["trim.flap_channel=delta_x"], 2, "trim.flap_channel"),
        (["modes.n_modes=30", "trim.max_iterations=1", "trim.gravity_steps=[1.0]"], 1, "did not converge"),
    ],
)
def test_bad_trim_inputs_fail_cleanly(tmp_path, overrides, code, message):
    from typer.testing import CliRunner

    from vfapipe.cli import app

    args = ["trim", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", str(tmp_path), "--json"]
    for override in overrides:
        args += ["--set", override]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == code, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
