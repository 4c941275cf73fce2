"""Linear stability of the aeroelastic model: finite-difference Jacobians, eigenvalues, flutter and divergence
speeds (THEORY §7, §11 items 9–10; linearisation of seed eqs. (2), (9)).

Flutter is the lowest speed at which an *oscillatory* eigenvalue (|Im λ| > ``oscillatory_tol``) crosses into
the right half-plane; static divergence is the lowest speed at which a *real* eigenvalue does. Both are
located first on a speed sweep and then refined by bisection on the largest real part of the respective root
family. Real parts within ``neutral_tol`` (1 + |λ|) of zero count as neutral, so that modes without any
aerodynamic damping (in-plane bending, extension) do not trigger the criterion through round-off.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
Scheme = Literal["central", "forward", "richardson"]

_DEFAULT_RELATIVE_STEP = {"central": 6e-6, "forward": 1.5e-8, "richardson": 1e-3}


def jacobian(
    f: Callable[[FloatArray], FloatArray], x0: ArrayLike, h: float | ArrayLike | None = None,
    scheme: Scheme = "central",
) -> FloatArray:
    """A = ∂f/∂x at x0, shape (len f, len x0), by finite differences.

    ``scheme``: 'central' (f(x+h) − f(x−h))/2h, error O(h²); 'forward' (f(x+h) − f(x))/h, error O(h);
    'richardson' (4 D(h/2) − D(h))/3 on central differences D, error O(h⁴) — an independent second estimate.
    ``h``: step per component (scalar or (n,)); default relative step × max(1, |x0_j|).
    """
    x0 = np.asarray(x0, dtype=float)
    steps = np.broadcast_to(
        _DEFAULT_RELATIVE_STEP[scheme] * np.maximum(1.0, np.abs(x0)) if h is None else np.asarray(h, float),
        x0.shape,
    )
    if scheme == "richardson":
        coarse = jacobian(f, x0, steps, "central")
        fine = jacobian(f, x0, 0.5 * steps, "central")
        return (4.0 * fine - coarse) / 3.0
    f0 = np.asarray(f(x0), dtype=float) if scheme == "forward" else None
    columns = []
    for j, step in enumerate(steps):  # one column per state: the function is the expensive part
        shift = np.zeros_like(x0)
        shift[j] = step
        if scheme == "central":
            columns.append((np.asarray(f(x0 + shift)) - np.asarray(f(x0 - shift))) / (2.0 * step))
        elif scheme == "forward":
            columns.append((np.asarray(f(x0 + shift)) - f0) / step)
        else:
            raise ValueError(f"unknown finite-difference scheme '{scheme}'")
    return np.stack(columns, axis=1)


def eigen_analysis(A: ArrayLike) -> ComplexArray:
    """Eigenvalues of A sorted by decreasing real part, then by increasing |Im| (ties of conjugate pairs: +Im
    first)."""
    eigenvalues = np.linalg.eigvals(np.asarray(A, dtype=float))
    order = np.lexsort((-eigenvalues.imag, np.abs(eigenvalues.imag), -eigenvalues.real))
    return eigenvalues[order]


@dataclass(frozen=True)
class RootFamilies:
    """Largest real parts of the oscillatory and of the real eigenvalues at one speed."""

    oscillatory_growth: float  # max Re λ over |Im λ| > tol (−inf if none), minus the neutral band
    oscillatory_frequency: float  # |Im λ| of that root [rad/s]
    real_growth: float  # max Re λ over real roots, minus the neutral band
    eigenvalues: ComplexArray
    least_damping_ratio: float = np.nan  # min −Re λ/|λ| over the non-neutral oscillatory roots (NaN if none)
    least_damped_frequency: float = np.nan  # |Im λ| of that root [rad/s]


def root_families(
    eigenvalues: ArrayLike, oscillatory_tol: float = 1e-6, neutral_tol: float = 1e-7
) -> RootFamilies:
    """Split eigenvalues into oscillatory (|Im λ| > oscillatory_tol (1 + |λ|)) and real roots and return the
    largest growth rate Re λ − neutral_tol (1 + |λ|) of each family (−inf for an empty family)."""
    lam = np.asarray(eigenvalues, dtype=complex)
    band = neutral_tol * (1.0 + np.abs(lam))
    growth = lam.real - band
    oscillatory = np.abs(lam.imag) > oscillatory_tol * (1.0 + np.abs(lam))
    osc_growth, osc_freq = -np.inf, np.nan
    if np.any(oscillatory):
        k = np.flatnonzero(oscillatory)[np.argmax(growth[oscillatory])]
        osc_growth, osc_freq = float(growth[k]), float(abs(lam[k].imag))
    real_growth = float(growth[~oscillatory].max()) if np.any(~oscillatory) else -np.inf
    zeta, zeta_freq = least_damped(lam, oscillatory & (np.abs(lam.real) > band))
    return RootFamilies(osc_growth, osc_freq, real_growth, lam, zeta, zeta_freq)


def least_damped(eigenvalues: ArrayLike, candidates: ArrayLike) -> tuple[float, float]:
    """(ζ, |Im λ|) of the least-damped root among ``candidates`` (bool mask), ζ = −Re λ / |λ| (modal damping
    ratio; negative when the root grows). (NaN, NaN) if there is no candidate.

    Neutral roots (|Re λ| within the neutral band: modes the strip model does not damp at all, e.g. in-plane
    bending without drag) are left out by the caller: their ζ = 0 is not an aeroelastic damping.
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    mask = np.asarray(candidates, dtype=bool)
    if not np.any(mask):
        return np.nan, np.nan
    index = np.flatnonzero(mask)
    zeta = -lam.real[index] / np.abs(lam[index])
    k = int(np.argmin(zeta))
    return float(zeta[k]), float(abs(lam[index[k]].imag))


Bracket = Literal["below_range", "above_range"] | None


@dataclass(frozen=True)
class FlutterResult:
    """Flutter and divergence onset, a number only when the sweep brackets it (NaN otherwise).

    ``speeds`` (S,) swept speeds; ``oscillatory_growth``, ``real_growth`` (S,) largest growth rates of the two
    root families on the sweep [1/s] (neutral band subtracted); ``flutter_frequency`` |Im λ| of the crossing
    root [rad/s]; ``flutter_bracket`` / ``divergence_bracket``: None when bracketed, "below_range" when the
    first swept speed is already unstable (the onset lies below the sweep), "above_range" when the whole sweep
    is stable; ``damping_ratio`` (S,) modal damping −Re λ/|λ| of the least-damped aeroelastic (non-neutral,
    oscillatory) root and ``damping_frequency`` (S,) its |Im λ| [rad/s].
    """

    flutter_speed: float
    flutter_frequency: float
    divergence_speed: float
    speeds: FloatArray
    oscillatory_growth: FloatArray
    real_growth: FloatArray
    flutter_bracket: Bracket = None
    divergence_bracket: Bracket = None
    damping_ratio: FloatArray | None = None
    damping_frequency: FloatArray | None = None


def _bisect_crossing(
    growth_at: Callable[[float], float], low: float, high: float, tol: float
) -> tuple[float, float]:
    """Bracket (low, high), high − low ≤ ``tol``, of the speed where growth_at changes sign from < 0 (low)
    to ≥ 0 (high)."""
    while high - low > tol:
        middle = 0.5 * (low + high)
        if growth_at(middle) >= 0.0:
            high = middle
        else:
            low = middle
    return low, high


def flutter_search(
    build_A_at_speed: Callable[[float], FloatArray],
    speeds: Sequence[float] | ArrayLike,
    tol: float = 1e-4,
    oscillatory_tol: float = 1e-6,
    neutral_tol: float = 1e-7,
) -> FlutterResult:
    """Lowest flutter speed/frequency and divergence speed of the linear systems A(V) (THEORY §11).

    ``build_A_at_speed(V)`` returns the state matrix at speed V; ``speeds`` (S,) ascending sweep. The first
    sweep interval in which the oscillatory (resp. real) growth rate changes sign is refined by bisection to
    ``tol`` [m/s]; the flutter frequency is that of the critical oscillatory root at the refined speed.
    Real roots never count as flutter; they give the divergence speed.
    """
    speeds = np.asarray(speeds, dtype=float)
    cache: dict[float, RootFamilies] = {}

    def families(speed: float) -> RootFamilies:
        if speed not in cache:
            cache[speed] = root_families(eigen_analysis(build_A_at_speed(speed)), oscillatory_tol, neutral_tol)
        return cache[speed]

    sweep = [families(float(v)) for v in speeds]
    osc = np.array([fam.oscillatory_growth for fam in sweep])
    real = np.array([fam.real_growth for fam in sweep])

    def onset(growth: FloatArray, pick: Callable[[float], float]) -> tuple[float, float, Bracket]:
        """(crossing speed, first unstable speed of the refined bracket, bracket); NaN unless bracketed."""
        unstable = np.flatnonzero(growth >= 0.0)
        if unstable.size == 0:
            return np.nan, np.nan, "above_range"
        first = int(unstable[0])
        if first == 0:  # unstable at the lowest swept speed: a sweep end point is not a crossing
            return np.nan, np.nan, "below_range"
        low, high = _bisect_crossing(pick, float(speeds[first - 1]), float(speeds[first]), tol)
        return 0.5 * (low + high), high, None

    flutter_speed, unstable_speed, flutter_bracket = onset(osc, lambda v: families(v).oscillatory_growth)
    divergence_speed, _, divergence_bracket = onset(real, lambda v: families(v).real_growth)
    # the critical root is the most unstable oscillatory one just above the crossing
    frequency = families(unstable_speed).oscillatory_frequency if np.isfinite(flutter_speed) else np.nan
    return FlutterResult(
        flutter_speed, frequency, divergence_speed, speeds, osc, real, flutter_bracket, divergence_bracket,
        np.array([fam.least_damping_ratio for fam in sweep]), np.array([fam.least_damped_frequency for fam in sweep]),
    )


def quadratic_in_speed(
    build_A_at_speed: Callable[[float], FloatArray], reference_speeds: Sequence[float] = (10.0, 20.0, 30.0)
) -> Callable[[float], FloatArray]:
    """A(V) = A0 + V A1 + V² A2 interpolated through three speeds (Lagrange).

    Exact whenever the state matrix is a quadratic polynomial in the speed, as for the strip model of a
    clamped wing linearised about a speed-independent state: every load is a product of two factors that are
    affine in V (THEORY §4.4), the lag decay is linear in V and the structure does not depend on V.
    """
    nodes = np.asarray(reference_speeds, dtype=float)
    if nodes.shape != (3,) or len(set(nodes.tolist())) != 3:
        raise ValueError("quadratic_in_speed needs three distinct reference speeds")
    samples = np.stack([np.asarray(build_A_at_speed(float(v)), dtype=float) for v in nodes])

    def A_at(speed: float) -> FloatArray:
        weights = [
            np.prod([(speed - nodes[m]) / (nodes[k] - nodes[m]) for m in range(3) if m != k]) for k in range(3)
        ]
        return np.tensordot(np.asarray(weights), samples, axes=1)

    return A_at
