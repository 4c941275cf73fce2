"""Optional numba compilation of the MPC step kernels (issue 11, "Performance").

The re-linearising MPC step (eqs. (19)–(21) on the 15-state ROM, H = 15) is ~0.5 Mflop: in numpy its time is
call overhead (~100 array operations of ≤ 90 × 90). :func:`kernel` compiles a small pure function on arrays with
numba (``cache=True``: compiled once per machine, then loaded from ``__pycache__``) so that the whole step runs
as a handful of calls. The numpy implementations stay the reference the kernels are tested against, and are
used when numba is not installed or ``VFAPIPE_JIT=0`` is set (:data:`ENABLED`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

try:
    if os.environ.get("VFAPIPE_JIT", "1").strip() == "0":
        raise ImportError("disabled by VFAPIPE_JIT=0")
    import numba
except ImportError:  # numba missing or disabled: the numpy reference paths are used
    numba = None

ENABLED = numba is not None
"""True when the compiled kernels are used by default (numba importable and ``VFAPIPE_JIT`` is not ``0``)."""


FASTMATH = {"reassoc", "contract", "nsz", "arcp"}
"""LLVM fast-math flags of the kernels: reassociation lets the dot-product reductions vectorise (Cholesky,
triangular solves), changing results at rounding level only. Not "nnan"/"ninf": the kernels test for non-finite
models and failed pivots."""


def kernel(function: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit(cache=True)`` of ``function`` with the fast-math flags :data:`FASTMATH` (the plain function
    without numba)."""
    if numba is None:
        return function
    return numba.njit(cache=True, fastmath=FASTMATH, nogil=True)(function)


def _blas_gemm() -> Any:
    """numba's own external BLAS dgemm (what its ``np.dot`` calls; cacheable), or None without numba."""
    if numba is None:
        return None
    from numba import types
    from numba.np.linalg import _BLAS, ensure_blas

    ensure_blas()
    return _BLAS().numba_xxgemm(types.float64)


_GEMM = _blas_gemm()
_KIND_DOUBLE, _NO_TRANSPOSE = ord("d"), ord("N")


@kernel
def gemm(A, B, out, beta):  # pragma: no cover - compiled
    """out (m, n) = A (m, k) @ B (k, n) + beta out for float64 arrays with unit column stride (C-contiguous or
    column slices of one), by one BLAS dgemm call (column-major: outᵀ = Bᵀ Aᵀ + beta outᵀ, the row strides as
    leading dimensions)."""
    m, k = A.shape
    n = B.shape[1]
    scalars = np.array([1.0, beta])
    _GEMM(_KIND_DOUBLE, _NO_TRANSPOSE, _NO_TRANSPOSE, n, m, k, scalars[0:1].ctypes, B.ctypes, B.strides[0] // 8,
          A.ctypes, A.strides[0] // 8, scalars[1:2].ctypes, out.ctypes, out.strides[0] // 8)


@kernel
def matmul(A, B, out):  # pragma: no cover - compiled
    """out = A @ B (:func:`gemm`). Used instead of ``np.dot`` inside the kernels: the same BLAS call with a
    fraction of the compile time of numba's ``np.dot`` overloads."""
    gemm(A, B, out, 0.0)


@kernel
def matmul_accumulate(A, B, out):  # pragma: no cover - compiled
    """out += A @ B (:func:`gemm`)."""
    gemm(A, B, out, 1.0)
