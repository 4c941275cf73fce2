"""Compiled kernels of the condensed fast path of eq. (21) (THEORY §9.2; :mod:`vfapipe.jit`).

:func:`condensed_factor_kernel` and :func:`condensed_solve_kernel` compute what the numpy reference
:meth:`vfapipe.control.mpc.CondensedSolver.factor` and :meth:`vfapipe.control.mpc.CondensedFactor.solve` compute
(the tests compare them), with the same soundness checks, in two calls instead of ~100 array operations:

- powers A^k and impulse responses A^j B by repeated products (BLAS), Markov parameters Θ_j = C A^j B;
- 𝓗 = Γᵀ W̄ Γ + I⊗W2 + Dᵀ(I⊗W3)D from one product of the reversed stacked Markov parameters R = [Θ_{H-1} … Θ_0]:
  Xr = Rᵀ W1 R, and the suffix sums along its block diagonals, S[i, j] = Xr[i, j] + S[i + n_u, j + n_u]
  (block (k, l) of Γᵀ(I⊗W1)Γ is Σ_{t ≥ 0} Xr[k + t, l + t]); the terminal weight adds Rᵀ (W4 − W1) R;
- Cholesky 𝓗 = L Lᵀ by a left-looking column loop (its inner products vectorise; as fast as LAPACK's at
  n = 90 and without a call per column);
- the gradient g = −Dᵀ W̄3 E1 u_{T-1} + Γᵀ W̄ (C ξ_free − Y_ref) − vec(U_ref W2) with the free (affine) response
  ξ_free by forward simulation and Γᵀ W̄ e as the correlation Σ_{m ≥ l} Θ_{m-l}ᵀ W_m e_m, the two triangular
  solves, and the predicted states ξ_{T+1..T+H} by forward simulation of (21b).
"""

from __future__ import annotations

import numpy as np

from vfapipe.jit import kernel

STATUS_OK, STATUS_NON_FINITE, STATUS_GROWTH, STATUS_CONDITION, STATUS_NOT_DEFINITE = 0, 1, 2, 3, 4
"""Return codes of :func:`condensed_factor_kernel` (anything but OK: the caller uses the Riccati recursion)."""


@kernel
def cholesky_lower(M, L):  # pragma: no cover - compiled
    """Lower Cholesky factor L (n, n) of the symmetric M (n, n) (read: lower triangle) into L; returns 0, or
    j + 1 if the pivot of column j is not positive (L then undefined)."""
    n = M.shape[0]
    for j in range(n):
        pivot = M[j, j]
        for k in range(j):
            pivot -= L[j, k] * L[j, k]
        if not pivot > 0.0:
            return j + 1
        pivot = np.sqrt(pivot)
        L[j, j] = pivot
        inverse = 1.0 / pivot
        for i in range(j + 1, n):
            value = M[i, j]
            for k in range(j):
                value -= L[i, k] * L[j, k]
            L[i, j] = value * inverse
        for i in range(j):
            L[i, j] = 0.0
    return 0


@kernel
def multiply_add(M, x, out):  # pragma: no cover - compiled
    """out (n,) += M (n, k) x (k,) by a loop (no BLAS call: the matrices here are ≤ 15 × 15)."""
    for i in range(M.shape[0]):
        value = 0.0
        for j in range(M.shape[1]):
            value += M[i, j] * x[j]
        out[i] += value


@kernel
def condensed_factor_kernel(A, B, C, W1, terminal_extra, constant_hessian, growth_max, rcond_min,
                            input_weight_floor, H):  # pragma: no cover - compiled
    """(status, L (H n_u, H n_u), markov_t (H n_u, n_y), powers (H + 1, n_x, n_x), impulse (H, n_x, n_u)) of the
    condensed QP for A (n_x, n_x), B (n_x, n_u), C (n_y, n_x); ``terminal_extra`` = W4 − W1, ``constant_hessian``
    = I⊗W2 + Dᵀ(I⊗W3)D. ``status`` is one of the STATUS_* codes (checks of :class:`~vfapipe.control.mpc.
    CondensedSolver`: finite model, max |A^k| ≤ growth_max, λ_min(W2)/‖𝓗‖₁ ≥ rcond_min, 𝓗 ≻ 0)."""
    n_x, n_u = B.shape
    n_y = C.shape[0]
    N = H * n_u
    powers = np.empty((H + 1, n_x, n_x))
    impulse = np.empty((H, n_x, n_u))
    markov_t = np.empty((N, n_y))
    L = np.zeros((N, N))
    for i in range(n_x):
        for j in range(n_x):
            if not np.isfinite(A[i, j]):
                return STATUS_NON_FINITE, L, markov_t, powers, impulse
        for j in range(n_u):
            if not np.isfinite(B[i, j]):
                return STATUS_NON_FINITE, L, markov_t, powers, impulse
    powers[0] = 0.0
    for i in range(n_x):
        powers[0, i, i] = 1.0
    growth = 1.0
    for k in range(1, H + 1):
        np.dot(A, powers[k - 1], powers[k])
        power = powers[k].reshape(n_x * n_x)
        for i in range(n_x * n_x):
            growth = max(growth, abs(power[i]))
    if growth > growth_max:
        return STATUS_GROWTH, L, markov_t, powers, impulse
    np.dot(powers[:H].reshape(H * n_x, n_x), B, impulse.reshape(H * n_x, n_u))
    reversed_t = np.empty((N, n_y))  # Rᵀ: block row a = Θ_{H-1-a}ᵀ
    theta = np.empty((n_y, n_u))
    for j in range(H):
        np.dot(C, impulse[j], theta)
        for c in range(n_u):
            for y in range(n_y):
                markov_t[j * n_u + c, y] = theta[y, c]
                reversed_t[(H - 1 - j) * n_u + c, y] = theta[y, c]
    weighted = np.empty((n_y, 2 * N))  # [W1 R | (W4 − W1) R]
    weighted[:, :N] = np.dot(W1, reversed_t.T)
    weighted[:, N:] = np.dot(terminal_extra, reversed_t.T)
    gram = np.dot(reversed_t, weighted)  # (N, 2N): [Rᵀ W1 R | Rᵀ (W4 − W1) R]
    hessian = np.empty((N, N))
    for i in range(N - 1, -1, -1):  # suffix sums along the block diagonals, bottom-right first
        if i + n_u < N:
            for j in range(N - n_u):
                hessian[i, j] = gram[i, j] + hessian[i + n_u, j + n_u]
            for j in range(N - n_u, N):
                hessian[i, j] = gram[i, j]
        else:
            for j in range(N):
                hessian[i, j] = gram[i, j]
    column_sums = np.zeros(N)
    for i in range(N):
        for j in range(N):
            value = hessian[i, j] + gram[i, N + j] + constant_hessian[i, j]
            hessian[i, j] = value
            column_sums[j] += abs(value)
    if input_weight_floor < rcond_min * column_sums.max():
        return STATUS_CONDITION, L, markov_t, powers, impulse
    if cholesky_lower(hessian, L) != 0:
        return STATUS_NOT_DEFINITE, L, markov_t, powers, impulse
    return STATUS_OK, L, markov_t, powers, impulse


@kernel
def condensed_solve_kernel(L, markov_t, A, B, C, output_weights, W2, previous_input_to_gradient, s_T, Y_ref,
                           U_ref, u_prev, affine):  # pragma: no cover - compiled
    """(U* (H, n_u), ξ_{T+1..T+H} (H, n_x)) of eq. (21) from the factor of :func:`condensed_factor_kernel`;
    ``output_weights`` (H, n_y, n_y) = (W1, …, W1, W4), s_T (n_x,), Y_ref (H, n_y), U_ref (H, n_u), u_prev (n_u,),
    affine (n_x,) the constant term c of ξ_{i+1} = A ξ_i + B ν_i + c (zeros without)."""
    H, n_y = Y_ref.shape
    n_x, n_u = B.shape
    N = H * n_u
    g = np.zeros(N)
    multiply_add(previous_input_to_gradient, u_prev, g)
    weighted = np.zeros((H, n_y))  # W_m (C ξ_free,m − y_ref,m)
    state, error = s_T.copy(), np.empty(n_y)
    for m in range(H):
        previous = state
        state = affine.copy()
        multiply_add(A, previous, state)
        error[:] = -Y_ref[m]
        multiply_add(C, state, error)
        multiply_add(output_weights[m], error, weighted[m])
    for l in range(H):  # Γᵀ W̄ e, block l = Σ_{m ≥ l} Θ_{m-l}ᵀ W_m e_m
        for m in range(l, H):
            row = (m - l) * n_u
            for c in range(n_u):
                value = 0.0
                for y in range(n_y):
                    value += markov_t[row + c, y] * weighted[m, y]
                g[l * n_u + c] += value
    for i in range(H):  # − vec(U_ref W2)
        for c in range(n_u):
            value = 0.0
            for k in range(n_u):
                value += U_ref[i, k] * W2[k, c]
            g[i * n_u + c] -= value
    for i in range(N):  # L y = g
        value = g[i]
        for k in range(i):
            value -= L[i, k] * g[k]
        g[i] = value / L[i, i]
    for i in range(N - 1, -1, -1):  # Lᵀ x = y, column-oriented: x_i, then y[:i] −= L[i, :i] x_i
        g[i] /= L[i, i]
        x_i = g[i]
        for k in range(i):
            g[k] -= L[i, k] * x_i
    U = -g.reshape(H, n_u)
    states = np.empty((H, n_x))
    for i in range(H):
        states[i] = affine
        multiply_add(A, s_T if i == 0 else states[i - 1], states[i])
        multiply_add(B, U[i], states[i])
    return U, states
