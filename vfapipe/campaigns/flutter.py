"""Linear stability of a clamped wing vs flight speed: flutter and divergence (THEORY §11 items 9–10).

The state matrix A(V) is the Jacobian of the full-order aeroelastic right-hand side (q1, q2, lambda)
about either
  * the undeformed, unloaded state ("undeformed"): A(V) is then exactly quadratic in V and three
    Jacobians give the whole sweep; or
  * the nonlinear static aeroelastic equilibrium at each speed under the config's loads and gravity
    ("static"): unknowns (q2, lambda) at q1 = 0, solved by Newton from the previous speed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from vfapipe.aero.model import AeroelasticSystem
from vfapipe.aero.stability import FlutterResult, flutter_search, jacobian, quadratic_in_speed
from vfapipe.errors import NumericalFailure
from vfapipe.structure.solvers import newton

About = Literal["undeformed", "static"]


@dataclass
class FlutterSweep:
    result: FlutterResult
    about: str
    tip_deflection_m: dict[float, float]


def _no_inputs(system: AeroelasticSystem) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(len(system.flap_names)), np.zeros(system.engines.n_engines)


def static_aeroelastic_state(
    system: AeroelasticSystem, start: np.ndarray | None = None, tol: float = 1e-9
) -> np.ndarray:
    """Static aeroelastic equilibrium of a clamped wing at its flight speed (q1 = 0; q2, lambda unknown)."""
    flaps, thrust = _no_inputs(system)
    lay = system.structure.layout
    n_el, lag = lay.n_elastic, system.lag

    def state(x: np.ndarray) -> np.ndarray:
        return system.initial_state(q2=x[:n_el], lam=x[n_el:])

    def residual(x: np.ndarray) -> np.ndarray:
        rate = system.rhs(state(x), flaps, thrust)
        return np.concatenate([rate[lay.q1], rate[lag]])

    x0 = np.zeros(n_el + system.strips.n_lag * system.strips.n_strips) if start is None else start
    result = newton(residual, x0, tol=tol, max_iterations=40)
    if not result.converged:
        raise NumericalFailure(
            f"no static aeroelastic equilibrium at {system.flight_speed:g} m/s (max|R| = {result.residual:.2e}): "
            "the wing may be beyond divergence"
        )
    return state(result.x)


def state_matrix_about(
    system: AeroelasticSystem, about: About
) -> tuple[Callable[[float], np.ndarray], dict[float, float], Callable[[float], np.ndarray]]:
    """(A(V), tip deflections by speed, equilibrium state at V) for a clamped wing."""
    flaps, thrust = _no_inputs(system)
    tips: dict[float, float] = {}
    states: dict[float, np.ndarray] = {}

    def equilibrium(speed: float) -> np.ndarray:
        if about == "undeformed":
            return system.initial_state()
        if speed not in states:
            moving = system.with_speed(speed)
            previous = [v for v in states if v < speed]
            start = None
            if previous:
                y = states[max(previous)]
                lay = system.structure.layout
                start = np.concatenate([y[lay.q2], y[system.lag]])
            states[speed] = static_aeroelastic_state(moving, start)
            structure = system.structure
            _, q2, t0, r0 = structure.split(states[speed][: system.n_structural])
            positions = structure.shape(q2, t0, r0).positions
            tips[speed] = float(positions[-1, 2] - positions[0, 2])
        return states[speed]

    def A_at(speed: float) -> np.ndarray:
        moving = system.with_speed(speed)
        return jacobian(lambda y: moving.rhs(y, flaps, thrust), equilibrium(speed), h=1e-6)

    if about == "undeformed":
        return quadratic_in_speed(A_at), tips, equilibrium
    return A_at, tips, equilibrium


def flutter_sweep(system: AeroelasticSystem, speeds: np.ndarray, about: About = "undeformed") -> FlutterSweep:
    """Flutter and divergence speeds over ``speeds`` (ascending) [m/s]."""
    if system.structure.free:
        raise NumericalFailure("a flutter sweep needs a clamped wing (free aircraft: sweep payload or speed)")
    A_at, tips, _ = state_matrix_about(system, about)
    result = flutter_search(A_at, speeds)
    return FlutterSweep(result, about, tips)
