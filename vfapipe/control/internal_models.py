"""Internal models of the MPC for the error budget of issue 11 (THEORY §9.1–§9.3).

Each model is a function ``model_at(x) -> (A, B)`` or ``(A, B, c)`` of the state x the MPC re-linearises at
(:class:`~vfapipe.control.mpc.RelinearisingMPC`), with the output matrix C and the feedback map x = F q from the
full perturbation state q (N_q,). The variants separate the error sources of the seed's re-linearising MPC:

(a)/(b) :func:`rom_eq19_model` — the ROM (15 or 50 states, with or without the state-input coupling N_r) in
        the seed's eq. (19) form: ξ_{i+1} = Ā(s_T) ξ_i + B̄(s_T) ν_i with Ā = I + Φ1 (S_rA + Q_r(s_T)).
(c)     :func:`quadratic_eq19_model` — the full-order quadratic model of eq. (13) (no projection) in the same
        eq. (19) form: isolates the projection error of the ROM.
(d)/(e) :func:`jacobian_model` — successive linearisation: ξ_{i+1} = A ξ_i + B ν_i + c, the exact ZOH step of
        the Jacobian linearisation about (x_T, u = 0) with its affine term (one augmented ``expm``); on the exact
        full-order model (d) it isolates the quadratic truncation and the eq. (19) "state-dependent coefficient"
        form; on the ROM (e) it compares the eq. (19) form with the Jacobian form on the same model.

The eq. (19) form applies Ā(s_T) to ξ_i = the *absolute* state, the Jacobian form the linearisation about x_T
plus the affine term c = Φ1 (f(x_T) − J x_T); both are exact for the first step of a linear model.

The lean RHS and the directional Jacobians of the model-updating MPC are in :mod:`vfapipe.control.fused_perturbation`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from vfapipe.control.mpc import InternalModel
from vfapipe.rom.discrete import exponential_integral, relinearised_discrete_model
from vfapipe.rom.quadratic import QuadraticROM
from vfapipe.structure.rotations import (
    euler_quat_and_derivative,
    euler_rate_matrix,
    euler_rate_matrix_derivative,
    quat_product,
)
from vfapipe.trim.perturbation import PerturbationModel

FloatArray = NDArray[np.float64]
RHS = Callable[[FloatArray, FloatArray], FloatArray]
Jacobian = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True, eq=False)
class MPCInternalModel:
    """``model_at(x)`` (for :class:`~vfapipe.control.mpc.RelinearisingMPC`), output matrix ``C`` (n_y, n_x) and
    the feedback map ``feedback`` (n_x, N_q): the MPC sees x_T = feedback @ q(T Δt)."""

    name: str
    model_at: Callable[[FloatArray], InternalModel]
    C: FloatArray
    feedback: FloatArray


def affine_zoh(J: FloatArray, G: FloatArray, r: FloatArray, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact ZOH step of ẋ = J x + G u + r over dt: (A (n, n), B (n, m), c (n,)) from one ``expm`` of the
    (n + m + 1) augmented matrix [[J, G, r], [0, 0, 0]] = [[e^{J dt}, Φ1 G, Φ1 r], [0, I, 0]]."""
    n, m = G.shape
    augmented = np.zeros((n + m + 1, n + m + 1))
    augmented[:n, :n], augmented[:n, n : n + m], augmented[:n, -1] = J, G, r
    transition = sla.expm(dt * augmented)
    return transition[:n, :n], transition[:n, n : n + m], transition[:n, -1]


def central_jacobian(
    f: RHS, x: FloatArray, u: FloatArray, scale: FloatArray | None = None, h: float = 1e-6
) -> tuple[FloatArray, FloatArray]:
    """(∂f/∂x (n, n), ∂f/∂u (n, m)) at (x, u) by central differences with steps h·scale_j (states, default
    scale 1) and h (inputs). Exact up to round-off for f linear; O(h²) otherwise. Costs 2 (n + m) calls of f
    (an oracle, not a hot path: the analytic Jacobians replace it when available)."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    steps = h * (np.ones(x.size) if scale is None else np.asarray(scale, dtype=float))
    J = np.empty((x.size, x.size))
    for j, step in enumerate(steps):
        e = np.zeros(x.size)
        e[j] = step
        J[:, j] = (f(x + e, u) - f(x - e, u)) / (2.0 * step)
    G = np.empty((x.size, u.size))
    for k in range(u.size):
        e = np.zeros(u.size)
        e[k] = h
        G[:, k] = (f(x, u + e) - f(x, u - e)) / (2.0 * h)
    return J, G


def jacobian_model(
    f: RHS, n_inputs: int, dt: float, jacobian: Jacobian | None = None, scale: FloatArray | None = None
) -> Callable[[FloatArray], InternalModel]:
    """(d)/(e): ``model_at(x) = (A, B, c)``, the exact ZOH step (:func:`affine_zoh`) of the linearisation of
    ẋ = f(x, u) about (x, u = 0): J = ∂f/∂x, G = ∂f/∂u, r = f(x, 0) − J x, so that ξ_{i+1} = A ξ_i + B ν_i + c
    for the absolute state ξ. ``jacobian(x, u) -> (J, G)`` analytic, or central differences
    (:func:`central_jacobian` with ``scale``)."""
    zero_u = np.zeros(n_inputs)

    def model_at(x: FloatArray) -> InternalModel:
        x = np.asarray(x, dtype=float)
        J, G = jacobian(x, zero_u) if jacobian is not None else central_jacobian(f, x, zero_u, scale)
        return affine_zoh(J, G, f(x, zero_u) - J @ x, dt)

    return model_at


def rom_eq19_model(rom: QuadraticROM, dt: float) -> Callable[[FloatArray], InternalModel]:
    """(a)/(b): the seed's eq. (19)–(20) on the ROM (:func:`~vfapipe.rom.discrete.relinearised_discrete_model`)."""
    return lambda s: relinearised_discrete_model(rom, s, dt)


def rom_jacobian_model(rom: QuadraticROM, dt: float) -> Callable[[FloatArray], InternalModel]:
    """(e): the Jacobian form (:func:`jacobian_model`) on the ROM, with its analytic Jacobian
    J = S_rA + 2 Q_r^sym(s) (+ N_r u) and G = S_rB + N_r(s)."""
    return jacobian_model(rom.rhs, rom.B_r.shape[1], dt, jacobian=lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s)))


def quadratic_matrix(g: RHS, S_A: FloatArray, x: FloatArray, scale: FloatArray | None = None) -> FloatArray:
    """Q(x) (n, n), [Q(x)]_ik = Q_ijk x_j, of a quadratic model g(q, 0) = S_A q + Q(q, q) (eq. (13)).

    Column k from g(x + y) − g(x − y) = 2 S_A y + 4 Q(x, y) with y = t_k e_k (t_k = ``scale``_k, default 1);
    exact for a quadratic g up to round-off, 2 n calls of g."""
    n = S_A.shape[0]
    steps = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    zero_u = np.zeros(0)
    Q = np.empty((n, n))
    for k, step in enumerate(steps):
        y = np.zeros(n)
        y[k] = step
        Q[:, k] = (g(x + y, zero_u) - g(x - y, zero_u) - 2.0 * S_A @ y) / (4.0 * step)
    return Q


def quadratic_eq19_model(
    g: RHS, S_A: FloatArray, S_B: FloatArray, dt: float, scale: FloatArray | None = None
) -> Callable[[FloatArray], InternalModel]:
    """(c): the full-order quadratic model g(q, u) = S_A q + Q(q, q) + S_B u (eq. (13),
    :func:`~vfapipe.rom.quadratic.full_quadratic_rhs`) in the seed's eq. (19) form: Ā = I + Φ1 (S_A + Q(x)),
    B̄ = Φ1 S_B with Φ1 = ∫₀^dt exp(τ Ã) dτ on the Jacobian Ã = S_A + 2 Q(x) (Q(x) symmetric-part Jacobian:
    ∂[Q(x, x)]/∂x = 2 Q(x, ·)). ``g`` is called with u of size 0 or 6 and must ignore u = 0 inputs."""
    n, m = S_B.shape

    def model_at(x: FloatArray) -> InternalModel:
        x = np.asarray(x, dtype=float)
        Q = quadratic_matrix(lambda q, _u: g(q, np.zeros(m)), S_A, x, scale)
        blocks = exponential_integral(S_A + 2.0 * Q, dt, np.hstack([S_A + Q, S_B]))
        return np.eye(n) + blocks[:, :n], blocks[:, n:]

    return model_at


def perturbation_jacobian(
    perturbation: PerturbationModel, q: FloatArray, u: FloatArray | None = None, h: float | None = None
) -> tuple[FloatArray, FloatArray]:
    """(∂f/∂q (N_q, N_q), ∂f/∂u (N_q, 6)) of the exact perturbation model q̇ = f(q, u)
    (:meth:`~vfapipe.trim.perturbation.PerturbationModel.rhs`) at any (q, u), for (d) and the full-order RTI.

    The (Δq1, Δq2, Δλ) block and the input columns are the closed-form Jacobians of the full-order model
    (:meth:`~vfapipe.aero.model.AeroelasticSystem.jacobians`, the strip aerodynamics differentiated once) at
    y = to_full(q); the ψ columns chain them with ∂ζ/∂ψ of the attitude quaternion ζ = ζ_r(ψ) ⊗ ζ_e
    (:func:`euler_quat_and_derivative`) and the ψ rows ψ̇ = B(ψ)⁻¹ T0e ω0(q1) are linear in q1 with the ψ
    derivative ∂B⁻¹/∂ψ (:func:`euler_rate_matrix_derivative`), all closed form. ``h`` is ignored (kept for the
    former central-difference signature)."""
    q = np.asarray(q, dtype=float)
    u = np.zeros(perturbation.n_inputs) if u is None else np.asarray(u, dtype=float)
    system, psi = perturbation.system, perturbation.psi
    layout = system.structure.layout
    y = perturbation.to_full(q)
    flaps, thrust = perturbation.inputs_to_full(u)
    full, d_flaps, d_thrust = system.jacobians(y, flaps, thrust)
    n_rows = perturbation.size - 3  # (Δq1, Δq2, Δλ): the full state's q1, q2 and λ rows, in this order
    quat_trim = np.asarray(perturbation.trim.state, dtype=float)[layout.quat]
    quat_trim = quat_trim / np.sqrt(quat_trim @ quat_trim)  # ζ_e (its sign is fixed below)
    quat_r, d_quat_r = euler_quat_and_derivative(q[psi])
    sign = 1.0 if quat_product(quat_r, quat_trim) @ y[layout.quat] >= 0.0 else -1.0  # to_full's ζ0 ≥ 0 branch
    d_quat_d_psi = sign * quat_product(d_quat_r.T, quat_trim).T  # (4, 3)
    omega_rows = perturbation.attitude_trim @ system.structure.basis.velocity[:, 3:6].T  # (3, N)
    J = np.zeros((perturbation.size, perturbation.size))
    structural = slice(0, layout.n_modes + layout.n_elastic)
    J[:structural.stop, :structural.stop] = full[structural, structural]
    J[:structural.stop, structural.stop:n_rows] = full[structural, system.lag]
    J[structural.stop:n_rows, :structural.stop] = full[system.lag, structural]
    J[structural.stop:n_rows, structural.stop:n_rows] = full[system.lag, system.lag]
    J[:structural.stop, psi] = full[structural, layout.quat] @ d_quat_d_psi
    J[structural.stop:n_rows, psi] = full[system.lag, layout.quat] @ d_quat_d_psi
    J[psi, perturbation.q1] = euler_rate_matrix(q[psi]) @ omega_rows
    J[psi, psi] = np.einsum("iab,b->ai", euler_rate_matrix_derivative(q[psi]), omega_rows @ y[layout.q1])
    G = np.zeros((perturbation.size, perturbation.n_inputs))
    inputs = d_flaps @ perturbation.G_delta + d_thrust @ perturbation.G_thrust
    G[:structural.stop], G[structural.stop:n_rows] = inputs[structural], inputs[system.lag]
    return J, G


def quadratic_eq19_model_from_jacobian(
    jacobian: Callable[[FloatArray], FloatArray], S_A: FloatArray, S_B: FloatArray, dt: float,
    scale: FloatArray | None = None, h: float = 1e-3,
) -> Callable[[FloatArray], InternalModel]:
    """(c) from two analytic Jacobians instead of 2 N_q right-hand sides (:func:`quadratic_eq19_model`): with
    x̂ = x / |x / scale|, Q(x) = |x / scale| [J(h x̂) − J(−h x̂)] / (4 h), the quadratic term of eq. (13) along x
    up to O(h²) (quartic terms) — the same polarisation as :func:`~vfapipe.rom.quadratic.full_quadratic_rhs`.
    ``jacobian(q) -> ∂f/∂q`` (N_q, N_q) at u = 0."""
    n = S_A.shape[0]
    scale_vector = np.ones(n) if scale is None else np.asarray(scale, dtype=float)

    def model_at(x: FloatArray) -> InternalModel:
        x = np.asarray(x, dtype=float)
        norm = float(np.linalg.norm(x / scale_vector))
        Q = np.zeros((n, n))
        if norm > 0.0:
            direction = h * x / norm
            Q = (jacobian(direction) - jacobian(-direction)) * (norm / (4.0 * h))
        blocks = exponential_integral(S_A + 2.0 * Q, dt, np.hstack([S_A + Q, S_B]))
        return np.eye(n) + blocks[:, :n], blocks[:, n:]

    return model_at


@dataclass(frozen=True, eq=False)
class FullOrderModel:
    """The exact perturbation model in the interface of a :class:`~vfapipe.rom.quadratic.QuadraticROM` as the
    closed loop's "rti" controller uses it (``rhs``, ``jacobian``, ``input_matrix``, ``C_r``, ``R``): the RTI
    MPC linearised along its predicted trajectory on the full-order model with the analytic Jacobian
    (:func:`perturbation_jacobian`), full-state feedback R = I, C_r = S_C."""

    perturbation: PerturbationModel
    C_r: FloatArray
    R: FloatArray

    @classmethod
    def of(cls, perturbation: PerturbationModel) -> FullOrderModel:
        return cls(perturbation, perturbation.outputs_matrix(), np.eye(perturbation.size))

    def rhs(self, q: FloatArray, u: FloatArray) -> FloatArray:
        return self.perturbation.rhs(q, u)

    def jacobian(self, q: FloatArray, u: FloatArray | None = None) -> FloatArray:
        J, G = perturbation_jacobian(self.perturbation, q, u)
        object.__setattr__(self, "_last_input_matrix", (np.array(q, dtype=float), G))
        return J

    def input_matrix(self, q: FloatArray) -> FloatArray:
        """∂f/∂u (N_q, 6) at q — at the input of the last :meth:`jacobian` call at the same q (the RTI asks for
        both in turn), else at u = 0."""
        last = getattr(self, "_last_input_matrix", None)
        if last is not None and np.array_equal(last[0], q):
            return last[1]
        return perturbation_jacobian(self.perturbation, q)[1]


def held_then_trim(model_at: Callable[[FloatArray], InternalModel], n_held: int, H: int) -> Callable[[FloatArray], InternalModel]:
    """Mechanism experiment (issue 11): the model ``model_at(s_T)`` held for the first ``n_held`` horizon steps
    only, then the trim model ``model_at(0)``: a time-varying model (A (H, n, n), B (H, n, m)[, c (H, n)]) for
    the Riccati solver. ``n_held = H`` is the seed's frozen model; ``n_held = 0`` the linear (trim) MPC."""
    if not 0 <= n_held <= H:
        raise ValueError(f"n_held must be in 0..{H}, got {n_held}")
    trim: list[InternalModel] = []

    def model(x: FloatArray) -> InternalModel:
        x = np.asarray(x, dtype=float)
        if not trim:
            trim.append(model_at(np.zeros_like(x)))
        held = model_at(x)
        at_trim = trim[0]
        if len(held) == 3 and len(at_trim) == 2:
            at_trim = (*at_trim, np.zeros(x.size))
        return tuple(np.stack([held[j]] * n_held + [at_trim[j]] * (H - n_held)) for j in range(len(held)))  # type: ignore[return-value]

    return model
