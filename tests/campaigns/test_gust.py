"""Gust encounters of the free flying wing (configs/flying_wing_quick.yaml): the full nonlinear plant against its
linearisation with the gust inputs, the ROM against the full linear model, zero gust and zero-length preview.

Independent reference for the linear model: q̇ = S_A q + S_E d(t) integrated exactly (first-order hold of the
piecewise-linear gust inputs, one matrix exponential) — it shares only S_A (the closed-form Jacobian, tested
elsewhere against finite differences) and S_E (central differences of the RHS) with the plant.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from tests.helpers import shipped
from vfapipe.aero.gusts import GustSpec
from vfapipe.campaigns.closed_loop import closed_loop, mpc_controller
from vfapipe.campaigns.gust import GustCase, GustPoint, alleviation_ratios, gust_closed_loop, preview_matrix
from vfapipe.campaigns.mpc_campaigns import mpc_weights
from vfapipe.pipeline import rom_from_artefact, stage_reduce
from vfapipe.trim.perturbation import OUTPUT_NAMES

M2 = OUTPUT_NAMES.index("M2")  # root-moment column of the flying wing's (Table 3) outputs


def _weights(p, control):
    return mpc_weights(control, p.output_names, p.input_names, p.output_set.quantities, p.input_units)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    cfg = shipped("flying_wing_quick")
    _, _, perturbation, result = stage_reduce(cfg, tmp_path_factory.mktemp("fw_gust"), log=lambda message: None)
    rom = rom_from_artefact(result.artefact, cfg.control.rom_size)
    return GustCase.build(perturbation, rom, cfg.control, cfg.gusts, cfg.integrator), result.artefact


def exact_linear_response(S_A, S_E, encounter):
    """States q (K, N_q) of q̇ = S_A q + S_E d(t) at the encounter's samples, d linear between them."""
    d = encounter.inputs(encounter.t)
    step = encounter.t[1] - encounter.t[0]
    n, m = S_E.shape
    generator = np.zeros((n + 2 * m, n + 2 * m))
    generator[:n, :n], generator[:n, n : n + m], generator[n : n + m, n + m :] = S_A, S_E, np.eye(m)
    transition = sla.expm(step * generator)
    A, B0, B1 = transition[:n, :n], transition[:n, n : n + m], transition[:n, n + m :]
    states = np.zeros((d.shape[0], n))
    for k in range(d.shape[0] - 1):  # one matrix-vector step per gust sample
        states[k + 1] = A @ states[k] + B0 @ d[k] + B1 @ (d[k + 1] - d[k]) / step
    return states


@pytest.mark.parametrize("aerodynamics", ["kussner", "motion_lag"])
def test_small_one_minus_cos_response_equals_the_linearised_model(case, aerodynamics):
    from dataclasses import replace

    from vfapipe.aero.gusts import encounter_from_config

    gust_case, artefact = case
    settings = replace(gust_case.gusts, aerodynamics=aerodynamics)
    encounter = encounter_from_config(settings, GustSpec("one_minus_cos", 12.0, 0.01), gust_case.geometry)
    S_E = gust_case.S_E if aerodynamics == "kussner" else gust_case.perturbation.gust_input_matrix(kussner=False)
    run = gust_closed_loop(gust_case.perturbation, gust_case.rom, encounter, "open", gust_case.control, None,
                           duration=6.0)
    assert run.status == "completed"
    linear = exact_linear_response(artefact["S_A"], S_E, encounter) @ artefact["S_C"].T
    reference = np.interp(run.t_fine, encounter.t, linear[:, M2])
    peak = np.max(np.abs(reference))
    assert peak > 5e-3  # 9.3 N m of root moment for a 1 cm/s gust: the response is there
    # issue: 1e-3 of the peak; measured 6.9e-4 at 0.01 m/s and 7e-5 at 0.001 m/s (the nonlinearity, ∝ amplitude)
    assert np.max(np.abs(run.outputs_fine[:, M2] - reference)) <= 1e-3 * peak


def _rom_gust_errors(rom, gust_case, artefact):
    """Max |ΔM2| / peak |M2| of the ROM (A_r, R S_E, C_r) against the full linear model, same exact hold, for the
    1-cos gusts of H = 6, 12, 24 m (0.01 m/s, 10 s from trim)."""
    errors = []
    for H in (6.0, 12.0, 24.0):
        encounter = gust_case.encounter(GustSpec("one_minus_cos", H, 0.01))
        full = exact_linear_response(artefact["S_A"], gust_case.S_E, encounter) @ artefact["S_C"].T
        reduced = exact_linear_response(rom.A_r, rom.R @ gust_case.S_E, encounter) @ rom.C_r.T
        errors.append(np.max(np.abs(reduced[:, M2] - full[:, M2])) / np.max(np.abs(full[:, M2])))
    return np.array(errors)


def test_rom_gust_response_error_is_bounded(case):
    """The control ROM (15 states, balanced on the six control inputs only, the seed's): its gust response is
    measured 12.8-14.6 % of the peak root moment off, against a control Bode error of 1.3 dB (16 %) in ω3/δ_a."""
    gust_case, artefact = case
    assert np.max(_rom_gust_errors(gust_case.rom, gust_case, artefact)) <= 0.15


def test_gust_aware_rom_reproduces_the_gust_response_within_its_bode_error(case):
    """A 30-state ROM balanced on [S_B, w G] (G the uniform vertical gust's shapes g and ĝ, weight 10:
    reduction.roms gust_weight) against the full linear model: 1-cos M2 errors measured 1.9-3.3 % of the peak,
    within its control Bode error (1.3 dB = 16 % in v3/δ_s and ω3/δ_a), and smaller than the classical 30-state
    ROM's at every gust length (measured 8.6, 7.8, 4.9 % at H = 6, 12, 24 m: 4.4, 3.5, 1.5 times; balancing on the
    controls alone misses the gust directions)."""
    from vfapipe.rom.balanced import balanced_truncation
    from vfapipe.rom.model import bode_errors, reduce

    gust_case, artefact = case
    reduction = reduce(gust_case.perturbation, [(30, None, "hankel", 10.0, ("vertical",))])
    gust_rom = reduction.roms[30]
    classical = balanced_truncation(artefact["S_A"], artefact["S_B"], artefact["S_C"], 30)
    errors = _rom_gust_errors(gust_rom, gust_case, artefact)
    omegas = np.logspace(-2, 0, 100)  # the configured Bode band, 0.01-1 rad/s (seed Fig. 4)
    bode_db = min(e["max_magnitude_error_db"] for e in bode_errors(reduction.linear, gust_rom, omegas).values())
    assert np.max(errors) <= 10.0 ** (bode_db / 20.0) - 1.0
    assert np.all(errors <= _rom_gust_errors(classical, gust_case, artefact) / 1.4)
    # the control input matrix stays R S_B (only the balancing saw the gust shapes)
    np.testing.assert_allclose(gust_rom.B_r, gust_rom.R @ reduction.linear.S_B, rtol=0, atol=1e-12)


@pytest.mark.parametrize("controller", ["open", "linear", "nonlinear", "rti"])
def test_zero_gust_run_equals_the_undisturbed_run(case, controller):
    gust_case, _ = case
    control = gust_case.control
    perturbation, rom = gust_case.perturbation, gust_case.rom
    zero = gust_case.encounter(GustSpec("one_minus_cos", 12.0, 0.0))
    # with the closed loop's sampling (one plant sample per interval): the seed campaign's run bit for bit
    run = gust_closed_loop(perturbation, rom, zero, controller, control, None, duration=1.0, substeps=1)
    undisturbed = closed_loop(perturbation, rom, np.zeros(perturbation.size), controller, duration=1.0,
                              dt=control.dt_s, H=control.horizon_steps, weights=_weights(gust_case.perturbation, control),
                              integrator=gust_case.integrator,
                              rti_model=control.rti_model if controller == "rti" else None)
    assert run.status == undisturbed.status == "completed"
    assert np.array_equal(run.outputs, undisturbed.outputs)
    assert np.array_equal(run.inputs, undisturbed.inputs)
    # with the campaign's sampling: equal to still air
    zero_run = gust_closed_loop(perturbation, rom, zero, controller, control, None, duration=1.0)
    still = gust_closed_loop(perturbation, rom, None, controller, control, None, duration=1.0)
    assert np.array_equal(zero_run.outputs_fine, still.outputs_fine)
    assert np.array_equal(zero_run.inputs, still.inputs)


def test_zero_length_preview_equals_no_preview(case):
    gust_case, _ = case
    control = gust_case.control
    encounter = gust_case.encounter(GustSpec("one_minus_cos", 6.0, 1.0))
    E_bar = preview_matrix(gust_case.rom, gust_case.S_E, control.dt_s)
    common = (gust_case.perturbation, gust_case.rom, encounter, "linear", control, None)
    without = gust_closed_loop(*common, duration=2.0)
    zero_length = gust_closed_loop(*common, preview_steps=0, E_bar=E_bar, duration=2.0)
    previewed = gust_closed_loop(*common, preview_steps=control.horizon_steps, E_bar=E_bar, duration=2.0)
    assert np.array_equal(without.inputs, zero_length.inputs)
    assert np.array_equal(without.outputs_fine, zero_length.outputs_fine)
    # the gust front reaches the wing at t = 1 s: a full preview acts before it
    early = without.t < 1.0
    assert np.max(np.abs(without.inputs[early])) < 1e-12  # the trim residual's round-off only
    assert np.max(np.abs(previewed.inputs[early])) > 1e-3


def test_preview_disturbance_enters_the_mpc_prediction(case):
    """The MPC's predicted states with a known disturbance e_i equal the model's recursion
    ξ_{i+1} = A ξ_i + B ν_i + e_i under its plan (Riccati path and condensed fast path)."""
    gust_case, _ = case
    control = gust_case.control
    mpc = mpc_controller(gust_case.rom, control.dt_s, control.horizon_steps, _weights(gust_case.perturbation, control), update=False)
    rng = np.random.default_rng(0)
    disturbance = rng.normal(size=(control.horizon_steps, gust_case.rom.A_r.shape[0])) * 1e-2
    s0 = rng.normal(size=gust_case.rom.A_r.shape[0]) * 1e-2
    mpc.step(s0, disturbance=disturbance)
    A, B = mpc.qp.A, mpc.qp.B
    state = s0
    for i in range(control.horizon_steps):
        state = A @ state + B @ mpc.last_plan[i] + disturbance[i]
        np.testing.assert_allclose(mpc.last_prediction[i], state, atol=1e-9 * (1 + np.abs(state).max()))


def test_alleviation_ratio_against_the_open_loop():
    gust = {"kind": "one_minus_cos", "H_m": 6.0, "amplitude_m_s": 1.0, "seed": None}
    records = [{"controller": "open", "gust": gust, "status": "completed", "incremental_root_moment_kNm": 2.0},
               {"controller": "linear", "gust": gust, "status": "completed", "incremental_root_moment_kNm": 1.5},
               {"controller": "rti", "gust": gust, "status": "mpc_failed", "incremental_root_moment_kNm": 9.0}]
    assert alleviation_ratios(records) == [None, 0.25, None]
    assert GustPoint("linear", GustSpec("turbulence", None, 0.77, 2), True).tokens()[-1] == "@preview=1"


def test_turbulence_root_moment_psd_matches_the_linear_prediction(case):
    """A 1200-s von Kármán turbulence run (σ_w = 0.77 m/s, L_w = 30.5 m) of the linearised aircraft with the gust
    inputs, stabilised by an LQR state feedback (the open-loop phugoid is unstable: no stationary response
    without a controller). Welch PSD of M2 against |H(iω)|² Φ(ω/V)/V, H = C (iω − A_cl)⁻¹ S_E G(iω) with G the
    strips' penetration delays e^{−iωΔ_s/V} and the Küssner response 1 − Σ A ik/(ik + β): band powers over
    0.2-15 rad/s (the short-period / first-bending band and above) within 10 % (measured 0.93-1.06)."""
    from scipy.linalg import solve_continuous_are
    from scipy.signal import welch

    from vfapipe.aero import gusts

    gust_case, artefact = case
    S_A, S_B, S_C = artefact["S_A"], artefact["S_B"], artefact["S_C"]
    gain = S_B.T @ solve_continuous_are(S_A, S_B, S_C.T @ S_C + 1e-4 * np.eye(S_A.shape[0]), np.eye(S_B.shape[1]))
    A_cl = S_A - S_B @ gain
    geometry, speed = gust_case.geometry, gust_case.geometry.speed
    sigma, length = 0.77, 30.48
    kussner = gusts.kussner_coefficients("fitted", 3)
    t = np.arange(0.0, 1200.0, 0.02)
    encounter = gusts.encounter(
        lambda xi: np.where(xi >= 0, gusts.turbulence_realisation(xi, sigma, length, "von_karman", 7), 0.0),
        geometry, t, np.array([0.0, 0.0, 1.0]), 0.0, kussner=kussner)
    moment = exact_linear_response(A_cl, gust_case.S_E, encounter) @ S_C[M2]
    settled = t >= 100.0
    frequency, power = welch(moment[settled], fs=1 / 0.02, nperseg=int(100 / 0.02))
    omega, measured = 2 * np.pi * frequency[1:], power[1:] / (2 * np.pi)  # one-sided per rad/s
    semichord = gust_case.perturbation.system.strips.semichord
    up = np.array([0.0, 0.0, 1.0])
    predicted = np.empty(omega.size)
    for k, w in enumerate(omega):  # one complex solve per frequency
        delay = np.exp(-1j * w * geometry.delay_m / speed)[:, None] * up
        lagged = delay * gusts.rational_sears(w * semichord / speed, *kussner)[:, None]
        response = S_C[M2] @ np.linalg.solve(1j * w * np.eye(A_cl.shape[0]) - A_cl,
                                             gust_case.S_E @ np.concatenate([delay.ravel(), lagged.ravel()]))
        predicted[k] = abs(response) ** 2 * gusts.turbulence_psd(w / speed, sigma, length) / speed
    for low, high in [(0.2, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 15.0)]:
        band = (omega >= low) & (omega < high)
        ratio = np.trapezoid(measured[band], omega[band]) / np.trapezoid(predicted[band], omega[band])
        assert ratio == pytest.approx(1.0, abs=0.10), (low, high, ratio)


def test_lateral_gust_excites_the_antisymmetric_motion_only(case):
    """A uniform lateral gust on the symmetric aircraft (linearised): the antisymmetric outputs (M1, v1, ω2, ω3,
    ψ2) respond, the symmetric ones (M2, v2, v3, ω1, ψ1) stay at round-off."""
    from dataclasses import replace

    from vfapipe.aero.gusts import encounter_from_config

    SYMMETRIC_OUTPUTS = [OUTPUT_NAMES.index(n) for n in ("M2", "v2", "v3", "omega1", "psi1")]
    ANTISYMMETRIC_OUTPUTS = [OUTPUT_NAMES.index(n) for n in ("M1", "v1", "omega2", "omega3", "psi2")]
    gust_case, artefact = case
    lateral = replace(gust_case.gusts, direction="lateral", duration_s=4.0)
    encounter = encounter_from_config(lateral, GustSpec("one_minus_cos", 12.0, 1.0), gust_case.geometry)
    outputs = exact_linear_response(artefact["S_A"], gust_case.S_E, encounter) @ artefact["S_C"].T
    antisymmetric = np.abs(outputs[:, list(ANTISYMMETRIC_OUTPUTS)]).max()
    assert antisymmetric > 1e-3
    assert np.abs(outputs[:, list(SYMMETRIC_OUTPUTS)]).max() <= 1e-8 * antisymmetric


def _summary_row(controller, H, preview, moment, tip, status="completed"):
    return {"controller": controller, "gust": {"kind": "one_minus_cos", "H_m": H, "amplitude_m_s": 1.0, "seed": None},
            "preview": preview, "status": status, "peak_root_moment_kNm": 25.0 + moment,
            "incremental_root_moment_kNm": moment, "peak_tip_deflection_m": tip, "peak_load_factor": 1.1,
            "peak_pitch_deg": 1.0, "bounds_reached": None if controller == "open" else True, "validity": {}}


def test_report_gust_section_is_drawn_from_the_artefact():
    """REPORT.md's gust section (reports/case_results.gust_section) on a hand-made artefact: every number in the
    alleviation table and the findings is the artefact's (ratios from alleviation_ratios, 1 − 0.5/1.0 = +0.50 ...);
    no section without the artefact."""
    from types import SimpleNamespace

    from vfapipe.reports.case_results import gust_section

    rows = [_summary_row("open", 6.0, False, 1.0, 0.1), _summary_row("linear", 6.0, False, 0.9, 0.2),
            _summary_row("linear", 6.0, True, 0.5, 0.3), _summary_row("open", 12.0, False, 0.8, 0.1),
            _summary_row("linear", 12.0, False, 1.2, 0.2), _summary_row("linear", 12.0, True, 0.6, 0.25)]
    ratios = alleviation_ratios(rows)
    assert ratios[:3] == [None, pytest.approx(0.1), pytest.approx(0.5)]
    runs = [{**row, "alleviation_ratio": ratio} for row, ratio in zip(rows, ratios, strict=True)]
    attrs = {"runs": runs, "aerodynamics": "kussner", "kussner": "fitted", "preview_steps": 10, "saturation": True,
             "rom_size": 15}
    text = "\n".join(gust_section(SimpleNamespace(attrs=attrs), [], Path(".")))
    assert "| linear | +0.10 | -0.50 |" in text
    assert "| linear + preview | +0.50 | +0.25 |" in text
    assert "1-cos H = 6 m, 1 m/s: the largest alleviation is linear + preview's, 50 %" in text
    assert "mean alleviation over the discrete gusts from -20 % to 38 %" in text  # (0.1 − 0.5)/2, (0.5 + 0.25)/2
    assert "linear, 1-cos H = 12 m, 1 m/s (1.50 × open loop)" in text
    assert "Peak tip deflection of the closed loops: 2.00 to 3.00 times" in text
    assert "15-state ROM" in text
    assert gust_section(None, [], Path(".")) == []
