"""Frequency-limited gramians (Gawronski & Juang 1990) for balancing inside a bandwidth.

For a stable A (n, n) and 0 < omega_b:  S = (i / 2 pi) log[(A + i omega_b I)(A - i omega_b I)^{-1}] (real),
    P_w = S P + P S^T,    Q_w = S^T Q + Q S,
are the gramians of the frequency response restricted to |omega| <= omega_b (P, Q the usual gramians).
Balancing (P_w, Q_w) ranks states by their input–output energy inside the band: lightly damped
structural modes far above the flight-dynamics bandwidth then no longer crowd out the slow modes.
(Scalar check: a = -1, b = 1 gives P_w = atan(omega_b) / pi.)
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from vfapipe.rom.balanced import gramian_factor, split_unstable, stable_gramians


def band_operator(A: np.ndarray, omega_b: float) -> np.ndarray:
    """S(omega_b) (n, n), real."""
    n = A.shape[0]
    shifted = scipy.linalg.solve((A - 1j * omega_b * np.eye(n)).T, (A + 1j * omega_b * np.eye(n)).T).T
    return np.real(1j / (2 * np.pi) * scipy.linalg.logm(shifted))


def frequency_limited_factors(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, omega_b: float, eps: float = 1e-3, side: str = "controllability"
) -> tuple[np.ndarray, np.ndarray]:
    """Gramian factors (L_c, L_o) of the stable part of (A, B, C), in the coordinates of
    ``split_unstable(A, eps).A_s`` (pass them to ``balancing_factors(gramian_factors=...)``).

    Only one gramian is band-limited (``side`` = "controllability" or "observability"); the other is the
    true infinite-band one.  That keeps the ROM stable: in balanced coordinates the true gramian still
    solves its Lyapunov equation, whose leading block then proves the truncated A_r stable.  Limiting both
    (plain frequency-limited balancing) gave spurious unstable ROM poles on the flying wing.
    """
    split = split_unstable(A, eps)
    B_s, C_s = split.Pi_s @ B, C @ split.S_s
    P, Q = stable_gramians(split.A_s, B_s, C_s)
    S = band_operator(split.A_s, omega_b)
    if side == "controllability":
        P = S @ P + P @ S.T
    elif side == "observability":
        Q = S.T @ Q + Q @ S
    else:
        raise ValueError("side must be 'controllability' or 'observability'")
    return gramian_factor(0.5 * (P + P.T)), gramian_factor(0.5 * (Q + Q.T))
