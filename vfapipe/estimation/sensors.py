"""Sensors and the estimated-state feedback that sits between the plant and the controller.

A sensor set measures named outputs of the model (the rows of its output matrix S_C, by name):
``y_k = S_C[rows] q(t_k) + b + v_k`` with the bias b (p,) and white noise v_k ~ N(0, diag σ²) realised from a
``numpy.random.Generator`` seeded per run (reproducible), every ``sample_steps`` control intervals. The
estimator (:class:`~vfapipe.estimation.kalman.KalmanFilter` or
:class:`~vfapipe.estimation.ekf.ExtendedKalmanFilter`) runs on the ROM with the same rows of S_rC and hands
ŝ_{k|k} to the controller in place of the full-state feedback s_k = R q_k (eq. (16)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vfapipe.estimation.ekf import ExtendedKalmanFilter
from vfapipe.estimation.kalman import KalmanFilter, balanced_process_noise, measurement_covariance
from vfapipe.rom.discrete import DiscreteModelBuilder
from vfapipe.rom.quadratic import QuadraticROM

FloatArray = NDArray[np.float64]

ESTIMATORS = ("kf", "ekf")

DEFAULT_NOISE_STD_BY_UNIT = {"kNm": 0.01, "m/s": 0.05, "rad/s": 0.002, "rad": 0.002}
"""Default sensor noise standard deviation by output unit: root-bending strain gauges 10 Nm, air-data /
INS velocities 0.05 m/s, rate gyros 0.002 rad/s (0.11 deg/s), attitude 0.002 rad (0.11 deg)."""

MEASUREMENT_STD_FLOOR = 1e-6
"""Smallest σ the filters use (a noise-free sensor still needs R > 0; in the units of each output)."""


class Estimator(Protocol):
    def reset(self, x0: FloatArray, P0: FloatArray | None = None) -> None: ...
    def predict(self, u_prev: FloatArray) -> FloatArray: ...
    def step(self, y: FloatArray, u_prev: FloatArray | None = None) -> FloatArray: ...


@dataclass(frozen=True)
class SensorSet:
    """Measured outputs ``names`` (p,) with their rows ``rows`` (p,) in the model's output list, noise standard
    deviations ``noise_std`` (p,) and biases ``bias`` (p,) (output units), sampled every ``sample_steps``
    control intervals."""

    names: tuple[str, ...]
    rows: tuple[int, ...]
    noise_std: FloatArray
    bias: FloatArray
    sample_steps: int = 1

    @classmethod
    def of(cls, output_names: list[str], noise_std: dict[str, float], bias: dict[str, float] | None = None,
           sample_steps: int = 1) -> SensorSet:
        """Sensor set measuring the outputs named in ``noise_std`` (in the model's order ``output_names``)."""
        bias = bias or {}
        unknown = sorted(set(noise_std) - set(output_names))
        if unknown:
            raise ValueError(f"unknown output(s) {unknown}; the model's outputs are {output_names}")
        names = tuple(name for name in output_names if name in noise_std)
        return cls(names, tuple(output_names.index(name) for name in names),
                   np.array([noise_std[name] for name in names], dtype=float),
                   np.array([bias.get(name, 0.0) for name in names], dtype=float), int(sample_steps))


def make_estimator(kind: str, rom: QuadraticROM, dt: float, sensors: SensorSet, process_noise: float,
                   extra_process_noise: FloatArray | None = None) -> KalmanFilter | ExtendedKalmanFilter:
    """The ``kind`` ("kf": steady-state Kalman filter on the ROM at trim; "ekf": EKF on the re-linearised ROM)
    estimator for the sensed rows of S_rC, with white process noise of intensity ``process_noise``² on the
    balanced states (:func:`~vfapipe.estimation.kalman.balanced_process_noise`) plus the covariance
    ``extra_process_noise`` (Ns, Ns) per interval (e.g. the turbulence's, :mod:`vfapipe.estimation.turbulence`)."""
    if kind not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {kind!r}")
    builder = DiscreteModelBuilder(rom, dt)
    C = rom.C_r[list(sensors.rows)]
    Q = balanced_process_noise(rom.A_r, process_noise, dt)
    if extra_process_noise is not None:
        Q = Q + np.asarray(extra_process_noise, dtype=float)
    R = measurement_covariance(sensors.noise_std, MEASUREMENT_STD_FLOOR)
    if kind == "kf":
        A_d, B_d = builder(np.zeros(rom.n_states))
        return KalmanFilter(A_d, B_d, C, Q, R, steady=True)
    return ExtendedKalmanFilter(builder, C, Q, R)


class EstimatedFeedback:
    """The feedback map of a closed loop on estimated states: plant state q (N_q,) → ŝ (Ns,).

    ``estimator`` on the ROM, ``sensors``, ``C_plant`` (P, N_q) the plant's output matrix S_C (all P outputs, in
    ``output_names`` order), ``C_rom`` (P, Ns) the ROM's S_rC, ``R`` (Ns, N_q) the projection s = R q (only to
    initialise the estimate and to record the estimation error), ``lift`` (N_q, Ns) a right inverse of R (default
    its pseudo-inverse) that lifts ŝ to the plant state handed to a state-feedback controller. :meth:`reset` starts a run; :meth:`__call__`
    is called once per control sample with the command u_{k-1} held over the last interval.
    """

    def __init__(self, estimator: Estimator, sensors: SensorSet, C_plant: FloatArray, C_rom: FloatArray,
                 R: FloatArray, output_names: list[str], initial_error: float = 1.0, seed: int = 0,
                 label: str = "kf", lift: FloatArray | None = None) -> None:
        self.estimator, self.sensors = estimator, sensors
        self.C_plant, self.C_rom, self.R = C_plant, C_rom, R
        self.lift = np.linalg.pinv(R) if lift is None else np.asarray(lift, dtype=float)
        """(N_q, Ns) q̂ = lift ŝ handed to a state-feedback controller (the ROM's R†: R lift = I)."""
        self.C_sensed = C_plant[list(sensors.rows)]
        self.output_names = list(output_names)
        self.initial_error, self.seed, self.label = float(initial_error), int(seed), label
        self.reset(np.zeros(R.shape[1]))

    def reset(self, q0: FloatArray, seed: int | None = None) -> None:
        """New run from the plant state q0 (N_q,): ŝ_0 = (1 − e) R q0 (e = ``initial_error``: 0 exact, 1 the
        estimator starts at trim), P0 = diag((e R q0)²) + Q, fresh noise from ``seed`` (default the set one)."""
        s0 = self.R @ np.asarray(q0, dtype=float)
        error = self.initial_error * s0
        Q = self.estimator.Q
        self.estimator.reset((1.0 - self.initial_error) * s0, np.diag(error**2) + Q)
        self.seed = self.seed if seed is None else int(seed)
        self.generator = np.random.default_rng(self.seed)
        self.k = 0
        self.output_errors: list[FloatArray] = []
        self.state_errors: list[FloatArray] = []

    def measure(self, q: FloatArray) -> FloatArray:
        """y (p,) = S_C[rows] q + b + σ ⊙ N(0, 1) (one draw from the run's generator)."""
        noise = self.generator.standard_normal(len(self.sensors.rows)) * self.sensors.noise_std
        return self.C_sensed @ q + self.sensors.bias + noise

    def __call__(self, q: FloatArray, u_prev: FloatArray | None) -> FloatArray:
        """ŝ_{k|k} (Ns,) at the plant state q (N_q,), after the command u_prev (m,) (None at k = 0)."""
        if self.k % self.sensors.sample_steps == 0:
            estimate = self.estimator.step(self.measure(q), u_prev)
        else:
            estimate = self.estimator.predict(u_prev)
        self.k += 1
        self.output_errors.append(self.C_rom @ estimate - self.C_plant @ q)
        self.state_errors.append(estimate - self.R @ q)
        return estimate

    def summary(self) -> dict:
        """JSON-able record of the run: feedback, estimator, seed, estimation RMS per output and the output
        estimation errors (T, P)."""
        return {"feedback": "estimated", "estimator": self.label, "seed": self.seed,
                "estimation_rms": self.estimation_rms(),
                "output_errors": np.array(self.output_errors).reshape(-1, len(self.output_names)).tolist()}

    def estimation_rms(self) -> dict[str, float]:
        """{output name: RMS over the run of the output estimation error S_rC ŝ − S_C q} (output units)."""
        errors = np.array(self.output_errors).reshape(-1, len(self.output_names))
        rms = np.sqrt(np.mean(errors**2, axis=0)) if errors.size else np.full(len(self.output_names), np.nan)
        return {name: float(value) for name, value in zip(self.output_names, rms, strict=True)}
