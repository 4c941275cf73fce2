"""Helpers for the closed-form Jacobian tests: central-difference references and per-block comparisons."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from vfapipe.rom.quadratic import linear_part

BLOCK_TOLERANCE = 1e-6  # max |analytic - central| / max |central| per block (issue 10)


def central_jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """∂f/∂x at x by central differences with steps h·max(1, |x_j|) (independent of the code under test)."""
    x = np.asarray(x, dtype=float)
    return linear_part(lambda d: f(x + d), x.size, h=h, scale=np.maximum(1.0, np.abs(x)))


def block_errors(analytic: np.ndarray, reference: np.ndarray, rows: dict[str, slice], cols: dict[str, slice]) -> dict:
    """{(row, col): relative error} for every non-empty block, relative to the block's largest entry; a block
    that is zero (its differences are round-off only) is measured against 1e-6 of the whole matrix."""
    overall = float(np.max(np.abs(reference)))
    errors = {}
    for rname, rs in rows.items():
        for cname, cs in cols.items():
            ref = reference[rs, cs]
            if ref.size == 0:
                continue
            scale = max(float(np.max(np.abs(ref))), 1e-6 * overall)
            errors[(rname, cname)] = float(np.max(np.abs(analytic[rs, cs] - ref))) / scale
    return errors


def assert_blocks(analytic: np.ndarray, reference: np.ndarray, rows: dict, cols: dict | None = None,
                  tol: float = BLOCK_TOLERANCE) -> None:
    errors = block_errors(analytic, reference, rows, rows if cols is None else cols)
    worst = max(errors, key=errors.get)
    assert errors[worst] < tol, f"block {worst}: relative error {errors[worst]:.2e} (all: {errors})"
