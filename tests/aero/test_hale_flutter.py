"""Clamped Patil–Hodges–Cesnik HALE wing (configs/hale_wing.yaml): in-vacuo frequencies and linear flutter about
the undeformed state, gravity off (THEORY §11 items 9–10).

Reference values: tests/references/phc_hale_wing.yaml —
* results.natural_frequencies_rad_s.computed_here_exact (uniform Euler–Bernoulli / St-Venant cantilever):
  flap_1 2.2428, flap_2 14.0555, torsion_1 31.0456, chord_1 31.7183 rad/s;
* results.linear_flutter.computed_here_jones_2state (R.T. Jones approximation of C(k), full Theodorsen loads
  including apparent mass): 32.656 m/s, 22.071 rad/s;
* results.linear_flutter.computed_here_exact_theodorsen: divergence 37.154 m/s (static, C(0) = 1 for Jones too),
  equal to the closed-form strip-theory divergence of a uniform clamped wing,
  q_D = GJ (π/2L)² / (e c c_lα) with e = (x_ea − x_ac) c = 0.25 m  →  V_D = √(2 q_D/ρ) = 37.15 m/s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe.aero.model import AeroelasticSystem, build_aeroelastic_system
from vfapipe.aero.stability import FlutterResult, flutter_search, jacobian, quadratic_in_speed
from vfapipe.structure.model import StructuralModel, build_structural_model

EXACT_FREQUENCIES = {"flap_1": 2.2428, "flap_2": 14.0555, "torsion_1": 31.0456, "chord_1": 31.7183}
JONES_FLUTTER_SPEED = 32.656
JONES_FLUTTER_FREQUENCY = 22.071
DIVERGENCE_SPEED = 37.154
SWEEP = np.arange(20.0, 42.0, 2.0)
CLOSED_FORM_DIVERGENCE = float(np.sqrt(2.0 * 1.0e4 * (np.pi / 32.0) ** 2 / (0.25 * 1.0 * 2.0 * np.pi) / 0.0889))


def hale_model(n_modes: int) -> StructuralModel:
    return build_structural_model(shipped("hale_wing", f"modes.n_modes={n_modes}"))


@pytest.fixture(scope="module")
def model_20() -> StructuralModel:
    return hale_model(20)


def linear_flutter(model: StructuralModel, added_mass: bool) -> FlutterResult:
    """Flutter sweep of the state matrix about the undeformed, unloaded state (exactly quadratic in V)."""
    system = build_aeroelastic_system(shipped("hale_wing"), model, added_mass=added_mass)
    return flutter_search(quadratic_in_speed(state_matrix(system)), SWEEP)


def state_matrix(system: AeroelasticSystem) -> Callable[[float], np.ndarray]:
    y0 = system.initial_state()
    no_input = np.zeros(0)

    def A_at(speed: float) -> np.ndarray:
        moving = system.with_speed(speed)
        return jacobian(lambda y: moving.rhs(y, no_input, no_input), y0, h=1e-6)

    return A_at


def test_in_vacuo_frequencies_match_beam_theory(model_20):
    """Modes labelled by their kinetic-energy content (m u_z², m u_y², I11 θ_x²); 0.5 % of the exact values."""
    shapes, omega = model_20.modes.shapes, model_20.modes.omega  # (N, Nn, 6), body axes
    energy = np.stack([0.75 * (shapes[:, :, 2] ** 2).sum(1), 0.75 * (shapes[:, :, 1] ** 2).sum(1),
                       0.1 * (shapes[:, :, 3] ** 2).sum(1)], axis=1)
    kind = np.array(["flap", "chord", "torsion"])[np.argmax(energy, axis=1)]
    computed = {"flap_1": omega[kind == "flap"][0], "flap_2": omega[kind == "flap"][1],
                "torsion_1": omega[kind == "torsion"][0], "chord_1": omega[kind == "chord"][0]}
    for name, exact in EXACT_FREQUENCIES.items():
        assert computed[name] == pytest.approx(exact, rel=5e-3), name
    assert model_20.modes.n_rigid == 0


def test_linear_flutter_with_apparent_mass_matches_jones_reference(model_20):
    """Full Theodorsen form (velocity-level terms + apparent mass, Jones C(k)): 0.1 % of the 2-state reference."""
    result = linear_flutter(model_20, added_mass=True)
    assert result.flutter_speed == pytest.approx(JONES_FLUTTER_SPEED, rel=1e-3)
    assert result.flutter_frequency == pytest.approx(JONES_FLUTTER_FREQUENCY, rel=1e-3)
    assert result.divergence_speed == pytest.approx(DIVERGENCE_SPEED, rel=1e-3)
    assert result.divergence_speed == pytest.approx(CLOSED_FORM_DIVERGENCE, rel=1e-3)
    # below flutter every oscillatory root is damped or neutral, above it one grows
    assert np.all(result.oscillatory_growth[SWEEP < JONES_FLUTTER_SPEED] < 0.0)
    assert np.all(result.oscillatory_growth[SWEEP > JONES_FLUTTER_SPEED] > 0.0)


def test_linear_flutter_of_the_seed_strip_model_within_issue_tolerance(model_20):
    """Seed eq. (9a) form (no apparent mass, velocity-level non-circulatory terms on): 3 % speed, 5 % frequency.

    Measured: 32.18 m/s (−1.5 %), 22.88 rad/s (+3.6 %): the missing apparent mass (πρb² ≈ 9 % of the wing mass)
    raises the flutter frequency; divergence is static and unaffected.
    """
    result = linear_flutter(model_20, added_mass=False)
    assert result.flutter_speed == pytest.approx(JONES_FLUTTER_SPEED, rel=0.03)
    assert result.flutter_frequency == pytest.approx(JONES_FLUTTER_FREQUENCY, rel=0.05)
    assert result.flutter_speed == pytest.approx(32.181, abs=0.01)  # regression of the measured value
    assert result.divergence_speed == pytest.approx(DIVERGENCE_SPEED, rel=1e-3)


def test_flutter_is_converged_in_the_number_of_modes(model_20):
    """10 modes (up to ~190 rad/s) and 20 modes give the same flutter point to 1e-4."""
    coarse = linear_flutter(hale_model(10), added_mass=True)
    fine = linear_flutter(model_20, added_mass=True)
    assert coarse.flutter_speed == pytest.approx(fine.flutter_speed, rel=1e-4)
    assert coarse.flutter_frequency == pytest.approx(fine.flutter_frequency, rel=1e-4)
