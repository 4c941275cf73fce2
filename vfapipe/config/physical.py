"""Physical admissibility of sectional inertia (issue 9, item 4): pure functions on numbers, used by the loader.

The sectional mass matrix about the reference axis (THEORY §1.1, :func:`vfapipe.structure.mesh.section_matrices`)

    M = [[m I, -m skew(xi)], [m skew(xi), J]],   J = diag(I11, I22, I33) about the reference axis,

is positive semi-definite iff (m >= 0 and) its Schur complement, the inertia about the centre of mass

    J_cg = J - m (|xi|^2 I - xi xi^T),

is: for xi = (0, d2, d3) this needs I11 >= m (d2^2 + d3^2), I22 >= m d3^2, I33 >= m d2^2 and
(I22 - m d3^2)(I33 - m d2^2) >= (m d2 d3)^2.  An inadmissible J (e.g. I11 < m d^2, or I33 = 0 with a chordwise
CG offset) gives negative or lost modes instead of an error.
"""

from __future__ import annotations

import numpy as np

# relative round-off allowance: I11 = m d^2 exactly (a massless-about-CG section) is admissible
RTOL = 1e-9
_NAMES = ("I11", "I22", "I33")


def inertia_about_cg(mass_per_length: float, inertia: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """J_cg (3, 3) = J - m (|xi|^2 I - xi xi^T) from J = diag(inertia) about the reference axis."""
    xi = np.asarray(offset, dtype=float)
    return np.diag(np.asarray(inertia, dtype=float)) - mass_per_length * (xi @ xi * np.eye(3) - np.outer(xi, xi))


def section_inertia_violation(mass_per_length: float, inertia: list[float], offset: list[float]) -> str | None:
    """A one-line reason the section mass matrix is not positive semi-definite, or None if admissible."""
    j = np.asarray(inertia, dtype=float)
    xi = np.asarray(offset, dtype=float)
    j_cg = inertia_about_cg(mass_per_length, j, xi)
    scale = max(float(np.max(np.abs(j))), mass_per_length * float(xi @ xi), np.finfo(float).tiny)
    diagonal = np.diag(j_cg)
    bad = np.flatnonzero(diagonal < -RTOL * scale)
    if bad.size:
        parts = "; ".join(
            f"{_NAMES[k]} = {j[k]:.6g} kg m is below m x (squared CG offset) = {j[k] - diagonal[k]:.6g} kg m"
            for k in bad
        )
        return (
            f"{parts} (mass_per_length {mass_per_length:g} kg/m, cg_offset {list(map(float, xi))} m): inertia "
            "about the reference axis must include the CG offset (parallel-axis theorem), so the mass matrix is "
            "not positive semi-definite"
        )
    smallest = float(np.linalg.eigvalsh(j_cg)[0])
    if smallest < -RTOL * scale:
        return (
            f"the inertia about the centre of mass has a negative principal value {smallest:.6g} kg m "
            f"(inertia_per_length {list(map(float, j))}, cg_offset {list(map(float, xi))} m): the section mass "
            "matrix is not positive semi-definite"
        )
    return None
