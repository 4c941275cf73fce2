"""Quadratic state-space form (eq. (13)) and its projection on the balanced states (eqs. (17)-(18)).

The full right-hand side ``f(q)`` (trim at ``q = 0``, ``f(0) = 0``) is only ever *evaluated*: the linear
part by central differences and the quadratic tensor through bilinear evaluations ``Q(x, y) = Q_ijk x_j y_k``
obtained by polarisation (THEORY §7.2), so the ``N_q^3`` tensor is never formed. Only the reduced tensor
``Q_r,ijk = R_im Q_m(R†_:j, R†_:k)`` (``N_s^3``) is stored.

Convention (THEORY §0): ``[Q(x)]_ik = Q_ijk x_j``, so ``Q(x) y = Q_ijk x_j y_k``; ``Q`` symmetric in ``j, k``.

``f`` maps a state (n,) to (p,); with ``vectorised=True`` it must also map a batch (n, m) to (p, m) column by
column, which lets all perturbed states of a batch be evaluated in one call.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from vfapipe.rom.balanced import BalancedROM

from vfapipe.trim.differences import StateFunction, evaluate_columns, linear_part  # noqa: F401 (re-exported)

FloatArray = NDArray[np.float64]


def polarised_bilinear(
    f: StateFunction, x: FloatArray, y: FloatArray, h: float, vectorised: bool = False
) -> FloatArray:
    """Symmetric bilinear part ``Q(x, y)`` of ``f`` by polarisation (THEORY §7.2).

    ``Q(x, y) = [f(hx+hy) - f(hx-hy) - f(-hx+hy) + f(-hx-hy)] / (8 h^2)``: constant, linear and cubic terms of
    ``f`` cancel exactly, quartic terms leave an ``O(h^2)`` error. ``x``, ``y``: (n,) or (n, m) (m pairs of
    columns); returns (p,) or (p, m).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    single = x.ndim == 1
    x_columns = x.reshape(x.shape[0], -1)
    y_columns = y.reshape(y.shape[0], -1)
    n_pairs = x_columns.shape[1]
    plus, minus = h * (x_columns + y_columns), h * (x_columns - y_columns)
    values = evaluate_columns(f, np.hstack([plus, minus, -minus, -plus]), vectorised)
    f_pp, f_pm, f_mp, f_mm = (values[:, i * n_pairs : (i + 1) * n_pairs] for i in range(4))
    bilinear = (f_pp - f_pm - f_mp + f_mm) / (8.0 * h * h)
    return bilinear[:, 0] if single else bilinear


def unit_scaled_columns(R_pinv: FloatArray, scale: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    """(directions (n, Ns), norms (Ns,)): the columns of ``R_pinv`` normalised to unit norm in the scaled
    coordinates ``q / scale`` (``scale`` (n,), default ones), so polarisation steps ``h`` are relative."""
    scale_vector = np.ones(R_pinv.shape[0]) if scale is None else np.asarray(scale, dtype=float)
    column_norms = np.linalg.norm(R_pinv / scale_vector[:, None], axis=0)
    return R_pinv / column_norms, column_norms


def reduced_quadratic_tensor(
    f: StateFunction,
    R: FloatArray,
    R_pinv: FloatArray,
    h: float = 1e-3,
    scale: FloatArray | None = None,
    vectorised: bool = False,
    batch_pairs: int = 256,
) -> FloatArray:
    """Reduced tensor of eq. (18), ``Q_r[i, j, k] = R[i, :] @ Q(R_pinv[:, j], R_pinv[:, k])``; (Ns, Ns, Ns).

    ``R`` (Ns, n), ``R_pinv`` (n, Ns). Only ``j <= k`` is polarised (``4 Ns (Ns + 1) / 2`` calls of ``f``) and
    the result is symmetrised. Each column of ``R_pinv`` is normalised to unit norm in the scaled coordinates
    ``q / scale`` (``scale`` (n,) typical state magnitudes, default ones) before polarisation and the result
    rescaled, so ``h`` is a relative perturbation size. ``batch_pairs`` pairs are evaluated per batch.
    """
    n_states = R.shape[0]
    directions, column_norms = unit_scaled_columns(R_pinv, scale)
    j_index, k_index = np.triu_indices(n_states)
    reduced_pairs = np.concatenate(
        [
            R
            @ polarised_bilinear(
                f,
                directions[:, j_index[start : start + batch_pairs]],
                directions[:, k_index[start : start + batch_pairs]],
                h,
                vectorised,
            )
            for start in range(0, j_index.size, batch_pairs)
        ],
        axis=1,
    )
    reduced_pairs *= column_norms[j_index] * column_norms[k_index]
    tensor = np.empty((n_states, n_states, n_states))
    tensor[:, j_index, k_index] = reduced_pairs
    tensor[:, k_index, j_index] = reduced_pairs
    return tensor


def reduced_input_coupling_tensor(
    f_qu: Callable[[FloatArray, FloatArray], FloatArray],
    R: FloatArray,
    R_pinv: FloatArray,
    n_inputs: int,
    h: float = 1e-3,
    scale: FloatArray | None = None,
) -> FloatArray:
    """Reduced bilinear state-input tensor ``N_r[i, j, m] = R[i, :] @ d^2 f / dq du [R_pinv[:, j], e_m]``;
    (Ns, Ns, m).

    ``f_qu(q, u)`` is the full right-hand side ((n,), (m,)) -> (n,). Mixed polarisation
    ``N(x, e) = [f(hx, he) - f(hx, -he) - f(-hx, he) + f(-hx, -he)] / (4 h^2)`` cancels every term that is even
    in x or in u (constant, linear, Q(q, q), u-u terms); the input step is ``h`` in Table 2 units (rad, N) and
    each column of ``R_pinv`` is normalised in the scaled coordinates as in :func:`reduced_quadratic_tensor`.
    ``4 Ns m`` calls of ``f_qu``.
    """
    n_states = R.shape[0]
    directions, column_norms = unit_scaled_columns(R_pinv, scale)
    tensor = np.empty((n_states, n_states, n_inputs))
    for j in range(n_states):
        x = h * directions[:, j]
        for m in range(n_inputs):
            e = np.zeros(n_inputs)
            e[m] = h
            mixed = f_qu(x, e) - f_qu(x, -e) - f_qu(-x, e) + f_qu(-x, -e)
            tensor[:, j, m] = R @ mixed * column_norms[j] / (4.0 * h * h)
    return tensor


def full_quadratic_rhs(
    f_qu: Callable[[FloatArray, FloatArray], FloatArray],
    S_A: FloatArray,
    S_B: FloatArray,
    h: float = 1e-3,
    scale: FloatArray | None = None,
    control_coupling: bool = False,
) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """The full-order model in the ROM's form, eq. (13): ``(q, u) -> S_A q + Q(q, q) + S_B u [+ N(q, u)]``.

    ``Q(q, q) = [f(h q^) + f(-h q^) - 2 f(0)] / (2 h^2) |q|^2`` along ``q^ = q / |q / scale|`` (exact for the
    quadratic part, quartic terms leave O(h^2)); the coupling ``N(q, u)`` by the mixed polarisation of
    :func:`reduced_input_coupling_tensor` along ``q^`` and ``u^ = u / |u|``. ``S_A`` (n, n), ``S_B`` (n, m).
    It isolates the model-form error of the quadratic truncation from the projection error of a ROM; each call
    costs 2 (6 with coupling) evaluations of ``f_qu``.
    """
    scale_vector = np.ones(S_A.shape[0]) if scale is None else np.asarray(scale, dtype=float)
    zero_q, zero_u = np.zeros(S_A.shape[0]), np.zeros(S_B.shape[1])
    f0 = np.asarray(f_qu(zero_q, zero_u), dtype=float)

    def rhs(q: FloatArray, u: FloatArray) -> FloatArray:
        q, u = np.asarray(q, dtype=float), np.asarray(u, dtype=float)
        rate = S_A @ q + S_B @ u
        q_norm = float(np.linalg.norm(q / scale_vector))
        if q_norm == 0.0:
            return rate
        x = h * q / q_norm
        rate = rate + (f_qu(x, zero_u) + f_qu(-x, zero_u) - 2.0 * f0) * (q_norm * q_norm / (2.0 * h * h))
        u_norm = float(np.linalg.norm(u))
        if control_coupling and u_norm > 0.0:
            e = h * u / u_norm
            mixed = f_qu(x, e) - f_qu(x, -e) - f_qu(-x, e) + f_qu(-x, -e)
            rate = rate + mixed * (q_norm * u_norm / (4.0 * h * h))
        return rate

    return rhs


@dataclass(frozen=True, eq=False)
class QuadraticROM:
    """Reduced quadratic model of eq. (17): ``ds/dt = (A_r + Q_r(s)) s + (B_r + N_r(s)) u``, ``y = C_r s``.

    ``A_r`` (Ns, Ns) = S_rA, ``B_r`` (Ns, m) = S_rB, ``C_r`` (p, Ns) = S_rC, ``Q_r`` (Ns, Ns, Ns) symmetric in
    its last two indices, ``R`` (Ns, Nq), ``R_pinv`` (Nq, Ns). ``N_r`` (Ns, Ns, m), ``[N_r(s)]_im = N_r,ijm s_j``,
    is the optional state-input coupling (``reduction.control_coupling``); None is the seed's form, where the
    control acts only linearly.
    """

    A_r: FloatArray
    B_r: FloatArray
    C_r: FloatArray
    Q_r: FloatArray
    R: FloatArray
    R_pinv: FloatArray
    N_r: FloatArray | None = None

    @classmethod
    def from_balanced(cls, rom: BalancedROM, Q_r: FloatArray, N_r: FloatArray | None = None) -> QuadraticROM:
        """Combine a balanced linear ROM with its reduced quadratic (and optional coupling) tensors."""
        return cls(A_r=rom.A_r, B_r=rom.B_r, C_r=rom.C_r, Q_r=Q_r, R=rom.R, R_pinv=rom.R_pinv, N_r=N_r)

    @property
    def n_states(self) -> int:
        """Number of reduced states N_s."""
        return self.A_r.shape[0]

    def quadratic_matrix(self, s: FloatArray) -> FloatArray:
        """``Q_r(s)`` (Ns, Ns) with ``[Q_r(s)]_ik = Q_r,ijk s_j`` (eq. (17))."""
        return np.einsum("ijk,j->ik", self.Q_r, s)

    def input_matrix(self, s: FloatArray) -> FloatArray:
        """``B_r + N_r(s)`` (Ns, m): the input matrix at state ``s`` (just ``B_r`` without coupling)."""
        if self.N_r is None:
            return self.B_r
        return self.B_r + np.einsum("ijm,j->im", self.N_r, s)

    def rhs(self, s: FloatArray, u: FloatArray) -> FloatArray:
        """``ds/dt`` (Ns,) of eq. (17) for state ``s`` (Ns,) and input ``u`` (m,)."""
        return self.A_r @ s + np.einsum("ijk,j,k->i", self.Q_r, s, s) + self.input_matrix(s) @ u

    def jacobian(self, s: FloatArray, u: FloatArray | None = None) -> FloatArray:
        """``A~(s, u) = A_r + (Q_r[:, j, :] + Q_r[:, :, j]) s_j + N_r[:, :, m] u_m`` (Ns, Ns), Jacobian of
        eq. (17) (eq. (19)); the coupling term needs ``u`` (m,) (None = 0)."""
        jacobian = self.A_r + np.einsum("ijk,j->ik", self.Q_r, s) + np.einsum("ikj,j->ik", self.Q_r, s)
        if self.N_r is not None and u is not None:
            jacobian = jacobian + np.einsum("ijm,m->ij", self.N_r, u)
        return jacobian

    def outputs(self, s: FloatArray) -> FloatArray:
        """``y = C_r s`` (p,) (eq. (17))."""
        return self.C_r @ s
