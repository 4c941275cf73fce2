"""Observability of sensor sets on the flying wing's 15-state ROM and closed loops on estimated states.

References: the symmetry of the flying wing (symmetric outputs M2, v2, v3, ω1, ψ1 cannot see the antisymmetric
modes, which the MPC's cost weights), the heading zero (no output measures ψ3, nothing depends on it), and the
full-state closed loop (with zero noise and an exact initial estimate the EKF's prediction is the ROM plant's
own step, so the estimate is the state and the loops coincide).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.helpers import shipped
from vfapipe.campaigns.closed_loop import closed_loop, mpc_controller, phugoid_initial_condition
from vfapipe.campaigns.output_feedback import rom_closed_loop
from vfapipe.control.mpc import MPCWeights
from vfapipe.estimation.observability import observability_report
from vfapipe.estimation.sensors import EstimatedFeedback, SensorSet, make_estimator
from vfapipe.pipeline import rom_from_artefact, stage_reduce
from vfapipe.rom.discrete import DiscreteModelBuilder

DT, H = 0.2, 15
SYMMETRIC = ("M2", "v2", "v3", "omega1", "psi1")


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """(perturbation model, 15-state ROM, S_A) of the shipped flying wing at the 227 kg trim."""
    out = tmp_path_factory.mktemp("fw_estimation")
    _, _, perturbation, result = stage_reduce(shipped("flying_wing"), out, log=lambda message: None)
    return perturbation, rom_from_artefact(result.artefact, 15), result.artefact["S_A"]


def _report(perturbation, rom, names):
    rows = [perturbation.output_names.index(name) for name in names]
    return observability_report(rom.A_r, rom.C_r[rows], rom.C_r, MPCWeights.paper().W1, 1e-4 * np.eye(len(rows)),
                                DT, H, tuple(names))


def test_full_table3_set_sees_every_controlled_mode_and_misses_only_the_heading(case):
    perturbation, rom, _ = case
    report = _report(perturbation, rom, perturbation.output_names)
    assert report.warnings == ()
    assert [mode.status for mode in report.modes].count("unobservable") == 1
    (heading,) = report.unobservable
    assert abs(heading.eigenvalue) < 1e-10 and not heading.controlled  # the heading zero
    assert report.gramian_rank == rom.n_states - 1


def test_symmetric_sensors_miss_the_controlled_antisymmetric_modes(case):
    perturbation, rom, _ = case
    report = _report(perturbation, rom, SYMMETRIC)
    hidden = [mode for mode in report.modes if mode.status != "observable" and mode.controlled]
    # the antisymmetric modes of the ROM: measures at the ROM's symmetry-breaking round-off (< 1e-8), weighted by
    # the cost through M1, v1, ω2, ω3, ψ2
    assert len(hidden) >= 3 and all(mode.measure < 1e-8 for mode in hidden)
    assert report.warnings and all("controlled ROM mode" in message for message in report.warnings)
    assert report.gramian_rank < rom.n_states - 1


def _feedback(perturbation, rom, kind, noise=0.0, initial_error=0.0, rom_plant=False):
    names = perturbation.output_names
    sensors = SensorSet.of(names, {name: noise for name in names})
    estimator = make_estimator(kind, rom, DT, sensors, process_noise=1e-3)
    if rom_plant:  # the ROM is the plant: outputs S_rC s, s = I s
        return EstimatedFeedback(estimator, sensors, rom.C_r, rom.C_r, np.eye(rom.n_states), names, initial_error,
                                 label=kind)
    return EstimatedFeedback(estimator, sensors, perturbation.outputs_matrix(), rom.C_r, rom.R, names,
                             initial_error, label=kind)


@pytest.mark.parametrize(("kind", "update"), [("ekf", True), ("kf", False), ("ekf", False)])
def test_noise_free_exact_estimate_closed_loop_equals_the_full_state_loop(case, kind, update):
    """ROM plant (the eq. (19) step) from the phugoid disturbance q11(0) = 1, nonlinear (update) or linear MPC, 25 s:
    the estimated-state loop equals the full-state loop to 1e-8 (relative to the peak state and input)."""
    perturbation, rom, S_A = case
    s0 = rom.R @ phugoid_initial_condition(perturbation, S_A, 1.0)
    if kind == "kf":  # the KF's model is the ROM at trim: the plant is then the linear ROM
        rom = dataclasses.replace(rom, Q_r=np.zeros_like(rom.Q_r))
    builder = DiscreteModelBuilder(rom, DT)
    runs = []
    for observer in (None, _feedback(perturbation, rom, kind, rom_plant=True)):
        mpc = mpc_controller(rom, DT, H, MPCWeights.paper(), update=update)
        if observer is not None:
            observer.reset(s0)
        runs.append(rom_closed_loop(builder, s0, mpc.step, 125, observer))
    (states, inputs), (states_est, inputs_est) = runs
    print(f"{kind}: max |Δs| / max |s| = {np.max(np.abs(states_est - states)) / np.max(np.abs(states)):.2e}, "
          f"max |Δu| / max |u| = {np.max(np.abs(inputs_est - inputs)) / np.max(np.abs(inputs)):.2e}")
    assert np.max(np.abs(states_est - states)) <= 1e-8 * np.max(np.abs(states))
    assert np.max(np.abs(inputs_est - inputs)) <= 1e-8 * np.max(np.abs(inputs))
    assert np.max(np.abs(states[-1])) < 0.05 * np.max(np.abs(states[0]))  # regulated


def test_full_order_loop_on_estimates_runs_and_reports_the_estimation_error(case):
    """Full nonlinear plant, nonlinear MPC on EKF estimates from noisy Table 3 sensors, 2 s: completed, every
    output's estimation RMS finite, and below the disturbance's own size for v2 (the estimator starts at trim)."""
    perturbation, rom, S_A = case
    q0 = phugoid_initial_condition(perturbation, S_A, 0.5)
    observer = _feedback(perturbation, rom, "ekf", noise=0.01, initial_error=1.0)
    result = closed_loop(perturbation, rom, q0, "nonlinear", duration=2.0, dt=DT, H=H, observer=observer)
    assert result.status == "completed" and len(observer.output_errors) == result.t.size
    rms = observer.estimation_rms()
    assert set(rms) == set(perturbation.output_names) and all(np.isfinite(list(rms.values())))
    v2 = perturbation.output_names.index("v2")
    assert rms["v2"] < np.max(np.abs(result.outputs[:, v2]))


@pytest.mark.parametrize("direction", ["vertical", "lateral"])
def test_turbulence_process_noise_on_the_rom_respects_the_symmetry_of_the_aircraft(case, direction):
    """Uniform-span turbulence on the symmetric flying wing: a vertical gust drives only the symmetric outputs
    (M2, v2, v3, ω1, ψ1), a lateral one (side gust) mostly the antisymmetric ones; Q is symmetric positive
    semi-definite. The covariance in the outputs C Q Cᵀ is compared on the two output groups: the antisymmetric
    part of a vertical gust's is below 1e-6 of the symmetric part (the S_E columns by central differences, exact
    to O(h²) ≈ 1e-6, and the mesh's mirror symmetry to rounding)."""
    from vfapipe.campaigns.output_feedback import rom_turbulence_process_noise
    from vfapipe.config.schema import GustsConfig

    perturbation, rom, _ = case
    Q = rom_turbulence_process_noise(perturbation, rom, GustsConfig(direction=direction), DT)
    assert np.allclose(Q, Q.T) and np.linalg.eigvalsh(Q).min() > -1e-12 * np.abs(Q).max()
    C = rom.C_r
    names = list(perturbation.output_names)
    sym = [names.index(n) for n in SYMMETRIC]
    anti = [k for k in range(len(names)) if k not in sym]
    covariance = C @ Q @ C.T
    sym_part, anti_part = np.abs(covariance[np.ix_(sym, sym)]).max(), np.abs(covariance[np.ix_(anti, anti)]).max()
    if direction == "vertical":
        assert anti_part < 1e-6 * sym_part and sym_part > 0
    else:
        assert anti_part > sym_part
