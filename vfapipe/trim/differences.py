"""Central-difference linear part of a right-hand side evaluated column by column (THEORY §7.2).

Used by the perturbation model at trim (S_A, S_B of eq. (13)) and by the quadratic ROM (:mod:`vfapipe.rom.quadratic`,
which re-exports these names); kept here, below both, so that `trim` does not import `rom`.

``f`` maps a state (n,) to (p,); with ``vectorised=True`` it must also map a batch (n, m) to (p, m) column by
column, which lets all perturbed states of a batch be evaluated in one call.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
StateFunction = Callable[[FloatArray], FloatArray]


def evaluate_columns(f: StateFunction, states: FloatArray, vectorised: bool) -> FloatArray:
    """``f`` applied to every column of ``states`` (n, m) -> (p, m), in one call if ``vectorised``."""
    if vectorised:
        return np.asarray(f(states), dtype=float).reshape(-1, states.shape[1])
    return np.stack([np.asarray(f(state), dtype=float) for state in states.T], axis=1)


def linear_part(
    f: StateFunction,
    n: int,
    h: float = 1e-5,
    scale: FloatArray | None = None,
    vectorised: bool = False,
    batch_size: int = 512,
) -> FloatArray:
    """Jacobian ``df/dq(0)`` (p, n) by central differences, step ``h * scale[j]`` for column j (THEORY §7.2).

    Quadratic terms cancel exactly, cubic terms leave ``O(h^2)``. For ``S_A`` pass ``q -> f(q, 0)`` with
    ``n = N_q``; for ``S_B`` pass ``u -> f(0, u)`` with ``n = N_u``.
    """
    steps = h * (np.ones(n) if scale is None else np.asarray(scale, dtype=float))
    columns = []
    for start in range(0, n, batch_size):
        indices = np.arange(start, min(start + batch_size, n))
        perturbations = np.zeros((n, indices.size))
        perturbations[indices, np.arange(indices.size)] = steps[indices]
        values = evaluate_columns(f, np.hstack([perturbations, -perturbations]), vectorised)
        columns.append((values[:, : indices.size] - values[:, indices.size :]) / (2.0 * steps[indices]))
    return np.hstack(columns)
