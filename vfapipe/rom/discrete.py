"""Relinearised discrete-time reduced model, eqs. (19)-(20) (THEORY §9.1).

Linearising eq. (17) about ``s_i`` and holding ``u_i`` over ``[0, dt]`` gives the exact ZOH step
``s_{i+1} = s_i + Phi_1 [(S_rA + Q_r(s_i)) s_i + S_rB u_i]`` with ``Phi_1 = int_0^dt exp(tau A~) dtau`` and
``A~ = A~(s_i)`` the Jacobian. Eq. (19) writes ``Phi_1 = A~^{-1} (exp(dt A~) - I)``, but ``A~`` is singular
when the heading zero eigenvalue is kept, so ``Phi_1`` is taken from one exponential of an augmented matrix:
``expm(dt [[A~, G], [0, 0]]) = [[exp(dt A~), Phi_1 G], [0, I]]``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from vfapipe.rom.quadratic import QuadraticROM

FloatArray = NDArray[np.float64]


def exponential_integral(A: FloatArray, dt: float, G: FloatArray | None = None) -> FloatArray:
    """``Phi_1 G = int_0^dt exp(tau A) dtau G`` for ``A`` (n, n), ``G`` (n, k) (default identity); (n, k).

    One ``expm`` of the (n + k) augmented matrix ``dt [[A, G], [0, 0]]``; valid for singular ``A``.
    """
    n = A.shape[0]
    block = np.eye(n) if G is None else np.asarray(G, dtype=float)
    augmented = np.zeros((n + block.shape[1], n + block.shape[1]))
    augmented[:n, :n] = A
    augmented[:n, n:] = block
    return sla.expm(dt * augmented)[:n, n:]


def relinearised_discrete_model(
    rom: QuadraticROM, s: FloatArray, dt: float, u: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """``(S_bar_A, S_bar_B)`` of eq. (20) at ``s`` (Ns,): shapes (Ns, Ns) and (Ns, m).

    ``S_bar_A = I + Phi_1 (S_rA + Q_r(s))``, ``S_bar_B = Phi_1 S_rB`` with ``Phi_1`` built on ``A~(s)``
    (eq. (19)), from one ``expm`` of size ``2 Ns + m``. With the optional state-input coupling ``N_r``,
    ``S_bar_B = Phi_1 (S_rB + N_r(s))`` and ``A~`` includes ``N_r u`` at the input ``u`` (m,) the model is
    linearised about (None = 0, the trim input).
    """
    state_matrix = rom.A_r + rom.quadratic_matrix(s)
    Phi1_blocks = exponential_integral(rom.jacobian(s, u), dt, np.hstack([state_matrix, rom.input_matrix(s)]))
    n_states = rom.n_states
    return np.eye(n_states) + Phi1_blocks[:, :n_states], Phi1_blocks[:, n_states:]


def discrete_step(rom: QuadraticROM, s: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """One step ``s_{i+1} = S_bar_A(s_i) s_i + S_bar_B(s_i) u_i`` of eqs. (19)-(20); (Ns,)."""
    S_bar_A, S_bar_B = relinearised_discrete_model(rom, s, dt)
    return S_bar_A @ s + S_bar_B @ u
