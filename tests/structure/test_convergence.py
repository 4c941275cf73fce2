"""Modal-convergence checks of solved stages (issue 9, item 2): the shipped cantilever reproduces the elastica,
truncated bases that cannot carry the load path are flagged (stderr and JSON ``warnings``), mode requests above
what the mesh has are reported, and the converged flying-wing trim raises no warning.

References: tests/references/cantilever_tip_dead_load_elastica.yaml (Mattiasson 1981, quoted; exact elastica
computed here) and cantilever_tip_follower_load.yaml (computed_here_exact), both at PL^2/EI = 10 / 5.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tests.helpers import CONFIGS, REFERENCES, shipped
from tests.test_cli import run
from vfapipe.aero.model import build_aeroelastic_system
from vfapipe.structure.convergence import LOAD_PATH_TOLERANCE, aeroelastic_load_path, required_resultants
from vfapipe.structure.model import build_structural_model
from vfapipe.trim.solver import solve_trim

L, EI = 10.0, 1.0e4


def _exact(name: str, load: float) -> tuple[float, float]:
    with open(REFERENCES / name) as fh:
        ref = yaml.safe_load(fh)["computed_here_exact"]
    k = ref["PL2_over_EI"].index(load)
    return ref["u_over_L_axial_shortening"][k], ref["w_over_L_deflection"][k]


def _static(tmp_path, load: float, kind: str, *overrides: str):
    code, payload, stderr = run(
        "static", "--config", str(CONFIGS / "cantilever.yaml"), "--out", str(tmp_path), "--json",
        "--set", f"loads.0.force_N=[0,0,{-load * EI / L**2}]", "--set", f"loads.0.kind={kind}", *overrides,
    )
    assert code == 0, stderr
    dx, _, dz = payload["displacements_m"]["tip"]
    return payload, stderr, -dx / L, -dz / L


@pytest.mark.parametrize("name, load, kind", [
    ("cantilever_tip_dead_load_elastica.yaml", 10.0, "dead"),
    ("cantilever_tip_follower_load.yaml", 5.0, "follower"),
])
def test_shipped_cantilever_reproduces_the_elastica_without_warnings(tmp_path, name, load, kind):
    payload, stderr, u, w = _static(tmp_path, load, kind)
    u_ref, w_ref = _exact(name, load)
    assert (u, w) == (pytest.approx(u_ref, abs=1e-3), pytest.approx(w_ref, abs=1e-3))
    assert payload["n_modes"] == 70 and payload["warnings"] == [] and "warning" not in stderr


@pytest.mark.parametrize("load, kind", [(10.0, "dead"), (5.0, "follower")])
def test_sixty_mode_cantilever_of_issue_9_is_flagged(tmp_path, load, kind):
    """Issue 9 case 1: 60 modes (no axial mode) give w/L 0.712 / u/L 1.110: exit 0 but a loud warning."""
    payload, stderr, _, _ = _static(tmp_path, load, kind, "--set", "modes.n_modes=60")
    assert payload["n_modes"] == 60 and len(payload["warnings"]) == 1
    text = payload["warnings"][0]
    assert text.startswith("modal truncation: the 60-mode basis leaves") and "the mesh has 80 modes" in text
    assert "axial force" in text if kind == "dead" else "element" in text
    assert f"warning: {text}" in stderr


def test_mode_request_above_the_mesh_is_reported(tmp_path):
    """Issue 9 case 2: 120 modes asked of a 20-element cantilever that has 80."""
    payload, stderr, _, _ = _static(tmp_path, 1.0, "dead", "--set", "modes.n_modes=120")
    assert payload["n_modes"] == 80
    expected = "modes.n_modes = 120 exceeds the 80 modes of the mesh (DOFs without mass carry none): using 80"
    assert payload["warnings"] == [expected] and f"warning: {expected}" in stderr


def test_required_resultants_of_a_tip_load_on_a_straight_beam():
    """Outboard sum on a 2-element straight beam along x: tip force (0, 0, -P) gives shear -P and moment
    M2 = P (L - x_mid) in the element frames (independent statics)."""
    p = 7.0
    nodes = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    frames = np.repeat(np.eye(3)[None], 3, 0)
    outboard = np.array([[0.0, 1, 1], [0.0, 0, 1]])
    loads = np.zeros((3, 6))
    loads[2, 2] = -p
    mids = np.array([[0.5, 0, 0], [1.5, 0, 0]])
    out = required_resultants(outboard, nodes, frames, loads, mids, frames[:2])
    np.testing.assert_allclose(out[:, 2], [-p, -p])
    np.testing.assert_allclose(out[:, 4], [1.5 * p, 0.5 * p])
    np.testing.assert_allclose(out[:, [0, 1, 3, 5]], 0.0, atol=1e-14)


def test_converged_flying_wing_trim_reports_its_modes_and_no_warning(tmp_path):
    """The shipped 120-mode flying-wing trim (500 lb payload; alpha within 0.015 deg of a 200-mode trim)
    carries its load path (measured moment error 0.001): `vfa trim` JSON has n_modes and an empty list."""
    code, payload, stderr = run("trim", "--config", str(CONFIGS / "flying_wing.yaml"), "--out", str(tmp_path),
                                "--json")
    assert code == 0, stderr
    assert payload["n_modes"] == 120 and payload["warnings"] == [] and "warning" not in stderr


def test_truncated_flying_wing_trim_is_flagged():
    """40 modes: trim alpha 0.8 deg off the converged value; the check measures a moment error of 0.11."""
    cfg = shipped("flying_wing", "modes.n_modes=40")
    model = build_structural_model(cfg)
    system = build_aeroelastic_system(cfg, model)
    trim = solve_trim(cfg, system, model.mass_properties.mass).trim
    check = aeroelastic_load_path(model, system, trim.state, trim.flaps, trim.thrust)
    assert check.moment_error > LOAD_PATH_TOLERANCE
    assert check.warning(40, 366).startswith("modal truncation: the 40-mode basis")
