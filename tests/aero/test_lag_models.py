"""Unsteady aerodynamics choice (issue 9, item 6): aerodynamics.model = jones | rational (N lag states).

The rational model is a least-squares N-term fit of Theodorsen's C(k) with the structure of seed eq. (9b)
(constant forcing, decay proportional to V∞). References:
* tests/references/unsteady_aero_functions.yaml theodorsen_table (exact C(k), scipy Hankel functions);
* tests/references/phc_hale_wing.yaml results.linear_flutter: exact-Theodorsen strip flutter of the clamped
  PHC HALE wing 32.513 m/s / 22.373 rad/s (k-method, computed_here_exact_theodorsen) and the 2-state Jones
  value 32.656 m/s / 22.071 rad/s.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tests.aero.test_hale_flutter import SWEEP, state_matrix
from tests.helpers import REFERENCES, shipped
from vfapipe.aero.model import build_aeroelastic_system
from vfapipe.aero.stability import flutter_search, quadratic_in_speed
from vfapipe.aero.strips import effective_upwash, lag_state_rates, make_strip_set
from vfapipe.aero.unsteady import jones_theodorsen, rational_theodorsen, rational_theodorsen_coefficients
from vfapipe.structure.model import build_structural_model


@pytest.fixture(scope="module")
def references():
    with open(REFERENCES / "unsteady_aero_functions.yaml") as fh:
        aero = yaml.safe_load(fh)["theodorsen_table"]
    with open(REFERENCES / "phc_hale_wing.yaml") as fh:
        flutter = yaml.safe_load(fh)["results"]["linear_flutter"]
    return aero, flutter


def test_rational_fit_converges_to_the_theodorsen_table(references):
    table, _ = references
    k = np.array(table["k"])
    exact = np.array(table["F"]) + 1j * np.array(table["G"])
    jones = np.abs(jones_theodorsen(k) - exact).max()
    errors = []
    for n in (2, 3, 4, 6, 8):
        amplitude, beta = rational_theodorsen_coefficients(n)
        assert np.all(amplitude > 0.0) and np.all(beta > 0.0) and amplitude.sum() == pytest.approx(0.5, abs=1e-12)
        errors.append(np.abs(rational_theodorsen(k, amplitude, beta) - exact).max())
    assert np.all(np.diff(errors) < 0.0), errors
    assert errors[0] < jones and errors[3] < 5e-4 and errors[4] < 1e-4  # table is given to 6 decimals


def test_rational_lag_states_realise_the_fitted_indicial_response():
    """A unit step in upwash from rest: w_eff(s) = 1 − Σ A_k e^{−β_k s} (closed form of the lag ODEs)."""
    amplitude, beta = rational_theodorsen_coefficients(6)
    strips = make_strip_set(np.eye(3)[None], [0], span=1.0, chord=2.0, elastic_axis=0.5, aero_centre=0.25,
                            cl_alpha=2 * np.pi, lag=(amplitude, beta))
    speed, semichord = 10.0, 1.0
    t = np.linspace(0.0, 30.0, 7)
    # λ_k(t) = (b / (β_k V)) (1 − e^{−β_k V t / b}) solves dλ/dt = 1 − β_k (V/b) λ from λ = 0
    lam = semichord / (beta * speed) * (1.0 - np.exp(-np.outer(speed * t / semichord, beta)))
    w_eff = np.array([effective_upwash(strips, [1.0], row[None], speed)[0] for row in lam])
    s = speed * t / semichord
    np.testing.assert_allclose(w_eff, 1.0 - np.exp(-np.outer(s, beta)) @ amplitude, rtol=1e-12)
    rate = lag_state_rates(strips, [1.0], lam[3][None], speed)[0]
    np.testing.assert_allclose(rate, np.exp(-beta * s[3]), rtol=1e-10, atol=1e-13)
    assert strips.n_lag == 6


def _flutter(model, *overrides):
    system = build_aeroelastic_system(shipped("hale_wing", *overrides), model)
    return flutter_search(quadratic_in_speed(state_matrix(system)), SWEEP, tol=1e-5)


def test_hale_flutter_moves_from_jones_to_theodorsen_as_lag_states_are_added(references):
    _, flutter = references
    exact = flutter["computed_here_exact_theodorsen"]
    v_t, w_t = exact["flutter_speed"], exact["flutter_frequency_rad_s"]
    model = build_structural_model(shipped("hale_wing", "modes.n_modes=10"))  # converged to 1e-4 in modes
    jones = _flutter(model)  # the default lag model
    assert jones.flutter_speed == pytest.approx(flutter["computed_here_jones_2state"]["flutter_speed"], rel=1e-3)
    speed_error = [abs(jones.flutter_speed - v_t)]
    frequency_error = [abs(jones.flutter_frequency - w_t)]
    for n in (4, 6):
        result = _flutter(model, "aerodynamics.model=rational", f"aerodynamics.lag_states={n}")
        speed_error.append(abs(result.flutter_speed - v_t))
        frequency_error.append(abs(result.flutter_frequency - w_t))
        assert result.divergence_speed == pytest.approx(jones.divergence_speed, rel=1e-6)  # static: C(0) = 1
    # measured: speed 0.148 -> 0.019 -> 0.0026 m/s, frequency 0.305 -> 0.0026 -> 0.0045 rad/s
    assert speed_error[0] > 5 * speed_error[1] > 5 * speed_error[2]
    assert max(frequency_error[1:]) < 0.05 * frequency_error[0]
    assert speed_error[2] < 5e-4 * v_t and frequency_error[2] < 1e-3 * w_t


def test_default_aerodynamics_is_the_complete_model_for_flutter(references):
    """Issue 9 case 5: with every aerodynamics option at its default (apparent mass on, velocity-level
    non-circulatory terms on, Jones lag) the HALE wing flutters at the 2-state Jones reference."""
    _, flutter = references
    jones = flutter["computed_here_jones_2state"]
    cfg = shipped("hale_wing", "aerodynamics={}")
    assert cfg.aerodynamics.apparent_mass and cfg.aerodynamics.noncirculatory and cfg.aerodynamics.model == "jones"
    model = build_structural_model(shipped("hale_wing", "modes.n_modes=10"))
    system = build_aeroelastic_system(cfg, model)
    result = flutter_search(quadratic_in_speed(state_matrix(system)), SWEEP, tol=1e-5)
    assert result.flutter_speed == pytest.approx(jones["flutter_speed"], rel=1e-3)
    assert result.flutter_frequency == pytest.approx(jones["flutter_frequency_rad_s"], rel=1e-3)
