"""Structural cases run from a config: nonlinear static solution and free vibration.

Outputs are reported at every *named* node: displacement r_n - X_n (inertial axes, which for a
clamped structure are the config axes) and the rotation vector of T_n C_n^T (the rotation
taking the undeformed node frame to the deformed one, inertial components, right-hand rule).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vfapipe.config.errors import ConfigError
from vfapipe.config.schema import ModelConfig
from vfapipe.io.artefacts import Dataset
from vfapipe.structure.dynamics import PointLoads, StructuralSystem, build_structural_system
from vfapipe.structure.model import StructuralModel
from vfapipe.structure.rotations import log_so3
from vfapipe.structure.solvers import StaticSolution, TimeHistory, integrate_with, solve_static

Log = Callable[[str], None]


def system_from_config(cfg: ModelConfig, model: StructuralModel) -> StructuralSystem:
    return build_structural_system(model.mesh, model.modes, cfg.flight.gravity, PointLoads.from_config(cfg, model.mesh))


def named_node_response(
    system: StructuralSystem, model: StructuralModel, y: np.ndarray
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """({name: displacement [m]}, {name: rotation vector [rad]}) at the named nodes."""
    displacement, frames = system.nodal_displacements(y, model.mesh.node_xyz)
    rotation = log_so3(frames @ np.swapaxes(model.mesh.node_frame, -1, -2))
    names = sorted(model.mesh.node_names.items(), key=lambda kv: kv[1])
    return (
        {name: displacement[i].tolist() for name, i in names},
        {name: rotation[i].tolist() for name, i in names},
    )


@dataclass
class StaticCase:
    solution: StaticSolution
    state: np.ndarray
    displacements: dict[str, list[float]]
    rotations: dict[str, list[float]]
    positions: np.ndarray


def run_static(cfg: ModelConfig, model: StructuralModel, log: Log | None = None) -> StaticCase:
    """Nonlinear static solution under the configured point loads and gravity (clamped structures)."""
    if not model.mesh.clamped:
        raise ConfigError(
            "structure.boundary.kind",
            "`vfa static` needs a clamped structure",
            "use `vfa trim` for a free-flying aircraft, or set structure.boundary.kind=clamped",
        )
    system = system_from_config(cfg, model)
    solution = solve_static(
        system,
        load_steps=cfg.static.load_steps,
        tol=cfg.static.tolerance,
        max_iterations=cfg.static.max_iterations,
        log=log,
        jacobian=cfg.static.jacobian,
    )
    y = system.initial_state(q2=solution.q2)
    displacements, rotations = named_node_response(system, model, y)
    positions = system.shape(solution.q2, np.eye(3), system.root_position).positions
    return StaticCase(solution, y, displacements, rotations, positions)


def static_warnings(cfg: ModelConfig, model: StructuralModel, case: StaticCase) -> list[str]:
    """Mode-count and load-path warnings of a static solution (:mod:`vfapipe.structure.convergence`)."""
    from vfapipe.structure.convergence import solution_warnings, structural_load_path

    system = system_from_config(cfg, model)
    check = structural_load_path(model, system, case.solution.q2, np.eye(3), system.root_position)
    return solution_warnings(cfg.modes.n_modes, model, check)


def static_datasets(case: StaticCase) -> dict[str, Dataset]:
    return {
        "q2": Dataset(case.solution.q2, "sqrt(kg) m/s", "(N_el,) force-mode amplitudes at equilibrium"),
        "node_positions": Dataset(case.positions, "m", "(Nn, 3) deformed node positions, inertial axes"),
        "residual_history": Dataset(np.array(case.solution.history), "", "max|R| after each Newton iteration"),
        "load_steps": Dataset(np.array(case.solution.load_steps), "", "converged load factors"),
    }


@dataclass
class VibrationCase:
    history: TimeHistory
    energy: np.ndarray
    tip_names: list[str]
    node_displacements: np.ndarray  # (T, n_named, 3)


def _modal_vector(values: dict[int, float], size: int, offset: int, path: str) -> np.ndarray:
    out = np.zeros(size)
    for mode, value in values.items():
        index = mode - 1 - offset
        if not 0 <= index < size:
            raise ConfigError(path, f"mode number {mode} is out of range", f"use {offset + 1}..{offset + size}")
        out[index] = value
    return out


def run_vibration(cfg: ModelConfig, model: StructuralModel, log: Log | None = None) -> VibrationCase:
    """Undamped free vibration from the configured initial modal amplitudes (or released from static)."""
    system = system_from_config(cfg, model)
    lay = system.layout
    vib = cfg.vibration
    q1 = _modal_vector(vib.initial_q1, lay.n_modes, 0, "vibration.initial_q1")
    q2 = _modal_vector(vib.initial_q2, lay.n_elastic, system.basis.n_rigid, "vibration.initial_q2")
    if vib.release_from_static:
        q2 = q2 + run_static(cfg, model, log).solution.q2
    y0 = system.initial_state(q1=q1, q2=q2)
    load = 0.0 if vib.release_from_static else 1.0
    t_eval = np.arange(0.0, vib.duration_s + 0.5 * vib.output_dt_s, vib.output_dt_s)
    t_eval = t_eval[t_eval <= vib.duration_s]
    rhs = _rhs_with_load_histories(cfg, model, system, load)
    history = integrate_with(cfg.integrator, rhs, y0, vib.duration_s, t_eval)
    energy = np.array([system.energy(y) for y in history.y])
    names = sorted(model.mesh.node_names, key=model.mesh.node_names.get)
    idx = np.array([model.mesh.node_names[n] for n in names])
    disp = np.array([system.nodal_displacements(y, model.mesh.node_xyz)[0][idx] for y in history.y])
    return VibrationCase(history, energy, names, disp)


def _rhs_with_load_histories(cfg: ModelConfig, model: StructuralModel, system: StructuralSystem, load: float):
    """rhs(t, y): constant loads scaled by ``load``; loads with a time history (vfapipe.structure.load_history)
    enter as F(t) = f(t) F through the external term."""
    from dataclasses import replace

    from vfapipe.structure.load_history import has_time_histories, scaled_each, split_point_loads

    if not has_time_histories(cfg):
        return lambda t, y: system.rhs(y, load_factor=load)
    constant, varying, factors = split_point_loads(cfg, model.mesh)
    steady = replace(system, loads=constant)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        def external(q1, q2, shape):
            return steady.point_load_forces(shape.frames, scaled_each(varying, factors(t)))

        return steady.rhs(y, load_factor=load, external=external)

    return rhs


def vibration_datasets(case: VibrationCase, system_layout) -> dict[str, Dataset]:
    h = case.history
    return {
        "t": Dataset(h.t, "s", "(T,) output times"),
        "q1": Dataset(h.y[:, system_layout.q1], "sqrt(kg) m/s", "(T, N) velocity-mode amplitudes"),
        "q2": Dataset(h.y[:, system_layout.q2], "sqrt(kg) m/s", "(T, N_el) force-mode amplitudes"),
        "energy": Dataset(case.energy, "J", "(T,) kinetic + strain energy"),
        "named_node_displacements": Dataset(case.node_displacements, "m", "(T, n_named, 3) inertial axes"),
    }
