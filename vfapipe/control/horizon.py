"""Fast pieces of the full-order real-time iteration (:class:`~vfapipe.control.rti.RealTimeIterationMPC`):
the exact ZOH step of each horizon stage and the time-varying QP of eq. (21) in condensed form.

*ZOH.* The exact ZOH step of ẋ = J x + G u + r over Δt is the top block row of e^{Δt M}, M = [[J, G, r], [0, 0,
0]] (n + m + 1) (:func:`~vfapipe.control.internal_models.affine_zoh`, by ``scipy.linalg.expm``).
:func:`expm_pade13` computes the same exponential by the [13/13] Padé approximant with scaling and squaring of
Higham (SIAM J. Matrix Anal. Appl. 26, 2005, Algorithm 2.3): 6 matrix products, one LU solve and s squarings,
s = ⌈log2(‖Δt J‖₁ / θ13)⌉ from the 1-norm of the square block (backward error ≤ unit round-off at ‖·‖₁ ≤ θ13;
the result is linear in the columns [G, r], which therefore do not enter the scaling). SciPy's ``expm``
(Al-Mohy & Higham 2009) chooses the same degree and a scaling from norm estimates of powers; on the flying wing's
370-dimensional augmented matrices (‖Δt M‖₁ ≈ 130, s = 5) it spends two thirds of its time in those estimates.
Both are backward stable; they agree to round-off amplified by the squarings (measured 1e-13 relative to the
largest entry). Because the block row [0, 0, 0] of M stays zero in every power, the products only need the top
n rows: the bottom rows of the result are [0, I, 0; 0, 0, 1] and are never formed.

*Condensed time-varying QP.* For ξ_{i+1} = A_i ξ_i + B_i ν_i + c_i (i = 0..H−1, ξ_0 = s_T) the outputs are
y_k = C ξ_k = C ξ_free,k + Σ_{l<k} Θ_{k,l} ν_l with Θ_{k,l} = C A_{k−1} ⋯ A_{l+1} B_l. The sensitivities are
propagated forward, Z_{k+1} = [A_k Z_k | B_k] (n_x, (k+1) n_u), with the free response as one more column:
Σ_k 2 n_x² k n_u flops (H(H−1)/2 n_u columns, about 3 % of one matrix exponential at n_x = 363), against
the Riccati recursion's H factorisations of (n_x + 2 n_u)-dimensional stage Hessians. The Hessian 𝓗 = Γᵀ W̄ Γ +
I⊗W2 + Dᵀ(I⊗W3)D (Γ block lower triangular of the Θ_{k,l}) and the gradient are those of
:class:`~vfapipe.control.mpc.CondensedSolver` (its constant parts are reused); where the condensed problem is
numerically unsound (max |Z| > :data:`~vfapipe.control.mpc.GROWTH_MAX` or the condition bound of
:data:`~vfapipe.control.mpc.RCOND_MIN`, or the Cholesky fails) :func:`condensed_tv_solve` returns None and the
caller uses the Riccati recursion.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lu_factor, lu_solve
from scipy.linalg.lapack import dpotrf, dpotrs

from vfapipe.control.mpc import GROWTH_MAX, RCOND_MIN, CondensedSolver, _horizon_sequence

FloatArray = NDArray[np.float64]

PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
          10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0)
"""Coefficients b_0..b_13 of the [13/13] Padé approximant of e^z (Higham 2005, Table 2.2 / eq. (2.2))."""
THETA13 = 5.371920351148152
"""Largest ‖A‖₁ for which the [13/13] Padé approximant has backward error ≤ 2^-53 (Higham 2005, Table 2.3)."""


def expm_pade13(top: FloatArray) -> FloatArray:
    """Top block row [e^{A11} | Φ A12] (n, n + k) of e^M for M = [[A11, A12], [0, 0]] ((n + k) square; ``top`` =
    [A11 | A12] (n, n + k), the last k rows of M zero) by the [13/13] Padé approximant with scaling and squaring
    (module docstring); the last k rows of e^M are [0 | I_k]. Non-finite input gives an all-NaN result (the
    callers test for finiteness, as with ``scipy.linalg.expm``, which returns NaN there too).

    Block algebra (never forming the zero rows): powers of M are [[A11^j, A11^(j−1) A12], [0, 0]], so a product
    of two of them is X[:, :n] @ Y (top rows); a polynomial p(M) = Σ c_j M^j has c_0 I_k in its last block. With
    U = M W (W = Σ_odd b_j M^(j−1), last block b_1 I), V (last block b_0 I) the approximant (V − U)⁻¹(V + U)
    has top row P⁻¹ [V11 + U11 | 2 U12], P = V11 − U11, and last block I; a squaring of [[R11, R12], [0, I]]
    is [R11² | R11 R12 + R12]."""
    n, width = top.shape
    if not np.all(np.isfinite(top)):
        return np.full((n, width), np.nan)
    # scaling from ‖A11‖₁: e^M is linear in A12 (top row [e^{A11} | φ1(A11) A12]), so the trailing columns do not
    # affect the approximant's relative accuracy, and scaling by them would drown A11 (overscaling: a huge affine
    # column made e^{A11} ≈ I instead of overflowing, as it must and as scipy's expm does)
    norm = float(np.abs(top[:, :n]).sum(axis=0).max()) if n else 0.0
    s = int(np.ceil(np.log2(norm / THETA13))) if norm > THETA13 else 0
    b = PADE13
    A = top / 2.0**s
    A2 = A[:, :n] @ A
    A4 = A2[:, :n] @ A2
    A6 = A4[:, :n] @ A2
    W = A6[:, :n] @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2
    W[:, :n][np.diag_indices(n)] += b[1]
    U = A[:, :n] @ W
    U[:, n:] += b[1] * A[:, n:]  # M (… + b1 I): the identity of the last block times A12
    V = A6[:, :n] @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2
    V[:, :n][np.diag_indices(n)] += b[0]
    right = np.empty_like(top)
    right[:, :n] = V[:, :n] + U[:, :n]
    right[:, n:] = 2.0 * U[:, n:]
    with np.errstate(all="ignore"):
        R = lu_solve(lu_factor(V[:, :n] - U[:, :n], check_finite=False), right, check_finite=False)
        for _ in range(s):
            squared = R[:, :n] @ R
            squared[:, n:] += R[:, n:]
            R = squared
    return R


def affine_zoh_pade(J: FloatArray, G: FloatArray, r: FloatArray, dt: float) -> tuple[FloatArray, FloatArray,
                                                                                        FloatArray]:
    """Exact ZOH step (A (n, n), B (n, m), c (n,)) of ẋ = J x + G u + r over dt, as
    :func:`~vfapipe.control.internal_models.affine_zoh` (the same augmented exponential) by :func:`expm_pade13`."""
    n, m = G.shape
    top = np.empty((n, n + m + 1))
    top[:, :n], top[:, n : n + m], top[:, -1] = J, G, r
    E = expm_pade13(dt * top)
    return E[:, :n], E[:, n : n + m], E[:, -1]


def condensed_tv_solve(
    A: FloatArray, B: FloatArray, c: FloatArray, solver: CondensedSolver, s_T: FloatArray,
    Y_ref: FloatArray | None = None, U_ref: FloatArray | None = None, u_prev: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray] | None:
    """(U* (H, n_u), predicted states ξ_1..ξ_H (H, n_x)) of eq. (21) on the time-varying model
    ξ_{i+1} = A_i ξ_i + B_i ν_i + c_i (A (H, n_x, n_x), B (H, n_x, n_u), c (H, n_x)) from ξ_0 = s_T (n_x,), by the
    condensed QP (module docstring) with the constant parts, output matrix and weights of ``solver``; references
    as in :meth:`~vfapipe.control.mpc.CondensedMPC.solve`. None where the condensed problem is numerically unsound
    (amplification max |Z| / max |B_l| of the propagated sensitivities above
    :data:`~vfapipe.control.mpc.GROWTH_MAX`, the condition bound below :data:`~vfapipe.control.mpc.RCOND_MIN`, or
    𝓗 not positive definite): the caller then uses the Riccati recursion, which is the same optimum where both
    are sound (tests: to 1e-9 relative)."""
    H, n_x, n_u = B.shape
    C, weights = solver.C, solver.weights
    n_y = C.shape[0]
    Y = _horizon_sequence(Y_ref, H, n_y, "Y_ref")
    Uref = _horizon_sequence(U_ref, H, n_u, "U_ref")
    previous = np.zeros(n_u) if u_prev is None else np.asarray(u_prev, dtype=float)
    X = np.empty((n_x, 1 + H * n_u))  # [ξ_free,k | Φ(k,0) B_0 | … | Φ(k,k−1) B_{k−1}] at stage k
    X[:, 0] = s_T
    Gamma = np.zeros((H, n_y, H * n_u))  # row block k: outputs y_{k+1} per unit input
    free_outputs = np.empty((H, n_y))
    for k in range(H):
        active = 1 + k * n_u
        X[:, :active] = A[k] @ X[:, :active]
        X[:, 0] += c[k]
        X[:, active : active + n_u] = B[k]
        outputs = C @ X[:, : active + n_u]
        free_outputs[k], Gamma[k, :, : k * n_u + n_u] = outputs[:, 0], outputs[:, 1:]
    scale = float(np.abs(B).max())
    if not np.isfinite(X).all() or (scale > 0.0 and float(np.abs(X[:, 1:]).max()) > GROWTH_MAX * scale):
        return None
    weighted = np.einsum("kij,kjl->kil", solver.output_weights, Gamma).reshape(H * n_y, H * n_u)  # W̄ Γ
    Gamma = Gamma.reshape(H * n_y, H * n_u)
    hessian = Gamma.T @ weighted + solver.constant_hessian
    if solver.input_weight_floor < RCOND_MIN * float(np.abs(hessian).sum(axis=0).max()):
        return None
    cholesky, info = dpotrf(hessian, lower=1, clean=1)
    if info != 0:
        return None
    gradient = weighted.T @ (free_outputs - Y).ravel() + solver.previous_input_to_gradient @ previous
    if np.any(Uref):
        gradient -= (Uref @ weights.W2).ravel()
    plan = -dpotrs(cholesky, gradient, lower=1)[0].reshape(H, n_u)
    states, x = np.empty((H, n_x)), np.asarray(s_T, dtype=float)
    for k in range(H):
        x = states[k] = A[k] @ x + B[k] @ plan[k] + c[k]
    return plan, states
