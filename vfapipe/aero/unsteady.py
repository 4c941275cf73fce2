"""Classical 2-D unsteady thin-aerofoil functions (THEORY §4.3; seed Section II.C, eq. (9b)).

Reduced frequency k = ω b / U and reduced time s = U t / b, with b the semichord.

* Theodorsen's function C(k) = H1⁽²⁾(k) / (H1⁽²⁾(k) + i H0⁽²⁾(k)) = F + iG (frequency domain).
* Wagner's indicial function φ(s) (time domain): lift build-up after a step in incidence, φ(0) = 1/2,
  φ(∞) = 1. It is the inverse Fourier transform of C(k):
  φ(s) = 1 + (2/π) ∫₀^∞ G(k)/k cos(ks) dk  (s > 0).
* R.T. Jones' two-exponential approximation φ(s) ≈ 1 − A1 e^{−b1 s} − A2 e^{−b2 s}, whose Laplace/Fourier
  transform is the rational approximation C(k) ≈ 1 − A1 ik/(ik + b1) − A2 ik/(ik + b2). This is what the
  two lag states per strip of :mod:`vfapipe.aero.strips` realise.

* Higher-order rational approximations C(k) ≈ 1 − Σ_k A_k ik/(ik + β_k) with N = 3..8 terms fitted to the
  exact C(k) (:func:`rational_theodorsen_coefficients`), realised by N lag states per strip with the same
  eq. (9b) structure as Jones' (constant forcing P1, decay V∞ P2): ``aerodynamics.model: rational``.

The exact functions are references for tests and documentation; the model uses a rational form (Jones' by
default) selected by :func:`lag_coefficients`.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import quad
from scipy.optimize import least_squares
from scipy.special import hankel2

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

JONES_WAGNER: tuple[float, float, float, float] = (0.165, 0.0455, 0.335, 0.3)
"""(A1, b1, A2, b2) of R.T. Jones' approximation of the Wagner function (THEORY §4.3)."""


def jones_coefficients() -> tuple[FloatArray, FloatArray]:
    """Amplitudes A_k (2,) and reduced decay rates β_k (2,) of :data:`JONES_WAGNER`."""
    a1, b1, a2, b2 = JONES_WAGNER
    return np.array([a1, a2]), np.array([b1, b2])


def wagner_jones(s: ArrayLike) -> FloatArray:
    """Jones' Wagner approximation φ(s) = 1 − A1 e^{−b1 s} − A2 e^{−b2 s} for s ≥ 0 (0 for s < 0); shape of s."""
    s_arr = np.asarray(s, dtype=float)
    amplitude, beta = jones_coefficients()
    s_pos = np.maximum(s_arr, 0.0)[..., None]
    phi = 1.0 - np.sum(amplitude * np.exp(-beta * s_pos), axis=-1)
    return np.where(s_arr >= 0.0, phi, 0.0)


def theodorsen(k: ArrayLike) -> ComplexArray:
    """Theodorsen's function C(k) = H1⁽²⁾/(H1⁽²⁾ + i H0⁽²⁾); C(0) = 1, C(−k) = conj C(k); shape of k."""
    k_arr = np.asarray(k, dtype=float)
    k_abs = np.abs(k_arr)
    k_safe = np.where(k_abs > 0.0, k_abs, 1.0)
    h1 = hankel2(1, k_safe)
    h0 = hankel2(0, k_safe)
    c_positive = np.where(k_abs > 0.0, h1 / (h1 + 1j * h0), 1.0 + 0.0j)
    return np.where(k_arr < 0.0, np.conj(c_positive), c_positive)


def jones_theodorsen(k: ArrayLike) -> ComplexArray:
    """Jones' rational approximation C(k) ≈ 1 − A1 ik/(ik + b1) − A2 ik/(ik + b2); shape of k."""
    ik = 1j * np.asarray(k, dtype=float)[..., None]
    amplitude, beta = jones_coefficients()
    return 1.0 - np.sum(amplitude * ik / (ik + beta), axis=-1)


def rational_theodorsen(k: ArrayLike, amplitude: ArrayLike, beta: ArrayLike) -> ComplexArray:
    """C(k) ≈ 1 − Σ_k A_k ik/(ik + β_k) for amplitudes A (n,) and reduced decay rates β (n,); shape of k.

    Its indicial response is φ(s) = 1 − Σ A_k e^{−β_k s}: the lag-state model of :mod:`vfapipe.aero.strips`.
    """
    ik = 1j * np.asarray(k, dtype=float)[..., None]
    return 1.0 - np.sum(np.asarray(amplitude, float) * ik / (ik + np.asarray(beta, float)), axis=-1)


RATIONAL_FIT_K = np.concatenate([[0.0], np.geomspace(1e-3, 20.0, 200)])
"""Reduced frequencies of the least-squares fit of :func:`rational_theodorsen_coefficients`."""
RATIONAL_LAG_STATES = range(2, 9)
"""Numbers of lag states per strip the rational fit supports."""


@cache
def _rational_fit(n_lag: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if n_lag not in RATIONAL_LAG_STATES:
        raise ValueError(f"the rational fit of C(k) supports {RATIONAL_LAG_STATES.start}..{RATIONAL_LAG_STATES.stop - 1}"
                         f" lag states, got {n_lag}")
    exact = theodorsen(RATIONAL_FIT_K)

    def unpack(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        amplitude = np.append(x[n_lag:], 0.5 - x[n_lag:].sum())  # Σ A = 1/2: C(∞) = φ(0) = 1/2 exactly
        return amplitude, np.exp(x[:n_lag])

    def residual(x: FloatArray) -> FloatArray:
        error = rational_theodorsen(RATIONAL_FIT_K, *unpack(x)) - exact
        return np.concatenate([error.real, error.imag])

    start = np.concatenate([np.log(np.geomspace(0.03, 1.5, n_lag)), np.full(n_lag - 1, 0.5 / n_lag)])
    fit = least_squares(residual, start, method="lm", xtol=1e-14, ftol=1e-14, max_nfev=20000)
    amplitude, beta = unpack(fit.x)
    order = np.argsort(beta)
    return tuple(amplitude[order].tolist()), tuple(beta[order].tolist())


def rational_theodorsen_coefficients(n_lag: int) -> tuple[FloatArray, FloatArray]:
    """(A (n,), β (n,)) of the n-term rational approximation of Theodorsen's C(k) (THEORY §4.3).

    Least squares on the complex error at :data:`RATIONAL_FIT_K` (0 ≤ k ≤ 20) over log β and A with Σ A = 1/2
    (so C(0) = 1 and C(∞) = 1/2 exactly, like Theodorsen's function; φ(0) = 1/2 like Wagner's). Deterministic
    (Levenberg–Marquardt from log-spaced poles) and cached. Measured max |C_fit − C| over the grid: 1.4e-2 (2),
    4.2e-3 (3), 1.5e-3 (4), 3.3e-4 (6), 6.3e-5 (8); Jones' 2 terms: 1.5e-2. All fitted A, β are positive.
    """
    amplitude, beta = _rational_fit(int(n_lag))
    return np.array(amplitude), np.array(beta)


def lag_coefficients(model: str, n_lag: int = 2) -> tuple[FloatArray, FloatArray]:
    """(A, β) of the lag model ``aerodynamics.model``: 'jones' (R.T. Jones, 2 states) or 'rational' (n_lag)."""
    if model == "jones":
        return jones_coefficients()
    if model == "rational":
        return rational_theodorsen_coefficients(n_lag)
    raise ValueError(f"unknown unsteady aerodynamics model '{model}' (use jones or rational)")


def _theodorsen_g_over_k(k: float) -> float:
    """Integrand G(k)/k of the Wagner cosine integral (log-singular at k → 0, ~ −1/(8k²) at k → ∞)."""
    return float(np.imag(theodorsen(k))) / k


def _wagner_exact_scalar(s: float) -> float:
    """φ(s) by the cosine Fourier integral of G(k)/k; s = 0 gives the limit φ(0⁺) = 1/2."""
    if s < 0.0:
        return 0.0
    if s == 0.0:
        # The cosine form is even in s and continuous at 0, so its s → 0⁺ limit is φ(0⁺) = 1/2.
        return 0.5
    # Split at one cosine period: adaptive Gauss-Kronrod (no end-point evaluation) handles the log
    # singularity at k = 0, and the oscillatory tail uses QUADPACK's Fourier-integral routine (QAWF).
    k_split = 2.0 * np.pi / s
    head, _ = quad(lambda k: _theodorsen_g_over_k(k) * np.cos(k * s), 0.0, k_split, limit=400)
    tail, _ = quad(_theodorsen_g_over_k, k_split, np.inf, weight="cos", wvar=s, limlst=200)
    return 1.0 + 2.0 / np.pi * (head + tail)


def wagner_exact(s: ArrayLike) -> FloatArray:
    """Exact Wagner function φ(s) from Theodorsen's G(k) by numerical integration (reference only); shape of s."""
    s_arr = np.asarray(s, dtype=float)
    values = [_wagner_exact_scalar(float(value)) for value in s_arr.ravel()]
    return np.asarray(values, dtype=float).reshape(s_arr.shape)
