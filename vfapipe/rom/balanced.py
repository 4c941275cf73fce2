"""Balanced truncation of a linear system with unstable and marginal modes (seed eq. (16), THEORY §8).

The linear part ``(S_A, S_B, S_C)`` of eq. (13)-(14) is split into an "unstable" invariant subspace
(eigenvalues with ``Re >= -eps``: phugoid, heading zero, near-marginal roots), kept exactly, and a stable
part that is balanced and truncated by the square-root method. The result is the projection ``R``
(``N_s x N_q``) and its right inverse ``R_pinv`` ("R†", ``N_q x N_s``, ``R @ R_pinv = I``) of eq. (16),
and the reduced matrices ``S_rA = R S_A R†``, ``S_rB = R S_B``, ``S_rC = S_C R†`` of eq. (17).

Cost (dense, ``n = N_q``): one ordered real Schur form, one Sylvester and two Lyapunov solves, two ``eigh``
and one SVD, all ``O(n^3)``. The Lyapunov solves reuse the Schur form with a recursive blocked solver
(:func:`solve_quasi_triangular_sylvester`, ~1 s at n = 2000 where ``scipy.linalg.solve_continuous_lyapunov``
takes ~60 s each). Measured totals (2 cores): 0.3 s at n = 500, 1.3 s at n = 1000, 11 s at n = 2000.
Compute :func:`balancing_factors` once and pass it as ``factors=`` to :func:`balanced_truncation` to build
ROMs of several sizes at the cost of a matrix product each.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.linalg import lapack

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


class ModalSplit(NamedTuple):
    """Decoupling ``Pi A S = blockdiag(A_u, A_s)``, ``Pi S = I``; ``S = [S_u, S_s]``, ``Pi = [Pi_u; Pi_s]``.

    Shapes: ``S_u`` (n, n_u), ``S_s`` (n, n_s), ``Pi_u`` (n_u, n), ``Pi_s`` (n_s, n), ``A_u`` (n_u, n_u) and
    ``A_s`` (n_s, n_s), both quasi-upper-triangular (real Schur blocks). THEORY §8 steps 1-2.
    """

    S_u: FloatArray
    S_s: FloatArray
    Pi_u: FloatArray
    Pi_s: FloatArray
    A_u: FloatArray
    A_s: FloatArray


def split_unstable(A: FloatArray, eps: float = 1e-3) -> ModalSplit:
    """Split ``A`` (n, n) into its ``Re(lambda) >= -eps`` and ``< -eps`` invariant subspaces (THEORY §8).

    Ordered real Schur form ``A = U T U^T`` with the unstable/marginal eigenvalues first, then the Sylvester
    equation ``T11 X - X T22 + T12 = 0`` removes the coupling block: ``S = U [[I, X], [0, I]]``,
    ``Pi = [[I, -X], [0, I]] U^T``.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    schur_form, schur_basis, n_unstable = sla.schur(A, output="real", sort=lambda re, im: re >= -eps)
    T11 = schur_form[:n_unstable, :n_unstable]
    T12 = schur_form[:n_unstable, n_unstable:]
    T22 = schur_form[n_unstable:, n_unstable:]
    U_u = schur_basis[:, :n_unstable]
    U_s = schur_basis[:, n_unstable:]
    if 0 < n_unstable < n:
        coupling = sla.solve_sylvester(T11, -T22, -T12)
    else:
        coupling = np.zeros((n_unstable, n - n_unstable))
    return ModalSplit(
        S_u=U_u.copy(),
        S_s=U_s + U_u @ coupling,
        Pi_u=U_u.T - coupling @ U_s.T,
        Pi_s=U_s.T.copy(),
        A_u=T11.copy(),
        A_s=T22.copy(),
    )


def gramian_factor(gramian: FloatArray) -> FloatArray:
    """Square factor ``L`` (n, n) with ``L @ L.T = gramian`` for a symmetric positive semidefinite gramian.

    Uses ``eigh`` with negative (round-off) eigenvalues clipped to zero, so rank-deficient gramians are fine
    (a Cholesky factorisation would fail on them). THEORY §8 step 3.
    """
    symmetric = 0.5 * (gramian + gramian.T)
    eigenvalues, eigenvectors = np.linalg.eigh(symmetric)
    return eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))


def _block_split(T: FloatArray, size: int) -> int:
    """Split index near ``size // 2`` that does not cut a 2x2 block of the quasi-triangular ``T``."""
    split = size // 2
    return split + 1 if T[split, split - 1] != 0.0 else split


def solve_quasi_triangular_sylvester(
    A: FloatArray, B: FloatArray, C: FloatArray, block_size: int = 64
) -> FloatArray:
    """Solve ``A X + X B^T = C`` for ``X`` (m, n); ``A`` (m, m), ``B`` (n, n) upper quasi-triangular (Schur).

    Recursive blocked Bartels-Stewart: the larger of ``A``, ``B`` is halved (never inside a 2x2 block), the
    trailing block solved first and its coupling removed by one matrix product; blocks up to ``block_size`` go
    to LAPACK ``dtrsyl``. The work is in matrix products, so this is ~50x faster than the unblocked ``dtrsyl``
    behind ``scipy.linalg.solve_continuous_lyapunov`` at n = 2000 (about 1 s instead of about 60 s).
    """
    m, n = C.shape
    if m == 0 or n == 0:
        return np.zeros((m, n))
    if m <= block_size and n <= block_size:
        solution, scale, info = lapack.dtrsyl(A, B, C, trana="N", tranb="T", isgn=1)
        if info < 0:
            raise ValueError(f"dtrsyl: illegal argument {-info}")
        return solution / scale
    if m >= n:
        split = _block_split(A, m)
        lower = solve_quasi_triangular_sylvester(A[split:, split:], B, C[split:], block_size)
        upper = solve_quasi_triangular_sylvester(
            A[:split, :split], B, C[:split] - A[:split, split:] @ lower, block_size
        )
        return np.vstack([upper, lower])
    split = _block_split(B, n)
    right = solve_quasi_triangular_sylvester(A, B[split:, split:], C[:, split:], block_size)
    left = solve_quasi_triangular_sylvester(
        A, B[:split, :split], C[:, :split] - right @ B[:split, split:].T, block_size
    )
    return np.hstack([left, right])


def stable_gramians(A_s: FloatArray, B_s: FloatArray, C_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Controllability ``P`` and observability ``Q`` gramians (n_s, n_s) of a stable ``(A_s, B_s, C_s)``.

    ``A_s P + P A_s^T + B_s B_s^T = 0``, ``A_s^T Q + Q A_s + C_s^T C_s = 0`` (THEORY §8 step 3). ``A_s``
    must be upper quasi-triangular in real Schur form (``split_unstable(...).A_s``). The observability
    equation is brought to the same form by the index reversal ``J``: ``J A_s^T J`` is upper quasi-triangular.
    """
    if np.any(np.tril(A_s, -2)) or np.any(np.diag(A_s, -1)[1:] * np.diag(A_s, -1)[:-1]):
        raise ValueError(
            "A_s must be upper quasi-triangular (real Schur form), as returned by split_unstable"
        )
    reversal = np.arange(A_s.shape[0])[::-1]
    reversed_transpose = A_s.T[np.ix_(reversal, reversal)]
    controllability = solve_quasi_triangular_sylvester(A_s, A_s, -B_s @ B_s.T)
    observability_reversed = solve_quasi_triangular_sylvester(
        reversed_transpose, reversed_transpose, -(C_s.T @ C_s)[np.ix_(reversal, reversal)]
    )
    observability = observability_reversed[np.ix_(reversal, reversal)]
    return 0.5 * (controllability + controllability.T), 0.5 * (observability + observability.T)


@dataclass(frozen=True, eq=False)
class BalancingFactors:
    """Everything expensive of a balanced truncation, reusable for any ROM size (THEORY §8 steps 1-3).

    ``controllability_factor`` L_c (n_s, k_c) and ``observability_factor`` L_o (n_s, k_o) in the coordinates
    of ``split.A_s``; ``L_o^T L_c = Z diag(hankel_singular_values) Y^T`` with ``Z`` (k_o, k), ``Y`` (k_c, k).
    """

    split: ModalSplit
    controllability_factor: FloatArray
    observability_factor: FloatArray
    hankel_singular_values: FloatArray
    Z: FloatArray
    Y: FloatArray
    eps: float

    @property
    def n_unstable(self) -> int:
        """Number of modes with ``Re(lambda) >= -eps`` kept exactly."""
        return self.split.A_u.shape[0]


def balancing_factors(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    eps: float = 1e-3,
    gramian_factors: tuple[FloatArray, FloatArray] | None = None,
) -> BalancingFactors:
    """Unstable/stable split, gramian factors and their SVD for ``(A, B, C)`` ((n, n), (n, m), (p, n)).

    ``gramian_factors = (L_c, L_o)`` may be supplied (e.g. from a previous run or a low-rank solver); they
    must be factors of the gramians of ``(split.A_s, split.Pi_s @ B, C @ split.S_s)`` for
    ``split = split_unstable(A, eps)`` and may be rectangular (n_s, k). Otherwise two Lyapunov
    equations are solved (the dominant cost).
    """
    split = split_unstable(A, eps)
    if gramian_factors is None:
        B_s = split.Pi_s @ B
        C_s = C @ split.S_s
        controllability, observability = stable_gramians(split.A_s, B_s, C_s)
        L_c, L_o = gramian_factor(controllability), gramian_factor(observability)
    else:
        L_c, L_o = (np.asarray(factor, dtype=float) for factor in gramian_factors)
        if L_c.shape[0] != split.A_s.shape[0] or L_o.shape[0] != split.A_s.shape[0]:
            raise ValueError(
                f"gramian factors must have {split.A_s.shape[0]} rows (stable part), "
                f"got {L_c.shape[0]} and {L_o.shape[0]}"
            )
    Z, hsv, Yt = np.linalg.svd(L_o.T @ L_c, full_matrices=False)
    return BalancingFactors(
        split=split,
        controllability_factor=L_c,
        observability_factor=L_o,
        hankel_singular_values=hsv,
        Z=Z,
        Y=Yt.T,
        eps=eps,
    )


@dataclass(frozen=True, eq=False)
class BalancedROM:
    """Reduced linear model of eqs. (16)-(17): ``s = R q``, ``q ~ R_pinv s``.

    ``R`` (N_s, N_q), ``R_pinv`` (N_q, N_s) with ``R @ R_pinv = I``; the first ``n_unstable`` reduced states
    span the unstable/marginal subspace exactly, the rest are balanced states by descending Hankel singular
    value.
    ``hankel_singular_values``: all of the stable part (descending), not only the kept ones.
    ``A_r`` (N_s, N_s), ``B_r`` (N_s, m), ``C_r`` (p, N_s); ``poles`` = eigenvalues of ``A_r``.
    """

    R: FloatArray
    R_pinv: FloatArray
    hankel_singular_values: FloatArray
    n_unstable: int
    A_r: FloatArray
    B_r: FloatArray
    C_r: FloatArray
    poles: ComplexArray

    @property
    def n_states(self) -> int:
        """Total ROM size N_s = n_unstable + number of balanced states."""
        return self.R.shape[0]


def balanced_truncation(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    n_states: int,
    eps: float = 1e-3,
    factors: BalancingFactors | None = None,
) -> BalancedROM:
    """Balanced ROM with ``n_states`` states in total: all ``Re >= -eps`` modes plus balanced stable states.

    ``A`` (n, n), ``B`` (n, m), ``C`` (p, n). THEORY §8 steps 3-5: ``W_r = L_c Y_r S_r^{-1/2}``,
    ``W_l = S_r^{-1/2} Z_r^T L_o^T``, ``R = [Pi_u; W_l Pi_s]``, ``R† = [S_u, S_s W_r]``, ``A_r = R A R†``
    (i.e. ``T^{-1} A T`` with ``T = R†``). Pass ``factors`` from :func:`balancing_factors` (same
    ``A, B, C, eps``) to skip the Lyapunov solves.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    if factors is None:
        factors = balancing_factors(A, B, C, eps)
    n_unstable = factors.n_unstable
    hsv = factors.hankel_singular_values
    n_balanced = n_states - n_unstable
    if n_balanced < 0:
        raise ValueError(
            f"n_states={n_states} is smaller than the number of unstable/marginal modes "
            f"(Re(lambda) >= -{factors.eps:g}): n_unstable={n_unstable}; all of them must be kept"
        )
    if n_balanced > hsv.size:
        raise ValueError(
            f"n_states={n_states} exceeds n_unstable + number of Hankel singular values "
            f"= {n_unstable + hsv.size}"
        )
    if n_balanced > 0 and not hsv[n_balanced - 1] > 10.0 * np.finfo(float).eps * hsv[0]:
        raise ValueError(
            f"balanced state {n_balanced} has a negligible Hankel singular value "
            f"({hsv[n_balanced - 1]:.3e} vs {hsv[0]:.3e}): it is uncontrollable/unobservable; "
            "use fewer states"
        )
    inverse_sqrt_sigma = 1.0 / np.sqrt(hsv[:n_balanced])
    right_balancing = (factors.controllability_factor @ factors.Y[:, :n_balanced]) * inverse_sqrt_sigma
    left_balancing = inverse_sqrt_sigma[:, None] * (
        factors.Z[:, :n_balanced].T @ factors.observability_factor.T
    )
    split = factors.split
    R = np.vstack([split.Pi_u, left_balancing @ split.Pi_s])
    R_pinv = np.hstack([split.S_u, split.S_s @ right_balancing])
    A_r = R @ A @ R_pinv
    return BalancedROM(
        R=R,
        R_pinv=R_pinv,
        hankel_singular_values=hsv,
        n_unstable=n_unstable,
        A_r=A_r,
        B_r=R @ B,
        C_r=C @ R_pinv,
        poles=np.linalg.eigvals(A_r),
    )


def balanced_gramians(
    rom: BalancedROM, A: FloatArray, B: FloatArray, C: FloatArray, eps: float = 1e-3
) -> tuple[FloatArray, FloatArray]:
    """Gramians (r, r) of the full stable part in the ROM's balanced coordinates (verification helper).

    Recomputes the split and solves the stable-part Lyapunov equations of the FULL model with
    ``scipy.linalg.solve_continuous_lyapunov``, independently of :func:`stable_gramians` (slow: about a minute
    at n = 2000), then projects:
    ``P_b = W_l P W_l^T`` and ``Q_b = W_r^T Q W_r`` with ``W_l = R_s S_s``, ``W_r = Pi_s R†_s``. For a correct
    balancing both equal ``diag(hankel_singular_values[:r])``.
    """
    split = split_unstable(A, eps)
    B_s, C_s = split.Pi_s @ B, C @ split.S_s
    controllability = sla.solve_continuous_lyapunov(split.A_s, -B_s @ B_s.T)
    observability = sla.solve_continuous_lyapunov(split.A_s.T, -C_s.T @ C_s)
    left_balancing = rom.R[rom.n_unstable :] @ split.S_s
    right_balancing = split.Pi_s @ rom.R_pinv[:, rom.n_unstable :]
    return (
        left_balancing @ controllability @ left_balancing.T,
        right_balancing.T @ observability @ right_balancing,
    )


def frequency_response(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    omegas: FloatArray,
    method: Literal["auto", "direct", "schur"] = "auto",
) -> ComplexArray:
    """Transfer matrix ``G(i w) = C (i w I - A)^{-1} B`` for every ``w`` in ``omegas``; shape (n_omega, p, m).

    ``direct``: batched complex LU solves of ``(i w I - A) X = B`` (chunks of about 32 MB), ``O(n^3)`` per
    frequency. ``schur``: one complex Schur form ``A = U T U^H`` and triangular solves
    ``(i w I - T) Y = U^H B``,
    ``O(n^2 m)`` per frequency after an ``O(n^3)`` start; ``auto`` picks ``schur`` for n > 200.
    """
    A = np.asarray(A, dtype=float)
    omegas = np.atleast_1d(np.asarray(omegas, dtype=float))
    n = A.shape[0]
    if method == "auto":
        method = "schur" if n > 200 else "direct"
    identity = np.eye(n)
    if method == "direct":
        chunk = max(1, int(32e6 // (16 * n * n)))
        states = np.concatenate(
            [
                np.linalg.solve(
                    1j * omegas[start : start + chunk, None, None] * identity - A,
                    np.broadcast_to(B, (min(chunk, omegas.size - start), *B.shape)),
                )
                for start in range(0, omegas.size, chunk)
            ]
        )
        return C @ states
    if method != "schur":
        raise ValueError(f"unknown method {method!r}; use 'auto', 'direct' or 'schur'")
    triangular, unitary = sla.schur(A.astype(complex), output="complex")
    projected_input = unitary.conj().T @ B
    output_map = C @ unitary
    return np.stack(
        [
            output_map @ sla.solve_triangular(1j * omega * identity - triangular, projected_input)
            for omega in omegas
        ]
    )


def bode(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    omegas: FloatArray,
    input_index: int,
    output_index: int,
    method: Literal["auto", "direct", "schur"] = "auto",
) -> tuple[FloatArray, FloatArray]:
    """Bode magnitude [dB] and unwrapped phase [deg] (n_omega,) of one input -> output pair (seed Fig. 4)."""
    response = frequency_response(A, B[:, [input_index]], C[[output_index], :], omegas, method)[:, 0, 0]
    return 20.0 * np.log10(np.abs(response)), np.degrees(np.unwrap(np.angle(response)))
