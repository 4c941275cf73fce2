"""Large static deflections of the clamped cantilever (issue 3 verification).

References (tests/references/):
  cantilever_tip_dead_load_elastica.yaml  — Mattiasson (1981) elastica, exact shooting values;
  cantilever_tip_follower_load.yaml       — follower tip force, exact shooting values.
Both are for an inextensible, shear-rigid beam; the shipped cantilever has EA L^2/EI = 1e7.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tests.helpers import REFERENCES, shipped
from vfapipe.structure.cases import run_static
from vfapipe.structure.dynamics import build_structural_system
from vfapipe.structure.model import build_structural_model
from vfapipe.structure.solvers import solve_static

L, EI = 10.0, 1.0e4


def _reference(name: str) -> dict:
    with open(REFERENCES / name) as fh:
        return yaml.safe_load(fh)["computed_here_exact"]


def _tip(load: float, kind: str, n_modes: int, n_elements: int = 20):
    cfg = shipped(
        "cantilever",
        f"modes.n_modes={n_modes}",
        f"loads.0.force_N=[0,0,{-load * EI / L**2}]",
        f"loads.0.kind={kind}",
        f"structure.segments.0.n_elements={n_elements}",
        "structure.segments.0.node_names={}",
    )
    case = run_static(cfg, build_structural_model(cfg))
    assert case.solution.converged
    dx, _, dz = case.displacements["tip"]
    return -dx / L, -dz / L, case.rotations["tip"][1]


@pytest.fixture(scope="module")
def dead_reference():
    return _reference("cantilever_tip_dead_load_elastica.yaml")


@pytest.mark.parametrize("load", [0.5, 2.0, 5.0, 10.0])
def test_dead_tip_load_matches_elastica_with_all_modes(dead_reference, load):
    """All 120 modes of the 20-element mesh: within 0.1 % of Mattiasson's elastica (issue asks 1 % at PL^2/EI=10)."""
    i = dead_reference["PL2_over_EI"].index(load)
    u, w, rot = _tip(load, "dead", 120)
    assert w == pytest.approx(dead_reference["w_over_L_deflection"][i], rel=1e-3)
    assert u == pytest.approx(dead_reference["u_over_L_axial_shortening"][i], rel=2e-3, abs=1e-4)
    assert rot == pytest.approx(dead_reference["tip_rotation_rad"][i], rel=1e-3)


def test_dead_tip_load_converges_with_mode_count(dead_reference):
    """Convergence table at PL^2/EI = 10 (axial-force modes are needed: the tip force turns axial)."""
    w_ref = dead_reference["w_over_L_deflection"][-1]
    errors = {}
    for n_modes in (30, 60, 90, 120):
        errors[n_modes] = abs(_tip(10.0, "dead", n_modes)[1] / w_ref - 1.0)
    print("\nmodes  |w/L error| at PL^2/EI = 10\n" + "\n".join(f"{n:5d}  {e:.2e}" for n, e in errors.items()))
    values = list(errors.values())
    assert max(values[1:]) <= values[0] * 1.01  # more modes never make it (materially) worse
    # with EA L^2/EI = 1e7 the axial-force modes sit at the top of the spectrum (modes > 60): below that the
    # rotating tip force cannot be carried axially and the error stalls at ~12 %
    assert errors[90] < 1e-3 and errors[120] < 1e-3 and errors[30] > 1e-2


def test_follower_tip_load_matches_exact_solution():
    """Tolerance 2e-3 (reference file) on the shipped 20-element mesh up to PL^2/EI = 7; at 10 the beam curls
    past the vertical and the O(h^2) mesh error shows: it drops ~4x from 20 to 40 elements."""
    ref = _reference("cantilever_tip_follower_load.yaml")
    for load in (1.0, 4.0, 7.0):
        i = ref["PL2_over_EI"].index(load)
        u, w, rot = _tip(load, "follower", 120)
        assert w == pytest.approx(ref["w_over_L_deflection"][i], abs=2e-3)
        assert u == pytest.approx(ref["u_over_L_axial_shortening"][i], abs=2e-3)
        assert rot == pytest.approx(ref["tip_rotation_rad"][i], abs=2e-3)
    i = ref["PL2_over_EI"].index(10.0)
    exact = np.array([ref["u_over_L_axial_shortening"][i], ref["w_over_L_deflection"][i], ref["tip_rotation_rad"][i]])
    err20 = np.abs(np.array(_tip(10.0, "follower", 120, 20)) - exact).max()
    err40 = np.abs(np.array(_tip(10.0, "follower", 240, 40)) - exact).max()
    print(f"\nfollower PL^2/EI=10: max error 20 el {err20:.2e}, 40 el {err40:.2e}")
    assert err20 < 4e-3 and err40 < 1e-3 and err20 / err40 > 3.0


def test_small_dead_load_matches_linear_fe():
    """PL^2/EI = 1e-4: the nonlinear modal solution equals the linear FE solution K u = f to 1e-6."""
    cfg = shipped("cantilever", "modes.n_modes=120", "loads.0.force_N=[0,0,-0.01]")
    model = build_structural_model(cfg)
    case = run_static(cfg, model)
    t = model.fe.constraint
    f = np.zeros(model.fe.stiffness.shape[0])
    f[6 * model.mesh.node_names["tip"] + 2] = -0.01
    u = t @ np.linalg.solve(t.T @ model.fe.stiffness @ t, t.T @ f)
    tip = 6 * model.mesh.node_names["tip"]
    assert case.displacements["tip"][2] == pytest.approx(u[tip + 2], rel=1e-6)
    assert case.displacements["tip"][2] == pytest.approx(-0.01 * L**3 / (3 * EI), rel=1e-5)  # PL^3/3EI (+shear)


def _self_weight_tip(gravity: float, n_modes: int) -> tuple[float, np.ndarray]:
    cfg = shipped("cantilever", f"modes.n_modes={n_modes}", f"flight.gravity={gravity}")
    model = build_structural_model(cfg)
    system = build_structural_system(model.mesh, model.modes, gravity)
    sol = solve_static(system, load_steps=5)
    assert sol.converged
    positions = system.shape(sol.q2, np.eye(3), system.root_position).positions
    tip = model.mesh.node_names["tip"]
    return positions[tip, 2] - model.mesh.node_xyz[tip, 2], model


def test_self_weight_small_load_matches_linear_fe():
    """Gravity projected on the deformed shape (eq. (5)): tiny g reproduces K u = M g (and q L^4 / 8 EI)."""
    g = 1e-3
    tip_dz, model = _self_weight_tip(g, 120)
    t = model.fe.constraint
    weight = model.fe.mass @ np.tile([0, 0, -g, 0, 0, 0], model.mesh.n_nodes)
    u = t @ np.linalg.solve(t.T @ model.fe.stiffness @ t, t.T @ weight)
    assert tip_dz == pytest.approx(u[6 * model.mesh.node_names["tip"] + 2], rel=1e-6)
    # lumped load on 20 elements vs the continuous q L^4 / (8 EI): O(h^2) difference
    assert tip_dz == pytest.approx(-1.0 * g * L**4 / (8 * EI), rel=2e-3)


def test_self_weight_large_load_converges_with_modes():
    """q L^3 / EI = 9.81: large deflection; the tip deflection converges as modes are added."""
    tips = {n: _self_weight_tip(9.81, n)[0] for n in (20, 40, 80, 120)}
    print("\nmodes  tip dz under self weight [m]\n" + "\n".join(f"{n:5d}  {v:.6f}" for n, v in tips.items()))
    ref = tips[120]
    errors = [abs(tips[n] - ref) for n in (20, 40, 80)]
    # bending modes alone give 0.3 %; the axial-force modes (beyond mode 60) carry the rest
    assert errors[0] < 5e-3 * abs(ref) and errors[2] < 1e-6 * abs(ref)
    linear = -9.81 * L**4 / (8 * EI)
    assert abs(ref) < abs(linear)  # the large deflection is shorter than linear theory
