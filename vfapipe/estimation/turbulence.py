"""Process noise of the state estimators from the turbulence model: the covariance of the ROM-state increment over
one control interval caused by stationary continuous turbulence (Dryden or von Kármán, :mod:`vfapipe.aero.gusts`)
entering through the ROM's gust-input matrix.

Model (ROM at trim, eq. (17) linearised, gust inputs d of :meth:`~vfapipe.trim.perturbation.PerturbationModel.gust_input_matrix`
projected on the ROM, G = R S_E (n, 6 Ns))::

    ds/dt = A s + B u + G d(t),    d = (g (Ns, 3), ĝ (Ns, 3)) flattened strip-major

The turbulence is a frozen scalar field w(ξ) along the gust direction, uniform along the span: strip s sees
g_s(t) = w(t − Δ_s/V) (Δ_s its penetration delay, :class:`~vfapipe.aero.gusts.StripGeometry`) and, with the Küssner
lag, ĝ_s = K_s g_s with K_s(iω) = (1 − Σ A_k) + Σ A_k a_k/(iω + a_k), a_k = β_k V/b_s (the filter of
:func:`~vfapipe.aero.gusts.kussner_filter`). For w = e^{iωt} the gust input is d = e(ω) e^{iωt}, and the
increment over one interval from s = 0, w_k = ∫_0^Δt e^{A(Δt−τ)} G d(τ) dτ, has for a stationary w of one-sided
PSD Φ(ω) (∫_0^∞ Φ dω = σ²) the covariance

    Q = ∫_0^∞ Φ(ω) Re[h(ω) h(ω)ᴴ] dω,    h(ω) = M(ω) G e(ω),    M(ω) = ∫_0^Δt e^{A(Δt−τ)} e^{iωτ} dτ,

exact for any spectrum (the von Kármán one has no finite shaping filter), penetration delay and Küssner lag.
The filters use Q as the covariance of white process noise; the turbulence increments of successive intervals
are correlated (over L/V), which a filter on the 15 ROM states cannot represent: that is the approximation.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from vfapipe.aero.gusts import StripGeometry, turbulence_psd

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

FREQUENCIES = 2000
"""Points of the logarithmic frequency grid of :func:`turbulence_increment_covariance` (trapezoidal rule in ln ω)."""
CUTOFF_WAVENUMBER_LENGTHS = 50.0
"""Default upper wavenumber of the spectrum, in 1/L: that of :func:`~vfapipe.aero.gusts.turbulence_realisation`
(the end of the Küssner fit and of strip theory's validity), so that the filter models the turbulence the plant sees."""


EIGENVECTOR_CONDITION_LIMIT = 1e8
"""Largest eigenvector condition number of A for the modal form of :func:`interval_response` (beyond: expm)."""


def _modal_form(A: FloatArray) -> tuple[ComplexArray, ComplexArray, ComplexArray] | None:
    """(Λ (n,), V (n, n), V⁻¹) of A = V Λ V⁻¹, None when V is ill-conditioned (:data:`EIGENVECTOR_CONDITION_LIMIT`)."""
    eigenvalues, V = np.linalg.eig(A)
    if np.linalg.cond(V) >= EIGENVECTOR_CONDITION_LIMIT:
        return None
    return eigenvalues, V, np.linalg.inv(V)


def _modal_weights(eigenvalues: ComplexArray, omega: FloatArray, dt: float) -> ComplexArray:
    """(W, n) Δt e^{λΔt} φ1((iω − λ)Δt) = ∫_0^Δt e^{λ(Δt−τ)} e^{iωτ} dτ, φ1(z) = (e^z − 1)/z (1 at z = 0)."""
    z = (1j * omega[:, None] - eigenvalues[None, :]) * dt
    small = np.abs(z) < 1e-300
    phi1 = np.where(small, 1.0, np.expm1(z) / np.where(small, 1.0, z))
    return dt * np.exp(eigenvalues * dt)[None, :] * phi1


def interval_response(A: FloatArray, omega: FloatArray, dt: float) -> ComplexArray:
    """M (W, n, n) = ∫_0^Δt e^{A(Δt−τ)} e^{iωτ} dτ at the frequencies ``omega`` (W,) [rad/s] for A (n, n).

    Modal form A = V Λ V⁻¹: M = V diag(Δt e^{λΔt} φ1((iω − λ)Δt)) V⁻¹; when V is ill-conditioned (cond >
    :data:`EIGENVECTOR_CONDITION_LIMIT`, a defective A) the top-right block of expm(Δt [[A, I], [0, iω I]])
    (stacked, one call, ~100x slower)."""
    n = A.shape[0]
    modal = _modal_form(A)
    if modal is not None:
        eigenvalues, V, V_inv = modal
        return np.einsum("ij,wj,jk->wik", V, _modal_weights(eigenvalues, omega, dt), V_inv)
    block = np.zeros((omega.size, 2 * n, 2 * n), dtype=complex)
    block[:, :n, :n] = A
    block[:, :n, n:] = np.eye(n)
    block[:, n:, n:] = 1j * omega[:, None, None] * np.eye(n)
    return sla.expm(dt * block)[:, :n, n:]


def interval_input_response(A: FloatArray, inputs: ComplexArray, omega: FloatArray, dt: float) -> ComplexArray:
    """h (W, n) = M(ω) b(ω) of :func:`interval_response` for the input vectors ``inputs`` b (W, n), without forming M
    in the modal form (memory W n: fine for the full-order model)."""
    modal = _modal_form(A)
    if modal is None:
        return np.einsum("wij,wj->wi", interval_response(A, omega, dt), inputs)
    eigenvalues, V, V_inv = modal
    return (_modal_weights(eigenvalues, omega, dt) * (inputs @ V_inv.T)) @ V.T


def kussner_response(omega: FloatArray, semichord: ArrayLike, speed: float, amplitude: ArrayLike, beta: ArrayLike
                     ) -> ComplexArray:
    """K (W, Ns) = (1 − Σ A_k) + Σ A_k a_k/(iω + a_k), a_k = β_k V/b_s: the frequency response of the Küssner lag
    ĝ/g of :func:`~vfapipe.aero.gusts.kussner_filter` per strip (``semichord`` b_s (Ns,), ``speed`` V)."""
    amplitude, beta = np.asarray(amplitude, dtype=float), np.asarray(beta, dtype=float)
    a = beta[None, None, :] * speed / np.asarray(semichord, dtype=float)[None, :, None]  # (1, Ns, K)
    return (1.0 - amplitude.sum()) + np.sum(amplitude * a / (1j * omega[:, None, None] + a), axis=-1)


def gust_input_response(omega: FloatArray, geometry: StripGeometry, direction: ArrayLike,
                        kussner: tuple[ArrayLike, ArrayLike] | None = None) -> ComplexArray:
    """e (W, 6 Ns): the gust inputs d = (g, ĝ) (strip-major, :class:`~vfapipe.aero.gusts.GustEncounter`) per unit
    turbulence w = e^{iωt} along ``direction`` (3,) met on the trim path (penetration delays), with the Küssner lag
    (A, β) (None: ĝ = 0, the motion-lag route)."""
    direction = np.asarray(direction, dtype=float)
    phase = np.exp(-1j * omega[:, None] * geometry.delay_m[None, :] / geometry.speed)  # (W, Ns)
    g = (phase[:, :, None] * direction[None, None, :]).reshape(omega.size, -1)
    if kussner is None:
        return np.concatenate([g, np.zeros_like(g)], axis=1)
    lag = kussner_response(omega, geometry.semichord, geometry.speed, *kussner) * phase
    return np.concatenate([g, (lag[:, :, None] * direction[None, None, :]).reshape(omega.size, -1)], axis=1)


def frequency_grid(dt: float, omega_max: float, n: int = FREQUENCIES) -> FloatArray:
    """(n,) logarithmic grid from 1e-6/Δt to ``omega_max`` [rad/s] (the trapezoidal rule in ln ω)."""
    return np.geomspace(1e-6 / dt, omega_max, n)


def turbulence_increment_covariance(A: FloatArray, G: FloatArray, response, psd, dt: float, omega_max: float,
                                    n: int = FREQUENCIES) -> FloatArray:
    """Q (n_s, n_s) = ∫_0^{ω_max} Φ(ω) Re[h hᴴ] dω, h = M(ω) G e(ω) (module docstring), for A (n_s, n_s), G (n_s, r),
    ``response(ω (W,)) -> e (W, r)`` and ``psd(ω (W,)) -> Φ (W,)`` one-sided [(m/s)² s/rad]. Trapezoidal rule on the
    logarithmic grid of :func:`frequency_grid` (ω dω/ω) plus Φ(ω_0) Re[h hᴴ](ω_0) ω_0 for [0, ω_0]."""
    omega = frequency_grid(dt, omega_max, n)
    h = interval_input_response(A, response(omega) @ G.T, omega, dt)  # (W, n_s)
    log_step = np.diff(np.log(omega))
    weights = np.zeros(omega.size)  # trapezoid in ln ω of Φ ω, plus Φ(ω_0) ω_0 for [0, ω_0]
    weights[1:] += 0.5 * log_step
    weights[:-1] += 0.5 * log_step
    weights = (weights * omega + np.eye(1, omega.size).ravel() * omega[0]) * psd(omega)
    Q = (h.real.T * weights) @ h.real + (h.imag.T * weights) @ h.imag  # Σ_w weight Re[h hᴴ]
    return 0.5 * (Q + Q.T)


def turbulence_process_noise_of(A: FloatArray, G: FloatArray, geometry: StripGeometry, direction: ArrayLike,
                                sigma: float, length: float, spectrum: str, dt: float,
                                kussner: tuple[ArrayLike, ArrayLike] | None = None,
                                max_wavenumber: float | None = None) -> FloatArray:
    """Q (n, n) of :func:`turbulence_increment_covariance` for the turbulence of intensity ``sigma`` [m/s], scale
    ``length`` [m] and ``spectrum`` ('von_karman' or 'dryden', :func:`~vfapipe.aero.gusts.turbulence_psd`) met at
    the trim speed: Φ(ω) = Φ_w(ω/V)/V up to the wavenumber ``max_wavenumber`` (default
    :data:`CUTOFF_WAVENUMBER_LENGTHS`/L; ``np.inf``: the whole spectrum, to 10⁴/Δt)."""
    speed = geometry.speed
    cutoff = CUTOFF_WAVENUMBER_LENGTHS / length if max_wavenumber is None else max_wavenumber
    omega_max = min(cutoff * speed, 1e4 / dt)
    return turbulence_increment_covariance(
        A, G, lambda omega: gust_input_response(omega, geometry, direction, kussner),
        lambda omega: turbulence_psd(omega / speed, sigma, length, spectrum) / speed, dt, omega_max)
