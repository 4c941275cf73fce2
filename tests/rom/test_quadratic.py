"""Tests of the quadratic form (eq. (13)) and its reduction (eqs. (17)-(18)) by polarisation (THEORY §7.2)."""

import numpy as np
import pytest

from vfapipe.rom.balanced import BalancedROM
from vfapipe.rom.quadratic import (
    QuadraticROM,
    linear_part,
    polarised_bilinear,
    reduced_quadratic_tensor,
)

N_FULL, N_REDUCED, N_INPUTS = 12, 5, 2


class PolynomialModel:
    """f(q, u) = A q + B u + Q_ijk q_j q_k + K_ijkl q_j q_k q_l + c (w.q)^4 with explicit random tensors."""

    def __init__(self, seed: int, quartic: float = 0.0):
        rng = np.random.default_rng(seed)
        self.A = rng.standard_normal((N_FULL, N_FULL))
        self.B = rng.standard_normal((N_FULL, N_INPUTS))
        self.Q = rng.standard_normal((N_FULL, N_FULL, N_FULL))  # deliberately not symmetric in (j, k)
        self.K = rng.standard_normal((N_FULL, N_FULL, N_FULL, N_FULL))
        self.quartic_direction = rng.standard_normal(N_FULL)
        self.quartic_weights = (
            quartic * rng.standard_normal(N_FULL) / np.linalg.norm(self.quartic_direction) ** 4
        )

    @property
    def Q_symmetric(self) -> np.ndarray:
        return 0.5 * (self.Q + self.Q.transpose(0, 2, 1))

    def __call__(self, q: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Works column-wise for q (n,) or (n, m)."""
        linear = self.A @ q if u is None else self.A @ q + self.B @ u
        projection = np.tensordot(self.quartic_direction, q, axes=1)
        return (
            linear
            + np.einsum("ijk,j...,k...->i...", self.Q, q, q)
            + np.einsum("ijkl,j...,k...,l...->i...", self.K, q, q, q)
            + np.multiply.outer(self.quartic_weights, projection**4)
        )


def random_projection(seed: int, column_scales: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R_pinv (n, r) with given column norms and a non-Moore-Penrose left inverse R (r, n), R @ R_pinv = I."""
    rng = np.random.default_rng(seed)
    directions = rng.standard_normal((N_FULL, N_REDUCED))
    R_pinv = directions / np.linalg.norm(directions, axis=0) * column_scales
    moore_penrose = np.linalg.pinv(R_pinv)
    null_component = rng.standard_normal((N_REDUCED, N_FULL)) @ (np.eye(N_FULL) - R_pinv @ moore_penrose)
    return moore_penrose + null_component, R_pinv


def brute_force_reduced_tensor(Q: np.ndarray, R: np.ndarray, R_pinv: np.ndarray) -> np.ndarray:
    """R_im Q_mnp R†_nj R†_pk of eq. (18), symmetrised in (j, k)."""
    reduced = np.einsum("im,mnp,nj,pk->ijk", R, Q, R_pinv, R_pinv)
    return 0.5 * (reduced + reduced.transpose(0, 2, 1))


def relative_error(value: np.ndarray, reference: np.ndarray) -> float:
    return float(np.abs(value - reference).max() / np.abs(reference).max())


@pytest.mark.parametrize("h", [1e-3, 1e-1, 1.0])
def test_polarisation_is_exact_with_cubic_terms(h):
    """Constant/linear/cubic terms cancel exactly in the 4-point formula, for any h."""
    model = PolynomialModel(seed=0)
    rng = np.random.default_rng(1)
    x, y = rng.standard_normal((2, N_FULL))
    expected = np.einsum("ijk,j,k->i", model.Q_symmetric, x, y)
    # Round-off grows like eps |A x| / h: 1e-9 relative is ample even at h = 1e-3.
    assert relative_error(polarised_bilinear(model, x, y, h), expected) < 1e-9


def test_polarisation_quartic_error_is_second_order():
    """For g(q) = c (w.q)^4 the polarisation error is exactly 2 h^2 (a^3 b + a b^3) c, a = w.x, b = w.y."""
    model = PolynomialModel(seed=0, quartic=1.0)
    rng = np.random.default_rng(2)
    x, y = rng.standard_normal((2, N_FULL))
    x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
    exact = np.einsum("ijk,j,k->i", model.Q_symmetric, x, y)
    a, b = model.quartic_direction @ x, model.quartic_direction @ y
    errors = []
    for h in (0.1, 0.05, 0.025):
        error = polarised_bilinear(model, x, y, h) - exact
        predicted = 2 * h**2 * (a**3 * b + a * b**3) * model.quartic_weights
        np.testing.assert_allclose(error, predicted, rtol=1e-6, atol=1e-12)
        errors.append(np.linalg.norm(error))
    np.testing.assert_allclose(np.array(errors[:-1]) / np.array(errors[1:]), 4.0, rtol=1e-6)


def test_polarisation_batched_columns_match_single_pairs():
    model = PolynomialModel(seed=3)
    rng = np.random.default_rng(4)
    x, y = rng.standard_normal((2, N_FULL, 7))
    batched = polarised_bilinear(model, x, y, 1e-2, vectorised=True)
    looped = np.stack([polarised_bilinear(model, x[:, m], y[:, m], 1e-2) for m in range(7)], axis=1)
    assert batched.shape == (N_FULL, 7)
    np.testing.assert_allclose(batched, looped, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("vectorised", [False, True])
def test_reduced_tensor_equals_brute_force_projection(vectorised):
    model = PolynomialModel(seed=5)
    R, R_pinv = random_projection(seed=6, column_scales=np.array([1e-3, 0.1, 1.0, 10.0, 1e3]))
    np.testing.assert_allclose(R @ R_pinv, np.eye(N_REDUCED), atol=1e-9)  # entries up to 1e3 * 1e3
    reduced = reduced_quadratic_tensor(model, R, R_pinv, h=1e-3, vectorised=vectorised, batch_pairs=4)
    expected = brute_force_reduced_tensor(model.Q, R, R_pinv)
    assert reduced.shape == (N_REDUCED,) * 3
    np.testing.assert_array_equal(reduced, reduced.transpose(0, 2, 1))
    assert relative_error(reduced, expected) < 1e-8


def test_column_normalisation_makes_h_relative():
    """Columns of norm 1e3, h=1e-3: normalisation keeps the quartic error O(h^2), naive polarisation not."""
    model = PolynomialModel(seed=7, quartic=1.0)
    R, R_pinv = random_projection(seed=8, column_scales=np.full(N_REDUCED, 1e3))
    expected = brute_force_reduced_tensor(model.Q, R, R_pinv)
    reduced = reduced_quadratic_tensor(model, R, R_pinv, h=1e-3, vectorised=True)
    assert relative_error(reduced, expected) < 1e-5
    naive = np.einsum(
        "im,mjk->ijk",
        R,
        np.stack(
            [
                np.stack([polarised_bilinear(model, R_pinv[:, j], R_pinv[:, k], 1e-3) for k in range(5)], 1)
                for j in range(5)
            ],
            axis=1,
        ),
    )
    assert relative_error(naive, expected) > 1e-2


def test_state_scaling_of_reduced_tensor():
    """With scale s the steps are h * s in physical units; with only cubic extra terms the result is exact."""
    model = PolynomialModel(seed=9)
    R, R_pinv = random_projection(seed=10, column_scales=np.ones(N_REDUCED))
    scale = np.geomspace(1e-2, 1e2, N_FULL)
    reduced = reduced_quadratic_tensor(model, R, R_pinv, h=1e-3, scale=scale, vectorised=True)
    assert relative_error(reduced, brute_force_reduced_tensor(model.Q, R, R_pinv)) < 1e-8


@pytest.mark.parametrize("vectorised", [False, True])
def test_linear_part_by_central_differences(vectorised):
    """Quadratic terms cancel, cubic terms give O(h^2) = 1e-10; B from u -> f(0, u)."""
    model = PolynomialModel(seed=11)
    S_A = linear_part(model, N_FULL, h=1e-5, vectorised=vectorised, batch_size=5)
    assert relative_error(S_A, model.A) < 1e-8
    S_B = linear_part(lambda u: model(np.zeros((N_FULL, *u.shape[1:])), u), N_INPUTS, vectorised=vectorised)
    assert relative_error(S_B, model.B) < 1e-8
    scaled = linear_part(model, N_FULL, h=1e-6, scale=np.geomspace(0.1, 10, N_FULL), vectorised=vectorised)
    assert relative_error(scaled, model.A) < 1e-8


@pytest.fixture
def quadratic_rom() -> tuple[QuadraticROM, PolynomialModel]:
    model = PolynomialModel(seed=12)
    R, R_pinv = random_projection(seed=13, column_scales=np.ones(N_REDUCED))
    rng = np.random.default_rng(14)
    C = rng.standard_normal((3, N_FULL))
    balanced = BalancedROM(
        R=R,
        R_pinv=R_pinv,
        hankel_singular_values=np.ones(N_REDUCED),
        n_unstable=0,
        A_r=R @ model.A @ R_pinv,
        B_r=R @ model.B,
        C_r=C @ R_pinv,
        poles=np.linalg.eigvals(R @ model.A @ R_pinv),
    )
    Q_r = reduced_quadratic_tensor(model, R, R_pinv, vectorised=True)
    return QuadraticROM.from_balanced(balanced, Q_r), model


def test_rom_rhs_is_projected_quadratic_model(quadratic_rom):
    """rhs(s, u) = R [A R†s + Q(R†s, R†s) + B u] (eq. (17)) with the exact quadratic part of the model."""
    rom, model = quadratic_rom
    rng = np.random.default_rng(15)
    s, u = rng.standard_normal(N_REDUCED), rng.standard_normal(N_INPUTS)
    q = rom.R_pinv @ s
    expected = rom.R @ (model.A @ q + np.einsum("ijk,j,k->i", model.Q, q, q) + model.B @ u)
    np.testing.assert_allclose(rom.rhs(s, u), expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    np.testing.assert_allclose(rom.quadratic_matrix(s) @ s, rom.rhs(s, 0 * u) - rom.A_r @ s, atol=1e-12)
    np.testing.assert_allclose(rom.outputs(s), rom.C_r @ s)
    assert rom.n_states == N_REDUCED


def test_rom_jacobian_matches_finite_differences(quadratic_rom):
    """A~(s) of eq. (19) vs central differences of rhs (exact for a quadratic rhs up to round-off)."""
    rom, _ = quadratic_rom
    rng = np.random.default_rng(16)
    s, u = rng.standard_normal(N_REDUCED), rng.standard_normal(N_INPUTS)
    step = 1e-4
    finite_difference = np.stack(
        [(rom.rhs(s + step * e, u) - rom.rhs(s - step * e, u)) / (2 * step) for e in np.eye(N_REDUCED)],
        axis=1,
    )
    jacobian = rom.jacobian(s)
    assert relative_error(jacobian, finite_difference) < 1e-8
    # The quadratic part contributes: A~(s) differs from A_r by 2 Q_r(s) (symmetric tensor).
    np.testing.assert_allclose(jacobian - rom.A_r, 2 * rom.quadratic_matrix(s), atol=1e-12)
