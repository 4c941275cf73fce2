"""Flight dynamics of the trimmed flying wing vs payload (issue 4).

Seed (Section IV.A): at 227 kg payload the open-loop aircraft is dynamically unstable through the phugoid
(THEORY §7.3 prototype: 0.059 ± 0.559i at 227 kg; -0.079 ± 0.109i at 0 kg).  No published onset payload exists;
the measured onset is reported (172.6 kg with the shipped config, 25 kg steps).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.helpers import CONFIGS
from vfapipe.cli import app


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("stability")
    result = CliRunner().invoke(
        app,
        ["stability", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", str(out), "--json",
         "--sweep", "payload=0:225:75", "--jobs", "2"],
    )
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1]), out


def test_phugoid_is_stable_when_light_and_unstable_at_227_kg(sweep):
    data, _ = sweep
    phugoid = np.array(data["phugoid"])
    assert phugoid[0][0] < -0.05 and phugoid[1][0] < 0.0  # 0 and 75 kg: stable
    assert phugoid[-1][0] > 0.03  # 225 kg: unstable pair
    period = 2 * np.pi / phugoid[-1][1]
    assert 8.0 < period < 14.0  # THEORY §7.3: ~11 s
    onset = data["phugoid_unstable_above_payload"]
    assert onset is not None and 120.0 < onset < 220.0
    print(f"\nphugoid unstable above {onset:.1f} kg payload (75 kg steps)")


def test_every_other_mode_is_stable_and_heading_is_the_exact_zero(sweep):
    data, _ = sweep
    light = data["points"][0]
    eig = np.array(light["eigenvalues"])
    assert eig[0][0] == pytest.approx(0.0, abs=1e-6)  # psi3 (heading) neutral mode
    assert np.all(eig[1:, 0] < 0.0)
    modes = light["flight_modes"]
    assert {"phugoid", "short_period", "dutch_roll", "spiral"} <= set(modes)
    assert modes["short_period"][0] < modes["phugoid"][0]  # short period much better damped


def test_sweep_resumes_from_its_point_cache(sweep):
    """Re-running the same sweep reads every point from its JSON cache (a killed sweep resumes)."""
    data, out = sweep
    cached = sorted((out / "sweeps" / "stability_payload").glob("*.json"))
    assert len(cached) == len(data["values"])
    stamps = {p: p.stat().st_mtime_ns for p in cached}
    result = CliRunner().invoke(
        app,
        ["stability", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", str(out), "--json",
         "--sweep", "payload=0:225:75"],
    )
    again = json.loads(result.stdout.strip().splitlines()[-1])
    assert again["phugoid"] == data["phugoid"]
    assert {p: p.stat().st_mtime_ns for p in cached} == stamps  # nothing recomputed or rewritten
