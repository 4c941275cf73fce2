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
