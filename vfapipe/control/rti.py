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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfapipe.control.internal_models import affine_zoh
from vfapipe.control.mpc import MPCWeights, riccati_factor

FloatArray = NDArray[np.float64]


class RealTimeIterationMPC:
    """MPC of eq. (21) on ẋ = ``rhs(x, u)`` linearised along the predicted trajectory (module docstring).

    ``jacobian(x, u) -> (J (n_x, n_x), G (n_x, n_u))``; ``C`` (n_y, n_x); Δt ``dt``; horizon ``H``. Same
    interface as :class:`~vfapipe.control.mpc.RelinearisingMPC`: :meth:`step`, :meth:`reset`, ``u_prev``,
    ``last_plan`` (H, n_u), ``last_prediction`` (H, n_x), ``bounds_active`` (always False: no bounds).
    """

    def __init__(
        self,
        rhs: Callable[[FloatArray, FloatArray], FloatArray],
        jacobian: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]],
        C: ArrayLike,
        weights: MPCWeights,
        H: int,
        dt: float,
    ) -> None:
        self.rhs, self.jacobian = rhs, jacobian
        self.C = np.asarray(C, dtype=float)
        self.weights, self.horizon, self.dt = weights, H, dt
        self.bounds_active = False
        self.reset()

    def reset(self) -> None:
        self.u_prev = np.zeros(self.weights.n_inputs)
        self.last_plan: FloatArray | None = None
        self.last_prediction: FloatArray | None = None

    def linearise_along(self, s_T: FloatArray, nominal_inputs: FloatArray) -> tuple[FloatArray, ...]:
        """(A (H, n_x, n_x), B (H, n_x, n_u), c (H, n_x), nominal states x̄_1..x̄_H (H, n_x)) along the nominal
        trajectory from s_T under ``nominal_inputs`` (H, n_u)."""
        H, n_x, n_u = self.horizon, s_T.size, nominal_inputs.shape[1]
        A, B, c, states = np.empty((H, n_x, n_x)), np.empty((H, n_x, n_u)), np.empty((H, n_x)), np.empty((H, n_x))
        x = s_T
        for i, u in enumerate(nominal_inputs):
            J, G = self.jacobian(x, u)
            A[i], B[i], c[i] = affine_zoh(J, G, self.rhs(x, u) - J @ x - G @ u, self.dt)
            x = states[i] = A[i] @ x + B[i] @ u + c[i]
        return A, B, c, states

    def step(self, s_T: ArrayLike, Y_ref: ArrayLike | None = None, U_ref: ArrayLike | None = None) -> FloatArray:
        """Applied input u_T (n_u,) for the state s_T (n_x,); references as in
        :meth:`~vfapipe.control.mpc.CondensedMPC.solve`."""
        s_T = np.asarray(s_T, dtype=float)
        n_u = self.weights.n_inputs
        if self.last_plan is None:
            nominal = np.zeros((self.horizon, n_u))
        else:
            nominal = np.vstack([self.last_plan[1:], self.last_plan[-1:]])
        A, B, c, _ = self.linearise_along(s_T, nominal)
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(c))):
            raise np.linalg.LinAlgError("the nominal trajectory of the internal model is not finite")
        factor = riccati_factor(A, B, self.C, self.weights, self.horizon)
        self.last_plan, self.last_prediction = factor.solve(s_T, Y_ref, U_ref, self.u_prev, c)
        self.u_prev = self.last_plan[0].copy()
        return self.u_prev.copy()
