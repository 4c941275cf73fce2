"""Steady climbing-turn trims of the flying wing (THEORY §9.5; seed Section IV.C.3).

Independent references: the level trim of :mod:`vfapipe.trim.solver` (a different residual: T0e v0 = (0, V, 0),
least squares on an overdetermined system) for the level point; the rigid-body coordinated-turn bank angle
tan φ = V ω_T / g; the kinematics of a steady turn (constant yaw rate ω_T, horizontal radius V/ω_T) for the full
nonlinear model flown open loop with the library's own trim inputs.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe.campaigns.closed_loop import PLANT_INTEGRATOR
from vfapipe.campaigns.tracking import fit_circle, flight_state, fly_open_loop
from vfapipe.config.errors import ConfigError
from vfapipe.pipeline import stage_turns
from vfapipe.trim.perturbation import total_mass
from vfapipe.trim.turns import (
    continuation_order,
    level_speed,
    resultant_forces,
    rigid_bank_angle,
    turn_problem,
)

OMEGA = 0.05  # rad/s: the turn of the bank-angle check (issue 12)
GRID = ["turns.omega_T_rad_s=[-0.025,0.0,0.025,0.05]", "turns.v_T_m_s=[0.0,0.5]"]


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """(perturbation model, library, config) on a coarse grid: 8 points, ~30 s."""
    out = tmp_path_factory.mktemp("fw_turns")
    cfg = shipped("flying_wing", *GRID)
    perturbation, lib, _ = stage_turns(cfg, out, log=lambda message: None)
    return perturbation, lib, cfg


def _index(grid, value):
    return int(np.flatnonzero(np.isclose(grid, value))[0])


def test_every_grid_point_converges_to_the_trim_tolerance(library):
    _, lib, cfg = library
    assert lib.converged.all()
    assert np.all(lib.residual <= cfg.trim.tolerance)


def test_level_point_is_the_level_trim(library):
    perturbation, lib, cfg = library
    i, j = _index(lib.omega_T, 0.0), _index(lib.v_T, 0.0)
    trim = np.asarray(perturbation.trim.state)
    layout = perturbation.system.structure.layout
    q = perturbation.from_full(lib.states[i, j])
    scale = perturbation.state_scales()
    # the two residuals differ, so agreement is to the solvers' tolerance (|R| ~ 1e-8 in SI), not round-off
    assert np.max(np.abs(q) / scale) < 1e-8
    np.testing.assert_allclose(lib.states[i, j][layout.quat], trim[layout.quat], atol=1e-9)
    np.testing.assert_allclose(lib.u_ref[i, j], 0.0, atol=1e-7)
    np.testing.assert_allclose(lib.y_ref[i, j], 0.0, atol=1e-7)
    assert abs(lib.bank[i, j]) < 1e-9


def test_turn_residual_vanishes_at_the_stored_turn(library):
    perturbation, lib, cfg = library
    problem = turn_problem(perturbation, list(cfg.turns.channels))
    i, j = _index(lib.omega_T, OMEGA), _index(lib.v_T, 0.5)
    state = lib.states[i, j]
    # rebuild z from the stored state and check the residual independently of the solver's bookkeeping
    layout = perturbation.system.structure.layout
    z = np.concatenate([state[layout.q1], state[layout.q2], state[perturbation.system.lag],
                        [lib.pitch[i, j], lib.bank[i, j]], lib.u_ref[i, j][list(problem.channels)]])
    assert np.max(np.abs(problem.residual(z, OMEGA, 0.5))) <= cfg.trim.tolerance
    velocity = flight_state(perturbation, state).velocity
    assert velocity[2] == pytest.approx(0.5, abs=1e-8)  # climb rate
    assert np.linalg.norm(velocity) == pytest.approx(problem.speed, abs=1e-8)


def test_bank_angle_is_the_coordinated_turn_bank_less_the_fin_side_force(library):
    """tan φ = V ω_T / g for a rigid aircraft whose lift alone turns it: 3.56° at 0.05 rad/s. Our wing banks
    3.26° (8.4 % less). The deficit is not the wing's flexibility: the three vertical pods (side-normal strips)
    carry 55 N, 9.4 % of the centripetal force m V ω_T = 581 N, and the same 8.3 % deficit appears with a 100x
    stiffer wing without dihedral (whose aerodynamic resultant then leans exactly atan(V ω_T / g): 580.5 of
    581.2 N; docs/theory_choices.md). Asserted: bank within 10 % below the rigid value, fins 7-12 % of m V ω_T,
    resultant horizontal force within 4 % of m V ω_T and vertical within 0.2 % of the weight (the flexible
    aircraft's truncated modal inertia gives the 3.3 % shortfall), sign (left turn: left wing down, ψ2 < 0),
    and the bank is odd in ω_T."""
    perturbation, lib, cfg = library
    j = _index(lib.v_T, 0.0)
    i = _index(lib.omega_T, OMEGA)
    speed = level_speed(perturbation)
    assert speed == pytest.approx(cfg.flight.speed, abs=1e-6)
    rigid = rigid_bank_angle(OMEGA, speed, cfg.flight.gravity)
    bank = -lib.bank[i, j]
    assert rigid == pytest.approx(np.radians(3.559), abs=1e-4)
    assert 0.90 * rigid < bank < rigid
    mass = total_mass(perturbation.system)
    forces = resultant_forces(perturbation, lib.states[i, j], lib.u_ref[i, j])
    total = sum(forces.values())
    centripetal = mass * speed * OMEGA
    assert 0.07 * centripetal < -forces["fins"][0] < 0.12 * centripetal  # towards the centre (−x)
    assert -total[0] == pytest.approx(centripetal, rel=0.04)
    assert total[2] == pytest.approx(mass * cfg.flight.gravity, rel=2e-3)
    ratio = -lib.bank[_index(lib.omega_T, 0.025), j] / rigid_bank_angle(0.025, speed, cfg.flight.gravity)
    assert 0.90 < ratio < 1.0
    assert lib.bank[_index(lib.omega_T, -0.025), j] == pytest.approx(-lib.bank[_index(lib.omega_T, 0.025), j],
                                                                    rel=1e-6)


def test_steady_turn_flown_open_loop_keeps_its_turn_rate_and_radius(library):
    """Full nonlinear model from the 0.05 rad/s library trim with its own inputs held, for one full turn
    (2π/ω_T = 126 s, exponential plant integrator): yaw rate and radius of the reference-node path stay within
    2 %, altitude within 5 cm (issue 12). The unstable phugoid (+0.082 1/s) grows only from the trim residual
    (~1e-10), e^(0.082·126) ~ 3e4 times, so the turn holds for the whole lap."""
    perturbation, lib, _ = library
    i, j = _index(lib.omega_T, OMEGA), _index(lib.v_T, 0.0)
    duration = float(np.ceil(2.0 * np.pi / OMEGA))
    flight = fly_open_loop(perturbation, lib.states[i, j], lib.u_ref[i, j], duration, 1.0, PLANT_INTEGRATOR)
    assert flight.status == "completed"
    assert flight.t[-1] == pytest.approx(duration)
    assert flight.heading[-1] - flight.heading[0] > 2.0 * np.pi  # one full turn flown
    mean_rate = (flight.heading[-1] - flight.heading[0]) / flight.t[-1]
    assert mean_rate == pytest.approx(OMEGA, rel=0.02)
    np.testing.assert_allclose(flight.yaw_rate, OMEGA, rtol=0.02)
    _, radius = fit_circle(flight.positions[:, :2])
    speed = np.linalg.norm(flight_state(perturbation, lib.states[i, j]).velocity[:2])
    assert radius == pytest.approx(speed / OMEGA, rel=0.02)
    np.testing.assert_allclose(flight.positions[:, 2], 0.0, atol=0.05)  # level


def test_interpolation_is_bilinear_between_grid_points(library):
    _, lib, _ = library
    j0, j1 = _index(lib.v_T, 0.0), _index(lib.v_T, 0.5)
    i0, i1 = _index(lib.omega_T, 0.025), _index(lib.omega_T, 0.05)
    y_mid, u_mid = lib.references(0.0375, 0.25)
    expected = 0.25 * (lib.y_ref[i0, j0] + lib.y_ref[i1, j0] + lib.y_ref[i0, j1] + lib.y_ref[i1, j1])
    np.testing.assert_allclose(y_mid, expected, rtol=1e-12)
    np.testing.assert_allclose(lib.references(0.05, 0.0)[1], lib.u_ref[i1, j0], rtol=1e-12)
    with pytest.raises(ConfigError, match="tracking.omega_limit_rad_s"):
        lib.check_range(0.1, "tracking.omega_limit_rad_s")


def test_continuation_visits_every_point_once_after_a_predecessor():
    omegas, climbs = np.array([-0.1, -0.05, 0.0, 0.05]), np.array([-1.0, 0.0, 1.0])
    order = continuation_order(omegas, climbs)
    points = [point for point, _ in order]
    assert sorted(points) == sorted((i, j) for i in range(4) for j in range(3))
    seen = set()
    for point, previous in order:
        assert all(p in seen for p in previous)
        seen.add(point)


@pytest.mark.parametrize(
    "override, field",
    [("turns.omega_T_rad_s=[0.01,0.02]", "turns.omega_T_rad_s"), ("turns.v_T_m_s=[0.5,0.0]", "turns.v_T_m_s"),
     ("turns.channels=[delta_s,delta_s,F_s,F_a]", "turns.channels")],
)
def test_bad_grids_name_the_field(tmp_path, override, field):
    from typer.testing import CliRunner

    from tests.helpers import CONFIGS
    from vfapipe.cli import app

    result = CliRunner().invoke(app, ["turns", "--config", str(CONFIGS / "flying_wing.yaml"), "--out",
                                      str(tmp_path), "--set", override])
    assert result.exit_code == 2
    assert field in result.stderr


def test_turn_jacobian_equals_central_differences(library):
    """The closed-form Newton Jacobian of the turn residual (attitude ψ1, ψ2 and channel columns included), at
    a climbing turn of the library, against central differences of R (tests/jacobian_checks.py)."""
    from tests.jacobian_checks import assert_blocks, central_jacobian

    perturbation, lib, cfg = library
    problem = turn_problem(perturbation, cfg.turns.channels)
    i, j = _index(lib.omega_T, OMEGA), _index(lib.v_T, 0.5)
    y, lay, system = lib.states[i, j], perturbation.system.structure.layout, perturbation.system
    z = np.concatenate([y[lay.q1], y[lay.q2], y[system.lag], [lib.pitch[i, j], lib.bank[i, j]],
                        lib.u_ref[i, j][list(problem.channels)]])
    assert np.max(np.abs(problem.residual(z, OMEGA, 0.5))) < 1e-6  # the library point is the turn trim
    n = problem.n_states
    blocks = {"states": slice(0, n), "attitude": slice(n, n + 2), "channels": slice(n + 2, None)}
    rows = {"rates": slice(0, n), "kinematics": slice(n, None)}
    assert_blocks(problem.jacobian(z, OMEGA, 0.5), central_jacobian(lambda x: problem.residual(x, OMEGA, 0.5), z),
                  rows, blocks)
