"""Model-updating MPC linearised along its predicted trajectory: one SQP real-time iteration per control step
(beyond the seed; issue 11, "a model-updating MPC that deserves the name").

At control step T the previous plan, shifted by one step (its last input repeated; zeros at the first step), is
the nominal input sequence ū_0..ū_{H-1}. The nominal trajectory x̄_0 = s_T, x̄_{i+1} = A_i x̄_i + B_i ū_i + c_i
uses the exact ZOH step of the linearisation of ẋ = f(x, u) about (x̄_i, ū_i) (:func:`affine_zoh` with
J_i = ∂f/∂x, G_i = ∂f/∂u, r_i = f − J_i x̄_i − G_i ū_i), so the time-varying affine model
ξ_{i+1} = A_i ξ_i + B_i ν_i + c_i is exact along the nominal and first-order accurate around it. Eq. (21) on
this model is solved by the time-varying Riccati recursion (:func:`~vfapipe.control.mpc.riccati_factor`) —
one Gauss–Newton/SQP iteration per step, as the real-time iteration of acados-class NMPC solvers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from vfapipe.control.fused_perturbation import FusedPerturbation
from vfapipe.control.horizon import affine_zoh_pade, condensed_tv_solve
from vfapipe.control.internal_models import FullOrderModel, affine_zoh, perturbation_jacobian
from vfapipe.control.mpc import CondensedSolver, MPCWeights, riccati_factor
from vfapipe.rom.quadratic import QuadraticROM
from vfapipe.trim.perturbation import PerturbationModel

FloatArray = NDArray[np.float64]


class RealTimeIterationMPC:
    """MPC of eq. (21) on ẋ = ``rhs(x, u)`` linearised along the predicted trajectory (module docstring).

    ``jacobian(x, u) -> (J (n_x, n_x), G (n_x, n_u))``; ``C`` (n_y, n_x); Δt ``dt``; horizon ``H``. Same
    interface as :class:`~vfapipe.control.mpc.RelinearisingMPC`: :meth:`step`, :meth:`reset`, ``u_prev``,
    ``last_plan`` (H, n_u), ``last_prediction`` (H, n_x), ``bounds_active`` (always False: no bounds).

    ``method`` (:data:`RTI_METHODS`): "fast" (default) computes the stage ZOH steps by
    :func:`~vfapipe.control.horizon.affine_zoh_pade` and solves the QP condensed
    (:func:`~vfapipe.control.horizon.condensed_tv_solve`, the Riccati recursion where that is unsound); "reference"
    keeps ``scipy.linalg.expm`` and the Riccati recursion at every step. Both give the same plans to round-off
    (measured along a 25-s closed loop of the flying wing at q11(0) = 4: inputs within 1.2e-12 of their peak).
    ``reuse_tolerance`` > 0 (default 0: every stage afresh) keeps the previous step's stage i + 1 as stage i where
    its linearisation reproduces the vector field at the new nominal point to that relative tolerance
    (:func:`stage_reusable`; stage 0, at the measured state, is always fresh); ``max_linearisations`` bounds the
    fresh stages per step (:meth:`linearise_along`). ``n_linearisations`` counts the fresh stages.
    """

    def __init__(
        self,
        rhs: Callable[[FloatArray, FloatArray], FloatArray],
        jacobian: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]],
        C: ArrayLike,
        weights: MPCWeights,
        H: int,
        dt: float,
        method: RTIMethod = "fast",
        reuse_tolerance: float = 0.0,
        max_linearisations: int | None = None,
    ) -> None:
        if max_linearisations is not None and max_linearisations < 1:
            raise ValueError(f"max_linearisations must be >= 1 or None, got {max_linearisations}")
        self.max_linearisations = max_linearisations
        if method not in RTI_METHODS:
            raise ValueError(f"method must be one of {RTI_METHODS}, got {method!r}")
        if not reuse_tolerance >= 0.0:
            raise ValueError(f"reuse_tolerance must be >= 0, got {reuse_tolerance}")
        self.rhs, self.jacobian = rhs, jacobian
        self.C = np.asarray(C, dtype=float)
        self.weights, self.horizon, self.dt = weights, H, dt
        self.method, self.reuse_tolerance = method, float(reuse_tolerance)
        self._zoh = affine_zoh_pade if method == "fast" else affine_zoh
        self._condensed = CondensedSolver(self.C, weights, H, compiled=False) if method == "fast" else None
        self.bounds_active = False
        self.n_linearisations = 0  # stages linearised afresh (Jacobian + ZOH) so far (cost accounting)
        self.reset()

    def reset(self) -> None:
        self.u_prev = np.zeros(self.weights.n_inputs)
        self.last_plan: FloatArray | None = None
        self.last_prediction: FloatArray | None = None
        self.nominal_scale = 1.0
        self._stages: list[StageModel] | None = None  # the last step's stage models (for reuse)

    def linearise_along(self, s_T: FloatArray, nominal_inputs: FloatArray,
                        reuse: bool = False) -> tuple[FloatArray, ...]:
        """(A (H, n_x, n_x), B (H, n_x, n_u), c (H, n_x), nominal states x̄_1..x̄_H (H, n_x)) along the nominal
        trajectory from s_T under ``nominal_inputs`` (H, n_u). With ``reuse`` (and ``reuse_tolerance`` > 0) stage
        i ≥ 1 keeps the previous step's stage i + 1 (the last stage: H − 1) where its linearisation reproduces
        the vector field at the new nominal point (:meth:`reusable`); otherwise every stage is linearised afresh.
        ``max_linearisations`` k (with reuse) bounds the fresh stages per step: once k stages (stage 0 included)
        are linearised, the later ones keep the previous step's models whatever their defect (a bounded step
        cost for real time; the far stages go stale first). Measured on the flying wing with k = 6: the ladder runs
        at q11(0) = 4 and 10 no longer settle (every-stage and uncapped reuse: stable), so it is off by default.
        The stage models are left in ``_stage_candidates`` (kept by :meth:`finite_linearisation`)."""
        H, n_x, n_u = self.horizon, s_T.size, nominal_inputs.shape[1]
        A, B, c, states = np.empty((H, n_x, n_x)), np.empty((H, n_x, n_u)), np.empty((H, n_x)), np.empty((H, n_x))
        previous = self._stages if reuse and self.reuse_tolerance > 0.0 else None
        budget = H if previous is None or self.max_linearisations is None else self.max_linearisations
        stages: list[StageModel] = []
        x = s_T
        for i, u in enumerate(nominal_inputs):
            f = self.rhs(x, u)
            old = None if previous is None or i == 0 else previous[min(i + 1, H - 1)]
            if old is not None and (budget <= 0 or self.reusable(old, x, u, f)):
                stage = old
            else:
                J, G = self.jacobian(x, u)
                self.n_linearisations += 1
                budget -= 1
                stage = StageModel(x, u, f, J, G, *self._zoh(J, G, f - J @ x - G @ u, self.dt))
            stages.append(stage)
            A[i], B[i], c[i] = stage.A, stage.B, stage.c
            x = states[i] = A[i] @ x + B[i] @ u + c[i]
        self._stage_candidates = stages
        return A, B, c, states

    def reusable(self, stage: StageModel, x: FloatArray, u: FloatArray, f: FloatArray) -> bool:
        """:func:`stage_reusable` with ``reuse_tolerance``."""
        return stage_reusable(stage, x, u, f, self.reuse_tolerance)

    def predict(self, s_T: FloatArray, nominal_inputs: FloatArray, plan: FloatArray) -> FloatArray:
        """Predicted states ξ_{T+1..T+H} (H, n_x) of the model linearised along ``nominal_inputs`` (H, n_u) from
        s_T under the input sequence ``plan`` (H, n_u) (the QP's prediction when ``plan`` is its optimum)."""
        A, B, c, _ = self.linearise_along(np.asarray(s_T, dtype=float), nominal_inputs)
        states, x = np.empty((self.horizon, A.shape[1])), np.asarray(s_T, dtype=float)
        for i, u in enumerate(plan):
            x = states[i] = A[i] @ x + B[i] @ u + c[i]
        return states

    def finite_linearisation(self, s_T: FloatArray, candidate: FloatArray) -> tuple[FloatArray, ...]:
        """(A, B, c) of :meth:`linearise_along` along the first finite nominal trajectory of α ``candidate``,
        α in :data:`NOMINAL_SCALES` (a globalisation of the one Gauss–Newton step: a shifted plan that commands
        hundreds of degrees of flap can make the nominal's exact ZOH overflow; the linearisation point then moves
        towards the open loop from s_T). ``nominal_scale`` records α. Raises ``numpy.linalg.LinAlgError`` if even
        the zero-input nominal is not finite."""
        for alpha in NOMINAL_SCALES:
            with np.errstate(all="ignore"):
                A, B, c, _ = self.linearise_along(s_T, alpha * candidate, reuse=True)
            if np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(c)):
                self.nominal_scale = alpha
                self._stages = self._stage_candidates
                return A, B, c
            if not np.any(candidate):
                break
        raise np.linalg.LinAlgError("the nominal trajectory of the internal model is not finite")

    def step(self, s_T: ArrayLike, Y_ref: ArrayLike | None = None, U_ref: ArrayLike | None = None) -> FloatArray:
        """Applied input u_T (n_u,) for the state s_T (n_x,); references as in
        :meth:`~vfapipe.control.mpc.CondensedMPC.solve`."""
        s_T = np.asarray(s_T, dtype=float)
        n_u = self.weights.n_inputs
        if self.last_plan is None:
            nominal = np.zeros((self.horizon, n_u))
        else:
            nominal = np.vstack([self.last_plan[1:], self.last_plan[-1:]])
        A, B, c = self.finite_linearisation(s_T, nominal)
        solved = None
        if self._condensed is not None:
            solved = condensed_tv_solve(A, B, c, self._condensed, s_T, Y_ref, U_ref, self.u_prev)
        if solved is None:
            solved = riccati_factor(A, B, self.C, self.weights, self.horizon).solve(s_T, Y_ref, U_ref, self.u_prev, c)
        self.last_plan, self.last_prediction = solved
        self.u_prev = self.last_plan[0].copy()
        return self.u_prev.copy()


@dataclass(frozen=True, eq=False)
class StageModel:
    """One horizon stage of :class:`RealTimeIterationMPC`: the linearisation point x (n_x,), u (n_u,), f(x, u)
    (n_x,), J (n_x, n_x), G (n_x, n_u) and its exact ZOH step A (n_x, n_x), B (n_x, n_u), c (n_x,) (None in the
    records of :class:`ProjectedRTIMPC`, which keeps its projected stage models apart)."""

    x: FloatArray
    u: FloatArray
    f: FloatArray
    J: FloatArray
    G: FloatArray
    A: FloatArray | None
    B: FloatArray | None
    c: FloatArray | None


def stage_reusable(stage: StageModel, x: FloatArray, u: FloatArray, f: FloatArray, tolerance: float,
                   change: FloatArray | None = None) -> bool:
    """True if the linearisation of ``stage`` predicts the vector field f(x, u) (n_x,) at a new nominal point to
    ``tolerance`` relative (2-norms): ‖f − f_s − J_s (x − x_s) − G_s (u − u_s)‖ ≤ tol ‖f‖ (``change``: the
    product J_s (x − x_s) + G_s (u − u_s) if known, e.g. a directional derivative). The exact ZOH step of
    either linearisation from x then differs by about Δt times that defect (first order in it). A non-finite f is
    never reusable: the overflow of a nominal must reach the nominal backtracking
    (:meth:`RealTimeIterationMPC.finite_linearisation`) as with fresh stages."""
    scale = float(np.linalg.norm(f))
    if not np.isfinite(scale):  # a nominal that overflows is linearised afresh (and then backtracked)
        return False
    if change is None:
        defect = f - stage.f - stage.J @ (x - stage.x) - stage.G @ (u - stage.u)
    else:
        defect = f - stage.f - change
    return bool(np.linalg.norm(defect) <= tolerance * scale)


def zoh_with_integral(J: FloatArray, G: FloatArray, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(A = e^{J dt} (n, n), B = Φ1 G (n, m), Φ1 = ∫₀^dt e^{Jτ} dτ (n, n)) from one ``expm`` of the (2n + m)
    augmented matrix [[J, G, I], [0, 0, 0]]: the exact ZOH step of ẋ = J x + G u + r is
    (A, B, Φ1 r) for any constant r, so one matrix exponential serves every affine term at this Jacobian."""
    n, m = G.shape
    augmented = np.zeros((2 * n + m, 2 * n + m))
    augmented[:n, :n], augmented[:n, n : n + m], augmented[:n, n + m :] = J, G, np.eye(n)
    transition = sla.expm(dt * augmented)
    return transition[:n, :n], transition[:n, n : n + m], transition[:n, n + m :]


def reduced_zoh(J: FloatArray, G: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """(A = e^{J dt} (n, n), B = Φ1 G (n, m)) of :func:`zoh_with_integral` from the scaled Taylor pair
    (e^X, φ1(X)) of X = J dt (:func:`~vfapipe.rom.discrete.exp_and_phi1`, compiled when numba is enabled),
    Φ1 = dt φ1(J dt): the same step to rounding without the (2n + m) augmented ``expm`` (small n)."""
    from vfapipe import jit
    from vfapipe.rom import discrete

    X = np.ascontiguousarray(dt * J)
    if jit.ENABLED:
        from vfapipe.rom.discrete_kernels import exp_and_phi1_kernel

        A, phi1 = exp_and_phi1_kernel(X, discrete._CHUNKS, discrete.PHI_THETA)
    else:
        A, phi1 = discrete.exp_and_phi1(X)
    return A, dt * (phi1 @ G)


class ProjectedRTIMPC:
    """RTI of eq. (21) with the full-order model along the predicted trajectory and its Jacobians projected on the
    MPC's reduced (balanced) basis: the fast real-time iteration of issue 11 (beyond the seed).

    *Nominal* (full order): from the plant state x̄_0 = q_T (N,) under the nominal inputs ū_i (the previous plan
    shifted), n exponential-Euler steps per control interval on the fixed linear part L (the trim Jacobian,
    as the plant integrator): x̄ ← x̄ + Φ1(L) f(x̄, ū_i), Φ1(L) = ∫₀^{Δt/n} e^{Lτ} dτ (N, N) computed once,
    n = ``substeps`` (default 4) steps per interval. Exact for a linear plant; n H right-hand sides. Measured on
    the flying wing at q11(0) = 2 under a converged plan: 4 substeps predict the plant to 1–4 % of the horizon
    peaks, one step to 7–18 %, one step on the local Jacobian (the exact RTI's nominal) to 2–4 %.

    *Sensitivities* (reduced): with the basis R (Ns, N), R⁺ (N, Ns) (R R⁺ = I) the deviation δx = R⁺ δs from
    the nominal follows the full-order Jacobian at x̄_i projected as the balanced ROM's linear part is at trim
    (Petrov–Galerkin, S_rA = R S_A R⁺): J_r = R ∂f/∂x R⁺ (Ns, Ns), G_r = R ∂f/∂u (Ns, n_u), exact ZOH
    (A_i, B_i) (:func:`zoh_with_integral`). The affine term c_i = s̄_{i+1} − A_i s̄_i − B_i ū_i (s̄_i = R x̄_i)
    makes the time-varying model reproduce the projected nominal exactly. The cost is on y_i = C_r s_i
    (C_r = C R⁺), as the ROM's MPC; the predicted states reported (``last_prediction``) are the lifted
    x̄_i + R⁺ (s_i − s̄_i), whose outputs add d_i = C x̄_i − C_r s̄_i, the nominal outside the basis.
    ``truncated_outputs=True`` puts d_i in the cost as a shift of the output reference: measured on the flying
    wing, the MPC then fights that part, which its reduced inputs cannot reach, with a growing flap (diverges at
    the Fig. 11 point v2(0) = 1 m/s, M2(0) = 0, where the default settles). The QP (Ns states) is the
    time-varying Riccati recursion (:func:`~vfapipe.control.mpc.riccati_factor`).

    The first control step (no previous plan) iterates ``first_iterations`` (default 3) SQP steps from zero
    inputs, each linearised along the previous iterate: one iteration from the zero nominal predicts its plan
    badly (the exact RTI's t = 0 horizon error 0.60 at q11(0) = 2, docs/studies/mpc_error_budget.md §3).

    *Jacobian schedule* (the cost): ``jacobians="shifted"`` evaluates two full-order Jacobians per control
    step, at the current state (stage 0) and at the end of the new nominal (stage H − 1); stage i of 1..H − 2
    reuses the projected Jacobian of stage i + 1 of the previous step, evaluated on the previous nominal one
    interval later, i.e. near the new nominal's x̄_i (the first step evaluates every stage). ``"every"``
    evaluates one at every ``stride``-th stage of the current nominal and holds it over the next stride − 1
    stages (stride 1: the exact RTI's linearisation points, H Jacobians; the first step: every stage).
    Measured on the flying wing at the Fig. 11 point v2(0) = 2 m/s, M2(0) = 0: "every" with stride 1 is stable
    (δs −15.6 … 22.5°; linear MPC −4.6 … 13.5°); "shifted" commands 35° at the second step and diverges (its
    reused Jacobians are one plan change stale), stride 3 fails at 5 s.

    With R = I and ``"every"`` this is :class:`RealTimeIterationMPC` on the exact model except for the nominal's
    exponential-Euler step (fixed L instead of the local Jacobian); on a linear plant (f = L x + G u) whose
    input–output map the basis reproduces it is the linear MPC of the reduced model.

    ``rhs(x, u) -> (N,)``, ``jacobian(x, u) -> (J (N, N), G (N, n_u))`` of the full-order model, ``C``
    (n_y, N), ``linear_part`` L (N, N) (default ``jacobian(0, 0)``). ``projected_jacobian(x, u) -> (R J R⁺,
    R G)`` (optional) gives the stage's projected Jacobians without J (e.g. the directional derivatives of
    :class:`~vfapipe.control.fused_perturbation.ProjectedJacobian`), with ``directional(x, u, δx, δu) -> J δx + G δu``
    (N,) for the stage-reuse test; ``jacobian`` then serves only the default L. Interface of
    :class:`RealTimeIterationMPC` with the full state as the feedback (``step(q_T)``); ``last_prediction`` (H, N)
    the lifted predicted states.
    """

    def __init__(
        self,
        rhs: Callable[[FloatArray, FloatArray], FloatArray],
        jacobian: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]],
        R: ArrayLike,
        R_pinv: ArrayLike,
        C: ArrayLike,
        weights: MPCWeights,
        H: int,
        dt: float,
        jacobians: JacobianSchedule = "every",
        linear_part: ArrayLike | None = None,
        substeps: int = 4,
        first_iterations: int = 3,
        truncated_outputs: bool = False,
        stride: int = 1,
        reuse_tolerance: float = 0.0,
        projected_jacobian: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]] | None = None,
        directional: Callable[[FloatArray, FloatArray, FloatArray, FloatArray], FloatArray] | None = None,
    ) -> None:
        if not reuse_tolerance >= 0.0:
            raise ValueError(f"reuse_tolerance must be >= 0, got {reuse_tolerance}")
        if projected_jacobian is not None and reuse_tolerance > 0.0 and directional is None:
            raise ValueError("stage reuse with projected_jacobian needs directional")
        self.reuse_tolerance = float(reuse_tolerance)
        self.projected_jacobian, self.directional = projected_jacobian, directional
        if jacobians not in JACOBIAN_SCHEDULES:
            raise ValueError(f"jacobians must be one of {JACOBIAN_SCHEDULES}, got {jacobians!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.rhs, self.jacobian = rhs, jacobian
        self.R, self.R_pinv = np.asarray(R, dtype=float), np.asarray(R_pinv, dtype=float)
        self.C = np.asarray(C, dtype=float)
        self.C_r = self.C @ self.R_pinv
        self.weights, self.horizon, self.dt = weights, H, dt
        if first_iterations < 1:
            raise ValueError(f"first_iterations must be >= 1, got {first_iterations}")
        self.jacobians, self.substeps, self.first_iterations = jacobians, substeps, first_iterations
        self.truncated_outputs = truncated_outputs
        if not 1 <= stride <= H:
            raise ValueError(f"stride must be in 1..{H}, got {stride}")
        self.stride = stride
        n_full, n_u = self.R.shape[1], weights.n_inputs
        L = jacobian(np.zeros(n_full), np.zeros(n_u))[0] if linear_part is None else np.asarray(linear_part, float)
        self._linear_part = L
        self._integrals = {substeps: zoh_with_integral(L, np.zeros((n_full, 0)), dt / substeps)[2]}  # n: Φ1(L)
        self.bounds_active = False
        self.n_jacobians = 0  # full-order Jacobians evaluated so far (cost accounting)
        self.reset()

    def reset(self) -> None:
        self.u_prev = np.zeros(self.weights.n_inputs)
        self.last_plan: FloatArray | None = None
        self.last_prediction: FloatArray | None = None
        self._stages: list[tuple[FloatArray, FloatArray]] | None = None  # (A_i, B_i) of the last step
        self._records: list[StageModel] | None = None  # their linearisation points (``reuse_tolerance`` > 0)

    def nominal(self, q_T: FloatArray, nominal_inputs: FloatArray, refinement: int = 1) -> FloatArray:
        """Full-order nominal states x̄_0..x̄_H (H + 1, N) from q_T under ``nominal_inputs`` (H, n_u), with
        ``refinement`` times the configured substeps."""
        n = self.substeps * refinement
        if n not in self._integrals:
            self._integrals[n] = zoh_with_integral(self._linear_part, np.zeros((q_T.size, 0)), self.dt / n)[2]
        integral = self._integrals[n]
        states = np.empty((self.horizon + 1, q_T.size))
        self._nominal_rates = np.empty((self.horizon, q_T.size))  # f(x̄_i, ū_i), the stages' linearisation points
        x = states[0] = q_T
        for i, u in enumerate(nominal_inputs):
            for substep in range(n):
                rate = self.rhs(x, u)
                if substep == 0:
                    self._nominal_rates[i] = rate
                x = x + integral @ rate
            states[i + 1] = x
        return states

    def stage(self, x: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(A (Ns, Ns), B (Ns, n_u)): exact ZOH of the full-order Jacobian at (x, u) projected on the basis."""
        self.n_jacobians += 1
        if self.projected_jacobian is not None:
            J_r, G_r = self.projected_jacobian(x, u)
            self._last_jacobian = (None, None)
        else:
            J, G = self.jacobian(x, u)
            J_r, G_r = self.R @ J @ self.R_pinv, self.R @ G
            self._last_jacobian = (J, G)
        return reduced_zoh(J_r, G_r, self.dt)

    def reusable(self, stage: StageModel, x: FloatArray, u: FloatArray, f: FloatArray) -> bool:
        """:func:`stage_reusable` with ``reuse_tolerance`` (the stage's J δx + G δu from ``directional`` when
        its Jacobians were projected directly)."""
        change = None if stage.J is not None else self.directional(stage.x, stage.u, x - stage.x, u - stage.u)
        return stage_reusable(stage, x, u, f, self.reuse_tolerance, change)

    def finite_nominal(self, q_T: FloatArray, candidate: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(nominal inputs (H, n_u), nominal states (H + 1, N)): the first finite nominal trajectory of
        :data:`NOMINAL_FALLBACKS` — ``candidate`` with 1, 4, 16 times the substeps, then α ``candidate``, α = 1/2,
        1/4, 1/8, 0, with 16 times. A plan that drives the aircraft far (hundreds of degrees of flap at a large
        bending disturbance) can make the explicit nominal diverge: the step is refined, then the linearisation
        point moves towards the open loop. Raises ``numpy.linalg.LinAlgError`` if none is finite."""
        for alpha, refinement in NOMINAL_FALLBACKS:
            inputs = alpha * candidate
            with np.errstate(all="ignore"):
                states = self.nominal(q_T, inputs, refinement)
            if np.all(np.isfinite(states)):
                return inputs, states
        raise np.linalg.LinAlgError("the nominal trajectory of the internal model is not finite")

    def linearise_along(self, q_T: FloatArray, nominal_inputs: FloatArray, fresh: bool = False,
                        states: FloatArray | None = None) -> tuple[FloatArray, ...]:
        """(A (H, Ns, Ns), B (H, Ns, n_u), c (H, Ns), nominal x̄_0..x̄_H (H + 1, N)) (class docstring); ``fresh``
        evaluates every stage's Jacobian whatever the schedule; ``states``: the nominal if already computed."""
        H = self.horizon
        states = self.nominal(q_T, nominal_inputs) if states is None else states
        previous = self._stages
        reuse = (self.reuse_tolerance > 0.0 and self.jacobians == "every" and self.stride == 1 and not fresh
                 and previous is not None and self._records is not None)
        if reuse:  # stage i keeps the last step's stage i + 1 where its linearisation reproduces f at x̄_i
            stages, records = [], []
            for i, (x, u, f) in enumerate(zip(states[:H], nominal_inputs, self._nominal_rates, strict=True)):
                j = min(i + 1, H - 1)
                old = self._records[j]
                if i > 0 and self.reusable(old, x, u, f):
                    stages.append(previous[j])
                    records.append(old)
                else:
                    stages.append(self.stage(x, u))
                    records.append(StageModel(x, u, f, *self._last_jacobian, None, None, None))
            self._records = records
        elif self.jacobians == "every" or previous is None or fresh:
            stride = 1 if fresh or previous is None else self.stride
            stages = []
            records = []
            for i, (x, u) in enumerate(zip(states[:H], nominal_inputs, strict=True)):
                stages.append(self.stage(x, u) if i % stride == 0 else stages[-1])
                if self.reuse_tolerance > 0.0:
                    records.append(StageModel(x, u, self._nominal_rates[i], *self._last_jacobian, None, None, None))
            self._records = records if self.reuse_tolerance > 0.0 and stride == 1 else None
        else:
            stages = [self.stage(states[0], nominal_inputs[0]), *previous[2:H], self.stage(states[H - 1],
                                                                                           nominal_inputs[H - 1])]
        self._stages = stages
        A, B = np.stack([a for a, _ in stages]), np.stack([b for _, b in stages])
        reduced = states @ self.R.T  # (H + 1, Ns) s̄_i
        c = reduced[1:] - np.einsum("hij,hj->hi", A, reduced[:-1]) - np.einsum("hij,hj->hi", B, nominal_inputs)
        return A, B, c, states

    def predict(self, q_T: FloatArray, nominal_inputs: FloatArray, plan: FloatArray) -> FloatArray:
        """Lifted predicted states x̄_i + R⁺ (s_i − s̄_i), i = 1..H (H, N), of the model linearised along
        ``nominal_inputs`` (H, n_u) from q_T under the input sequence ``plan`` (H, n_u); evaluates every stage."""
        q_T = np.asarray(q_T, dtype=float)
        A, B, c, states = self.linearise_along(q_T, nominal_inputs, fresh=True)
        reduced, s = states @ self.R.T, self.R @ q_T
        deviations = np.empty((self.horizon, s.size))
        for i, u in enumerate(plan):
            s = A[i] @ s + B[i] @ u + c[i]
            deviations[i] = s - reduced[i + 1]
        return states[1:] + deviations @ self.R_pinv.T

    def step(self, q_T: ArrayLike, Y_ref: ArrayLike | None = None, U_ref: ArrayLike | None = None) -> FloatArray:
        """Applied input u_T (n_u,) for the full state q_T (N,); references as in
        :meth:`~vfapipe.control.mpc.CondensedMPC.solve`."""
        q_T = np.asarray(q_T, dtype=float)
        H, n_u = self.horizon, self.weights.n_inputs
        first = self.last_plan is None
        plan = np.zeros((H, n_u)) if first else np.vstack([self.last_plan[1:], self.last_plan[-1:]])
        for _ in range(self.first_iterations if first else 1):
            plan, self.last_prediction = self.iterate(q_T, plan, Y_ref, U_ref, fresh=first)
        self.last_plan = plan
        self.u_prev = plan[0].copy()
        return self.u_prev.copy()

    def iterate(self, q_T: FloatArray, nominal: FloatArray, Y_ref: ArrayLike | None, U_ref: ArrayLike | None,
                fresh: bool = False) -> tuple[FloatArray, FloatArray]:
        """One SQP iteration from the nominal inputs (H, n_u), backtracked towards zero where their nominal is not
        finite (:meth:`finite_nominal`): (plan (H, n_u), lifted predicted states (H, N))."""
        inputs, states = self.finite_nominal(q_T, nominal)
        A, B, c, _ = self.linearise_along(q_T, inputs, fresh, states)
        if not np.all(np.isfinite(A)):
            raise np.linalg.LinAlgError("the linearisation of the internal model is not finite")
        reduced = states[1:] @ self.R.T
        reference = np.broadcast_to(0.0 if Y_ref is None else np.asarray(Y_ref, dtype=float), (self.horizon, self.C.shape[0]))
        if self.truncated_outputs:  # (H, n_y) d_i: the nominal's outputs outside the basis, in the cost
            reference = reference - (states[1:] @ self.C.T - reduced @ self.C_r.T)
        factor = riccati_factor(A, B, self.C_r, self.weights, self.horizon)
        plan, predicted = factor.solve(self.R @ q_T, reference, U_ref, self.u_prev, c)
        return plan, states[1:] + (predicted - reduced) @ self.R_pinv.T


NOMINAL_SCALES = (1.0, 0.5, 0.25, 0.125, 0.0)
"""Scalings of the nominal inputs tried in order by :meth:`RealTimeIterationMPC.finite_linearisation`."""
NOMINAL_FALLBACKS = ((1.0, 1), (1.0, 4), (1.0, 16), (0.5, 16), (0.25, 16), (0.125, 16), (0.0, 16))
"""(scaling of the nominal inputs, substep refinement) tried in order by :meth:`ProjectedRTIMPC.finite_nominal`."""

RTI_REUSE_TOLERANCE = 1e-4
"""Stage-reuse tolerance of the "rti" controller on the full-order model (:func:`rti_controller`; relative defect
of the vector field, :func:`stage_reusable`). Measured on the flying wing (25-s closed loops with the plant): the
speed-loss ladder q11(0) = 4, 6, 8, 10 stable with the δs ranges of every-stage linearisation to 0.05°
(inputs within 5e-4 of their peak at q11(0) = 4), "mpc_failed" at 12, and the 15 Fig. 11 points of
docs/studies/mpc_error_budget.md §10 classified alike; 4–8 fresh stages per step on average instead of 15."""

RTIMethod = Literal["fast", "reference"]
RTI_METHODS = get_args(RTIMethod)
"""Implementations of :class:`RealTimeIterationMPC`'s step: "fast" (default: the ZOH exponentials by
:func:`~vfapipe.control.horizon.expm_pade13` and the QP condensed, :func:`~vfapipe.control.horizon.condensed_tv_solve`,
the Riccati recursion where that is unsound) and "reference" (``scipy.linalg.expm`` and the Riccati recursion at
every step); the same plans to round-off (tests)."""

JacobianSchedule = Literal["shifted", "every"]
JACOBIAN_SCHEDULES = get_args(JacobianSchedule)
"""Jacobian schedules of :class:`ProjectedRTIMPC`: two per control step (stages 0 and H − 1, the others shifted
from the previous step) or one per horizon stage."""


RTI_MODELS = ("projected", "full", "rom")
"""Internal models of the "rti" controller (``control.rti_model``): the full-order model along the predicted
trajectory with its Jacobians projected on the ROM's basis (:class:`ProjectedRTIMPC`, fast: on the flying wing a
median of 16 ms and at most 42 ms per step along a 25-s transient); the exact full-order model
(:class:`RealTimeIterationMPC` on :class:`~vfapipe.control.internal_models.FullOrderModel`, with stage reuse:
median 78 ms along the same transient, but up to 0.76 s per step while all 15 stages are relinearised, each
one exact ZOH exponential of a 370-dimensional matrix of about 42 ms); the quadratic ROM (known to fail far
from trim: its Jacobian there is 20–30 % off; kept for the record)."""


def rti_controller(
    kind: str, perturbation: PerturbationModel, rom: QuadraticROM, weights: MPCWeights, H: int, dt: float,
    jacobians: JacobianSchedule = "every", stride: int = 1, method: RTIMethod = "fast",
    reuse_tolerance: float | None = None, max_linearisations: int | None = None,
) -> tuple[RealTimeIterationMPC | ProjectedRTIMPC, FloatArray, FloatArray]:
    """(MPC, feedback map (n_x, N_q), output matrix of its predicted states (10, n_x)) of the "rti" controller
    on the internal model ``kind`` (:data:`RTI_MODELS`); ``rom`` gives the basis ("projected") or the model
    ("rom"); ``jacobians`` and ``stride``: the Jacobian schedule of the projected RTI (:data:`JACOBIAN_SCHEDULES`;
    default: a fresh Jacobian at every stage of the current nominal, H per step — the cheaper schedules,
    "shifted" (2 per step) and stride 3 (5 per step), fail at the Fig. 11 point v2(0) = 2 m/s, M2(0) = 0).
    ``method``, ``reuse_tolerance`` and ``max_linearisations``: those of :class:`RealTimeIterationMPC` ("full");
    ``reuse_tolerance`` None means :data:`RTI_REUSE_TOLERANCE` for "full" and 0 (no reuse) for "projected",
    whose closed loops were not re-run with it. For a fusable system (:meth:`FusedPerturbation.of
    <vfapipe.control.fused_perturbation.FusedPerturbation.of>`) both full-order models evaluate the right-hand side
    through the fused kernel without the per-call conversions, and "projected" takes its stage Jacobians
    R J R⁺, R G as directional derivatives (:class:`~vfapipe.control.fused_perturbation.ProjectedJacobian`) instead
    of projecting the dense J: the same plans to round-off (measured along the 126-step transient of the flying
    wing at q11(0) = 2: 7.5e-14 of their peak; median step 152 → 23 ms)."""
    S_C = perturbation.outputs_matrix()
    full_state = np.eye(perturbation.size)
    if kind == "projected":
        fused = FusedPerturbation.of(perturbation)
        rhs, projected, directional = perturbation.rhs, None, None
        if fused is not None:  # the fused RHS and the directional projected Jacobian (same model to round-off)
            rhs, projected = fused.rhs, fused.projected(rom.R, rom.R_pinv)
            directional = lambda q, u, dq, du: fused.tangent(q, u, dq[None], du[None])[0]  # noqa: E731
        mpc = ProjectedRTIMPC(rhs, lambda q, u: perturbation_jacobian(perturbation, q, u), rom.R,
                              rom.R_pinv, S_C, weights, H, dt, jacobians=jacobians, stride=stride,
                              reuse_tolerance=reuse_tolerance or 0.0, projected_jacobian=projected,
                              directional=directional)
        return mpc, full_state, S_C
    if kind == "full":
        fused = FusedPerturbation.of(perturbation)
        rhs = FullOrderModel.of(perturbation).rhs if fused is None else fused.rhs
        return RealTimeIterationMPC(rhs, lambda q, u: perturbation_jacobian(perturbation, q, u), S_C, weights,
                                    H, dt, method, RTI_REUSE_TOLERANCE if reuse_tolerance is None else reuse_tolerance,
                                    max_linearisations), full_state, S_C
    if kind == "rom":
        return RealTimeIterationMPC(rom.rhs, lambda s, u: (rom.jacobian(s, u), rom.input_matrix(s)), rom.C_r,
                                    weights, H, dt), rom.R, rom.C_r
    raise ValueError(f"rti_model must be one of {RTI_MODELS}, got {kind!r}")
