"""Compiled kernel of the re-linearised discrete model, eqs. (19)-(20) (THEORY §9.1; :mod:`vfapipe.jit`).

Same algorithm as :func:`vfapipe.rom.discrete.exp_and_phi1` and :class:`vfapipe.rom.discrete.DiscreteModelBuilder`
(the numpy references the tests compare against): the state-dependent matrices as one product s · K, then
φ1(Δt Ã) by scaling, a Paterson–Stockmeyer Taylor polynomial and doubling, in one call without per-operation
overhead. The matrix products are BLAS calls (:func:`vfapipe.jit.matmul`).
"""

from __future__ import annotations

import numpy as np

from vfapipe.jit import kernel, matmul


@kernel
def exp_and_phi1_kernel(X, chunks, theta):  # pragma: no cover - compiled
    """(exp(X), φ1(X)) for X (n, n); ``chunks`` (p + 1, p) the Taylor chunk coefficients of φ1, ``theta`` the
    scaling threshold on ‖X / 2^s‖₁ (:func:`vfapipe.rom.discrete.exp_and_phi1`)."""
    n = X.shape[0]
    p = chunks.shape[1]
    norm = 0.0
    for j in range(n):
        column = 0.0
        for i in range(n):
            column += abs(X[i, j])
        norm = max(norm, column)
    if not np.isfinite(norm):  # a non-finite Jacobian: non-finite results (the MPC then reports a failed QP)
        return np.full((n, n), np.nan), np.full((n, n), np.nan)
    s = 0 if norm <= theta else int(np.ceil(np.log2(norm / theta)))
    scale = 2.0**-s
    powers = np.empty((p + 1, n, n))  # Y^0..Y^p
    for i in range(n):
        for j in range(n):
            powers[0, i, j] = 1.0 if i == j else 0.0
            powers[1, i, j] = scale * X[i, j]
    flat = powers.reshape(p + 1, n * n)
    for k in range(2, p + 1):
        matmul(powers[k - 1], powers[1], powers[k])
    phi1 = np.empty((n, n))
    product = np.zeros((n, n))
    phi1_flat, product_flat = phi1.reshape(n * n), product.reshape(n * n)
    for r in range(p, -1, -1):  # Horner in Y^p over the chunks Σ_i c[r, i] Y^i
        if r < p:
            matmul(powers[p], phi1, product)
        for k in range(n * n):
            value = product_flat[k]
            for i in range(p):
                value += chunks[r, i] * flat[i, k]
            phi1_flat[k] = value
    expY = np.empty((n, n))
    matmul(powers[1], phi1, expY)
    for i in range(n):
        expY[i, i] += 1.0
    squared = np.empty((n, n))
    for _ in range(s):  # φ1(2Y) = ½ φ1(Y)(exp(Y) + I), exp(2Y) = exp(Y)²
        matmul(phi1, expY, product)
        for k in range(n * n):
            phi1_flat[k] = 0.5 * (product_flat[k] + phi1_flat[k])
        matmul(expY, expY, squared)
        expY, squared = squared, expY
    return expY, phi1


@kernel
def discrete_model_kernel(s, tensor, A_r, B_r, jacobian_offset, dt, chunks, theta):  # pragma: no cover
    """(S̄_A (n, n), S̄_B (n, m)) of eq. (20) at s (n,): ``tensor`` (n, 2n² [+ n m]) of
    :class:`~vfapipe.rom.discrete.DiscreteModelBuilder` (with the N_r block when its width has it),
    ``jacobian_offset`` (n, n) added to Ã (N_r u, or zeros)."""
    n, m = B_r.shape
    nn = n * n
    terms = np.empty((1, tensor.shape[1]))
    matmul(s.reshape(1, n), tensor, terms)
    coupled = tensor.shape[1] > 2 * nn
    state_matrix, jacobian, input_matrix = np.empty((n, n)), np.empty((n, n)), np.empty((n, m))
    for i in range(n):
        for j in range(n):
            state_matrix[i, j] = A_r[i, j] + terms[0, i * n + j]
            jacobian[i, j] = dt * (A_r[i, j] + terms[0, nn + i * n + j] + jacobian_offset[i, j])
        for j in range(m):
            input_matrix[i, j] = B_r[i, j] + (terms[0, 2 * nn + i * m + j] if coupled else 0.0)
    _, Phi1 = exp_and_phi1_kernel(jacobian, chunks, theta)
    for i in range(n):
        for j in range(n):
            Phi1[i, j] *= dt
    A_bar, B_bar = np.empty((n, n)), np.empty((n, m))
    matmul(Phi1, state_matrix, A_bar)
    matmul(Phi1, input_matrix, B_bar)
    for i in range(n):
        A_bar[i, i] += 1.0
    return A_bar, B_bar
