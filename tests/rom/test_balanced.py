"""Tests of balanced truncation with unstable/marginal modes (THEORY §8, seed eqs. (16)-(17))."""

import numpy as np
import pytest
import scipy.linalg as sla

from vfapipe.rom.balanced import (
    BalancedROM,
    balanced_gramians,
    balanced_truncation,
    balancing_factors,
    bode,
    frequency_response,
    gramian_factor,
    solve_quasi_triangular_sylvester,
    split_unstable,
    stable_gramians,
)

# Designed unstable/marginal spectrum: two unstable pairs (phugoid-like) and one exact zero (heading).
UNSTABLE_EIGENVALUES = np.array([0.05 + 0.6j, 0.05 - 0.6j, 0.3 + 1.5j, 0.3 - 1.5j, 0.0])


def rotation_block(real: float, imag: float) -> np.ndarray:
    """Real 2x2 block with eigenvalues real +- i imag."""
    return np.array([[real, imag], [-imag, real]])


def random_system(
    seed: int, n: int = 40, unstable: bool = True, n_inputs: int = 3, n_outputs: int = 4
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random (A, B, C) with prescribed eigenvalues in a random non-orthogonal basis."""
    rng = np.random.default_rng(seed)
    blocks = []
    if unstable:
        blocks += [rotation_block(0.05, 0.6), rotation_block(0.3, 1.5), np.zeros((1, 1))]
    n_stable_pairs = (n - sum(b.shape[0] for b in blocks)) // 3
    blocks += [rotation_block(-rng.uniform(0.1, 2.0), rng.uniform(0.3, 8.0)) for _ in range(n_stable_pairs)]
    n_real = n - sum(b.shape[0] for b in blocks)
    blocks.append(np.diag(-rng.uniform(0.2, 5.0, n_real)))
    modal = sla.block_diag(*blocks)
    basis = rng.standard_normal((n, n))
    A = basis @ modal @ np.linalg.inv(basis)
    return (
        A,
        rng.standard_normal((n, n_inputs)),
        rng.standard_normal((n_outputs, n)),
        np.linalg.eigvals(modal),
    )


def max_distance_to_set(values: np.ndarray, reference: np.ndarray) -> float:
    """Largest distance from each reference value to its nearest member of ``values``."""
    return float(np.abs(reference[:, None] - values[None, :]).min(axis=1).max())


def transfer_error(rom: BalancedROM, A, B, C, omegas) -> np.ndarray:
    """Spectral norm of G(iw) - G_r(iw) at each frequency (n_omega,)."""
    difference = frequency_response(A, B, C, omegas) - frequency_response(rom.A_r, rom.B_r, rom.C_r, omegas)
    return np.linalg.norm(difference, ord=2, axis=(1, 2))


@pytest.fixture(scope="module")
def unstable_system():
    A, B, C, _ = random_system(seed=1)
    return A, B, C, balancing_factors(A, B, C, eps=1e-3)


def test_split_unstable_decouples_and_separates_spectrum(unstable_system):
    A, _, _, _ = unstable_system
    split = split_unstable(A, eps=1e-3)
    S = np.hstack([split.S_u, split.S_s])
    Pi = np.vstack([split.Pi_u, split.Pi_s])
    n_u = split.A_u.shape[0]
    assert n_u == 5
    np.testing.assert_allclose(Pi @ S, np.eye(A.shape[0]), atol=1e-12)
    projected = Pi @ A @ S
    scale = np.abs(A).max()
    assert np.abs(projected[:n_u, n_u:]).max() < 1e-12 * scale
    assert np.abs(projected[n_u:, :n_u]).max() < 1e-12 * scale
    np.testing.assert_allclose(projected[:n_u, :n_u], split.A_u, atol=1e-12 * scale)
    np.testing.assert_allclose(projected[n_u:, n_u:], split.A_s, atol=1e-12 * scale)
    assert max_distance_to_set(np.linalg.eigvals(split.A_u), UNSTABLE_EIGENVALUES) < 1e-10
    assert np.linalg.eigvals(split.A_s).real.max() < -1e-3


@pytest.mark.parametrize("n_states", [5, 12, 25])
def test_projection_is_right_inverse_and_keeps_unstable_poles(unstable_system, n_states):
    A, B, C, factors = unstable_system
    rom = balanced_truncation(A, B, C, n_states, factors=factors)
    assert rom.R.shape == (n_states, 40) and rom.R_pinv.shape == (40, n_states)
    np.testing.assert_allclose(rom.R @ rom.R_pinv, np.eye(n_states), atol=1e-10)
    assert rom.n_unstable == 5
    assert max_distance_to_set(rom.poles, UNSTABLE_EIGENVALUES) < 1e-8
    # The balanced block is decoupled from the unstable one and stays stable (truncated balanced system).
    assert (
        np.abs(rom.A_r[:5, 5:]).max(initial=0.0) < 1e-10 and np.abs(rom.A_r[5:, :5]).max(initial=0.0) < 1e-10
    )
    assert np.linalg.eigvals(rom.A_r[5:, 5:]).real.max(initial=-np.inf) < 0


def test_too_few_states_raises(unstable_system):
    A, B, C, factors = unstable_system
    with pytest.raises(ValueError, match="n_unstable=5"):
        balanced_truncation(A, B, C, 4, factors=factors)
    with pytest.raises(ValueError, match="exceeds"):
        balanced_truncation(A, B, C, 41, factors=factors)


def test_balanced_coordinates_have_equal_diagonal_gramians(unstable_system):
    A, B, C, factors = unstable_system
    n_states = 20
    rom = balanced_truncation(A, B, C, n_states, factors=factors)
    hsv = factors.hankel_singular_values
    assert hsv.size == 35 and np.all(np.diff(hsv) <= 0)
    expected = np.diag(hsv[: n_states - 5])
    # Full-model stable gramians (solved independently) projected on the balanced coordinates.
    controllability, observability = balanced_gramians(rom, A, B, C, eps=1e-3)
    np.testing.assert_allclose(controllability, expected, atol=1e-8 * hsv[0])
    np.testing.assert_allclose(observability, expected, atol=1e-8 * hsv[0])
    # Moore: the truncation of a balanced system is itself balanced with gramians diag(sigma_1..sigma_r).
    A_rs, B_rs, C_rs = rom.A_r[5:, 5:], rom.B_r[5:], rom.C_r[:, 5:]
    np.testing.assert_allclose(
        sla.solve_continuous_lyapunov(A_rs, -B_rs @ B_rs.T), expected, atol=1e-8 * hsv[0]
    )
    np.testing.assert_allclose(
        sla.solve_continuous_lyapunov(A_rs.T, -C_rs.T @ C_rs), expected, atol=1e-8 * hsv[0]
    )


@pytest.mark.parametrize("seed", [0, 3])
@pytest.mark.parametrize("n_balanced", [4, 8, 12])
def test_hinf_error_within_balanced_truncation_bounds(seed, n_balanced):
    """sigma_{r+1} <= ||G - G_r||_inf <= 2 sum_{i>r} sigma_i (Glover/Enns) for a stable system."""
    A, B, C, _ = random_system(seed, n=30, unstable=False, n_inputs=2, n_outputs=3)
    factors = balancing_factors(A, B, C)
    assert factors.n_unstable == 0
    rom = balanced_truncation(A, B, C, n_balanced, factors=factors)
    omegas = np.concatenate([[0.0], np.logspace(-3, 3, 1500)])
    hinf_error = transfer_error(rom, A, B, C, omegas).max()
    hsv = factors.hankel_singular_values
    assert hinf_error <= 2.0 * hsv[n_balanced:].sum()
    assert hinf_error >= hsv[n_balanced]


def test_full_order_rom_bode_equals_full_model(unstable_system):
    A, B, C, factors = unstable_system
    rom = balanced_truncation(A, B, C, A.shape[0], factors=factors)
    omegas = np.logspace(-2, 2, 200)
    for input_index, output_index in [(0, 0), (2, 3)]:
        magnitude, phase = bode(A, B, C, omegas, input_index, output_index)
        magnitude_r, phase_r = bode(rom.A_r, rom.B_r, rom.C_r, omegas, input_index, output_index)
        np.testing.assert_allclose(magnitude_r, magnitude, atol=1e-8)
        np.testing.assert_allclose(phase_r, phase, atol=1e-8)
    assert max_distance_to_set(rom.poles, np.linalg.eigvals(A)) < 1e-8


def test_wrong_similarity_is_detected(unstable_system):
    """The pitfall T A T^{-1} (instead of T^{-1} A T, T = R_pinv) breaks the full-order Bode match above."""
    A, B, C, factors = unstable_system
    rom = balanced_truncation(A, B, C, A.shape[0], factors=factors)
    omegas = np.logspace(-2, 2, 200)
    magnitude, _ = bode(A, B, C, omegas, 0, 0)
    wrong_A_r = rom.R_pinv @ A @ rom.R
    magnitude_wrong, _ = bode(wrong_A_r, rom.B_r, rom.C_r, omegas, 0, 0)
    assert np.abs(magnitude_wrong - magnitude).max() > 1.0


def test_precomputed_and_rectangular_gramian_factors_give_same_rom(unstable_system):
    A, B, C, factors = unstable_system
    rom = balanced_truncation(A, B, C, 15, factors=factors)
    rom_fresh = balanced_truncation(A, B, C, 15)
    np.testing.assert_allclose(rom_fresh.A_r, rom.A_r, atol=1e-10)
    # Rectangular factors: L_c = [L_c, 0] spans the same gramian; the ROM transfer function is unchanged.
    padded = (np.hstack([factors.controllability_factor, np.zeros((35, 3))]), factors.observability_factor)
    rom_padded = balanced_truncation(A, B, C, 15, factors=balancing_factors(A, B, C, gramian_factors=padded))
    omegas = np.logspace(-2, 2, 50)
    reference = frequency_response(rom.A_r, rom.B_r, rom.C_r, omegas)
    np.testing.assert_allclose(
        frequency_response(rom_padded.A_r, rom_padded.B_r, rom_padded.C_r, omegas),
        reference,
        atol=1e-9 * np.abs(reference).max(),
    )
    with pytest.raises(ValueError, match="35 rows"):
        balancing_factors(A, B, C, gramian_factors=(np.ones((34, 34)), np.ones((35, 35))))


def test_gramian_factor_of_semidefinite_matrix():
    rng = np.random.default_rng(7)
    low_rank = rng.standard_normal((10, 3))
    gramian = low_rank @ low_rank.T  # rank 3: Cholesky fails, eigh + clipping must not
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(gramian - 1e-12 * np.eye(10))
    factor = gramian_factor(gramian)
    np.testing.assert_allclose(factor @ factor.T, gramian, atol=1e-12 * np.abs(gramian).max())
    assert np.all(np.isfinite(factor))


def test_bode_of_first_order_lag_is_analytic():
    """G(s) = k / (s + a): |G| = k / sqrt(w^2 + a^2), phase = -atan(w / a)."""
    a, k = 0.7, 3.0
    omegas = np.logspace(-2, 2, 30)
    magnitude, phase = bode(np.array([[-a]]), np.array([[k]]), np.array([[1.0]]), omegas, 0, 0)
    np.testing.assert_allclose(magnitude, 20 * np.log10(k / np.sqrt(omegas**2 + a**2)), atol=1e-12)
    np.testing.assert_allclose(phase, -np.degrees(np.arctan(omegas / a)), atol=1e-10)


def test_frequency_response_methods_agree_with_pointwise_solve(unstable_system):
    A, B, C, _ = unstable_system
    omegas = np.array([0.01, 0.3, 1.0, 7.0])
    reference = np.stack([C @ np.linalg.solve(1j * w * np.eye(40) - A, B) for w in omegas])
    for method in ("direct", "schur"):
        np.testing.assert_allclose(
            frequency_response(A, B, C, omegas, method=method), reference, rtol=1e-10, atol=0
        )


@pytest.mark.parametrize("block_size", [3, 8, 64])
def test_quasi_triangular_sylvester_residual_and_scipy_agreement(block_size):
    """Recursive blocked solver vs scipy solve_sylvester; small blocks force splits next to 2x2 blocks."""
    rng = np.random.default_rng(21)
    A, _ = sla.schur(rng.standard_normal((37, 37)) - 6.0 * np.eye(37), output="real")
    B, _ = sla.schur(rng.standard_normal((23, 23)) - 6.0 * np.eye(23), output="real")
    assert np.count_nonzero(np.diag(A, -1)) >= 8  # several complex pairs present
    C = rng.standard_normal((37, 23))
    X = solve_quasi_triangular_sylvester(A, B, C, block_size=block_size)
    np.testing.assert_allclose(A @ X + X @ B.T, C, atol=1e-12 * np.abs(C).max())
    np.testing.assert_allclose(X, sla.solve_sylvester(A, B.T, C), atol=1e-12 * np.abs(X).max())


def test_stable_gramians_match_scipy_lyapunov(unstable_system):
    A, B, C, factors = unstable_system
    split = factors.split
    B_s, C_s = split.Pi_s @ B, C @ split.S_s
    controllability, observability = stable_gramians(split.A_s, B_s, C_s)
    reference_P = sla.solve_continuous_lyapunov(split.A_s, -B_s @ B_s.T)
    reference_Q = sla.solve_continuous_lyapunov(split.A_s.T, -C_s.T @ C_s)
    np.testing.assert_allclose(controllability, reference_P, atol=1e-10 * np.abs(reference_P).max())
    np.testing.assert_allclose(observability, reference_Q, atol=1e-10 * np.abs(reference_Q).max())
    with pytest.raises(ValueError, match="quasi-triangular"):
        stable_gramians(A, B, C)


def test_hankel_singular_value_of_first_order_lag_with_unstable_mode():
    """A = diag(0.5, -0.7), B = C^T = 1: stable part 1/(s + 0.7) has P = Q = 1/(2 * 0.7), sigma = 1/1.4."""
    A, B, C = np.diag([0.5, -0.7]), np.ones((2, 1)), np.ones((1, 2))
    rom = balanced_truncation(A, B, C, 2)
    assert rom.n_unstable == 1
    np.testing.assert_allclose(rom.hankel_singular_values, [1 / 1.4], rtol=1e-14)
    np.testing.assert_allclose(np.sort(rom.poles.real), [-0.7, 0.5], atol=1e-14)
    only_unstable = balanced_truncation(A, B, C, 1)
    np.testing.assert_allclose(only_unstable.A_r, [[0.5]], atol=1e-14)
    np.testing.assert_allclose(only_unstable.C_r @ only_unstable.B_r, [[1.0]], atol=1e-14)


def test_all_modes_unstable_gives_empty_stable_part():
    A = np.array([[0.1, 1.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.0]])
    rom = balanced_truncation(A, np.ones((3, 1)), np.ones((1, 3)), 3)
    assert rom.n_unstable == 3 and rom.hankel_singular_values.size == 0
    np.testing.assert_allclose(rom.R @ rom.R_pinv, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(np.sort(rom.poles.real), [0.0, 0.1, 0.2], atol=1e-14)
