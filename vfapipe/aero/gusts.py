"""Atmospheric disturbances: gust fields, their frozen-field convection over the strips and the Küssner
(gust-penetration) lag (docs/theory_gusts.md).

Fields are functions of the penetration distance ξ [m] along the flight path (Taylor's frozen field: the
air does not change while the aircraft flies through it), optionally times a spanwise profile of the span
coordinate η [m]. Strip s sees the field at its own leading edge, ξ_s(t) = V (t − t_0) − Δ_s, with Δ_s the
distance of that leading edge behind the most forward one (penetration delay Δ_s/V) on the trim flight path.

* discrete 1-cos gust of gradient distance H: U/2 (1 − cos(π ξ/H)) for 0 ≤ ξ ≤ 2H (CS-25.341 convention;
  design amplitude U_ds = U_ref F_g (H/107)^(1/6), :func:`cs25_design_velocity`, as an option);
* sinusoidal gust U sin(2π ξ/λ) for ξ ≥ 0 (verification against Sears' function);
* tabulated profile (linear interpolation, zero outside the table);
* continuous turbulence with the von Kármán or Dryden spectrum (MIL-F-8785C / MIL-HDBK-1797 forms,
  :func:`turbulence_psd`), realised reproducibly from a seed by spectral synthesis (:func:`turbulence_realisation`,
  one inverse FFT);
  :func:`dryden_shaping_filter` gives the equivalent shaping filter driven by white noise (process-noise models).

Küssner lag (indicial lift after a sharp-edged gust front reaches the leading edge): ψ(s) = 1 − Σ A_k e^{−β_k s}
in reduced time s = V t / b, ψ(0) = 0 (Σ A_k = 1). Its frequency response is Sears' function referred to the
leading edge, S(k) e^{−ik} ≈ 1 − Σ A_k ik/(ik + β_k). Each strip's lagged gust velocity ĝ (the circulatory part
that the lift sees) is the output of that filter: ĝ = (1 − Σ A) g + (V/b) Σ A_k β_k μ_k, dμ_k/dt = g − β_k (V/b) μ_k,
integrated exactly for a piecewise-linear g (:func:`kussner_filter`).
"""

from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.signal import lfilter

from vfapipe.aero.unsteady import theodorsen

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

SEARS_SPARKS: tuple[tuple[float, float], tuple[float, float]] = ((0.5, 0.5), (0.13, 1.0))
"""(A_k, β_k) of the Sears–Sparks approximation of Küssner's function, ψ(s) ≈ 1 − 0.5 e^{−0.13 s} − 0.5 e^{−s}
(W.R. Sears and B.O. Sparks, J. Aeronaut. Sci. 8(2), 1941; as quoted in Bisplinghoff, Ashley & Halfman,
Aeroelasticity, 1955, and Leishman, Principles of Helicopter Aerodynamics, 2006)."""

CS25_REFERENCE_GUST_M_S = 17.07
"""U_ref of CS-25.341(a)(5): 17.07 m/s EAS at sea level (decreasing linearly to 13.41 m/s at 4572 m)."""
CS25_REFERENCE_GRADIENT_M = 107.0
"""The 107 m (350 ft) gradient of the CS-25.341 design-gust formula."""

MIL_LIGHT_WIND_20FT_M_S = 7.72
"""Wind speed at 20 ft for light turbulence, 15 kt (MIL-F-8785C §3.7.2.3, MIL-HDBK-1797 Fig. 266)."""
_FT = 0.3048
_VON_KARMAN_A = 1.339


# ---------------------------------------------------------------------------------------------------- Küssner
def sears_sparks_coefficients() -> tuple[FloatArray, FloatArray]:
    """(A (2,), β (2,)) of :data:`SEARS_SPARKS`."""
    amplitude, beta = SEARS_SPARKS
    return np.array(amplitude), np.array(beta)


def sears_leading_edge(k: ArrayLike) -> NDArray[np.complex128]:
    """Sears' function referred to the leading edge, S(k) e^{−ik}, S = (J0 − iJ1) C + iJ1 (mid-chord reference;
    C Theodorsen's function); shape of k (k ≥ 0). The Fourier transform of Küssner's indicial function."""
    from scipy.special import jv

    k_arr = np.asarray(k, dtype=float)
    sears = (jv(0, k_arr) - 1j * jv(1, k_arr)) * theodorsen(k_arr) + 1j * jv(1, k_arr)
    return sears * np.exp(-1j * k_arr)


def rational_sears(k: ArrayLike, amplitude: ArrayLike, beta: ArrayLike) -> NDArray[np.complex128]:
    """Frequency response 1 − Σ A_k ik/(ik + β_k) of the exponential Küssner approximation (leading-edge
    reference); shape of k."""
    ik = 1j * np.asarray(k, dtype=float)[..., None]
    return 1.0 - np.sum(np.asarray(amplitude, float) * ik / (ik + np.asarray(beta, float)), axis=-1)


KUSSNER_FIT_K = np.concatenate([[0.0], np.geomspace(1e-3, 2.0, 200)])
"""Reduced frequencies of the least-squares fit of :func:`fitted_kussner_coefficients` (0 ≤ k ≤ 2)."""


@cache
def _kussner_fit(n_terms: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if not 2 <= n_terms <= 6:
        raise ValueError(f"the Küssner fit supports 2..6 terms, got {n_terms}")
    exact = sears_leading_edge(KUSSNER_FIT_K)

    def unpack(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.append(x[n_terms:], 1.0 - x[n_terms:].sum()), np.exp(x[:n_terms])  # Σ A = 1: ψ(0) = 0

    def residual(x: FloatArray) -> FloatArray:
        error = rational_sears(KUSSNER_FIT_K, *unpack(x)) - exact
        return np.concatenate([error.real, error.imag])

    start = np.concatenate([np.log(np.geomspace(0.1, 2.0, n_terms)), np.full(n_terms - 1, 1.0 / n_terms)])
    fit = least_squares(residual, start, method="lm", xtol=1e-14, ftol=1e-14, max_nfev=20000)
    amplitude, beta = unpack(fit.x)
    order = np.argsort(beta)
    return tuple(amplitude[order].tolist()), tuple(beta[order].tolist())


def fitted_kussner_coefficients(n_terms: int = 3) -> tuple[FloatArray, FloatArray]:
    """(A (n,), β (n,)) of an n-term exponential Küssner approximation fitted to Sears' function (leading-edge
    reference) over 0 ≤ k ≤ 2 with Σ A = 1 (ψ(0) = 0). Deterministic and cached. Measured over k = 0.05…1:
    2 terms 10 % / 3.3°, 3 terms 1.8 % / 1.3°, 4 terms 0.7 % / 0.6° (magnitude / phase); Sears–Sparks 5.2 % / 12°.
    """
    amplitude, beta = _kussner_fit(int(n_terms))
    return np.array(amplitude), np.array(beta)


def kussner_coefficients(approximation: str, n_terms: int = 3) -> tuple[FloatArray, FloatArray]:
    """(A, β) of ``gusts.kussner``: 'fitted' (n_terms) or 'sears_sparks'."""
    if approximation == "sears_sparks":
        return sears_sparks_coefficients()
    if approximation == "fitted":
        return fitted_kussner_coefficients(n_terms)
    raise ValueError(f"unknown Küssner approximation '{approximation}' (use fitted or sears_sparks)")


def kussner_function(s: ArrayLike, amplitude: ArrayLike, beta: ArrayLike) -> FloatArray:
    """ψ(s) = 1 − Σ A_k e^{−β_k s} for s ≥ 0 (0 for s < 0); shape of s."""
    s_arr = np.asarray(s, dtype=float)
    psi = 1.0 - np.sum(np.asarray(amplitude, float) * np.exp(-np.asarray(beta, float) * np.maximum(s_arr, 0)[..., None]),
                       axis=-1)
    return np.where(s_arr >= 0.0, psi, 0.0)


def kussner_filter(
    t: ArrayLike, velocity: ArrayLike, semichord: ArrayLike, speed: float, amplitude: ArrayLike, beta: ArrayLike
) -> FloatArray:
    """Lagged gust velocity ĝ (K, Ns, 3) of the strip gust velocities ``velocity`` (K, Ns, 3) sampled at the
    uniform times ``t`` (K,), exact for g linear between samples and μ = 0 at t[0].

    Per strip s and term k, a = β_k V/b_s: μ_{n+1} = e^{−aΔ} μ_n + g_n (1 − e^{−aΔ})/a + (g_{n+1} − g_n)
    (aΔ − 1 + e^{−aΔ})/(a²Δ); ĝ = (1 − Σ A) g + Σ A_k a_k μ_k. ``semichord`` (Ns,) [m]; ``speed`` V [m/s].
    """
    t = np.asarray(t, dtype=float)
    g = np.asarray(velocity, dtype=float)
    step = float(t[1] - t[0]) if t.size > 1 else 1.0
    amplitude, beta = np.asarray(amplitude, float), np.asarray(beta, float)
    lagged = (1.0 - amplitude.sum()) * g
    for a_k, beta_k in zip(amplitude, beta, strict=True):  # 2..6 terms
        for b in np.unique(np.asarray(semichord, float)):  # one filter per distinct semichord (setup only)
            strips = np.flatnonzero(np.asarray(semichord, float) == b)
            a = beta_k * speed / b
            decay = np.exp(-a * step)
            c0 = (1.0 - decay) / a
            c1 = (a * step - 1.0 + decay) / (a * a * step)
            # μ_{n+1} − decay μ_n = (c0 − c1) g_n + c1 g_{n+1}: an IIR filter along time, μ_0 = 0
            mu = lfilter([c1, c0 - c1], [1.0, -decay], g[:, strips], axis=0)
            # lfilter starts from y_0 = c1 g_0 where μ_0 = 0: remove that initial condition's free decay
            mu -= (c1 * decay ** np.arange(t.size))[:, None, None] * g[0, strips][None]
            lagged[:, strips] += a_k * a * mu
    return lagged


# ---------------------------------------------------------------------------------------------------- profiles
def one_minus_cos(xi: ArrayLike, gradient_m: float, amplitude: float) -> FloatArray:
    """Discrete gust U/2 (1 − cos(π ξ/H)) for 0 ≤ ξ ≤ 2H, 0 elsewhere (CS-25.341; H the gradient distance)."""
    xi = np.asarray(xi, dtype=float)
    inside = (xi >= 0.0) & (xi <= 2.0 * gradient_m)
    return np.where(inside, 0.5 * amplitude * (1.0 - np.cos(np.pi * xi / gradient_m)), 0.0)


def sinusoid(xi: ArrayLike, wavelength_m: float, amplitude: float) -> FloatArray:
    """U sin(2π ξ/λ) for ξ ≥ 0, 0 before the front."""
    xi = np.asarray(xi, dtype=float)
    return np.where(xi >= 0.0, amplitude * np.sin(2.0 * np.pi * xi / wavelength_m), 0.0)


def tabulated(xi: ArrayLike, distances_m: ArrayLike, velocities_m_s: ArrayLike) -> FloatArray:
    """Linear interpolation of (distance, velocity) pairs, 0 outside the table."""
    return np.interp(np.asarray(xi, dtype=float), distances_m, velocities_m_s, left=0.0, right=0.0)


def cs25_design_velocity(gradient_m: ArrayLike, reference_m_s: float = CS25_REFERENCE_GUST_M_S,
                         alleviation_factor: float = 1.0) -> FloatArray:
    """CS-25.341(a) design gust velocity U_ds = U_ref F_g (H/107)^(1/6) [m/s] for gradients H [m]."""
    return reference_m_s * alleviation_factor * (np.asarray(gradient_m, dtype=float) / CS25_REFERENCE_GRADIENT_M) ** (1 / 6)


# ---------------------------------------------------------------------------------------------------- turbulence
def turbulence_psd(wavenumber: ArrayLike, sigma: float, length: float, spectrum: str = "von_karman") -> FloatArray:
    """One-sided spatial PSD Φ_w(Ω) [(m/s)² per rad/m] of the vertical (or lateral) turbulence velocity, with
    ∫₀^∞ Φ dΩ = σ² (MIL-F-8785C §3.7.2, MIL-HDBK-1797 §3.7.2):

    * Dryden: Φ = σ² L/π (1 + 3 (LΩ)²)/(1 + (LΩ)²)²;
    * von Kármán: Φ = σ² L/π (1 + 8/3 (1.339 LΩ)²)/(1 + (1.339 LΩ)²)^{11/6}.

    In time at speed V: Φ(ω) = Φ(Ω = ω/V)/V (one-sided, per rad/s).
    """
    x = np.asarray(wavenumber, dtype=float) * length
    if spectrum == "dryden":
        shape = (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2
    elif spectrum == "von_karman":
        ax = (_VON_KARMAN_A * x) ** 2
        shape = (1.0 + 8.0 / 3.0 * ax) / (1.0 + ax) ** (11.0 / 6.0)
    else:
        raise ValueError(f"unknown turbulence spectrum '{spectrum}' (use von_karman or dryden)")
    return sigma**2 * length / np.pi * shape


def mil_low_altitude_turbulence(altitude_m: float, wind_20ft_m_s: float = MIL_LIGHT_WIND_20FT_M_S) -> tuple[float, float]:
    """(σ_w [m/s], L_w [m]) of the vertical component at low altitude (h < 1000 ft), MIL-F-8785C §3.7.2.3:
    L_w = h, σ_w = 0.1 W20 (W20 the wind speed at 20 ft: 15 kt light, 30 kt moderate, 45 kt severe)."""
    if not 0.0 < altitude_m <= 1000.0 * _FT:
        raise ValueError(f"the low-altitude model needs 0 < h <= 304.8 m, got {altitude_m:g}")
    return 0.1 * wind_20ft_m_s, float(altitude_m)


def dryden_shaping_filter(sigma: float, length: float, speed: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """State-space (A (2, 2), B (2, 1), C (1, 2), D (1, 1)) of the Dryden vertical shaping filter
    G(s) = σ √(L/V) (1 + √3 (L/V) s)/(1 + (L/V) s)², driven by unit white noise n(t) (E[n(t) n(t+τ)] = δ(τ)):
    the output's one-sided PSD is |G(iω)|²/π = Φ_w(ω/V)/V of :func:`turbulence_psd` ('dryden')."""
    tau = length / speed
    gain = sigma * np.sqrt(tau)
    # G = gain (1 + √3 τ s)/(τ s + 1)²: controllable canonical form of (√3 τ s + 1)/(τ² s² + 2 τ s + 1)
    A = np.array([[0.0, 1.0], [-1.0 / tau**2, -2.0 / tau]])
    B = np.array([[0.0], [1.0]])
    C = gain * np.array([[1.0 / tau**2, np.sqrt(3.0) / tau]])
    return A, B, C, np.zeros((1, 1))


MIN_TURBULENCE_POINTS = 2**16
"""Smallest FFT grid of :func:`turbulence_realisation` (so that runs shorter than the grid share one field)."""


def turbulence_realisation(
    xi: ArrayLike, sigma: float, length: float, spectrum: str, seed: int, spacing_m: float | None = None,
    max_wavenumber: float | None = None,
) -> FloatArray:
    """Frozen turbulence velocity w(ξ) [m/s] (shape of ξ, ξ ≥ 0) by spectral synthesis on a periodic grid:
    w(ξ_m) = Σ_j √(2 Φ(Ω_j) ΔΩ) cos(Ω_j ξ_m + φ_j), Ω_j = j ΔΩ, ΔΩ = 2π/D, on ξ_m = m δ (δ = ``spacing_m``,
    default L/200) over the domain D = n δ, n the next power of two ≥ max(ξ)/δ and ≥ :data:`MIN_TURBULENCE_POINTS`
    (one inverse real FFT), phases φ_j uniform on [0, 2π) from ``numpy.random.default_rng(seed)``; linear
    interpolation in between. The same seed gives the same field for every ξ inside the same domain (all runs
    shorter than 2^16 δ: 9.9 km at L = 30.5 m). Wavenumbers above ``max_wavenumber`` (default 50/L: 1.6 rad/m,
    k = Ω b = 2 for the flying wing, the end of the Küssner fit and of strip theory's validity) are left out.
    Variance: σ² times the part of the spectrum between ΔΩ and that cut-off (0.94 for von Kármán, 0.98 Dryden)."""
    xi = np.asarray(xi, dtype=float)
    spacing = length / 200.0 if spacing_m is None else float(spacing_m)
    needed = max(float(np.max(xi, initial=0.0)) / spacing + 2.0, MIN_TURBULENCE_POINTS)
    n = int(2 ** np.ceil(np.log2(needed)))
    step = 2.0 * np.pi / (n * spacing)
    wavenumber = step * np.arange(n // 2 + 1)
    amplitude = np.sqrt(2.0 * turbulence_psd(wavenumber, sigma, length, spectrum) * step)
    amplitude[0] = amplitude[-1] = 0.0  # no mean, no Nyquist term
    amplitude[wavenumber > (50.0 / length if max_wavenumber is None else max_wavenumber)] = 0.0
    phase = np.random.default_rng(int(seed)).uniform(0.0, 2.0 * np.pi, wavenumber.size)
    field = np.fft.irfft(0.5 * n * amplitude * np.exp(1j * phase), n)  # Σ_j a_j cos(Ω_j ξ_m + φ_j)
    return np.interp(xi, spacing * np.arange(n), field)


# ---------------------------------------------------------------------------------------------------- encounters
@dataclass(frozen=True)
class StripGeometry:
    """Where each strip meets the frozen field on the trim flight path.

    ``delay_m`` (Ns,) distance of the strip's leading edge behind the most forward one (penetration delay
    delay_m / V); ``span_m`` (Ns,) span coordinate η (inertial, starboard positive) of the leading edge;
    ``semichord`` (Ns,) [m]; ``speed`` V [m/s] of the trim; ``flight_direction`` (3,) inertial unit vector."""

    delay_m: FloatArray
    span_m: FloatArray
    semichord: FloatArray
    speed: float
    flight_direction: FloatArray

    @property
    def n_strips(self) -> int:
        return int(self.delay_m.shape[0])


def strip_geometry(system, trim_state: ArrayLike) -> StripGeometry:
    """:class:`StripGeometry` of an :class:`~vfapipe.aero.model.AeroelasticSystem` (free aircraft) at the trim
    state (its deformed shape, attitude and reference-node velocity)."""
    from vfapipe.structure.kinematics import element_midpoint_frames

    structure = system.structure
    y = np.asarray(trim_state, dtype=float)
    q1, q2, t0, r0 = structure.split(y[: system.n_structural])
    shape = structure.shape(q2, t0, r0)
    midpoint = element_midpoint_frames(structure.topology, structure.basis.strains(q2), shape.frames, shape.positions)
    strips = system.strips
    frames = midpoint.frames[strips.element]  # (Ns, 3, 3) local -> inertial
    tangent = np.einsum("sij,sj->si", frames, strips.tangent)  # chordwise forward, inertial
    leading_edge = midpoint.positions[strips.element] + (strips.elastic_axis * strips.chord)[:, None] * tangent
    if structure.free:  # inertial velocity T0 v0 of the reference node
        velocity = t0 @ (structure.basis.velocity[:, :3].T @ q1)
    else:  # clamped wing: the air moves at −V ŷ
        velocity = np.array([0.0, system.flight_speed, 0.0])
    speed = float(np.linalg.norm(velocity))
    direction = velocity / np.linalg.norm(velocity)
    ahead = leading_edge @ direction
    span_axis = np.cross(direction, np.array([0.0, 0.0, 1.0]))
    span_axis = span_axis / np.linalg.norm(span_axis)
    return StripGeometry(delay_m=ahead.max() - ahead, span_m=leading_edge @ span_axis, semichord=strips.semichord,
                         speed=speed, flight_direction=direction)


@dataclass(frozen=True)
class GustEncounter:
    """A gust encounter sampled on a uniform time grid, ready for the plant and for the MPC's preview.

    ``t`` (K,) [s]; ``velocity`` (K, Ns, 3) inertial air velocity g at every strip's leading edge [m/s];
    ``lagged`` (K, Ns, 3) its Küssner-filtered part ĝ, or None for the motion-lag route (the gust then enters
    the strips' own Wagner lag). Linear interpolation between samples; zero outside [t[0], t[-1]].
    """

    t: FloatArray
    velocity: FloatArray
    lagged: FloatArray | None

    @property
    def n_strips(self) -> int:
        return int(self.velocity.shape[1])

    @property
    def n_inputs(self) -> int:
        """Size of the linear gust input d = (g (3 Ns), ĝ (3 Ns)) (ĝ = 0 on the motion-lag route)."""
        return 6 * self.n_strips

    def _weights(self, times: FloatArray) -> tuple[IntArray, FloatArray, NDArray[np.bool_]]:
        """(sample index i (M,), weight w (M,), inside [t[0], t[-1]] (M,)) of the linear interpolation
        (1 − w) v_i + w v_{i+1} at ``times`` (M,)."""
        t = self.t
        index = np.minimum(np.searchsorted(t, times, side="right") - 1, t.size - 2)
        inside = (times >= t[0]) & (times <= t[-1])
        index = np.where(inside, index, 0)
        return index, (times - t[index]) / (t[index + 1] - t[index]), inside

    def _interpolate(self, values: FloatArray, times: FloatArray) -> FloatArray:
        """``values`` (K, ...) interpolated at ``times`` (M,) -> (M, ...), zero outside the samples."""
        index, weight, inside = self._weights(times)
        shape = (-1,) + (1,) * (values.ndim - 1)
        out = (1.0 - weight).reshape(shape) * values[index] + weight.reshape(shape) * values[index + 1]
        out[~inside] = 0.0
        return out

    @functools.cached_property
    def _samples(self) -> tuple[list[float], list[bool], FloatArray]:
        """(t as a list, still air at every strip per sample (K,), g and ĝ stacked (K, 2 or 1, Ns, 3)): what
        :meth:`at` reads on every plant RHS call."""
        stacked = self.velocity[:, None] if self.lagged is None else np.stack([self.velocity, self.lagged], axis=1)
        return self.t.tolist(), (~np.any(stacked, axis=(1, 2, 3))).tolist(), stacked

    def at(self, time: float) -> tuple[FloatArray | None, FloatArray | None]:
        """(g (Ns, 3), ĝ (Ns, 3) or None) at ``time``; (None, None) where the air is still at every strip (so
        that the plant takes exactly the undisturbed path)."""
        t, still, stacked = self._samples
        if time < t[0] or time > t[-1]:
            return None, None
        index = min(bisect.bisect_right(t, time) - 1, len(t) - 2)
        if still[index] and still[index + 1]:
            return None, None
        weight = (time - t[index]) / (t[index + 1] - t[index])
        both = (1.0 - weight) * stacked[index] + weight * stacked[index + 1]
        return both[0], None if self.lagged is None else both[1]

    def inputs(self, times: ArrayLike) -> FloatArray:
        """Linear gust inputs d (len(times), 6 Ns) = (g, ĝ) flattened strip-major (ĝ = 0 when None)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        g = self._interpolate(self.velocity, times).reshape(times.size, -1)
        lagged = np.zeros_like(g) if self.lagged is None else self._interpolate(self.lagged, times).reshape(times.size, -1)
        return np.concatenate([g, lagged], axis=1)

    def interval_means(self, start: float, dt: float, n_steps: int) -> FloatArray:
        """(n_steps, 6 Ns) mean gust inputs over [start + i dt, start + (i+1) dt] (trapezoid on 8 sub-samples):
        the zero-order-hold disturbance of the MPC's preview."""
        if n_steps == 0:
            return np.zeros((0, self.n_inputs))
        sub = start + dt * (np.arange(n_steps)[:, None] + np.linspace(0.0, 1.0, 9)[None, :])
        values = self.inputs(sub.reshape(-1)).reshape(n_steps, 9, -1)
        return 0.5 * (values[:, :-1] + values[:, 1:]).mean(axis=1)

    @property
    def is_zero(self) -> bool:
        return not np.any(self.velocity) and (self.lagged is None or not np.any(self.lagged))


def gust_direction(direction: str) -> FloatArray:
    """Inertial unit vector of a gust: 'vertical' = up (+z), 'lateral' = from port to starboard (+x)."""
    if direction == "vertical":
        return np.array([0.0, 0.0, 1.0])
    if direction == "lateral":
        return np.array([1.0, 0.0, 0.0])
    raise ValueError(f"unknown gust direction '{direction}' (use vertical or lateral)")


def span_profile(span_m: ArrayLike, kind: str, centre_m: float = 0.0, width_m: float = 1.0) -> FloatArray:
    """Spanwise factor (Ns,): 'uniform' 1, or 'cosine' cos²(π (η − η_c)/W) for |η − η_c| ≤ W/2, 0 outside."""
    eta = np.asarray(span_m, dtype=float)
    if kind == "uniform":
        return np.ones_like(eta)
    if kind == "cosine":
        x = (eta - centre_m) / width_m
        return np.where(np.abs(x) <= 0.5, np.cos(np.pi * x) ** 2, 0.0)
    raise ValueError(f"unknown span profile '{kind}' (use uniform or cosine)")


def sample_times(duration_s: float, sample_dt_s: float) -> FloatArray:
    """Uniform grid 0, Δ, …, ≥ duration (K,)."""
    n = int(np.ceil(duration_s / sample_dt_s - 1e-9))
    return sample_dt_s * np.arange(n + 2)


def encounter(
    profile, geometry: StripGeometry, times: ArrayLike, direction: ArrayLike, start_s: float = 0.0,
    spanwise: ArrayLike | None = None, kussner: tuple[FloatArray, FloatArray] | None = None,
) -> GustEncounter:
    """:class:`GustEncounter` of a frozen field ``profile(ξ) -> velocity`` (vectorised over ξ (K, Ns)) met on
    the trim path: strip s at time t sees profile(V (t − start_s) − delay_s) · spanwise_s along ``direction``.
    ``kussner`` = (A, β) of the Küssner lag (None: motion-lag route)."""
    t = np.asarray(times, dtype=float)
    delays, strip_delay = np.unique(geometry.delay_m, return_inverse=True)  # symmetric wings: half the strips
    xi = geometry.speed * (t[:, None] - start_s) - delays[None, :]  # (K, n_delays)
    magnitude = np.asarray(profile(xi), dtype=float)[:, strip_delay]
    if spanwise is not None:
        magnitude = magnitude * np.asarray(spanwise, dtype=float)[None, :]
    velocity = magnitude[:, :, None] * np.asarray(direction, dtype=float)[None, None, :]
    lagged = None if kussner is None else kussner_filter(t, velocity, geometry.semichord, geometry.speed, *kussner)
    return GustEncounter(t=t, velocity=velocity, lagged=lagged)


# ---------------------------------------------------------------------------------------------------- from config
GUST_KINDS = ("none", "one_minus_cos", "sinusoid", "table", "turbulence")


@dataclass(frozen=True)
class GustSpec:
    """One gust of a campaign: ``kind`` (:data:`GUST_KINDS`), gradient ``H_m`` (1-cos), peak ``amplitude_m_s``
    (1-cos, sinusoid; the σ_w of turbulence), turbulence ``seed``."""

    kind: str
    H_m: float | None = None
    amplitude_m_s: float | None = None
    seed: int | None = None

    def record(self) -> dict:
        return {"kind": self.kind, "H_m": self.H_m, "amplitude_m_s": self.amplitude_m_s, "seed": self.seed}


def turbulence_parameters(cfg) -> tuple[float, float]:
    """(σ_w, L_w) of a ``gusts`` config section: the overrides, else MIL-F-8785C low altitude."""
    sigma, length = mil_low_altitude_turbulence(cfg.turbulence_altitude_m, cfg.turbulence_wind_20ft_m_s)
    return (cfg.turbulence_intensity_m_s or sigma, cfg.turbulence_length_m or length)


def campaign_gusts(cfg) -> list[GustSpec]:
    """The gusts of `vfa gust` from a ``gusts`` section: every (H, U) 1-cos gust (U from CS-25.341 with
    ``design_amplitude: cs25``), then every turbulence seed."""
    specs = []
    for H in cfg.gradients_m:
        if cfg.design_amplitude == "cs25":
            amplitudes = [float(cs25_design_velocity(H, cfg.cs25_reference_m_s, cfg.cs25_alleviation_factor))]
        else:
            amplitudes = list(cfg.amplitudes_m_s)
        specs += [GustSpec("one_minus_cos", float(H), float(U)) for U in amplitudes]
    sigma, _ = turbulence_parameters(cfg)
    specs += [GustSpec("turbulence", None, float(sigma), int(seed)) for seed in cfg.turbulence_seeds]
    return specs


def gust_profile(cfg, spec: GustSpec):
    """ξ -> velocity [m/s] of a :class:`GustSpec` with the ``gusts`` section ``cfg``."""
    if spec.kind == "none":
        return lambda xi: np.zeros_like(np.asarray(xi, dtype=float))
    if spec.kind == "one_minus_cos":
        return lambda xi: one_minus_cos(xi, float(spec.H_m), float(spec.amplitude_m_s))
    if spec.kind == "sinusoid":
        return lambda xi: sinusoid(xi, cfg.sinusoid_wavelength_m, float(spec.amplitude_m_s))
    if spec.kind == "table":
        return lambda xi: tabulated(xi, cfg.table_distances_m, cfg.table_velocities_m_s)
    if spec.kind == "turbulence":
        _, length = turbulence_parameters(cfg)

        def field(xi):
            xi = np.asarray(xi, dtype=float)
            return np.where(xi >= 0.0, turbulence_realisation(
                xi, float(spec.amplitude_m_s), length, cfg.turbulence_spectrum, int(spec.seed or 0)), 0.0)

        return field
    raise ValueError(f"unknown gust kind '{spec.kind}' (use one of {', '.join(GUST_KINDS)})")


def encounter_from_config(cfg, spec: GustSpec, geometry: StripGeometry, duration_s: float | None = None) -> GustEncounter:
    """:class:`GustEncounter` of ``spec`` under the ``gusts`` section ``cfg`` over [0, duration] (default
    ``cfg.duration_s``) on the uniform grid ``cfg.sample_dt_s``; the Küssner lag when ``cfg.aerodynamics`` is
    'kussner'. The spanwise profile applies to the discrete gusts (turbulence is uniform along the span)."""
    times = sample_times(cfg.duration_s if duration_s is None else duration_s, cfg.sample_dt_s)
    spanwise = None
    if spec.kind != "turbulence" and cfg.span_profile != "uniform":
        spanwise = span_profile(geometry.span_m, cfg.span_profile, cfg.span_centre_m, cfg.span_width_m)
    kussner = kussner_coefficients(cfg.kussner, cfg.kussner_terms) if cfg.aerodynamics == "kussner" else None
    return encounter(gust_profile(cfg, spec), geometry, times, gust_direction(cfg.direction), cfg.start_s,
                     spanwise, kussner)
