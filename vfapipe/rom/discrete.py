"""Relinearised discrete-time reduced model, eqs. (19)-(20) (THEORY §9.1).

Linearising eq. (17) about ``s_i`` and holding ``u_i`` over ``[0, dt]`` gives the exact ZOH step
``s_{i+1} = s_i + Phi_1 [(S_rA + Q_r(s_i)) s_i + S_rB u_i]`` with ``Phi_1 = int_0^dt exp(tau A~) dtau`` and
``A~ = A~(s_i)`` the Jacobian. Eq. (19) writes ``Phi_1 = A~^{-1} (exp(dt A~) - I)``, but ``A~`` is singular
when the heading zero eigenvalue is kept, so ``Phi_1`` is taken from one exponential of an augmented matrix:
``expm(dt [[A~, G], [0, 0]]) = [[exp(dt A~), Phi_1 G], [0, I]]``.
"""

from __future__ import annotations

import functools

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


PHI_THETA = 1.0
"""Scaling threshold of :func:`exp_and_phi1`: ``X / 2^s`` with ‖X / 2^s‖₁ ≤ 1 before the Taylor series."""
PHI_CHUNK = 4
"""Paterson–Stockmeyer chunk p of the degree-(p² + p − 1) = 19 Taylor polynomial of φ1 (:func:`exp_and_phi1`)."""


def _taylor_chunks(p: int) -> FloatArray:
    """(p + 1, p) coefficients: chunk r of φ1(Y) = Σ_j Y^j / (j + 1)! is Σ_i c[r, i] Y^i (terms j = r p + i)."""
    from math import factorial

    return np.array([[1.0 / factorial(r * p + i + 1) for i in range(p)] for r in range(p + 1)])


_CHUNKS = _taylor_chunks(PHI_CHUNK)


@functools.lru_cache(maxsize=8)
def _identity(n: int) -> FloatArray:
    identity = np.eye(n)
    identity.flags.writeable = False
    return identity


def exp_and_phi1(X: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(exp(X), φ1(X)) for X (n, n), φ1(X) = Σ_j X^j / (j + 1)! (= X⁻¹(exp(X) − I) for regular X).

    Scaling and squaring on the pair: Y = X / 2^s with ‖Y‖₁ ≤ :data:`PHI_THETA`, the Taylor polynomial of φ1(Y)
    of degree 19 (truncation ≤ 1/21! ≈ 2e-20 relative) evaluated by Paterson–Stockmeyer in Y⁴ (7 products),
    exp(Y) = I + Y φ1(Y), then s doublings φ1(2Y) = ½ φ1(Y)(exp(Y) + I), exp(2Y) = exp(Y)². About 12 + 2s
    small products, against scipy's Padé ``expm`` of the (2n + m) augmented matrix of eq. (19).
    """
    n = X.shape[0]
    norm = float(np.linalg.norm(X, 1))
    s = 0 if norm <= PHI_THETA else int(np.ceil(np.log2(norm / PHI_THETA)))
    powers = np.empty((PHI_CHUNK, n, n))  # Y^0..Y^{p-1}
    powers[0] = _identity(n)
    np.multiply(X, 2.0**-s, out=powers[1])
    Y = powers[1]
    np.matmul(Y, Y, out=powers[2])
    np.matmul(powers[2], Y, out=powers[3])
    Y4 = powers[2] @ powers[2]
    chunks = (_CHUNKS @ powers.reshape(PHI_CHUNK, n * n)).reshape(PHI_CHUNK + 1, n, n)
    pair = np.empty((2, n, n))  # (φ1(Y), exp(Y)), doubled together: one batched product per doubling
    phi1 = chunks[PHI_CHUNK]
    for r in range(PHI_CHUNK - 1, 0, -1):
        phi1 = Y4 @ phi1
        phi1 += chunks[r]
    np.matmul(Y4, phi1, out=pair[0])
    pair[0] += chunks[0]
    np.matmul(Y, pair[0], out=pair[1])
    pair[1] += powers[0]
    for _ in range(s):
        doubled = pair @ pair[1]  # (φ1 exp, exp²)
        doubled[0] += pair[0]
        doubled[0] *= 0.5
        pair = doubled
    return pair[1], pair[0]


class DiscreteModelBuilder:
    """Fast :func:`relinearised_discrete_model` for one ROM and Δt (the MPC's ``model_at``, THEORY §9.1).

    The state-dependent matrices of eq. (19) are linear in s, so they are one product of s (Ns,) with a tensor
    precomputed here: [Q_r(s) | Q_r(s) + Q_r[:, :, j] s_j | N_r(s)] = s · K, K (Ns, 2 Ns² + Ns m). Φ1 =
    Δt φ1(Δt A~(s)) comes from :func:`exp_and_phi1` on the (Ns, Ns) Jacobian instead of an ``expm`` of the
    (2 Ns + m) augmented matrix; the results equal :func:`relinearised_discrete_model`'s to rounding.

    ``compiled`` (default :data:`vfapipe.jit.ENABLED`) evaluates the same algorithm in one compiled call
    (:func:`vfapipe.rom.discrete_kernels.discrete_model_kernel`); False keeps the numpy reference.
    """

    def __init__(self, rom: QuadraticROM, dt: float, compiled: bool | None = None) -> None:
        from vfapipe import jit

        n, m = rom.n_states, rom.B_r.shape[1]
        self.rom, self.dt, self.n, self.m = rom, float(dt), n, m
        self.compiled = jit.ENABLED if compiled is None else bool(compiled) and jit.ENABLED
        self._no_offset = np.zeros((n, n))
        self._A_r = np.ascontiguousarray(rom.A_r, dtype=float)
        self._B_r = np.ascontiguousarray(rom.B_r, dtype=float)
        Q = np.asarray(rom.Q_r, dtype=float)
        by_middle = Q.transpose(1, 0, 2).reshape(n, n * n)  # [Q_r(s)]_ik = Q_ijk s_j
        by_last = Q.transpose(2, 0, 1).reshape(n, n * n)  # Q_ikj s_j
        blocks = [by_middle, by_middle + by_last]
        if rom.N_r is not None:
            blocks.append(np.asarray(rom.N_r, dtype=float).transpose(1, 0, 2).reshape(n, n * m))
        self.tensor = np.ascontiguousarray(np.hstack(blocks))

    def kernel_arguments(self) -> tuple | None:
        """(tensor, A_r, B_r, Ñ u offset (zeros), Δt, Taylor chunks, θ): the model arguments of the compiled
        :func:`~vfapipe.rom.discrete_kernels.discrete_model_kernel` (linearised about the trim input), for a
        caller that fuses the model with its own kernel (:class:`~vfapipe.control.mpc.RelinearisingMPC`);
        None when not compiled."""
        if not self.compiled:
            return None
        return self.tensor, self._A_r, self._B_r, self._no_offset, self.dt, _CHUNKS, PHI_THETA

    def __call__(self, s: FloatArray, u: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """(S̄_A (Ns, Ns), S̄_B (Ns, m)) of eq. (20) at s (Ns,), linearised about the input u (m,) (None = 0)."""
        if self.compiled:
            from vfapipe.rom.discrete_kernels import discrete_model_kernel

            offset = self._no_offset
            if self.rom.N_r is not None and u is not None:
                offset = np.einsum("ijm,m->ij", self.rom.N_r, np.asarray(u, dtype=float))
            return discrete_model_kernel(np.asarray(s, dtype=float), self.tensor, self._A_r, self._B_r, offset,
                                         self.dt, _CHUNKS, PHI_THETA)
        rom, n, nn = self.rom, self.n, self.n * self.n
        terms = np.asarray(s, dtype=float) @ self.tensor
        state_matrix = rom.A_r + terms[:nn].reshape(n, n)
        jacobian = rom.A_r + terms[nn : 2 * nn].reshape(n, n)
        input_matrix = rom.B_r if rom.N_r is None else rom.B_r + terms[2 * nn :].reshape(n, self.m)
        if rom.N_r is not None and u is not None:
            jacobian = jacobian + np.einsum("ijm,m->ij", rom.N_r, u)
        _, phi1 = exp_and_phi1(self.dt * jacobian)
        Phi1 = self.dt * phi1
        A_bar = Phi1 @ state_matrix
        A_bar[np.diag_indices(n)] += 1.0
        return A_bar, Phi1 @ input_matrix
