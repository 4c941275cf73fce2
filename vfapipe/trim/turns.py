"""Steady coordinated climbing turns: the trim library of the trajectory-tracking guidance (seed Section IV.C.3;
THEORY §9.4–9.5).

A steady turn at horizontal turn rate ω_T [rad/s] (positive counter-clockwise seen from above, a left turn,
as in :mod:`vfapipe.control.guidance`) and climb rate v_T [m/s] is an equilibrium of eq. (2) in the rotating body
frame: q1, q2, λ are constant, the attitude rotates about the inertial vertical, T0(t) = R3(ω_T t) T0(0), so
gravity in body axes T0ᵀ g is constant. Unknowns (THEORY §9.5), z = (q1 (N), q2 (N_el), λ (2 Ns), ψ1, ψ2, u4):

* the attitude T0 = R2(ψ2) R1(ψ1) (ψ3 = 0: the heading is arbitrary), ψ1 pitch about x, ψ2 roll about the
  inertial forward axis y (right wing down > 0, the sense of Table 3's ψ2 and ω2);
* u4 = increments w.r.t. the level trim of the four input channels ``turns.channels`` (default δ_s, δ_a, F_s,
  F_a of Table 2; δ_d = F_d = 0).

Equations (2N + 2Ns = N + N_el + 2Ns + 6 of them, square):

    dq1/dt = 0, dq2/dt = 0, dλ/dt = 0,   ω0 = T0ᵀ (0, 0, ω_T),   i3ᵀ T0 v0 = v_T,   |v0| = V∞,   v0,1 = 0

(v0, ω0: velocity and angular velocity of the reference node in its own frame; v0,1 = 0 is the coordinated
turn, no sideslip at the centre). With ψ3 = 0 and v0,1 = 0 the inertial velocity lies in the vertical plane
x = 0, so ψ2 is the bank angle about the flight direction. The level point (0, 0) is the level trim
(:mod:`vfapipe.trim.solver`) with ψ1 = θ, ψ2 = 0, u4 = 0.

Solution: Newton's method with a finite-difference Jacobian (the level trim's machinery), by continuation over
the (ω_T, v_T) grid from the level trim: along v_T = 0 outwards in ω_T, then along every ω_T column outwards in
v_T, each point starting from the linear extrapolation of its two predecessors. A point whose Newton
solve fails is retried by bisecting the continuation step (:func:`continued_solve`); a point that still does not
converge keeps converged = False (its arrays are NaN), is never used by the interpolation, and the rest of its
continuation ray is not attempted (reported as not converged).

References for the MPC (eq. (21a)) are increments w.r.t. the level trim: y_ref = S_C q_turn (Table 3, with
q_turn = ``PerturbationModel.from_full`` of the turn state and ψ3 := 0) and u_ref (Table 2, six channels).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from vfapipe.config.errors import ConfigError
from vfapipe.structure.rotations import matrix_from_euler_zyx, matrix_to_quat
from vfapipe.structure.solvers import finite_difference_jacobian
from vfapipe.trim.perturbation import PerturbationModel
from vfapipe.trim.solver import steady_rate_jacobian

FloatArray = NDArray[np.float64]
Log = Callable[[str], None]

E_UP = np.array([0.0, 0.0, 1.0])
E1 = np.array([1.0, 0.0, 0.0])
PSI3 = 2  # index of the heading in ψ


def turn_attitude(psi1: float, psi2: float) -> FloatArray:
    """T0 = R2(ψ2) R1(ψ1) (3, 3), body -> inertial (THEORY §9.5; ψ3 = 0)."""
    return matrix_from_euler_zyx(np.array([psi1, psi2, 0.0]))


@dataclass(frozen=True, eq=False)
class TurnProblem:
    """Residual of a steady climbing turn relative to the level trim of ``perturbation`` (module docstring).

    ``channels`` (4,) indices of the unknown input channels in ``perturbation.input_names``; ``speed`` V∞ [m/s].
    """

    perturbation: PerturbationModel
    channels: tuple[int, ...]
    speed: float

    @property
    def n_q1(self) -> int:
        return self.perturbation.n_q1

    @property
    def n_states(self) -> int:
        """N + N_el + 2 Ns (the q1, q2, λ blocks of z)."""
        return self.perturbation.lag.stop

    @property
    def size(self) -> int:
        return self.n_states + 2 + len(self.channels)

    def split(self, z: FloatArray) -> tuple[FloatArray, float, float, FloatArray]:
        """(q1 | q2 | λ blocks (n_states,), ψ1, ψ2, channel increments (4,))."""
        n = self.n_states
        return z[:n], float(z[n]), float(z[n + 1]), z[n + 2 :]

    def inputs(self, z: FloatArray) -> FloatArray:
        """Six channel increments u (Table 2 order) of z; the channels not in ``channels`` are zero."""
        u = np.zeros(self.perturbation.n_inputs)
        u[list(self.channels)] = self.split(z)[3]
        return u

    def state(self, z: FloatArray) -> FloatArray:
        """Full aeroelastic state (size,) of z at the trim r0."""
        p = self.perturbation
        blocks, psi1, psi2, _ = self.split(z)
        y = np.array(p.trim.state, dtype=float)
        layout = p.system.structure.layout
        y[layout.q1] = blocks[p.q1]
        y[layout.q2] = blocks[p.q2]
        y[p.system.lag] = blocks[p.lag]
        y[layout.quat] = matrix_to_quat(turn_attitude(psi1, psi2))
        return y

    def level_start(self) -> FloatArray:
        """z of the level trim (ψ1 = θ, ψ2 = 0, u4 = 0): the continuation's starting point."""
        p = self.perturbation
        trim = np.asarray(p.trim.state, dtype=float)
        layout = p.system.structure.layout
        blocks = np.concatenate([trim[layout.q1], trim[layout.q2], trim[p.system.lag]])
        return np.concatenate([blocks, [p.trim.pitch, 0.0], np.zeros(len(self.channels))])

    def residual(self, z: FloatArray, omega_T: float, v_T: float) -> FloatArray:
        """R(z) (size,) of THEORY §9.5, SI units (module docstring)."""
        p = self.perturbation
        system = p.system
        layout = system.structure.layout
        y = self.state(z)
        flaps, thrust = p.inputs_to_full(self.inputs(z))
        rate = system.rhs(y, flaps, thrust)
        node0 = system.structure.basis.nodal_velocities(y[layout.q1])[0]
        v0, w0 = node0[:3], node0[3:]
        _, psi1, psi2, _ = self.split(z)
        T0 = turn_attitude(psi1, psi2)
        return np.concatenate(
            [
                rate[layout.q1],
                rate[layout.q2],
                rate[system.lag],
                w0 - omega_T * (T0.T @ E_UP),
                [E_UP @ T0 @ v0 - v_T, np.linalg.norm(v0) - self.speed, v0[0]],
            ]
        )

    def jacobian(self, z: FloatArray, omega_T: float, v_T: float) -> FloatArray:
        """∂R/∂z (size, size) of :meth:`residual` in closed form (:meth:`AeroelasticSystem.jacobian` and
        ``input_jacobian``; ``v_T`` enters R additively only).

        T0 = R2(ψ2) R1(ψ1): ∂T0/∂ψ1 = T0 ẽ1 (a body-axis turn, ∂ζ/∂ψ1 = ½ ζ ⊗ (0, e1)) and ∂T0/∂ψ2 = ẽ2 T0 = T0
        (T0ᵀe2)~ (∂ζ/∂ψ2 = ½ ζ ⊗ (0, T0ᵀe2)); the channel increments through the constant mixing G_δ, G_F.
        """
        p = self.perturbation
        system = p.system
        lay = system.structure.layout
        y = self.state(z)
        flaps, thrust = p.inputs_to_full(self.inputs(z))
        n, channels = self.n_states, list(self.channels)
        _, psi1, psi2, _ = self.split(z)
        T0 = turn_attitude(psi1, psi2)
        axes = (E1, T0.T @ np.array([0.0, 1.0, 0.0]))  # body components of the ψ1, ψ2 rotation axes
        states, attitude, d_flaps, d_thrust = steady_rate_jacobian(system, y, flaps, thrust, axes)
        velocity0 = system.structure.basis.velocity[:, :6]  # node-0 (v; ω) per unit q1
        v0 = y[lay.q1] @ velocity0[:, :3]
        up_body = T0.T @ E_UP
        jac = np.zeros((self.size, self.size))
        jac[:n, :n] = states
        jac[:n, n : n + 2] = attitude
        jac[:n, n + 2 :] = d_flaps @ p.G_delta[:, channels] + d_thrust @ p.G_thrust[:, channels]
        q1 = slice(0, self.n_q1)
        jac[n : n + 3, q1] = velocity0[:, 3:].T  # ω0 − ω_T T0ᵀ e3
        for k, axis in enumerate(axes):
            jac[n : n + 3, n + k] = omega_T * np.cross(axis, up_body)  # ∂(T0ᵀe3)/∂ψ = −axis × T0ᵀe3
        jac[n + 3, q1] = up_body @ velocity0[:, :3].T  # climb rate e3·T0 v0
        for k, axis in enumerate(axes):
            jac[n + 3, n + k] = up_body @ np.cross(axis, v0)
        jac[n + 4, q1] = (v0 / np.linalg.norm(v0)) @ velocity0[:, :3].T  # |v0|
        jac[n + 5, q1] = velocity0[:, 0]  # no sideslip
        return jac


def turn_problem(perturbation: PerturbationModel, channel_names: list[str]) -> TurnProblem:
    """TurnProblem with the named unknown channels (ConfigError naming ``turns.channels`` otherwise)."""
    names = list(perturbation.input_names)
    unknown = [name for name in channel_names if name not in names]
    if unknown or len(set(channel_names)) != 4:
        raise ConfigError(
            "turns.channels", f"need four distinct input channels, got {channel_names}", f"use four of {names}"
        )
    return TurnProblem(perturbation, tuple(names.index(name) for name in channel_names), level_speed(perturbation))


def level_speed(perturbation: PerturbationModel) -> float:
    """|v0| [m/s] of the reference node at the level trim (= flight.speed to the trim tolerance)."""
    layout = perturbation.system.structure.layout
    q1 = np.asarray(perturbation.trim.state, dtype=float)[layout.q1]
    return float(np.linalg.norm(perturbation.system.structure.basis.nodal_velocities(q1)[0, :3]))


@dataclass
class TurnSolution:
    z: FloatArray
    converged: bool
    iterations: int
    residual: float


DIVERGED = 1e3  # a Newton iterate whose residual exceeds this multiple of the initial one is a failure
MAX_BISECTIONS = 4  # continuation step halvings before a grid point is reported as not converged


def solve_turn(
    problem: TurnProblem, z0: FloatArray, omega_T: float, v_T: float, tol: float, max_iterations: int,
    jacobian: str = "analytic",
) -> TurnSolution:
    """Newton's method on R(z; ω_T, v_T) = 0 from z0 with a fresh Jacobian every iteration (closed form,
    :meth:`TurnProblem.jacobian`, or forward differences with ``jacobian="finite_difference"``).

    Full steps: the max-norm may grow in the first iteration (the gyroscopic terms of the turn are quadratic in
    q1) before converging quadratically, so there is no monotone line search; an iterate whose max|R| exceeds
    :data:`DIVERGED` times the initial one, or is not finite, ends the solve. Converged when max|R| <= tol.
    """

    def residual(x: FloatArray) -> FloatArray:
        return problem.residual(x, omega_T, v_T)

    z = np.array(z0, dtype=float)
    r = residual(z)
    norm = initial = float(np.max(np.abs(r)))
    for iteration in range(max_iterations + 1):
        if norm <= tol:
            return TurnSolution(z, True, iteration, norm)
        if not np.isfinite(norm) or norm > DIVERGED * max(initial, tol) or iteration == max_iterations:
            break
        tangent = (problem.jacobian(z, omega_T, v_T) if jacobian == "analytic"
                   else finite_difference_jacobian(residual, z, r))
        try:
            z = z - sla.solve(tangent, r)
        except (np.linalg.LinAlgError, ValueError):
            break
        r = residual(z)
        norm = float(np.max(np.abs(r)))
    return TurnSolution(z, False, max_iterations, norm)


def continued_solve(
    problem: TurnProblem,
    z_from: FloatArray,
    command_from: tuple[float, float],
    command: tuple[float, float],
    tol: float,
    max_iterations: int,
    depth: int = 0,
) -> TurnSolution:
    """Solve at ``command`` (ω_T, v_T) from the solution z_from at ``command_from``; on failure bisect the
    continuation step (up to :data:`MAX_BISECTIONS` times) and solve the two halves in turn."""
    solution = solve_turn(problem, z_from, *command, tol, max_iterations)
    if solution.converged or depth >= MAX_BISECTIONS:
        return solution
    middle = (0.5 * (command_from[0] + command[0]), 0.5 * (command_from[1] + command[1]))
    half = continued_solve(problem, z_from, command_from, middle, tol, max_iterations, depth + 1)
    if not half.converged:
        return half
    second = continued_solve(problem, half.z, middle, command, tol, max_iterations, depth + 1)
    second.iterations += half.iterations
    return second


def continuation_order(omegas: FloatArray, climbs: FloatArray) -> list[tuple[tuple[int, int], list[tuple[int, int]]]]:
    """Visiting order of the (ω_T, v_T) grid: [(point, predecessors (nearest first))].

    Along v_T = 0 from ω_T = 0 outwards on both sides, then along every ω_T column from v_T = 0 outwards. The
    predecessors (up to two) are the previous points on the same ray, used for the predictor.
    """
    i0, j0 = int(np.flatnonzero(omegas == 0.0)[0]), int(np.flatnonzero(climbs == 0.0)[0])

    def rays(n: int, start: int) -> list[list[int]]:
        return [list(range(start, n)), list(range(start, -1, -1))]

    order: list[tuple[tuple[int, int], list[tuple[int, int]]]] = [((i0, j0), [])]
    for ray in rays(omegas.size, i0):
        order += [((i, j0), [(ray[k - 1], j0)] + ([(ray[k - 2], j0)] if k >= 2 else [])) for k, i in enumerate(ray)
                  if k >= 1]
    for i in range(omegas.size):
        for ray in rays(climbs.size, j0):
            order += [((i, j), [(i, ray[k - 1])] + ([(i, ray[k - 2])] if k >= 2 else [])) for k, j in enumerate(ray)
                      if k >= 1]
    return order


@dataclass(frozen=True, eq=False)
class TurnLibrary:
    """Steady-turn trims on the (ω_T, v_T) grid (``turns.h5``).

    ``omega_T`` (n_w,) [rad/s], ``v_T`` (n_v,) [m/s] increasing grids (both contain 0); ``converged`` (n_w, n_v);
    ``states`` (n_w, n_v, n_full) full aeroelastic states; ``y_ref`` (n_w, n_v, 10) Table 3 outputs and
    ``u_ref`` (n_w, n_v, 6) Table 2 inputs, increments w.r.t. the level trim; ``bank`` (n_w, n_v) ψ2 [rad] (right
    wing down > 0); ``pitch`` (n_w, n_v) ψ1 [rad]; ``residual`` (n_w, n_v) max|R|; ``iterations`` (n_w, n_v).
    Arrays of a point that did not converge are NaN.
    """

    omega_T: FloatArray
    v_T: FloatArray
    converged: NDArray[np.bool_]
    states: FloatArray
    y_ref: FloatArray
    u_ref: FloatArray
    bank: FloatArray
    pitch: FloatArray
    residual: FloatArray
    iterations: NDArray[np.int64]

    def check_range(self, omega_limit: float, field: str) -> None:
        """ConfigError naming ``field`` unless ±omega_limit lies within the library's ω_T grid."""
        if not (self.omega_T[0] <= -omega_limit and omega_limit <= self.omega_T[-1]):
            raise ConfigError(
                field,
                f"turn rates up to ±{omega_limit:g} rad/s are outside the turn library "
                f"[{self.omega_T[0]:g}, {self.omega_T[-1]:g}] rad/s",
                "widen turns.omega_T_rad_s or lower the limit",
            )

    def _cell(self, grid: FloatArray, value: float) -> tuple[int, float]:
        index = int(np.clip(np.searchsorted(grid, value, side="right") - 1, 0, max(grid.size - 2, 0)))
        if grid.size == 1:
            return 0, 0.0
        return index, float(np.clip((value - grid[index]) / (grid[index + 1] - grid[index]), 0.0, 1.0))

    def weights(self, omega_T: float, v_T: float) -> tuple[list[tuple[int, int]], FloatArray]:
        """Bilinear interpolation corners and weights at (ω_T, v_T) clipped to the grid.

        Raises ValueError if a corner with a non-zero weight did not converge.
        """
        i, a = self._cell(self.omega_T, omega_T)
        j, b = self._cell(self.v_T, v_T)
        di = 1 if self.omega_T.size > 1 else 0
        dj = 1 if self.v_T.size > 1 else 0
        corners = [(i, j), (i + di, j), (i, j + dj), (i + di, j + dj)]
        w = np.array([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b])
        for corner, weight in zip(corners, w, strict=True):
            if weight > 0.0 and not self.converged[corner]:
                raise ValueError(
                    f"turn library point (omega_T={self.omega_T[corner[0]]:g}, v_T={self.v_T[corner[1]]:g}) "
                    "did not converge"
                )
        return corners, w

    def interpolate(self, name: str, omega_T: float, v_T: float) -> FloatArray:
        """Bilinear interpolation of ``y_ref``, ``u_ref``, ``bank``... at (ω_T, v_T) (clipped to the grid)."""
        return self.interpolate_values(getattr(self, name), omega_T, v_T)

    def interpolate_values(self, values: FloatArray, omega_T: float, v_T: float) -> FloatArray:
        """Bilinear interpolation at (ω_T, v_T) of any per-point array ``values`` (n_w, n_v, ...) on this grid."""
        corners, w = self.weights(omega_T, v_T)
        return sum(weight * values[corner] for corner, weight in zip(corners, w, strict=True) if weight > 0.0)

    def references(self, omega_T: float, v_T: float) -> tuple[FloatArray, FloatArray]:
        """(y_ref (10,), u_ref (6,)) at the command (ω_T, v_T), increments w.r.t. the level trim."""
        return self.interpolate("y_ref", omega_T, v_T), self.interpolate("u_ref", omega_T, v_T)


def build_turn_library(
    perturbation: PerturbationModel,
    omegas: FloatArray,
    climbs: FloatArray,
    channel_names: list[str],
    tol: float,
    max_iterations: int,
    log: Log | None = None,
) -> tuple[TurnLibrary, dict]:
    """Continuation over the grid (module docstring); returns the library and build statistics."""
    omegas, climbs = np.asarray(omegas, dtype=float), np.asarray(climbs, dtype=float)
    problem = turn_problem(perturbation, channel_names)
    if not (np.any(omegas == 0.0) and np.any(climbs == 0.0)):
        raise ConfigError("turns", "the grids must contain omega_T = 0 and v_T = 0 (the level trim)",
                          "add 0 to turns.omega_T_rad_s and turns.v_T_m_s")
    started = time.perf_counter()
    shape = (omegas.size, climbs.size)
    solutions: dict[tuple[int, int], TurnSolution] = {}
    for point, previous in continuation_order(omegas, climbs):
        command = (float(omegas[point[0]]), float(climbs[point[1]]))
        good = [p for p in previous if solutions[p].converged]
        if not previous:
            solution = solve_turn(problem, problem.level_start(), *command, tol, max_iterations)
        elif not good or good[0] != previous[0]:  # the ray broke off: the rest of it is not attempted
            solution = TurnSolution(problem.level_start(), False, 0, float("nan"))
        else:
            near = previous[0]
            z0 = solutions[near].z
            if len(good) == 2:  # secant predictor along the ray
                z0 = 2.0 * z0 - solutions[previous[1]].z
            solution = solve_turn(problem, z0, *command, tol, max_iterations)
            if not solution.converged:
                near_command = (float(omegas[near[0]]), float(climbs[near[1]]))
                solution = continued_solve(problem, solutions[near].z, near_command, command, tol, max_iterations)
        solutions[point] = solution
        if log is not None:
            log(f"turns: omega_T = {command[0]:+.3f} rad/s, v_T = {command[1]:+.2f} m/s: "
                f"{'converged' if solution.converged else 'NOT converged'}, |R|max = {solution.residual:.2e} "
                f"after {solution.iterations} iterations")
    S_C = perturbation.outputs_matrix()
    n_full = perturbation.system.size
    states = np.full((*shape, n_full), np.nan)
    y_ref = np.full((*shape, S_C.shape[0]), np.nan)
    u_ref = np.full((*shape, perturbation.n_inputs), np.nan)
    bank, pitch, residual = np.full(shape, np.nan), np.full(shape, np.nan), np.full(shape, np.nan)
    converged = np.zeros(shape, dtype=bool)
    iterations = np.zeros(shape, dtype=np.int64)
    for point, solution in solutions.items():  # one pass over the grid points, after the solves
        residual[point], iterations[point], converged[point] = solution.residual, solution.iterations, solution.converged
        if not solution.converged:
            continue
        states[point] = problem.state(solution.z)
        _, pitch[point], bank[point], _ = problem.split(solution.z)
        q = perturbation.from_full(states[point])
        q[perturbation.psi.start + PSI3] = 0.0
        y_ref[point] = S_C @ q
        u_ref[point] = problem.inputs(solution.z)
    library = TurnLibrary(omegas, climbs, converged, states, y_ref, u_ref, bank, pitch, residual, iterations)
    stats = {
        "n_points": int(converged.size),
        "n_converged": int(converged.sum()),
        "build_time_s": time.perf_counter() - started,
    }
    return library, stats


def rigid_bank_angle(omega_T: float, speed: float, gravity: float) -> float:
    """Bank angle [rad] of a coordinated level turn of a rigid aircraft, atan(V ω_T / g) (positive into a left
    turn, i.e. −ψ2 in this module's sign)."""
    return float(np.arctan(speed * omega_T / gravity))


def library_datasets(library: TurnLibrary) -> dict:
    """Datasets of ``turns.h5``."""
    from vfapipe.io.artefacts import Dataset

    return {
        "omega_T": Dataset(library.omega_T, "rad/s", "(n_w,) turn-rate grid (> 0: left, counter-clockwise)"),
        "v_T": Dataset(library.v_T, "m/s", "(n_v,) climb-rate grid"),
        "converged": Dataset(library.converged.astype(np.int8), "", "(n_w, n_v) 1 if the Newton solve converged"),
        "states": Dataset(library.states, "SI", "(n_w, n_v, n) full aeroelastic turn states (NaN: not converged)"),
        "y_ref": Dataset(library.y_ref, "Table 3 units", "(n_w, n_v, 10) outputs w.r.t. level trim (psi3 := 0)"),
        "u_ref": Dataset(library.u_ref, "Table 2 units", "(n_w, n_v, 6) inputs w.r.t. level trim"),
        "bank": Dataset(library.bank, "rad", "(n_w, n_v) roll angle psi2 of T0 = R2(psi2) R1(psi1), right wing down > 0"),
        "pitch": Dataset(library.pitch, "rad", "(n_w, n_v) pitch angle psi1 (nose up > 0)"),
        "residual": Dataset(library.residual, "SI", "(n_w, n_v) final max|R|"),
        "iterations": Dataset(library.iterations, "", "(n_w, n_v) Newton iterations (all bisection steps)"),
    }


def library_from_artefact(artefact) -> TurnLibrary:
    """TurnLibrary of a ``turns.h5`` artefact."""
    d = artefact.datasets
    return TurnLibrary(
        omega_T=d["omega_T"], v_T=d["v_T"], converged=d["converged"].astype(bool), states=d["states"],
        y_ref=d["y_ref"], u_ref=d["u_ref"], bank=d["bank"], pitch=d["pitch"], residual=d["residual"],
        iterations=d["iterations"],
    )


def check_grid(values: list[float], field: str) -> FloatArray:
    """Strictly increasing grid containing 0 (ConfigError naming ``field`` otherwise)."""
    grid = np.asarray(values, dtype=float)
    if grid.size == 0 or np.any(np.diff(grid) <= 0.0) or not np.any(grid == 0.0):
        raise ConfigError(field, f"{values} is not a strictly increasing grid containing 0",
                          "give increasing values including 0 (the level trim)")
    return grid


def resultant_forces(perturbation: PerturbationModel, state: FloatArray, u: FloatArray) -> dict[str, FloatArray]:
    """Resultant external forces (3,) [N] in inertial axes at a full state (size,) with input increments u (6,):
    aerodynamic on the lifting surfaces (``wing``: strips whose lift normal is not sideways), on the side-normal
    strips (``fins``: the pods), and ``thrust``. In a steady turn their sum balances weight and the centripetal
    force m V ω_T (the check of the bank angle against tan φ = V ω_T / g)."""
    from vfapipe.structure.kinematics import element_midpoint_frames
    from vfapipe.trim.solver import _vertical_normal_fraction

    system = perturbation.system
    structure = system.structure
    flaps, thrust = perturbation.inputs_to_full(u)
    loads = system.strip_loads(state, flaps)
    q1, q2, t0, r0 = structure.split(state[: system.n_structural])
    shape = structure.shape(q2, t0, r0)
    midpoint = element_midpoint_frames(structure.topology, structure.basis.strains(q2), shape.frames, shape.positions)
    strip_force = np.einsum("sij,sj->si", midpoint.frames[system.strips.element], loads.force)
    strip_force *= system.strips.span[:, None]
    fins = _vertical_normal_fraction(system) < 0.5  # undeformed lift normal closer to horizontal than vertical
    engines = system.engines
    thrust_inertial = np.einsum("kij,kj,k->i", shape.frames[engines.node], engines.direction, thrust)
    return {"wing": strip_force[~fins].sum(axis=0), "fins": strip_force[fins].sum(axis=0), "thrust": thrust_inertial}
