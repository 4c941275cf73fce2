"""The optional state-input coupling N(q, u) of eq. (9a) (``reduction.control_coupling``) and the full-order
quadratic model of eq. (13): exactness of the mixed polarisation, the projected ROM and its relinearisation.

Reference: a polynomial model with explicit random tensors,
f(q, u) = A q + B u + Q(q, q) + N(q, u) + K(q, q, q) + P(q, q, u) + U(u, u),
whose cubic and u-u terms the polarisations must cancel exactly.
"""

import numpy as np
import pytest

from vfapipe.rom.balanced import BalancedROM
from vfapipe.rom.discrete import exponential_integral, relinearised_discrete_model
from vfapipe.rom.quadratic import (
    QuadraticROM,
    full_quadratic_rhs,
    reduced_input_coupling_tensor,
    reduced_quadratic_tensor,
)

N_FULL, N_REDUCED, N_INPUTS = 10, 4, 3


class CoupledPolynomialModel:
    def __init__(self, seed: int):
        rng = np.random.default_rng(seed)
        self.A = rng.standard_normal((N_FULL, N_FULL)) - 3 * np.eye(N_FULL)
        self.B = rng.standard_normal((N_FULL, N_INPUTS))
        self.Q = rng.standard_normal((N_FULL, N_FULL, N_FULL))
        self.N = rng.standard_normal((N_FULL, N_FULL, N_INPUTS))
        self.K = rng.standard_normal((N_FULL, N_FULL, N_FULL, N_FULL))
        self.P = rng.standard_normal((N_FULL, N_FULL, N_FULL, N_INPUTS))
        self.U = rng.standard_normal((N_FULL, N_INPUTS, N_INPUTS))

    def second_order(self, q, u):
        """A q + B u + Q(q, q) + N(q, u): what the coupled quadratic model must reproduce."""
        return self.A @ q + self.B @ u + np.einsum("ijk,j,k->i", self.Q, q, q) + np.einsum("ijm,j,m->i", self.N, q, u)

    def __call__(self, q, u):
        return (
            self.second_order(q, u)
            + np.einsum("ijkl,j,k,l->i", self.K, q, q, q)
            + np.einsum("ijkm,j,k,m->i", self.P, q, q, u)
            + np.einsum("imn,m,n->i", self.U, u, u)
        )


@pytest.fixture
def model():
    return CoupledPolynomialModel(seed=21)


@pytest.fixture
def projection():
    rng = np.random.default_rng(22)
    R_pinv = rng.standard_normal((N_FULL, N_REDUCED))
    R = np.linalg.pinv(R_pinv) + rng.standard_normal((N_REDUCED, N_FULL)) @ (
        np.eye(N_FULL) - R_pinv @ np.linalg.pinv(R_pinv)
    )
    return R, R_pinv


def test_mixed_polarisation_is_the_exact_projected_coupling(model, projection):
    """N_r = R N(R†, e_m) to round-off: the constant, linear, Q(q, q), cubic q^3 and q^2 u, and u-u terms cancel."""
    R, R_pinv = projection
    N_r = reduced_input_coupling_tensor(model, R, R_pinv, N_INPUTS, h=1e-2)
    expected = np.einsum("im,mjn,jk->ikn", R, model.N, R_pinv)
    np.testing.assert_allclose(N_r, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_full_quadratic_model_reproduces_the_second_order_terms(model):
    """full_quadratic_rhs = A q + B u + Q(q, q) [+ N(q, u)] exactly for a model with cubic terms."""
    rng = np.random.default_rng(23)
    q, u = rng.standard_normal(N_FULL), rng.standard_normal(N_INPUTS)
    with_coupling = full_quadratic_rhs(model, model.A, model.B, h=1e-2, control_coupling=True)
    without = full_quadratic_rhs(model, model.A, model.B, h=1e-2, control_coupling=False)
    expected = model.second_order(q, u)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(with_coupling(q, u), expected, atol=1e-9 * scale)
    coupling = np.einsum("ijm,j,m->i", model.N, q, u)
    np.testing.assert_allclose(without(q, u), expected - coupling, atol=1e-9 * scale)
    np.testing.assert_allclose(with_coupling(np.zeros(N_FULL), u), model.B @ u, atol=1e-12)


@pytest.fixture
def coupled_rom(model, projection):
    R, R_pinv = projection
    rng = np.random.default_rng(24)
    C = rng.standard_normal((2, N_FULL))
    A_r = R @ model.A @ R_pinv
    balanced = BalancedROM(R=R, R_pinv=R_pinv, hankel_singular_values=np.ones(N_REDUCED), n_unstable=0, A_r=A_r,
                           B_r=R @ model.B, C_r=C @ R_pinv, poles=np.linalg.eigvals(A_r))
    Q_r = reduced_quadratic_tensor(lambda q: model(q, np.zeros(N_INPUTS)), R, R_pinv, h=1e-2)
    N_r = reduced_input_coupling_tensor(model, R, R_pinv, N_INPUTS, h=1e-2)
    return QuadraticROM.from_balanced(balanced, Q_r, N_r)


def test_coupled_rom_rhs_and_jacobian(coupled_rom, model):
    """rhs = R f2(R† s, u); the Jacobian with the input term matches central differences."""
    rom = coupled_rom
    rng = np.random.default_rng(25)
    s, u = rng.standard_normal(N_REDUCED), rng.standard_normal(N_INPUTS)
    expected = rom.R @ model.second_order(rom.R_pinv @ s, u)
    np.testing.assert_allclose(rom.rhs(s, u), expected, atol=1e-8 * np.abs(expected).max())
    step = 1e-5
    finite_difference = np.stack(
        [(rom.rhs(s + step * e, u) - rom.rhs(s - step * e, u)) / (2 * step) for e in np.eye(N_REDUCED)], axis=1
    )
    np.testing.assert_allclose(rom.jacobian(s, u), finite_difference, atol=1e-7 * np.abs(finite_difference).max())
    np.testing.assert_allclose(rom.input_matrix(s) @ u, rom.rhs(s, u) - rom.rhs(s, 0 * u), atol=1e-10)


def test_relinearised_input_matrix_includes_the_coupling(coupled_rom):
    """eq. (20) with coupling: S_bar_B = Phi_1 (S_rB + N_r(s)), Phi_1 on A~(s, u) (augmented exponential)."""
    rom = coupled_rom
    rng = np.random.default_rng(26)
    s, u = 0.3 * rng.standard_normal(N_REDUCED), 0.3 * rng.standard_normal(N_INPUTS)
    dt = 0.2
    S_bar_A, S_bar_B = relinearised_discrete_model(rom, s, dt, u)
    Phi1 = exponential_integral(rom.jacobian(s, u), dt)
    np.testing.assert_allclose(S_bar_B, Phi1 @ rom.input_matrix(s), atol=1e-10)
    assert np.abs(rom.input_matrix(s) - rom.B_r).max() > 1e-2  # the coupling is really there
    np.testing.assert_allclose(S_bar_A, np.eye(N_REDUCED) + Phi1 @ (rom.A_r + rom.quadratic_matrix(s)), atol=1e-10)
