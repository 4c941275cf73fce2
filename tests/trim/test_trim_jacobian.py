"""Analytic trim Newton and linearisation at trim (issue 10): the closed-form Jacobians against central
differences, and the analytic and finite-difference paths giving the same trim."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import shipped
from tests.jacobian_checks import assert_blocks, central_jacobian
from vfapipe.aero.model import build_aeroelastic_system, input_mixing
from vfapipe.structure.model import build_structural_model
from vfapipe.trim.perturbation import PerturbationModel
from vfapipe.trim.solver import rigid_guess, solve_trim, trim_problem

N_MODES = 40


@pytest.fixture(scope="module")
def wing():
    cfg = shipped("flying_wing", f"modes.n_modes={N_MODES}")
    model = build_structural_model(cfg)
    return cfg, model, build_aeroelastic_system(cfg, model)


@pytest.fixture(scope="module")
def trims(wing):
    cfg, model, system = wing
    out = {}
    for method in ("analytic", "finite_difference"):
        settings = shipped("flying_wing", f"modes.n_modes={N_MODES}", f"trim.jacobian={method}")
        out[method] = solve_trim(settings, system, model.mass_properties.mass)
        print(f"\ntrim ({N_MODES} modes), {method} Jacobian: {out[method].iterations} Newton iterations, "
              f"alpha = {out[method].alpha_deg:.6f} deg")
    return out


def _trim_blocks(problem) -> dict[str, slice]:
    n, ne, nl = problem.n_modes, problem.n_elastic, problem.n_lag
    return {"q1": slice(0, n), "q2": slice(n, n + ne), "lag": slice(n + ne, n + ne + nl),
            "theta": slice(-3, -2), "delta0": slice(-2, -1), "F0": slice(-1, None)}


def test_trim_residual_jacobian_matches_central_differences(wing) -> None:
    cfg, model, system = wing
    problem = trim_problem(cfg, system)
    z = rigid_guess(problem, model.mass_properties.mass, cfg.flight.gravity)
    rng = np.random.default_rng(7)
    z[: problem.n_modes] += 0.3 * rng.normal(size=problem.n_modes)
    z[problem.n_modes : problem.n_modes + problem.n_elastic] += 2.0 * rng.normal(size=problem.n_elastic)
    z[-2] = 0.03
    for gravity_scale in (0.5, 1.0):
        analytic = problem.jacobian(z, gravity_scale)
        reference = central_jacobian(lambda x, s=gravity_scale: problem.residual(x, s), z)
        cols = _trim_blocks(problem)
        rows = {**{k: v for k, v in cols.items() if k in ("q1", "q2", "lag")},
                "omega0": slice(-6, -3), "velocity": slice(-3, None)}
        assert_blocks(analytic, reference, rows, cols)


def test_trim_analytic_and_finite_difference_paths_agree(trims) -> None:
    analytic, fd = trims["analytic"], trims["finite_difference"]
    state_a, state_f = analytic.trim.state, fd.trim.state
    assert np.max(np.abs(state_a - state_f)) <= 1e-8 * np.max(np.abs(state_a))
    for key in ("alpha_deg", "flap_deg", "thrust_amplitude_N"):
        assert getattr(analytic, key) == pytest.approx(getattr(fd, key), rel=1e-8)
    assert analytic.iterations <= fd.iterations


def test_linearisation_at_trim_matches_central_differences(wing, trims) -> None:
    cfg, _, system = wing
    g_delta, g_thrust, names = input_mixing(cfg, system.flap_names, list(system.engines.names))
    model = PerturbationModel(system, trims["analytic"].trim, g_delta, g_thrust, names)
    S_A, S_B = model.linearise()  # default: analytic
    S_A_cd, S_B_cd = model.linearise(method="finite_difference")
    blocks = {"q1": model.q1, "q2": model.q2, "lag": model.lag, "psi": model.psi}
    assert_blocks(S_A, S_A_cd, blocks)
    assert_blocks(S_B, S_B_cd, blocks, {"u": slice(None)})
    # the flight-dynamics eigenvalues (|λ| < 2 rad/s) agree too: each has a partner within 1e-6
    eig, eig_cd = np.linalg.eigvals(S_A), np.linalg.eigvals(S_A_cd)
    slow = eig[np.abs(eig) < 2.0]
    assert slow.size >= 6
    assert np.max(np.min(np.abs(slow[:, None] - eig_cd[None, :]), axis=1)) < 1e-6
