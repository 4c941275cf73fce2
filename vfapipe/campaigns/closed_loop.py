"""Closed-loop disturbance rejection of the full nonlinear aircraft with the re-linearising MPC (seed Section
IV.C.1–2, Figs. 9–11; THEORY §9.1–§9.3, [U15]).

The disturbance is an initial condition: the trim state plus a multiple of the unstable phugoid eigenvector
(and, for Fig. 11, of the first symmetric elastic eigenvector) of the full linear model S_A. The plant is the
full-order nonlinear model (:meth:`~vfapipe.aero.model.AeroelasticSystem.rhs`) integrated over each control
interval Δt with the input held constant (ZOH); the controller receives the full-state feedback
s_T = R q(TΔt) (eq. (16)) and regulates to trim (zero references).

Array conventions: T samples t_k = kΔt, k = 0..n_steps; n_y configured outputs (``perturbation.output_names``;
the seed's Table 3 for configs/flying_wing.yaml); n_u input channels (increments w.r.t. trim, rad and N per
engine); the disturbance signals (v2, M2) of :meth:`~vfapipe.trim.perturbation.PerturbationModel.signals_matrix`.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from vfapipe.aero.model import AeroelasticSystem
from vfapipe.campaigns.controllers import make_controller, mpc_controller
from vfapipe.campaigns.open_loop import PLANT_METHOD, plant_linearisation
from vfapipe.config.errors import ConfigError
from vfapipe.config.schema import IntegratorConfig
from vfapipe.control.constraints import InputBounds
from vfapipe.control.interface import Controller, ControllerContext, controller_name
from vfapipe.control.internal_models import MPCInternalModel
from vfapipe.control.mpc import MPCWeights
from vfapipe.estimation.sensors import EstimatedFeedback
from vfapipe.rom.quadratic import QuadraticROM
from vfapipe.structure.solvers import integrate_with
from vfapipe.trim.perturbation import SIGNAL_NAMES, PerturbationModel

FloatArray = NDArray[np.float64]

V2 = SIGNAL_NAMES.index("v2")  # forward velocity change of the reference node [m/s], row of the signals
M2 = SIGNAL_NAMES.index("M2")  # mean root bending moment [kNm], row of the signals

VELOCITY_PER_Q11 = -1.0
"""Default forward-velocity change per unit q11(0) [m/s] (``control.v2_per_q11_m_s``): a speed loss of 2.0 m/s
at q11(0) = 2 ("16.4 % of the reference velocity"); the seed's "q11(0) = 2.0 <-> 1.2 m/s" (+0.6) gives inputs
~10x below the seed's Fig. 10 ([U15], issue 11)."""

PLANT_INTEGRATOR = IntegratorConfig()
"""Plant integrator when none is given: the configuration default (the `integrator` section of a config)."""


# ---------------------------------------------------------------------------------------------- initial states
def _mode_with_real_output(vector: np.ndarray, output_row: FloatArray) -> FloatArray:
    """Real part of the complex eigenvector ``vector`` (N_q,) after the phase rotation that makes the output
    ``output_row @ vector`` real and positive, i.e. the modal state at the instant that output peaks."""
    phase = np.angle(output_row @ vector)
    return np.real(vector * np.exp(-1j * phase))


_EIGEN: dict[bytes, tuple[NDArray[np.complex128], NDArray[np.complex128]]] = {}
"""The eigendecompositions of :func:`_eigen` (the trim model S_A of a case: one per process in a sweep)."""


def _eigen(S_A: FloatArray) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """np.linalg.eig(S_A) (N_q, N_q), computed once per matrix and process (every run of a sweep builds its initial
    state from the same S_A; copies are returned)."""
    key = hashlib.sha1(np.ascontiguousarray(S_A, dtype=float).tobytes()).digest() + repr(S_A.shape).encode()
    if key not in _EIGEN:
        if len(_EIGEN) >= 4:
            _EIGEN.clear()
        _EIGEN[key] = np.linalg.eig(S_A)
    eigenvalues, eigenvectors = _EIGEN[key]
    return eigenvalues.copy(), eigenvectors.copy()


def phugoid_mode(S_A: FloatArray, signals: FloatArray) -> tuple[complex, FloatArray]:
    """(eigenvalue, real shape (N_q,)) of the phugoid: the oscillatory eigenpair of S_A (N_q, N_q) with the
    largest real part (unstable at the 227 kg trim, THEORY §7.3). The shape is the real part of the
    eigenvector rotated so that its v2 signal is real positive, normalised to v2 = signals[V2] · shape = 1 m/s
    (``signals`` (2, N_q): :meth:`~vfapipe.trim.perturbation.PerturbationModel.signals_matrix`)."""
    eigenvalues, eigenvectors = _eigen(S_A)
    oscillatory = np.flatnonzero(eigenvalues.imag > 1e-6)
    if oscillatory.size == 0:
        raise ValueError("S_A has no oscillatory eigenpair (no phugoid)")
    index = oscillatory[np.argmax(eigenvalues.real[oscillatory])]
    shape = _mode_with_real_output(eigenvectors[:, index], signals[V2])
    return complex(eigenvalues[index]), shape / (signals[V2] @ shape)


def symmetric_elastic_mode(S_A: FloatArray, perturbation: PerturbationModel) -> tuple[complex, FloatArray]:
    """(eigenvalue, real shape (N_q,)) of the first symmetric bending mode of S_A (Fig. 11, [U15]).

    Chosen as the lowest-frequency oscillatory eigenpair other than the phugoid whose antisymmetric outputs
    (M1, v1, ω2, ω3, ψ2) vanish (< 1e-6 of the symmetric ones) — at the 227 kg trim the coupled short-period /
    first-bending pair near −2.7 ± 2.6i, whose outputs are dominated by the root moment M2. Real part with the
    phase making M2 real positive, normalised to M2 = 1 kNm.
    """
    signals = perturbation.signals_matrix()
    phugoid_eigenvalue, _ = phugoid_mode(S_A, signals)
    eigenvalues, eigenvectors = _eigen(S_A)
    symmetric_rows, antisymmetric_rows = perturbation.symmetry_rows()
    symmetric = np.linalg.norm(symmetric_rows @ eigenvectors, axis=0)
    antisymmetric = np.linalg.norm(antisymmetric_rows @ eigenvectors, axis=0)
    candidates = np.flatnonzero(
        (eigenvalues.imag > 1e-6)
        & (np.abs(eigenvalues - phugoid_eigenvalue) > 1e-8)
        & (antisymmetric < 1e-6 * symmetric)
    )
    if candidates.size == 0:
        raise ValueError("S_A has no symmetric oscillatory eigenpair besides the phugoid")
    index = candidates[np.argmin(eigenvalues.imag[candidates])]
    shape = _mode_with_real_output(eigenvectors[:, index], signals[M2])
    return complex(eigenvalues[index]), shape / (signals[M2] @ shape)


def phugoid_initial_condition(
    perturbation: PerturbationModel, S_A: FloatArray, q11: float, velocity_per_q11: float = VELOCITY_PER_Q11
) -> FloatArray:
    """Perturbation state q0 (N_q,) of the seed's disturbance "q11(0)" ([U15]); S_A (N_q, N_q) at trim.

    The real phugoid shape of :func:`phugoid_mode` scaled so that the initial forward-velocity change is
    v2(0) = S_C[v2] q0 = ``velocity_per_q11`` q11 m/s (default −1.0: a speed loss, :data:`VELOCITY_PER_Q11`).
    The phase choice (v2 real) makes v2(0) the extremum of the linear phugoid's v2 oscillation over its first
    cycle up to the slow growth.
    """
    _, shape = phugoid_mode(S_A, perturbation.signals_matrix())
    return velocity_per_q11 * q11 * shape


def combined_initial_condition(
    perturbation: PerturbationModel, S_A: FloatArray, v2: float, M2_knm: float
) -> FloatArray:
    """q0 (N_q,) for Fig. 11: a phugoid shape plus a first-symmetric-bending shape (:func:`phugoid_mode`,
    :func:`symmetric_elastic_mode`) with amplitudes solved from the 2×2 system S_C[(v2, M2)] q0 = (v2, M2_knm)
    [m/s, kNm], so that the initial forward velocity and root bending moment are exactly the given ones ([U15]).
    """
    signals = perturbation.signals_matrix()
    _, phugoid = phugoid_mode(S_A, signals)
    _, bending = symmetric_elastic_mode(S_A, perturbation)
    shapes = np.column_stack([phugoid, bending])  # (N_q, 2)
    amplitudes = np.linalg.solve(signals[[V2, M2]] @ shapes, np.array([v2, M2_knm]))
    return shapes @ amplitudes


# ---------------------------------------------------------------------------------------------- closed loop
@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """Sampled closed-loop response.

    ``t`` (T,) [s]; ``outputs`` (T, n_y) y = S_C q of the full nonlinear state (the configured outputs);
    ``inputs`` (T, n_u) the command computed at t_k and held over [t_k, t_k + Δt) (channel units; the last row
    is the command at the final sample); ``status`` "completed", "diverged" or "mpc_failed" (then the arrays stop
    at the last finite sample); ``controller``; ``n_rhs`` plant RHS evaluations; ``wall_time_s``; ``signals``
    (T, 2) the disturbance signals (v2 [m/s], M2 [kNm]) of ``perturbation.signals_matrix()``.
    """

    t: FloatArray
    outputs: FloatArray
    inputs: FloatArray
    status: str
    controller: str
    n_rhs: int
    wall_time_s: float
    bounds_active: NDArray[np.bool_] | None = None
    """(T,) whether the input bounds changed the MPC's plan at each sample (None: no bounds configured)."""
    predicted_outputs: FloatArray | None = None
    """(T, H, n_y) the controller's predicted outputs y(t_k + (j+1)Δt | t_k) under the plan computed at t_k
    (NaN where the solver gives no prediction; None when the controller gives none)."""
    plant_states: FloatArray | None = None
    """(T, n_full) full plant states at the samples (for the error-budget oracles; the perturbation states q on
    the linear plant of :func:`linear_closed_loop`)."""
    plans: FloatArray | None = None
    """(T, H, n_u) the controller's planned input sequence at each sample (None when it gives none)."""
    signals: FloatArray | None = None
    """(T, 2) v2 [m/s] and M2 [kNm] (:data:`~vfapipe.trim.perturbation.SIGNAL_NAMES`)."""
    estimation: dict | None = None
    """Output feedback only: :meth:`~vfapipe.estimation.sensors.EstimatedFeedback.summary` of the run."""

    @property
    def v2(self) -> FloatArray:
        """Forward-velocity change of the reference node (T,) [m/s]."""
        return self.signals[:, V2]


def controller_context(
    perturbation: PerturbationModel,
    rom: QuadraticROM | None,
    dt: float,
    H: int,
    weights: MPCWeights | None = None,
    bounds: InputBounds | None = None,
    linear_model: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    campaign: str = "disturbance",
    **options,
) -> ControllerContext:
    """The :class:`~vfapipe.control.interface.ControllerContext` of a run (``linear_model`` (S_A, S_B, S_C):
    computed from ``perturbation`` when None)."""
    if linear_model is None:
        S_A, S_B = perturbation.linearise()
        linear_model = (S_A, S_B, perturbation.outputs_matrix())
    S_A, S_B, S_C = linear_model
    return ControllerContext(perturbation=perturbation, rom=rom, S_A=S_A, S_B=S_B, S_C=S_C, dt=dt, horizon=H,
                             input_names=list(perturbation.input_names), output_names=list(perturbation.output_names),
                             weights=weights, bounds=bounds, campaign=campaign,
                             options={key: value for key, value in options.items() if value is not None})


def closed_loop(
    perturbation: PerturbationModel,
    rom: QuadraticROM | None,
    q0: FloatArray,
    controller: str | Controller,
    duration: float = 25.0,
    dt: float = 0.2,
    H: int = 15,
    weights: MPCWeights | None = None,
    integrator: IntegratorConfig | None = None,
    bounds: InputBounds | None = None,
    internal_model: MPCInternalModel | None = None,
    rti_model: str | None = None,
    linear_model: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    observer: EstimatedFeedback | None = None,
) -> ClosedLoopResult:
    """Full nonlinear plant from the perturbation state q0 (N_q,) under ``controller`` (seed Section IV.C.2): a
    name of :data:`~vfapipe.campaigns.controllers.CONTROLLERS` or ``module:factory``, or any object with the
    interface of :mod:`vfapipe.control.interface` (reset with the case context, then ``step(x, t)``).

    "nonlinear": MPC re-linearised at every step; "linear": MPC on the trim model; "rti": MPC on the ROM
    linearised along its predicted trajectory (:class:`~vfapipe.control.rti.RealTimeIterationMPC`); "open":
    u = 0. At t_k the controller sees q_k = from_full(y(t_k)) (or y_k = S_C q_k if its ``feedback`` is
    "outputs"; the built-in MPCs reduce it to s_k = R q_k, eq. (16)) and returns u_k; the plant is integrated
    over [t_k, t_k + Δt] with flaps = δ_e + G_δ u_k and thrust = F_e + G_F u_k by ``integrator`` (default: the
    exponential integrator with its default tolerances, J at trim evaluated once per process and never refreshed:
    :func:`~vfapipe.campaigns.open_loop.plant_linearisation`). A state that
    becomes non-finite or with |v2| > V∞ ends the run with status "diverged"; a controller that fails (the
    model re-linearised far from trim gives a numerically indefinite Hessian or non-finite matrices) or returns
    a non-finite command ends it with status "mpc_failed". Both are results: :func:`is_stable` is False.
    With ``bounds`` the MPC enforces input saturation and rate limits (``bounds_active`` records when). With
    ``internal_model`` (:class:`~vfapipe.control.internal_models.MPCInternalModel`, error-budget oracles) the
    MPC uses that model and its feedback map instead of the ROM's eq. (19) and s = R q. ``rti_model``
    (:data:`~vfapipe.control.rti.RTI_MODELS`, ``control.rti_model``) chooses the "rti" controller's internal
    model (:func:`~vfapipe.control.rti.rti_controller`: "projected" on the basis of ``rom``, "full", "rom");
    None runs the RTI on ``rom`` itself (a ROM or a :class:`~vfapipe.control.internal_models.FullOrderModel`).
    ``linear_model`` (S_A, S_B, S_C) is handed to the controller (computed when None); ``weights`` default to
    :meth:`~vfapipe.control.mpc.MPCWeights.default_for` the case's outputs and channels.
    ``observer`` (:class:`~vfapipe.estimation.sensors.EstimatedFeedback`, reset here from q0): the controller
    gets the estimate ŝ from the noisy sensed outputs, lifted to q̂ = R† ŝ (so a ROM-based controller's s = R q̂
    is ŝ exactly), instead of the true state (output feedback).
    """
    settings = integrator or PLANT_INTEGRATOR
    if isinstance(controller, str):
        name, controller = controller, make_controller(controller)
    else:
        name = controller_name(controller)
    weights = weights or MPCWeights.default_for(perturbation.n_outputs, perturbation.n_inputs)
    controller.reset(controller_context(perturbation, rom, dt, H, weights, bounds,
                                        linear_model, internal_model=internal_model, rti_model=rti_model))
    use_outputs = getattr(controller, "feedback", "state") == "outputs"
    saturated: list[bool] = []
    predictions: list[FloatArray | None] = []
    plant_states: list[FloatArray] = []
    plans: list[FloatArray | None] = []
    S_C = perturbation.outputs_matrix()
    signal_rows = perturbation.signals_matrix()
    speed_limit = abs(perturbation.trim_speed)
    system = perturbation.system
    linearisation = plant_linearisation(system, perturbation.trim, refresh=False)  # J at trim, its step matrices
    n_steps = int(round(duration / dt))
    n_inputs = perturbation.n_inputs
    started = time.perf_counter()
    state = perturbation.to_full(np.asarray(q0, dtype=float))
    times, outputs, inputs, signals = [], [], [], []
    status, n_rhs = "completed", 0
    if observer is not None:
        observer.reset(np.asarray(q0, dtype=float))
    for k in range(n_steps + 1):
        q = perturbation.from_full(state)
        y, signal = S_C @ q, signal_rows @ q
        if not (np.all(np.isfinite(q)) and abs(signal[V2]) <= speed_limit):
            status = "diverged"
            break
        try:
            if observer is None:
                x = q
            else:
                x = observer.lift @ observer(q, inputs[-1] if inputs else None)
            u = np.asarray(controller.step(S_C @ x if use_outputs else x, k * dt), dtype=float).reshape(-1)
        except (np.linalg.LinAlgError, ValueError):  # QP of the model re-linearised far from trim not solvable
            status = "mpc_failed"
            break
        if u.shape != (n_inputs,):
            raise ConfigError("--controllers", f"controller '{name}' returned {u.shape[0]} inputs, the case has "
                              f"{n_inputs} channels ({', '.join(perturbation.input_names)})",
                              "return one increment per channel of `inputs`")
        if not np.all(np.isfinite(u)):
            status = "mpc_failed"
            break
        times.append(k * dt)
        outputs.append(y)
        signals.append(signal)
        inputs.append(u)
        saturated.append(bool(getattr(controller, "bounds_active", False)))
        predictions.append(getattr(controller, "last_prediction", None))
        plans.append(getattr(controller, "last_plan", None))
        plant_states.append(state)
        if k == n_steps:
            break
        flaps, thrust = perturbation.inputs_to_full(u)
        history = integrate_with(
            settings,
            interval_rhs(system, flaps, thrust),
            state,
            dt,
            np.array([dt]),
            jacobian=linearisation,
            auto=PLANT_METHOD,
        )
        n_rhs += history.n_rhs
        if not history.success:
            status = "diverged"
            break
        state = history.y_end
    n_y = S_C.shape[0]
    return ClosedLoopResult(
        t=np.array(times),
        outputs=np.array(outputs).reshape(-1, n_y),
        inputs=np.array(inputs).reshape(-1, n_inputs),
        status=status,
        controller=name,
        n_rhs=n_rhs,
        wall_time_s=time.perf_counter() - started,
        bounds_active=None if bounds is None else np.array(saturated, dtype=bool),
        predicted_outputs=_stack_diagnostics(predictions, (H, n_y)),
        plant_states=np.array(plant_states).reshape(len(plant_states), np.size(state)),
        plans=_stack_diagnostics(plans, (H, n_inputs)),
        signals=np.array(signals).reshape(-1, signal_rows.shape[0]),
        estimation=None if observer is None else observer.summary(),
    )


def interval_rhs(system: AeroelasticSystem, flaps: FloatArray, thrust: FloatArray
                 ) -> Callable[[float, FloatArray], FloatArray]:
    """(t, y) -> system.rhs(y, flaps, thrust): the plant over one ZOH interval, with the fused kernel's inputs
    bound once when the fused path applies (:meth:`~vfapipe.aero.fused.FusedRhs.bound`)."""
    if getattr(system, "fusable", False) and system.fused is not None:
        bound = system.fused.bound(flaps, thrust)
        return lambda _t, x: bound(x)
    return lambda _t, x: system.rhs(x, flaps, thrust)


def _stack_diagnostics(values: list[FloatArray | None], shape: tuple[int, int]) -> FloatArray | None:
    """(T, *shape) of per-step diagnostics (NaN where a step gave none); None when no step gave any."""
    if all(value is None for value in values):
        return None
    return np.array([np.full(shape, np.nan) if value is None else value for value in values]).reshape(-1, *shape)


def is_stable(result: ClosedLoopResult, settled_fraction: float = 1e-3) -> bool:
    """Seed stability criterion (Section IV.C.2): "decreasing oscillation amplitudes in the last half" of the run.

    Implemented on v2 as: the run completed (no divergence) and the peak |v2| over the last quarter of the
    samples is below the peak |v2| over the third quarter, or below ``settled_fraction`` of the peak |v2| of the
    whole run (regulated to trim: the comparison would then be between integration-noise levels).
    """
    if result.status != "completed" or result.v2.size < 4:
        return False
    n = result.v2.size
    magnitude = np.abs(result.v2)
    third_quarter, last_quarter = magnitude[n // 2 : (3 * n) // 4].max(), magnitude[(3 * n) // 4 :].max()
    return bool(last_quarter < third_quarter or last_quarter < settled_fraction * magnitude.max())


def linear_closed_loop(
    S_A: FloatArray,
    S_B: FloatArray,
    S_C: FloatArray,
    rom: QuadraticROM | None,
    q0: FloatArray,
    duration: float = 25.0,
    dt: float = 0.2,
    H: int = 15,
    weights: MPCWeights | None = None,
    signal_rows: FloatArray | None = None,
    controller: str | Controller | None = None,
    perturbation: PerturbationModel | None = None,
) -> ClosedLoopResult:
    """Linear plant (S_A (N_q, N_q), S_B (N_q, n_u), S_C (n_y, N_q) of eq. (13)) under the linear MPC: the seed's
    normalisation reference for Figs. 9–10 ("both linear system and linear control"); ``signal_rows`` (2, N_q)
    the disturbance signals recorded (zero when None).

    The ZOH plant step is exact: [[Ā, B̄], [0, I]] = expm(Δt [[S_A, S_B], [0, 0]]), q_{k+1} = Ā q_k + B̄ u_k; the
    controller is :func:`mpc_controller` with ``update=False`` fed s_k = R q_k, as in :func:`closed_loop`, or
    ``controller`` (a name or an object of the interface of :mod:`vfapipe.control.interface`, reset with the
    context of ``perturbation`` and this linear model, fed q_k or y_k = S_C q_k at t_k = kΔt).
    """
    n_q, n_u = S_B.shape
    generator = np.zeros((n_q + n_u, n_q + n_u))
    generator[:n_q, :n_q], generator[:n_q, n_q:] = S_A, S_B
    transition = sla.expm(dt * generator)
    A_bar, B_bar = transition[:n_q, :n_q], transition[:n_q, n_q:]
    weights = weights or MPCWeights.default_for(S_C.shape[0], n_u)
    if controller is None:
        name, mpc = "linear_system", mpc_controller(rom, dt, H, weights, update=False)

        def command(q: FloatArray, _t: float) -> FloatArray:
            return mpc.step(rom.R @ q)
    else:
        if perturbation is None:
            raise ValueError("a controller on the linear plant needs the perturbation model (its context)")
        if isinstance(controller, str):
            name, controller = controller, make_controller(controller)
        else:
            name = controller_name(controller)
        controller.reset(controller_context(perturbation, rom, dt, H, weights, None, (S_A, S_B, S_C)))
        use_outputs = getattr(controller, "feedback", "state") == "outputs"

        def command(q: FloatArray, t: float) -> FloatArray:
            return np.asarray(controller.step(S_C @ q if use_outputs else q, t), dtype=float).reshape(n_u)
    started = time.perf_counter()
    n_steps = int(round(duration / dt))
    q = np.asarray(q0, dtype=float)
    signal_rows = np.zeros((2, n_q)) if signal_rows is None else signal_rows
    outputs, inputs = np.empty((n_steps + 1, S_C.shape[0])), np.empty((n_steps + 1, n_u))
    signals, states = np.empty((n_steps + 1, signal_rows.shape[0])), np.empty((n_steps + 1, n_q))
    for k in range(n_steps + 1):
        outputs[k], signals[k], states[k] = S_C @ q, signal_rows @ q, q
        inputs[k] = command(q, k * dt)
        q = A_bar @ q + B_bar @ inputs[k]
    return ClosedLoopResult(
        t=dt * np.arange(n_steps + 1),
        outputs=outputs,
        inputs=inputs,
        status="completed",
        controller=name,
        n_rhs=0,
        wall_time_s=time.perf_counter() - started,
        plant_states=states,
        signals=signals,
    )
