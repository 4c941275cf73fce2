"""Process noise from the turbulence model (vfapipe.estimation.turbulence) against independent computations:

* Dryden turbulence, no penetration delay, motion-lag route: the ROM-state increment over one interval of the
  augmented model (ROM + Dryden shaping filter driven by unit white noise, the filter state stationary at the start
  of the interval) has the covariance Φ_sf P_f Φ_sfᵀ + Q_VanLoan (P_f the filter's Lyapunov covariance, Φ_sf the
  (ROM, filter) block of the augmented transition matrix, Q_VanLoan the white-noise part over the interval);
* with the Küssner lag: the same with the lag states μ_k (dμ_k/dt = w − a_k μ_k) in the augmented model;
* a delay common to every strip does not change Q (a phase);
* von Kármán over a short interval: Q → Δt² G e eᵀ Gᵀ σ_c² (σ_c² = ∫ Φ up to the cut-off, by scipy quad).

The frequency integral is a trapezoidal rule in ln ω on 2000 points (ln-step ≈ 0.01: relative error bounded by
~1e-5 for these smooth integrands, 3e-10 measured) and truncated at 10⁴/Δt (tail ~ω⁻³ of the Dryden integrand:
1e-8): tolerance 1e-6 of the largest entry.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad

from vfapipe.aero.gusts import StripGeometry, dryden_shaping_filter, sears_sparks_coefficients, turbulence_psd
from vfapipe.estimation import turbulence
from vfapipe.estimation.kalman import discrete_process_noise
from vfapipe.estimation.turbulence import interval_response, turbulence_process_noise_of

DT, SIGMA, LENGTH, SPEED = 0.2, 0.77, 30.48, 12.2
UP = np.array([0.0, 0.0, 1.0])


def _plant(seed: int = 3, n: int = 5, strips: int = 2):
    """A stable-but-for-one-zero A (n, n) (the heading-like zero eigenvalue of the flying wing's ROM), G (n, 6 Ns)."""
    rng = np.random.default_rng(seed)
    V = rng.standard_normal((n, n))
    eigenvalues = np.array([0.0, -0.3, -1.2, -4.0, -15.0])[:n]
    A = V @ np.diag(eigenvalues) @ np.linalg.inv(V)
    A[:2, :2] += np.array([[0.0, 2.0], [-2.0, 0.0]])  # an oscillatory pair
    G = rng.standard_normal((n, 6 * strips))
    return A, G


def _geometry(delays, semichord=1.22) -> StripGeometry:
    delays = np.asarray(delays, dtype=float)
    return StripGeometry(delay_m=delays, span_m=np.zeros(delays.size), semichord=np.full(delays.size, semichord),
                         speed=SPEED, flight_direction=np.array([0.0, 1.0, 0.0]))


def _increment_covariance(A_aug: np.ndarray, B_aug: np.ndarray, n: int) -> np.ndarray:
    """ROM-block covariance of the augmented state after Δt from (s = 0, filter states stationary)."""
    m = A_aug.shape[0] - n
    A_f, B_f = A_aug[n:, n:], B_aug[n:]
    P_f = sla.solve_continuous_lyapunov(A_f, -B_f @ B_f.T)
    transition = sla.expm(DT * A_aug)
    white = discrete_process_noise(A_aug, B_aug, np.eye(1), DT)  # unit white noise, E[n(t) n(t+τ)] = δ(τ)
    phi_sf = transition[:n, n:]
    assert m == P_f.shape[0]
    return phi_sf @ P_f @ phi_sf.T + white[:n, :n]


def _dryden_augmented(A: np.ndarray, input_column: np.ndarray):
    """(A_aug, B_aug) of ds/dt = A s + input_column w, w the Dryden filter's output (unit white noise input)."""
    A_f, B_f, C_f, _ = dryden_shaping_filter(SIGMA, LENGTH, SPEED)
    n = A.shape[0]
    A_aug = np.zeros((n + 2, n + 2))
    A_aug[:n, :n], A_aug[:n, n:], A_aug[n:, n:] = A, np.outer(input_column, C_f[0]), A_f
    B_aug = np.zeros((n + 2, 1))
    B_aug[n:] = B_f
    return A_aug, B_aug


def test_dryden_process_noise_equals_the_shaping_filter_covariance_over_the_interval():
    A, G = _plant()
    geometry = _geometry([0.0, 0.0])
    Q = turbulence_process_noise_of(A, G, geometry, UP, SIGMA, LENGTH, "dryden", DT, max_wavenumber=np.inf)
    unit_gust = np.concatenate([np.tile(UP, 2), np.zeros(6)])  # g = w ẑ on both strips, motion-lag route
    reference = _increment_covariance(*_dryden_augmented(A, G @ unit_gust), A.shape[0])
    np.testing.assert_allclose(Q, reference, rtol=1e-6, atol=1e-6 * np.abs(reference).max())
    assert np.all(np.linalg.eigvalsh(Q) > -1e-12 * np.abs(Q).max())


def test_kussner_lagged_process_noise_equals_the_augmented_lag_states():
    A, G = _plant(seed=5, strips=1)
    b = 1.22
    geometry = _geometry([0.0], semichord=b)
    amplitude, beta = sears_sparks_coefficients()
    Q = turbulence_process_noise_of(A, G, geometry, UP, SIGMA, LENGTH, "dryden", DT, kussner=(amplitude, beta),
                                    max_wavenumber=np.inf)
    # augmented: s (n), μ_1, μ_2, Dryden (2); ĝ = (1 − ΣA) w + Σ A_k a_k μ_k, dμ_k/dt = w − a_k μ_k
    n, a = A.shape[0], beta * SPEED / b
    A_f, B_f, C_f, _ = dryden_shaping_filter(SIGMA, LENGTH, SPEED)
    g_column, lag_column = G[:, :3] @ UP, G[:, 3:] @ UP
    A_aug = np.zeros((n + 4, n + 4))
    A_aug[:n, :n] = A
    A_aug[:n, n + 2 :] = np.outer(g_column + (1.0 - amplitude.sum()) * lag_column, C_f[0])
    A_aug[:n, n : n + 2] = np.outer(lag_column, amplitude * a)
    A_aug[n : n + 2, n : n + 2] = -np.diag(a)
    A_aug[n : n + 2, n + 2 :] = np.outer(np.ones(2), C_f[0])
    A_aug[n + 2 :, n + 2 :] = A_f
    B_aug = np.zeros((n + 4, 1))
    B_aug[n + 2 :] = B_f
    reference = _increment_covariance(A_aug, B_aug, n)
    np.testing.assert_allclose(Q, reference, rtol=1e-6, atol=1e-6 * np.abs(reference).max())


def test_a_delay_common_to_every_strip_leaves_the_process_noise_unchanged():
    A, G = _plant(seed=7)
    kussner = sears_sparks_coefficients()
    Q0 = turbulence_process_noise_of(A, G, _geometry([0.0, 0.5]), UP, SIGMA, LENGTH, "von_karman", DT, kussner)
    Q1 = turbulence_process_noise_of(A, G, _geometry([3.0, 3.5]), UP, SIGMA, LENGTH, "von_karman", DT, kussner)
    np.testing.assert_allclose(Q1, Q0, rtol=1e-10, atol=1e-12 * np.abs(Q0).max())
    Q_apart = turbulence_process_noise_of(A, G, _geometry([0.0, 20.0]), UP, SIGMA, LENGTH, "von_karman", DT, kussner)
    assert np.abs(Q_apart - Q0).max() > 1e-3 * np.abs(Q0).max()  # a relative delay does matter


def test_von_karman_short_interval_limit_is_the_gust_variance_through_the_input_matrix():
    A, G = _plant(seed=11)
    dt = 2e-4  # ω_cut Δt = 50 V/L Δt = 0.004, ‖A‖ Δt ≈ 0.003: relative deviation O(1e-2) (4e-3 measured)
    cutoff = 50.0 / LENGTH
    variance = quad(lambda k: turbulence_psd(k, SIGMA, LENGTH, "von_karman"), 0.0, cutoff, limit=200)[0]
    unit_gust = np.concatenate([np.tile(UP, 2), np.zeros(6)])
    reference = dt**2 * variance * np.outer(G @ unit_gust, G @ unit_gust)
    Q = turbulence_process_noise_of(A, G, _geometry([0.0, 0.0]), UP, SIGMA, LENGTH, "von_karman", dt)
    np.testing.assert_allclose(Q, reference, rtol=0, atol=1e-2 * np.abs(reference).max())
    assert variance == pytest.approx(0.94 * SIGMA**2, rel=0.02)  # turbulence_realisation's documented fraction


def test_modal_interval_response_equals_the_block_exponential_and_a_defective_matrix_uses_the_latter(monkeypatch):
    A, _ = _plant(seed=13)
    omega = np.geomspace(1e-3, 1e3, 50)
    modal = interval_response(A, omega, DT)
    monkeypatch.setattr(turbulence, "EIGENVECTOR_CONDITION_LIMIT", 0.0)
    np.testing.assert_allclose(modal, interval_response(A, omega, DT), rtol=0, atol=1e-12 * np.abs(modal).max())
    monkeypatch.undo()
    jordan = np.array([[0.0, 1.0], [0.0, 0.0]])  # heading and position: a double zero, one eigenvector
    w = np.array([0.5, 5.0, 50.0])  # away from ω Δt → 0, where the closed forms below cancel
    M = interval_response(jordan, w, DT)
    np.testing.assert_allclose(M[:, 0, 0], (np.exp(1j * w * DT) - 1) / (1j * w), rtol=1e-12)  # ∫ e^{iωτ} dτ
    np.testing.assert_allclose(M[:, 0, 1], (np.exp(1j * w * DT) - 1 - 1j * w * DT) / (1j * w) ** 2,
                               rtol=1e-10)  # ∫_0^Δt (Δt − τ) e^{iωτ} dτ
