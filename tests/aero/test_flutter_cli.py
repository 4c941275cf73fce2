"""`vfa stability --sweep speed=...` on the clamped HALE wing (issue 4 contract).

Reference: tests/references/phc_hale_wing.yaml — linear flutter with the 2-state Jones lag model
(computed_here_jones_2state) 32.656 m/s, 22.071 rad/s; PHC2001 quoted 32.21 m/s, 22.61 rad/s; nonlinear flutter
speed vs tip displacement (digitised PHC, deformation by a tip dead force, gravity off).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.helpers import CONFIGS
from vfapipe.cli import app


def stability(tmp_path, *args: str) -> dict:
    result = CliRunner().invoke(
        app, ["stability", "--config", str(CONFIGS / "hale_wing.yaml"), "--out", str(tmp_path), "--json", *args]
    )
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_linear_flutter_of_the_hale_wing(tmp_path):
    out = stability(tmp_path, "--sweep", "speed=20:40:2")
    assert out["flutter_speed_m_s"] == pytest.approx(32.656, rel=0.03)  # issue: 3 % (measured 0.02 %)
    assert out["flutter_frequency_rad_s"] == pytest.approx(22.071, rel=0.05)  # issue: 5 % (measured 0.01 %)
    assert out["flutter_speed_m_s"] == pytest.approx(32.21, rel=0.02)  # PHC2001's own value
    assert out["divergence_speed_m_s"] == pytest.approx(37.154, rel=0.01)


def test_flutter_speed_drops_with_static_tip_deflection(tmp_path):
    """Linearised about the statically deformed wing (tip dead force 20 N -> 1.35 m tip deflection).

    Digitised PHC at 1.35 m: about 24.1 m/s and 17.5 rad/s (from 32.1 m/s undeformed).  Measured here: 25.8 m/s
    and 17.8 rad/s — the drop is reproduced to within 2 m/s (the digitised undeformed value already sits
    0.5 m/s below the 2-state strip model).
    """
    out = stability(
        tmp_path, "--sweep", "speed=16:34:2", "--about", "static",
        "--set", "loads=[{node: tip, kind: dead, force_N: [0, 0, 20.0]}]",
    )
    tip = np.array([1.1339, 1.307, 1.4562])
    speed = np.array([25.772, 24.384, 23.414])
    published = float(np.interp(1.352, tip, speed))
    assert out["flutter_speed_m_s"] == pytest.approx(published, abs=2.0)
    assert out["flutter_speed_m_s"] < 0.85 * 32.656
    assert out["flutter_frequency_rad_s"] == pytest.approx(17.5, rel=0.05)


def test_bad_sweep_argument_is_a_usage_error(tmp_path):
    result = CliRunner().invoke(
        app, ["stability", "--config", str(CONFIGS / "hale_wing.yaml"), "--out", str(tmp_path), "--sweep", "speed=a:b"]
    )
    assert result.exit_code == 2 and "--sweep" in result.stderr


def test_report_draws_the_modes_and_the_flutter_sweep(tmp_path):
    stability(tmp_path, "--sweep", "speed=24:36:4")
    result = CliRunner().invoke(
        app, ["report", "--config", str(CONFIGS / "hale_wing.yaml"), "--out", str(tmp_path), "--json"]
    )
    assert result.exit_code == 0, result.stderr
    figures = json.loads(result.stdout.strip().splitlines()[-1])["figures"].values()
    names = {p.split("/")[-1] for p in figures}
    assert {"frequencies.png", "mode_shapes.png", "flutter_sweep.png"} <= names
    for path in figures:
        with open(path, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_report_without_artefacts_is_a_clear_error(tmp_path):
    result = CliRunner().invoke(app, ["report", "--config", str(CONFIGS / "hale_wing.yaml"), "--out", str(tmp_path)])
    assert result.exit_code == 2 and "vfa build-model" in result.stderr
