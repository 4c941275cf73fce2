"""Static (Newton + load stepping) and dynamic (solve_ivp / fixed-step RK4) solvers.

Static equilibrium of a clamped structure (THEORY §11 item 7): with q1 = 0 the q2-equations
are satisfied identically and the q1-equations reduce to

    R(q2) = omega q2 - Gamma2 q2 q2 + eta_g(q2) + eta_dead(q2) + eta_follower = 0,

solved by Newton's method on all unknowns with the closed-form Jacobian (or finite differences), continuation in
the load factor (steps halve on failure) and a logged residual history.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.integrate

from vfapipe.errors import NumericalFailure
from vfapipe.structure.dynamics import StructuralSystem
from vfapipe.structure.exponential import (
    Linearisation,
    finite_difference_rhs_jacobian,
    integrate_exponential,
    integrate_modal_exponential,
)
from vfapipe.structure.static import StaticOperators

Log = Callable[[str], None]


@dataclass
class NewtonResult:
    x: np.ndarray
    converged: bool
    iterations: int
    residual: float
    history: list[float] = field(default_factory=list)


def finite_difference_jacobian(residual: Callable[[np.ndarray], np.ndarray], x: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """Forward-difference Jacobian with steps scaled to |x| (one residual call per unknown)."""
    h = 1e-7 * np.maximum(1.0, np.abs(x))
    jac = np.empty((r0.size, x.size))
    for k in range(x.size):
        xk = x.copy()
        xk[k] += h[k]
        jac[:, k] = (residual(xk) - r0) / h[k]
    return jac


def _newton_step(jac: np.ndarray, r: np.ndarray) -> np.ndarray:
    """-J⁺ r: LU solve for a square, regular J; least squares otherwise (redundant or extra rows)."""
    if jac.shape[0] == jac.shape[1]:
        try:
            step = np.linalg.solve(jac, -r)
            if np.all(np.isfinite(step)):
                return step
        except np.linalg.LinAlgError:
            pass
    return np.linalg.lstsq(jac, -r, rcond=None)[0]


def newton(
    residual: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    tol: float = 1e-10,
    max_iterations: int = 30,
    scale: float = 1.0,
    jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    log: Log | None = None,
) -> NewtonResult:
    """Newton's method with a backtracking line search on |R|; least-squares steps (handles redundant rows).

    Converged when max|R| <= tol * scale.
    """
    x = np.array(x0, dtype=float)
    r = residual(x)
    norm = float(np.max(np.abs(r)))
    history = [norm]
    for it in range(1, max_iterations + 1):
        if norm <= tol * scale:
            return NewtonResult(x, True, it - 1, norm, history)
        jac = jacobian(x, r) if jacobian is not None else finite_difference_jacobian(residual, x, r)
        step = _newton_step(jac, r)
        alpha = 1.0
        while True:
            x_new = x + alpha * step
            r_new = residual(x_new)
            norm_new = float(np.max(np.abs(r_new)))
            if np.isfinite(norm_new) and (norm_new < norm or alpha < 1e-3):
                break
            alpha *= 0.5
        x, r, norm = x_new, r_new, norm_new
        history.append(norm)
        if log is not None:
            log(f"  newton {it:2d}: |R|max = {norm:.3e} (step {alpha:g})")
        if not np.isfinite(norm):
            break
    return NewtonResult(x, norm <= tol * scale, len(history) - 1, norm, history)


@dataclass
class StaticSolution:
    q2: np.ndarray
    converged: bool
    iterations: int
    residual: float
    load_steps: list[float]
    history: list[float]


def static_residual(system: StructuralSystem, load_factor: float) -> Callable[[np.ndarray], np.ndarray]:
    """R(q2): the elastic q1-rows of the right-hand side at q1 = 0."""
    return static_problem(system, load_factor)[0]


def static_problem(
    system: StructuralSystem, load_factor: float, operators: StaticOperators | None = None
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray, np.ndarray], np.ndarray]]:
    """(R(q2), ∂R/∂q2 in closed form with Newton's signature (q2, R)), R the elastic q1-rows of the right-hand
    side at q1 = 0 (:class:`~vfapipe.structure.static.StaticOperators`, built once per system and handed in by
    the load steps). The Jacobian reuses the deformed frames of the last residual call at the same q2."""
    ops = StaticOperators.of(system) if operators is None else operators
    last: dict[str, np.ndarray | None] = {}

    def residual(q2: np.ndarray) -> np.ndarray:
        q2 = np.array(q2, dtype=float)
        value, last["frames"] = ops.residual(q2, load_factor)
        last["q2"] = q2
        return value

    def jacobian(q2: np.ndarray, _residual: np.ndarray) -> np.ndarray:
        same = last.get("q2") is not None and np.array_equal(last["q2"], q2)
        return ops.tangent(q2, load_factor, last["frames"] if same else None)

    return residual, jacobian


def solve_static(
    system: StructuralSystem,
    load_steps: int = 10,
    tol: float = 1e-10,
    max_iterations: int = 30,
    q2_start: np.ndarray | None = None,
    log: Log | None = None,
    jacobian: str = "analytic",
) -> StaticSolution:
    """Nonlinear static solution of a clamped structure under its configured loads and gravity.

    ``jacobian``: 'analytic' (closed form, :func:`static_problem`) or 'finite_difference' (forward differences).
    """
    if system.free:
        raise NumericalFailure("a static solution needs a clamped structure (use `vfa trim` for a free aircraft)")
    q2 = np.zeros(system.layout.n_elastic) if q2_start is None else np.array(q2_start, float)
    operators = StaticOperators.of(system)
    full = static_problem(system, 1.0, operators)[0](np.zeros_like(q2))
    scale = max(1.0, float(np.max(np.abs(full))))
    factor, step = 0.0, 1.0 / max(1, load_steps)
    done, history, iterations = [], [], 0
    while factor < 1.0 - 1e-12:
        target = min(1.0, factor + step)
        residual, exact = static_problem(system, target, operators)
        result = newton(
            residual, q2, tol=tol, max_iterations=max_iterations, scale=scale,
            jacobian=exact if jacobian == "analytic" else None, log=log,
        )
        iterations += result.iterations
        history.extend(result.history)
        if result.converged:
            q2, factor = result.x, target
            done.append(target)
            if log is not None:
                log(f"load factor {target:.4f}: converged in {result.iterations} iterations")
        else:
            step *= 0.5
            if log is not None:
                log(f"load factor {target:.4f}: no convergence (|R| = {result.residual:.3e}); halving the step")
            if step < 1e-4:
                return StaticSolution(q2, False, iterations, result.residual, done, history)
    final = float(np.max(np.abs(static_problem(system, 1.0, operators)[0](q2))))
    return StaticSolution(q2, True, iterations, final, done, history)


@dataclass
class TimeHistory:
    t: np.ndarray  # (T,)
    y: np.ndarray  # (T, n_state)
    success: bool
    message: str
    n_rhs: int
    y_end: np.ndarray | None = None  # (n_state,) state where the run stopped (also when it stopped before t_eval)
    t_end: float | None = None  # time of y_end [s]


def integrate(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    y0: np.ndarray,
    t_end: float,
    t_eval: np.ndarray | None,
    method: str = "DOP853",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_step: float | None = None,
    fixed_step: float = 1e-3,
    divergence_limit: float = 1e8,
    jacobian: Callable[[np.ndarray], np.ndarray] | Linearisation | None = None,
    modal: tuple[np.ndarray, int] | None = None,
) -> TimeHistory:
    """Integrate dy/dt = rhs(t, y); samples at ``t_eval`` (every step if None).

    ``method`` is a scipy ``solve_ivp`` method (DOP853: an explicit 8th-order pair, efficient at the tight
    tolerances energy conservation needs, but limited to millisecond steps by lightly damped high modes),
    "exponential" (:mod:`vfapipe.structure.exponential`: ETDRK4 with the linear part J y propagated exactly;
    ``jacobian`` is J's callable y -> (n, n) or a reusable :class:`Linearisation`, by default finite differences
    of ``rhs`` at y0; with ``modal`` = (omega (N,), n_rigid) and no ``jacobian``, a structural state [q1 | q2 |
    ...] whose linear part is the exact modal one, :func:`~vfapipe.structure.exponential.integrate_modal_exponential`)
    or "rk4" (classical fixed step ``fixed_step``). A state whose norm exceeds
    ``divergence_limit`` stops the run with success=False and message "diverged": a divergent simulation is a
    result, not a crash. A run that stops early returns the samples reached; ``y_end`` / ``t_end`` always hold
    the state where it stopped.
    """
    counter = [0]

    def counted(t, y):
        counter[0] += 1
        return rhs(t, y)

    if method == "auto":  # the config's `auto` outside the plant (see integrate_with)
        method = "DOP853"
    if method == "exponential" and modal is not None and jacobian is None:
        run = integrate_modal_exponential(rhs, y0, t_end, t_eval, modal[0], modal[1], rtol=rtol, atol=atol,
                                          max_step=max_step, divergence_limit=divergence_limit)
        return TimeHistory(run.t, run.y, run.success, run.message, run.n_rhs, run.y_end, run.t_end)
    if method == "exponential":
        if not isinstance(jacobian, Linearisation):
            jacobian = Linearisation(jacobian or (lambda y: finite_difference_rhs_jacobian(rhs, y)))
        run = integrate_exponential(
            rhs, y0, t_end, t_eval, jacobian, rtol=rtol, atol=atol, max_step=max_step,
            divergence_limit=divergence_limit,
        )
        return TimeHistory(run.t, run.y, run.success, run.message, run.n_rhs, run.y_end, run.t_end)

    if method == "rk4":
        n_steps = int(np.ceil(t_end / fixed_step))
        dt = t_end / n_steps
        ts = np.linspace(0.0, t_end, n_steps + 1)
        y = np.array(y0, float)
        out = [y.copy()]
        ok, message = True, "completed"
        for k in range(n_steps):
            t = ts[k]
            k1 = counted(t, y)
            k2 = counted(t + dt / 2, y + dt / 2 * k1)
            k3 = counted(t + dt / 2, y + dt / 2 * k2)
            k4 = counted(t + dt, y + dt * k3)
            y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            out.append(y.copy())
            if not np.all(np.isfinite(y)) or np.max(np.abs(y)) > divergence_limit:
                ok, message = False, "diverged"
                break
        traj = np.array(out)
        if t_eval is None:
            return TimeHistory(ts[: len(traj)], traj, ok, message, counter[0], traj[-1], float(ts[len(traj) - 1]))
        reached = np.asarray(t_eval)[np.asarray(t_eval) <= ts[len(traj) - 1] + 1e-12]
        idx = np.clip(np.searchsorted(ts[: len(traj)], reached), 0, len(traj) - 1)
        return TimeHistory(ts[idx], traj[idx], ok, message, counter[0], traj[-1], float(ts[len(traj) - 1]))

    return _integrate_scipy(counted, y0, t_end, t_eval, method, rtol, atol, max_step, divergence_limit, counter)


def _integrate_scipy(counted, y0, t_end, t_eval, method, rtol, atol, max_step, divergence_limit, counter
                     ) -> TimeHistory:
    """The scipy ``OdeSolver`` stepped by hand (as ``solve_ivp`` does, dense output only on steps holding output
    times) so that a run stopping early — divergence (max|y| > ``divergence_limit`` after a step) or a step-size
    failure — still returns its samples and the state where it stopped."""
    solver_class = getattr(scipy.integrate, method)  # the public OdeSolver classes: DOP853, RK45, Radau, ...
    solver = solver_class(counted, 0.0, np.array(y0, float), t_end, rtol=rtol, atol=atol,
                          max_step=np.inf if max_step is None else max_step)
    times = None if t_eval is None else np.sort(np.asarray(t_eval, float))
    ts: list[float] = [0.0] if times is None else list(times[times <= 0.0])
    ys: list[np.ndarray] = [solver.y.copy() for _ in ts]
    next_index = len(ts)
    message = "completed"
    while solver.status == "running":
        failure = solver.step()
        if solver.status == "failed":
            message = failure or "step failed"
            break
        if not np.all(np.isfinite(solver.y)) or np.max(np.abs(solver.y)) > divergence_limit:
            message = "diverged"
            break
        if times is None:
            ts.append(solver.t)
            ys.append(solver.y.copy())
            continue
        stop = np.searchsorted(times, solver.t, side="right")
        if stop > next_index:
            dense = solver.dense_output()
            ts.extend(times[next_index:stop])
            ys.extend(np.atleast_2d(dense(times[next_index:stop]).T))
            next_index = stop
    y = np.array(ys).reshape(-1, np.size(y0))
    return TimeHistory(np.array(ts), y, message == "completed", message, counter[0], solver.y.copy(), solver.t)


DEFAULT_TOLERANCES = {"exponential": (1e-3, 1e-5)}
"""(rtol, atol) of a method when the config leaves them None (scipy methods: (1e-8, 1e-10)); the exponential
method's estimate is that of its second-order companion (docs/studies/plant_integrator.md)."""


def integrate_with(
    settings,
    rhs: Callable[[float, np.ndarray], np.ndarray],
    y0: np.ndarray,
    t_end: float,
    t_eval: np.ndarray | None,
    jacobian: Callable[[np.ndarray], np.ndarray] | Linearisation | None = None,
    auto: str = "DOP853",
    modal: tuple[np.ndarray, int] | None = None,
) -> TimeHistory:
    """:func:`integrate` with the method and tolerances of an :class:`~vfapipe.config.schema.IntegratorConfig`
    (``jacobian``: the linear part of the "exponential" method, see :func:`integrate`; ``auto``: the method that
    ``method: auto`` stands for at this call — "exponential" for the aeroelastic plant)."""
    method = auto if settings.method == "auto" else settings.method
    default_rtol, default_atol = DEFAULT_TOLERANCES.get(method, (1e-8, 1e-10))
    return integrate(
        rhs,
        y0,
        t_end,
        t_eval,
        method=method,
        rtol=default_rtol if settings.rtol is None else settings.rtol,
        atol=default_atol if settings.atol is None else settings.atol,
        max_step=settings.max_step_s,
        fixed_step=settings.fixed_step_s,
        jacobian=jacobian,
        modal=modal,
    )
