"""Discrete Kalman filter on a linear(ised) model: process-noise discretisation, steady-state gain from the
discrete algebraic Riccati equation (DARE), and the time-varying predict / update recursion.

Model (one control interval Δt, ZOH input)::

    x_{k+1} = A x_k + B u_k + w_k,   w_k ~ N(0, Q)      A (n, n), B (n, m), Q (n, n)
    y_k     = C x_k + v_k,           v_k ~ N(0, R)      C (p, n), R (p, p)

The filter is the "current" estimator: at sample k it predicts with u_{k-1}, then corrects with y_k, and the
controller acts on the posterior x̂_{k|k}. For the ROM of eq. (17) linearised at trim, A = exp(Δt S_rA) and
B = Φ1 S_rB (eqs. (19)-(20) at s = 0).

Unobservable modes on the unit circle (the heading zero of the flying wing: nothing depends on ψ3) make the
pair (A, C) undetectable and the DARE has no stabilising solution. :func:`steady_state_gain` then solves the
DARE on the observable part of the Kalman decomposition and the (linear) Stein equation of the
cross-covariance; the unobservable block's covariance grows without bound (it never enters the gain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def discrete_process_noise(A_c: FloatArray, G: FloatArray, W: FloatArray, dt: float) -> FloatArray:
    """Q (n, n) = ∫_0^Δt exp(τ A_c) G W Gᵀ exp(τ A_c)ᵀ dτ: the covariance over one interval of continuous white
    noise of spectral density W (r, r) entering ``ds/dt = A_c s + G w`` (A_c (n, n), G (n, r)).

    Van Loan's method: expm(Δt [[-A_c, G W Gᵀ], [0, A_cᵀ]]) = [[·, F⁻¹ Q], [0, Fᵀ]] with F = exp(Δt A_c).
    """
    n = A_c.shape[0]
    intensity = G @ W @ G.T
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n], block[:n, n:], block[n:, n:] = -A_c, intensity, A_c.T
    exponential = sla.expm(dt * block)
    F_T = exponential[n:, n:]
    Q = F_T.T @ exponential[:n, n:]
    return 0.5 * (Q + Q.T)


def balanced_process_noise(A_c: FloatArray, intensity: float, dt: float) -> FloatArray:
    """Q (n, n) of white noise of intensity ``intensity``² I on every state of ``ds/dt = A_c s`` (A_c (n, n)):
    the model-error allowance of the ROM in its balanced coordinates (``control.estimator_process_noise``)."""
    n = A_c.shape[0]
    return discrete_process_noise(A_c, np.eye(n), intensity**2 * np.eye(n), dt)


def measurement_covariance(noise_std: FloatArray, floor: float = 0.0) -> FloatArray:
    """R (p, p) = diag(max(σ, floor)²) of the sensor standard deviations σ (p,) (a filter needs R > 0)."""
    sigma = np.maximum(np.asarray(noise_std, dtype=float), floor)
    return np.diag(sigma**2)


@dataclass(frozen=True)
class SteadyStateKalman:
    """Steady-state Kalman filter: gain K (n, p), prior covariance P_prior (n, n) (the DARE solution, NaN on the
    unobservable block), posterior P_post = (I - K C) P_prior, and the observable-subspace dimension."""

    K: FloatArray
    P_prior: FloatArray
    P_post: FloatArray
    n_observable: int


def observable_split(A: FloatArray, C: FloatArray, tol: float | None = None) -> tuple[FloatArray, int]:
    """(T (n, n) orthogonal, n_o): the first n_o columns of T span the observable subspace of (A (n, n),
    C (p, n)), the rest its orthogonal complement (the largest A-invariant subspace in the kernel of C).

    The unobservable subspace is the kernel of the observability matrix [C; CA; ...; CA^{n-1}], computed from
    the SVD of its row-normalised blocks (each block scaled to unit norm, so that fast-decaying A^k do not hide
    directions); singular values below ``tol`` (default n max(p, n) ε σ_max) count as zero.
    """
    n = A.shape[0]
    blocks, power = [], np.asarray(C, dtype=float)
    for _ in range(n):
        norm = np.linalg.norm(power)
        blocks.append(power / norm if norm > 0 else power)
        power = power @ A
    _, sigma, Vt = np.linalg.svd(np.vstack(blocks))
    tol = n * max(C.shape[0], n) * np.finfo(float).eps * sigma[0] if tol is None else tol
    n_o = int(np.sum(sigma > tol))
    return Vt.T, n_o


def _stein(A_u: FloatArray, A_o_closed: FloatArray, W: FloatArray) -> FloatArray:
    """X (n_u, n_o) solving X = A_u X A_o_closedᵀ + W (vec(A X Bᵀ) = (B ⊗ A) vec X, column-major vec)."""
    n_u, n_o = W.shape
    system = np.eye(n_u * n_o) - np.kron(A_o_closed, A_u)
    return np.linalg.solve(system, W.reshape(-1, order="F")).reshape((n_u, n_o), order="F")


def steady_state_gain(
    A: FloatArray, C: FloatArray, Q: FloatArray, R: FloatArray, tol: float | None = None
) -> SteadyStateKalman:
    """Steady-state Kalman filter of (A (n, n), C (p, n), Q (n, n), R (p, p)).

    P_prior is the stabilising solution of P = A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q
    (``scipy.linalg.solve_discrete_are``), K = P Cᵀ (C P Cᵀ + R)⁻¹. With unobservable states (T, n_o of
    :func:`observable_split`): the DARE on the observable block (A_oo, C_o, Q_oo), then the cross block from the
    Stein equation P_uo = A_uu P_uo Āᵀ + A_uo P_oo Āᵀ + Q_uo (Ā = A_oo − A_oo P_oo C_oᵀ S⁻¹ C_o, stable), which
    converges whenever the unobservable modes are at most marginally stable; P_uu is NaN.
    """
    n = A.shape[0]
    T, n_o = observable_split(A, C, tol)
    if n_o == n:
        P = sla.solve_discrete_are(A.T, C.T, Q, R)
        S = C @ P @ C.T + R
        K = sla.solve(S, C @ P, assume_a="pos").T
        return SteadyStateKalman(K, P, P - K @ C @ P, n)
    A_t, C_t, Q_t = T.T @ A @ T, C @ T, T.T @ Q @ T
    o, u = slice(0, n_o), slice(n_o, n)
    A_oo, C_o = A_t[o, o], C_t[:, o]
    P_oo = sla.solve_discrete_are(A_oo.T, C_o.T, Q_t[o, o], R)
    S = C_o @ P_oo @ C_o.T + R
    K_o = sla.solve(S, C_o @ P_oo, assume_a="pos").T
    A_closed = A_oo - A_oo @ K_o @ C_o
    P_uo = _stein(A_t[u, u], A_closed, A_t[u, o] @ P_oo @ A_closed.T + Q_t[u, o])
    K_t = np.vstack([K_o, P_uo @ C_o.T @ np.linalg.inv(S)])
    P_t = np.full((n, n), np.nan)
    P_t[o, o], P_t[u, o], P_t[o, u] = P_oo, P_uo, P_uo.T
    K = T @ K_t
    P_post_t = P_t - K_t @ C_t @ P_t
    return SteadyStateKalman(K, T @ P_t @ T.T, T @ P_post_t @ T.T, n_o)


def kalman_predict(
    x: FloatArray, P: FloatArray, A: FloatArray, B: FloatArray, u: FloatArray, Q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Time update: (A x + B u (n,), A P Aᵀ + Q (n, n)) for x (n,), P (n, n), u (m,)."""
    return A @ x + B @ u, A @ P @ A.T + Q


def kalman_update(
    x: FloatArray, P: FloatArray, y: FloatArray, C: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Measurement update of the prior (x (n,), P (n, n)) with y (p,): (x + K (y − C x), (I − K C) P (I − K C)ᵀ
    + K R Kᵀ (Joseph form, symmetric and positive for any K), K (n, p) = P Cᵀ (C P Cᵀ + R)⁻¹)."""
    PCt = P @ C.T
    K = np.linalg.solve(C @ PCt + R, PCt.T).T  # S symmetric positive definite; LAPACK gesv has the least overhead
    x_post = x + K @ (y - C @ x)
    I_KC = -K @ C
    I_KC[np.diag_indices_from(I_KC)] += 1.0
    P_post = I_KC @ P @ I_KC.T + K @ R @ K.T
    P_post += P_post.T
    P_post *= 0.5
    return x_post, P_post, K


class KalmanFilter:
    """Kalman filter on the linear model (A, B, C, Q, R) of the module docstring, "current" form.

    ``steady=True`` uses the constant gain of :func:`steady_state_gain` (one predict + correct: four products,
    the form benchmarked at ≤ 20 µs); False runs the time-varying recursion from P0 (n, n). :meth:`reset` sets
    the initial estimate x̂_{0|-1}; :meth:`step` takes y_k (p,) and the input u_{k-1} (m,) applied over the
    last interval (None at the first sample: no prediction) and returns x̂_{k|k} (n,).
    """

    def __init__(self, A: FloatArray, B: FloatArray, C: FloatArray, Q: FloatArray, R: FloatArray,
                 steady: bool = True, P0: FloatArray | None = None) -> None:
        self.A, self.B, self.C, self.Q, self.R = (np.ascontiguousarray(M, dtype=float) for M in (A, B, C, Q, R))
        self.steady = bool(steady)
        self.P0 = np.array(Q if P0 is None else P0, dtype=float)
        self.gain = steady_state_gain(self.A, self.C, self.Q, self.R) if self.steady else None
        self.x = np.zeros(self.A.shape[0])
        self.P = self.P0.copy()

    def reset(self, x0: FloatArray, P0: FloatArray | None = None) -> None:
        """Initial estimate x̂ (n,) (and covariance P0 (n, n) for the time-varying form)."""
        self.x = np.array(x0, dtype=float)
        self.P = np.array(self.P0 if P0 is None else P0, dtype=float)

    def predict(self, u_prev: FloatArray) -> FloatArray:
        """Time update over one interval under u_prev (m,) (no measurement); returns the prior x̂ (n,)."""
        if self.gain is not None:
            self.x = self.A @ self.x + self.B @ u_prev
        else:
            self.x, self.P = kalman_predict(self.x, self.P, self.A, self.B, u_prev, self.Q)
        return self.x

    def step(self, y: FloatArray, u_prev: FloatArray | None = None) -> FloatArray:
        """x̂_{k|k} (n,) from y_k (p,) and u_{k-1} (m,) (None: the first sample, correction only)."""
        if self.gain is not None:
            if u_prev is not None:
                self.x = self.A @ self.x + self.B @ u_prev
            self.x = self.x + self.gain.K @ (y - self.C @ self.x)
            return self.x
        if u_prev is not None:
            self.x, self.P = kalman_predict(self.x, self.P, self.A, self.B, u_prev, self.Q)
        self.x, self.P, _ = kalman_update(self.x, self.P, y, self.C, self.R)
        return self.x
