"""Open-loop simulation of the full-order nonlinear model about a trim (seed Section IV.B)."""

from __future__ import annotations

import weakref
from collections.abc import Callable

import numpy as np

from vfapipe.aero.model import AeroelasticSystem
from vfapipe.config.schema import IntegratorConfig
from vfapipe.structure.exponential import Linearisation
from vfapipe.structure.solvers import TimeHistory, integrate_with
from vfapipe.trim.state import TrimState

InputHistory = Callable[[float], np.ndarray]  # t -> u (n_inputs,), increments w.r.t. trim (Table 2 units)


def smooth_pulse(amplitude: float, start: float = 1.0, duration: float = 4.0) -> Callable[[float], float]:
    """1-cos pulse of peak ``amplitude`` from ``start`` to ``start + duration`` (seed Fig. 6 stand-in, [U14])."""

    def value(t: float) -> float:
        if start <= t <= start + duration:
            return 0.5 * amplitude * (1.0 - np.cos(2.0 * np.pi * (t - start) / duration))
        return 0.0

    return value


PLANT_METHOD = "exponential"
"""What `integrator.method: auto` means for the full aeroelastic plant (measurements: docs/studies/plant_integrator.md)."""


def plant_jacobian(system: AeroelasticSystem, flaps: np.ndarray, thrust: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """y (n,) -> ∂f/∂y (n, n) of the full-order model at fixed inputs: the linear part of the "exponential" plant
    integrator: the system's closed-form Jacobian (:meth:`AeroelasticSystem.jacobian`, still air)."""
    return lambda y: system.jacobian(y, flaps, thrust)


_TRIM_LINEARISATIONS: dict[int, tuple[weakref.ref, bytes, Linearisation]] = {}
"""Per process: id(system) -> (a weak reference to the system, the trim it was taken at, its Linearisation at
trim); an entry goes with its system."""


def plant_linearisation(system: AeroelasticSystem, trim: TrimState, refresh: bool = True) -> Linearisation:
    """Reusable linear part for the plant integrator (:class:`~vfapipe.structure.exponential.Linearisation`):
    J at the trim state with the trim inputs, evaluated once per process and system; each call returns a fresh
    Linearisation sharing that J and its cached step matrices (:meth:`Linearisation.shared`), so that the runs of
    a sweep worker compute the φ-matrices once. The step-size control measures the modal coordinates (q1, q2) as
    one group (:func:`~vfapipe.structure.exponential.error_scale`). ``refresh`` False: J is never re-evaluated
    (the closed loop, which returns to trim; docs/studies/plant_integrator.md §7), else the refresh rules of
    :func:`~vfapipe.structure.exponential.integrate_exponential`. A plant without a trim state (a duck-typed
    system) gets its own J at the first integrated state."""
    layout = getattr(getattr(system, "structure", None), "layout", None)
    groups = () if layout is None else (slice(layout.q1.start, layout.q2.stop),)
    if getattr(trim, "state", None) is None:  # a plant without a trim state: J at the first integrated state
        linearisation = Linearisation(plant_jacobian(system, trim.flaps, trim.thrust), error_groups=groups)
    else:
        key = b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in (trim.state, trim.flaps, trim.thrust))
        cached = _TRIM_LINEARISATIONS.get(id(system))
        if cached is None or cached[0]() is not system or cached[1] != key:
            held = weakref.ref(system)  # the cache must not keep the system alive
            flaps, thrust = np.array(trim.flaps, dtype=float), np.array(trim.thrust, dtype=float)
            base = Linearisation(lambda y: held().jacobian(y, flaps, thrust), error_groups=groups)
            base.ensure(np.asarray(trim.state, dtype=float))
            _TRIM_LINEARISATIONS[id(system)] = cached = (weakref.ref(system), key, base)
            weakref.finalize(system, _TRIM_LINEARISATIONS.pop, id(system), None)  # drop J and its matrices with it
        linearisation = cached[2].shared()
    if not refresh:
        linearisation.refresh_levels = linearisation.refresh_level = None
    return linearisation


def simulate_full(
    system: AeroelasticSystem,
    trim: TrimState,
    g_delta: np.ndarray,
    g_thrust: np.ndarray,
    inputs: InputHistory,
    t_end: float,
    t_eval: np.ndarray,
    y0: np.ndarray | None = None,
    integrator: IntegratorConfig | None = None,
) -> TimeHistory:
    """Integrate the full nonlinear model with flaps = trim + G_delta u(t), thrust = trim + G_thrust u(t)."""
    settings = integrator or IntegratorConfig()

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        u = inputs(t)
        return system.rhs(y, trim.flaps + g_delta @ u, trim.thrust + g_thrust @ u)

    return integrate_with(settings, rhs, trim.state.copy() if y0 is None else y0, t_end, t_eval,
                          jacobian=plant_linearisation(system, trim), auto=PLANT_METHOD)
