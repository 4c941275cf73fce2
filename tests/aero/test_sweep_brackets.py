"""Honest flutter/divergence brackets and modal damping of `vfa stability --sweep speed=...` (issue 9, items 3
and 5): an onset is a number only when the sweep brackets it; a sweep end point is never a crossing.

Independent references: an analytic state-matrix family (roots V - 3 +- 7i, V - 5, a neutral oscillator and
a stable lag) whose damping ratio zeta = -(V - 3)/sqrt((V - 3)^2 + 49) is known in closed form; and the HALE
wing's bracketed onsets 32.656 m/s (flutter) / 37.154 m/s (divergence) from tests/references/phc_hale_wing.yaml
(2-state Jones strip model).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.aero.test_flutter_cli import stability
from tests.helpers import CONFIGS
from vfapipe.aero.stability import flutter_search
from vfapipe.cli import app


def A_at(speed: float) -> np.ndarray:
    A = np.zeros((6, 6))
    A[0:2, 0:2] = [[0.0, -40.0], [40.0, 0.0]]  # undamped, speed-independent: neutral, not aeroelastic
    A[2:4, 2:4] = [[speed - 3.0, -7.0], [7.0, speed - 3.0]]
    A[4, 4] = speed - 5.0
    A[5, 5] = -2.0
    return A


def test_bracketed_onsets_are_numbers():
    result = flutter_search(A_at, [1.0, 2.0, 4.0, 6.0])
    assert result.flutter_speed == pytest.approx(3.0, abs=1e-4) and result.flutter_bracket is None
    assert result.divergence_speed == pytest.approx(5.0, abs=1e-4) and result.divergence_bracket is None


def test_sweep_starting_above_flutter_reports_below_range_not_its_first_speed():
    result = flutter_search(A_at, [3.5, 4.0, 4.5, 6.0])
    assert np.isnan(result.flutter_speed) and result.flutter_bracket == "below_range"
    assert result.divergence_speed == pytest.approx(5.0, abs=1e-4)
    everywhere = flutter_search(A_at, [5.5, 6.0])
    assert np.isnan(everywhere.flutter_speed) and everywhere.flutter_bracket == "below_range"
    assert np.isnan(everywhere.divergence_speed) and everywhere.divergence_bracket == "below_range"


def test_stable_sweep_reports_above_range():
    result = flutter_search(A_at, [0.5, 1.0, 2.5])
    assert np.isnan(result.flutter_speed) and result.flutter_bracket == "above_range"
    assert np.isnan(result.divergence_speed) and result.divergence_bracket == "above_range"


def test_damping_ratio_is_that_of_the_least_damped_aeroelastic_root():
    speeds = np.array([0.5, 1.0, 2.5, 3.5])
    result = flutter_search(A_at, speeds)
    expected = -(speeds - 3.0) / np.hypot(speeds - 3.0, 7.0)  # the neutral +-40i oscillator is left out
    np.testing.assert_allclose(result.damping_ratio, expected, rtol=1e-12)
    np.testing.assert_allclose(result.damping_frequency, 7.0, rtol=1e-12)


def test_hale_sweep_above_flutter_is_below_range_in_json_and_table(tmp_path):
    """Issue 9 case 3: the sweep starts above the 32.66 m/s flutter speed."""
    result = CliRunner().invoke(app, ["stability", "--config", str(CONFIGS / "hale_wing.yaml"), "--out",
                                      str(tmp_path), "--json", "--sweep", "speed=34:40:2"])
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert result.stdout.count("below range (unstable at 34)") == 2  # flutter speed and frequency rows
    assert out["flutter_speed_m_s"] is None and out["flutter_bracket"] == "below_range"
    assert out["flutter_frequency_rad_s"] is None
    assert out["divergence_speed_m_s"] == pytest.approx(37.154, rel=1e-3) and out["divergence_bracket"] is None
    assert out["least_damping_ratio"][0] < 0.0  # the flutter mode grows at 34 m/s
    assert out["n_modes"] == 20 and out["warnings"] == []


def test_hale_sweep_below_both_onsets_is_above_range(tmp_path):
    out = stability(tmp_path, "--sweep", "speed=20:30:5")
    assert out["flutter_speed_m_s"] is None and out["flutter_bracket"] == "above_range"
    assert out["divergence_speed_m_s"] is None and out["divergence_bracket"] == "above_range"
    zeta = np.array(out["least_damping_ratio"])
    assert np.all(zeta > 0.0) and np.all(zeta < 0.05)  # lightly damped but damped below flutter


def test_hale_bracketed_sweep_damping_changes_sign_at_flutter(tmp_path):
    out = stability(tmp_path, "--sweep", "speed=28:36:2")
    assert out["flutter_speed_m_s"] == pytest.approx(32.656, rel=1e-3) and out["flutter_bracket"] is None
    speeds, zeta = np.array(out["speeds_m_s"]), np.array(out["least_damping_ratio"])
    assert np.all(zeta[speeds < 32.656] > 0.0) and np.all(zeta[speeds > 32.656] < 0.0)
