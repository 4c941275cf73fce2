"""The fast eq. (19)-(20) model of the MPC (vfapipe.rom.discrete.DiscreteModelBuilder, exp_and_phi1) against
scipy.linalg.expm of the augmented matrix (an independent Padé scaling-and-squaring implementation)."""

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from tests.rom.test_discrete import N_INPUTS, N_STATES, random_rom
from vfapipe.rom.discrete import DiscreteModelBuilder, exp_and_phi1, relinearised_discrete_model


@pytest.mark.parametrize("norm", [1e-3, 0.7, 3.0, 40.0, 900.0])
def test_exp_and_phi1_match_augmented_expm(norm: float) -> None:
    """exp(X) and φ1(X) from expm([[X, I], [0, 0]]) = [[exp X, φ1(X)], [0, I]], for ‖X‖₁ from 1e-3 (no scaling)
    to 900 (10 doublings), a non-normal X with an unstable and a stiff part; relative error ≤ 1e-12."""
    rng = np.random.default_rng(5)
    X = rng.standard_normal((15, 15)) + np.diag(np.linspace(-3.0, 1.0, 15))
    X *= norm / np.linalg.norm(X, 1)
    augmented = np.zeros((30, 30))
    augmented[:15, :15], augmented[:15, 15:] = X, np.eye(15)
    reference = sla.expm(augmented)
    expX, phi1 = exp_and_phi1(X)
    for value, expected in ((expX, reference[:15, :15]), (phi1, reference[:15, 15:])):
        assert np.abs(value - expected).max() <= 1e-12 * np.abs(expected).max()


def test_phi1_of_a_singular_matrix_is_the_integral() -> None:
    """φ1(X) = Σ X^j/(j+1)! for a nilpotent X (exact: I + X/2 + X²/6)."""
    X = np.diag([1.0, 2.0], k=1)
    _, phi1 = exp_and_phi1(X)
    np.testing.assert_allclose(phi1, np.eye(3) + X / 2 + X @ X / 6, rtol=0, atol=1e-15)


@pytest.mark.parametrize("heading_state", [False, True])
@pytest.mark.parametrize("scale", [0.0, 0.1, 1.0])
def test_builder_equals_relinearised_discrete_model(heading_state: bool, scale: float) -> None:
    """DiscreteModelBuilder(rom, dt)(s) equals relinearised_discrete_model (one expm of size 2 Ns + m) to 1e-12
    relative, with a singular Jacobian (heading state) and with the state-input coupling N_r at an input u."""
    rom = random_rom(2, heading_state=heading_state)
    rng = np.random.default_rng(9)
    s = scale * rng.standard_normal(N_STATES)
    for model, u in ((rom, None), (replace(rom, N_r=rng.standard_normal((N_STATES, N_STATES, N_INPUTS))), 0.3 * np.ones(2))):
        builder = DiscreteModelBuilder(model, 0.2)
        for fast, reference in zip(builder(s, u), relinearised_discrete_model(model, s, 0.2, u), strict=True):
            assert np.abs(fast - reference).max() <= 1e-12 * np.abs(reference).max()
