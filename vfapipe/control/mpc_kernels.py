"""Compiled kernels of the condensed fast path of eq. (21) (THEORY §9.2; :mod:`vfapipe.jit`).

:func:`condensed_factor_kernel` and :func:`condensed_solve_kernel` compute what the numpy reference
:meth:`vfapipe.control.mpc.CondensedSolver.factor` and :meth:`vfapipe.control.mpc.CondensedFactor.solve` compute
(the tests compare them), with the same soundness checks, in two calls instead of ~100 array operations;
:func:`relinearised_step_kernel` adds the model of eqs. (19)-(20) in front (one call per MPC step):

- powers A^k and impulse responses [B, AB, …, A^{H-1}B] by doublings (one BLAS product per level), the Markov
  parameters Θ_j = C A^j B in one product;
- 𝓗 = Γᵀ W̄ Γ + I⊗W2 + Dᵀ(I⊗W3)D (lower triangle only) from the reversed stacked Markov parameters
  R = [Θ_{H-1} … Θ_0]: Xr = Rᵀ W1 R and the suffix sums along its block diagonals, S[i, j] = Xr[i, j] +
  S[i + n_u, j + n_u] (block (k, l) of Γᵀ(I⊗W1)Γ is Σ_{t ≥ 0} Xr[k + t, l + t]); the terminal weight adds
  Rᵀ (W4 − W1) R, which is (α − 1) Xr when W4 = α W1 (the seed's weights), so one Gram product suffices;
  the constant part is added per block (block tridiagonal);
- Cholesky 𝓗 = L Lᵀ in place by a left-looking column loop four rows at a time (its inner products vectorise;
  faster than LAPACK's ``dpotrf`` at n = 90, and without a call per column);
- the gradient g = −Dᵀ W̄3 E1 u_{T-1} + Γᵀ W̄ (C ξ_free − Y_ref) − vec(U_ref W2) with the free (affine) response
  ξ_free by forward simulation and Γᵀ W̄ e as the correlation Σ_{m ≥ l} Θ_{m-l}ᵀ W_m e_m (one product and a
  sum), the two triangular solves, and the predicted states ξ_{T+1..T+H} by forward simulation of (21b).
"""

from __future__ import annotations

import numpy as np

from vfapipe.jit import kernel, matmul, matmul_accumulate
from vfapipe.rom.discrete_kernels import discrete_model_kernel

STATUS_OK, STATUS_NON_FINITE, STATUS_GROWTH, STATUS_CONDITION, STATUS_NOT_DEFINITE = 0, 1, 2, 3, 4
"""Return codes of :func:`condensed_factor_kernel` (anything but OK: the caller uses the Riccati recursion)."""


@kernel
def cholesky_lower(M, L):  # pragma: no cover - compiled
    """Lower Cholesky factor L (n, n) of the symmetric M (n, n) (read: lower triangle) into L (may be M itself:
    in place; the strict upper triangle is zeroed); returns 0, or j + 1 if the pivot of column j is not
    positive (L then undefined). Left-looking by columns, four rows at a time (each load of row j serves four
    inner products)."""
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
        i = j + 1
        while i + 3 < n:
            v0, v1, v2, v3 = M[i, j], M[i + 1, j], M[i + 2, j], M[i + 3, j]
            for k in range(j):
                ljk = L[j, k]
                v0 -= L[i, k] * ljk
                v1 -= L[i + 1, k] * ljk
                v2 -= L[i + 2, k] * ljk
                v3 -= L[i + 3, k] * ljk
            L[i, j], L[i + 1, j], L[i + 2, j], L[i + 3, j] = v0 * inverse, v1 * inverse, v2 * inverse, v3 * inverse
            i += 4
        while i < n:
            value = M[i, j]
            for k in range(j):
                value -= L[i, k] * L[j, k]
            L[i, j] = value * inverse
            i += 1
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
def condensed_factor_kernel(A, B, C, W1, terminal_extra, terminal_ratio, diagonal_blocks, off_diagonal_block,
                            growth_max, rcond_min, input_weight_floor):  # pragma: no cover - compiled
    """(status, L (H n_u, H n_u), markov_t (H n_u, n_y), powers (H + 1, n_x, n_x), impulse (H, n_x, n_u)) of the
    condensed QP for A (n_x, n_x), B (n_x, n_u), C (n_y, n_x); ``terminal_extra`` = W4 − W1, ``terminal_ratio``
    α ≥ 0 if W4 = α W1 exactly (one Gram product instead of two; the seed's α = 300), else −1; the constant part
    I⊗W2 + Dᵀ(I⊗W3)D is block tridiagonal with ``diagonal_blocks`` (H, n_u, n_u) and the sub-diagonal block
    ``off_diagonal_block`` (n_u, n_u). ``status`` is one of the STATUS_* codes (the checks of
    :class:`~vfapipe.control.mpc.CondensedSolver`: finite model, max |A^k| ≤ growth_max,
    λ_min(W2)/‖𝓗‖₁ ≥ rcond_min, 𝓗 ≻ 0). Only the lower triangle of 𝓗 is formed, in the array that then
    holds L."""
    n_x, n_u = B.shape
    n_y = C.shape[0]
    H = diagonal_blocks.shape[0]
    N = H * n_u
    powers = np.empty((H + 1, n_x, n_x))
    impulse = np.empty((H, n_x, n_u))
    markov_t = np.empty((N, n_y))
    hessian = np.empty((N, N))  # lower triangle: 𝓗, then L
    for i in range(n_x):
        for j in range(n_x):
            if not np.isfinite(A[i, j]):
                return STATUS_NON_FINITE, hessian, markov_t, powers, impulse
        for j in range(n_u):
            if not np.isfinite(B[i, j]):
                return STATUS_NON_FINITE, hessian, markov_t, powers, impulse
    for i in range(n_x):
        for j in range(n_x):
            powers[0, i, j] = 1.0 if i == j else 0.0
    impulse_columns = np.zeros((n_x, N))  # [A^0 B … A^{H-1} B]
    for i in range(n_x):
        for c in range(n_u):
            impulse_columns[i, c] = B[i, c]
    known, square = 1, A.copy()  # powers[:known] = A^0..A^{known-1} (and their impulse columns), square = A^known
    while known < H + 1:  # doubling: A^{known..2 known-1} = A^{0..known-1} A^known, one product per level
        count = min(known, H + 1 - known)
        matmul(powers[:count].reshape(count * n_x, n_x), square,
               powers[known : known + count].reshape(count * n_x, n_x))
        columns = min(count, H - known)  # A^known [A^0 B … ] for the impulse responses j < H
        if columns > 0:
            shifted = np.empty((n_x, N))  # contiguous operands: one compiled variant of matmul
            matmul(square, impulse_columns, shifted)
            for i in range(n_x):
                for j in range(columns * n_u):
                    impulse_columns[i, known * n_u + j] = shifted[i, j]
        known += count
        if known < H + 1:
            squared = np.empty((n_x, n_x))
            matmul(square, square, squared)
            square = squared
    exceeded = 0
    flat_powers = powers.reshape((H + 1) * n_x * n_x)
    for i in range(flat_powers.size):
        exceeded += abs(flat_powers[i]) > growth_max
    if exceeded > 0:
        return STATUS_GROWTH, hessian, markov_t, powers, impulse
    for j in range(H):
        for i in range(n_x):
            for c in range(n_u):
                impulse[j, i, c] = impulse_columns[i, j * n_u + c]
    stacked = np.empty((n_y, N))  # [Θ_0 … Θ_{H-1}], Θ_j = C A^j B
    matmul(C, impulse_columns, stacked)
    reversed_stack = np.empty((n_y, N))  # R = [Θ_{H-1} … Θ_0]
    reversed_t = np.empty((N, n_y))  # Rᵀ
    for y in range(n_y):
        for j in range(H):
            for c in range(n_u):
                value = stacked[y, j * n_u + c]
                markov_t[j * n_u + c, y] = value
                reversed_t[(H - 1 - j) * n_u + c, y] = reversed_stack[y, (H - 1 - j) * n_u + c] = value
    weighted = np.empty((n_y, N))
    matmul(W1, reversed_stack, weighted)
    matmul(reversed_t, weighted, hessian)  # Xr = Rᵀ W1 R
    if terminal_ratio >= 0.0:  # W4 = α W1: the terminal term is (α − 1) Xr, added along the suffix sums
        extra = terminal_ratio - 1.0
        previous_rows = np.empty((n_u, N))  # suffix sums of the n_u rows below (ring buffer)
        for i in range(N - 1, -1, -1):
            ring = i % n_u
            below = i + n_u < N
            for j in range(i + 1):
                value = hessian[i, j]
                suffix = value + (previous_rows[ring, j + n_u] if below and j + n_u < N else 0.0)
                hessian[i, j] = suffix + extra * value
                previous_rows[ring, j] = suffix
    else:
        for i in range(N - n_u - 1, -1, -1):  # suffix sums along the block diagonals, bottom-right first (lower)
            for j in range(i + 1):
                hessian[i, j] += hessian[i + n_u, j + n_u]
        matmul(terminal_extra, reversed_stack, weighted)
        matmul_accumulate(reversed_t, weighted, hessian)  # + Rᵀ (W4 − W1) R
    for k in range(H):  # + I⊗W2 + Dᵀ(I⊗W3)D (block tridiagonal)
        for a in range(n_u):
            for b in range(a + 1):
                hessian[k * n_u + a, k * n_u + b] += diagonal_blocks[k, a, b]
            if k > 0:
                for b in range(n_u):
                    hessian[k * n_u + a, (k - 1) * n_u + b] += off_diagonal_block[a, b]
    column_sums = np.zeros(N)  # ‖𝓗‖₁ from the lower triangle (𝓗 symmetric)
    for i in range(N):
        row_sum = 0.0
        for j in range(i):
            value = abs(hessian[i, j])
            row_sum += value
            column_sums[j] += value
        column_sums[i] += row_sum + abs(hessian[i, i])
    if input_weight_floor < rcond_min * column_sums.max():
        return STATUS_CONDITION, hessian, markov_t, powers, impulse
    if cholesky_lower(hessian, hessian) != 0:
        return STATUS_NOT_DEFINITE, hessian, markov_t, powers, impulse
    return STATUS_OK, hessian, markov_t, powers, impulse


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
    free = np.empty((H + 1, n_x))  # ξ_free: A^k s_T + Σ_{j<k} A^j c
    error = np.empty(n_y)
    for i in range(n_x):
        free[0, i] = s_T[i]
    for m in range(H):
        for i in range(n_x):
            free[m + 1, i] = affine[i]
        multiply_add(A, free[m], free[m + 1])
        for y in range(n_y):
            error[y] = -Y_ref[m, y]
        multiply_add(C, free[m + 1], error)
        multiply_add(output_weights[m], error, weighted[m])
    weighted_t = np.empty((n_y, H))
    for m in range(H):
        for y in range(n_y):
            weighted_t[y, m] = weighted[m, y]
    products = np.empty((N, H))  # [a n_u + c, m] = (Θ_aᵀ W_m e_m)_c
    matmul(markov_t, weighted_t, products)
    for l in range(H):  # Γᵀ W̄ e, block l = Σ_{m ≥ l} Θ_{m-l}ᵀ W_m e_m
        for m in range(l, H):
            row = (m - l) * n_u
            for c in range(n_u):
                g[l * n_u + c] += products[row + c, m]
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
    U = np.empty((H, n_u))
    for i in range(H):
        for c in range(n_u):
            U[i, c] = -g[i * n_u + c]
    states = np.empty((H + 1, n_x))  # row 0: s_T
    for i in range(n_x):
        states[0, i] = s_T[i]
    for k in range(H):
        for i in range(n_x):
            states[k + 1, i] = affine[i]
        multiply_add(A, states[k], states[k + 1])
        multiply_add(B, U[k], states[k + 1])
    return U, states[1:]


@kernel
def relinearised_step_kernel(s_T, tensor, A_r, B_r, jacobian_offset, dt, chunks, theta, C, W1, terminal_extra,
                             terminal_ratio, diagonal_blocks, off_diagonal_block, growth_max, rcond_min, input_weight_floor,
                             output_weights, W2, previous_input_to_gradient, Y_ref, U_ref, u_prev,
                             affine):  # pragma: no cover - compiled
    """One re-linearising MPC step in one call: the model (A, B) of eqs. (19)-(20) at s_T
    (:func:`~vfapipe.rom.discrete_kernels.discrete_model_kernel`, its arguments first), the condensed factor
    (:func:`condensed_factor_kernel`) and, if it is sound, the solve (:func:`condensed_solve_kernel`).

    Returns (status, A, B, L, markov_t, powers, impulse, U*, ξ_{T+1..T+H}); U* and ξ are zeros unless status is
    STATUS_OK (the caller then falls back to the Riccati recursion on (A, B))."""
    A, B = discrete_model_kernel(s_T, tensor, A_r, B_r, jacobian_offset, dt, chunks, theta)
    status, L, markov_t, powers, impulse = condensed_factor_kernel(
        A, B, C, W1, terminal_extra, terminal_ratio, diagonal_blocks, off_diagonal_block, growth_max, rcond_min,
        input_weight_floor)
    H, n_u = U_ref.shape
    if status != STATUS_OK:
        return status, A, B, L, markov_t, powers, impulse, np.zeros((H, n_u)), np.zeros((H, A.shape[0]))
    U, states = condensed_solve_kernel(L, markov_t, A, B, C, output_weights, W2, previous_input_to_gradient, s_T,
                                       Y_ref, U_ref, u_prev, affine)
    return status, A, B, L, markov_t, powers, impulse, U, states
