"""Any aircraft and any controller: a free flying wing written in the test (tests/campaigns/free_wing.py: other span,
two flaps, three engines, three channels, four outputs, Bryson weights) through build-model -> trim -> reduce ->
disturbance -> sweep-stability on 1-s runs, with nothing of seed Tables 2-3; a user controller (a discrete LQR in
tests/campaigns/lqr_user.py) in `vfa disturbance`, `vfa track` and from Python. Physics reference: on the linear
plant, the runner's trajectory under the user LQR equals an LQR simulation written here from the ROM and the full
linear model alone (exact ZOH of both, DARE gain) to 1e-10.
`vfa report` on the same wing writes its own results (modes, trim, ROMs, closed loop) with no seed verdicts.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.campaigns.free_wing import FREE_WING, write_free_wing
from tests.campaigns.lqr_user import lqr_gain, make_lqr, state_cost, zoh
from tests.helpers import CONFIGS
from vfapipe.campaigns.closed_loop import (
    closed_loop,
    is_stable,
    linear_closed_loop,
    phugoid_initial_condition,
)
from vfapipe.campaigns.controllers import parse_controllers
from vfapipe.campaigns.mpc_campaigns import mpc_weights
from vfapipe.cli import app
from vfapipe.config.errors import ConfigError
from vfapipe.config.loader import load_config
from vfapipe.pipeline import rom_from_artefact, stage_reduce

runner = CliRunner()
USER = "tests.campaigns.lqr_user:make_lqr"
OUTPUTS = [o["name"] for o in FREE_WING["outputs"]]
CHANNELS = list(FREE_WING["inputs"])


def _json(*args: str) -> dict:
    result = runner.invoke(app, [*args, "--json"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    directory = tmp_path_factory.mktemp("free_wing")
    return write_free_wing(directory), directory / "out"


@pytest.fixture(scope="module")
def chain(case):
    """JSON of build-model, trim, reduce, disturbance (nonlinear, linear and the user LQR) and sweep-stability."""
    config, out = case
    common = ["--config", str(config), "--out", str(out)]
    steps = {name: _json(name, *common) for name in ("build-model", "trim", "reduce")}
    steps["disturbance"] = _json("disturbance", *common, "--jobs", "1", "--controllers", f"nonlinear,linear,{USER}")
    steps["sweep-stability"] = _json("sweep-stability", *common, "--jobs", "1")
    return steps


def test_free_wing_runs_end_to_end_without_the_seed_tables(chain, case):
    _, out = case
    from vfapipe.io.artefacts import read_artefact

    rom = read_artefact(out / "rom.h5")
    assert rom.attrs["output_names"] == OUTPUTS and rom.attrs["input_names"] == CHANNELS
    assert rom["S_C"].shape[0] == 4 and rom["S_B"].shape[1] == 3
    disturbance = chain["disturbance"]
    assert disturbance["controllers"] == ["nonlinear", "linear", USER, "linear_system"]
    for name in ("nonlinear", "linear", USER, "linear_system"):
        (run,) = disturbance["runs"][name]
        assert run["status"] == "completed" and run["final_time_s"] == pytest.approx(1.0)
        assert run["v2_0_m_s"] == pytest.approx(-0.2, rel=1e-9)  # v2(0) = -1.0 q11(0) on the reference node
        assert set(run["peak_abs"]) == {"forward_speed_m_s", "sink_rate_m_s", "pitch_rad", "root_bending_kNm"}
        assert {"elevon_deg", "roll_deg", "thrust_N"} <= set(run)
    sweep = chain["sweep-stability"]
    assert sweep["controllers"] == ["linear", "nonlinear"] and np.shape(sweep["stable"]["linear"]) == (1, 1)
    text = json.dumps(chain)
    for seed_name in ("delta_s", "F_s", "omega3", "psi2", "Table"):
        assert seed_name not in text


def test_free_wing_report_has_its_own_results_and_no_seed_verdicts(chain, case):
    config, out = case
    payload = _json("report", "--config", str(config), "--out", str(out))
    assert payload["verdicts"] == {} or payload["verdicts"] == []
    text = (out / "REPORT.md").read_text()
    assert text.startswith("# free") or "free aircraft" in text.splitlines()[0]
    for seed_name in ("seed figures reproduced", "Fig. 9", "delta_s", "Table 3"):
        assert seed_name not in text


def test_user_lqr_regulates_the_full_plant_like_the_linear_mpc(chain):
    """Small disturbance (q11 = 0.2): the user LQR and the MPC both hold v2 near its start; the user run is kept
    under its own name in the artefact."""
    runs = chain["disturbance"]["runs"]
    user, linear = runs[USER][0], runs["linear"][0]
    assert user["peak_abs"]["forward_speed_m_s"] == pytest.approx(linear["peak_abs"]["forward_speed_m_s"], rel=0.2)


@pytest.fixture(scope="module")
def python_case(chain, case):
    config, out = case
    cfg = load_config(config)
    _, _, perturbation, result = stage_reduce(cfg, out, log=lambda message: None)
    rom = rom_from_artefact(result.artefact, cfg.control.rom_size)
    return cfg, perturbation, rom, result.artefact


def test_user_lqr_on_the_linear_plant_equals_an_independent_simulation(python_case):
    cfg, perturbation, rom, art = python_case
    S_A, S_B, S_C = art["S_A"], art["S_B"], art["S_C"]
    control = cfg.control
    weights = mpc_weights(control, OUTPUTS, CHANNELS, [o["quantity"] for o in FREE_WING["outputs"]],
                          ["rad", "rad", "N"])
    q0 = phugoid_initial_condition(perturbation, S_A, 0.5)
    duration = 4.0
    run = linear_closed_loop(S_A, S_B, S_C, rom, q0, duration, control.dt_s, control.horizon_steps, weights,
                             perturbation.signals_matrix(), controller=make_lqr(), perturbation=perturbation)
    # the independent simulation: ROM gain from its own ZOH and DARE, full linear plant by its own ZOH
    K = lqr_gain(*zoh(rom.A_r, rom.B_r, control.dt_s), state_cost(rom.C_r, weights.W1), weights.W2)
    A_bar, B_bar = zoh(S_A, S_B, control.dt_s)
    q, ys, us = q0.copy(), [], []
    for _ in range(int(round(duration / control.dt_s)) + 1):
        u = -K @ (rom.R @ q)
        ys.append(S_C @ q)
        us.append(u)
        q = A_bar @ q + B_bar @ u
    ys, us = np.array(ys), np.array(us)
    assert run.controller == "user_lqr" and run.outputs.shape == (21, 4)
    assert np.abs(run.outputs - ys).max() <= 1e-10 * np.abs(ys).max()
    assert np.abs(run.inputs - us).max() <= 1e-10 * np.abs(us).max()
    assert np.abs(run.v2[-5:]).max() < 0.5 * abs(run.v2[0])  # the LQR damps the phugoid


def test_user_lqr_object_in_the_nonlinear_closed_loop(python_case):
    """An object passed from Python: same runner as the campaigns; the first command is -K R q0."""
    cfg, perturbation, rom, art = python_case
    control = cfg.control
    weights = mpc_weights(control, OUTPUTS, CHANNELS, [o["quantity"] for o in FREE_WING["outputs"]],
                          ["rad", "rad", "N"])
    q0 = phugoid_initial_condition(perturbation, art["S_A"], 0.2)
    controller = make_lqr()
    run = closed_loop(perturbation, rom, q0, controller, duration=2.0, dt=control.dt_s, H=control.horizon_steps,
                      weights=weights, linear_model=(art["S_A"], art["S_B"], art["S_C"]))
    assert run.status == "completed" and run.t.size == 11
    first = -controller.K @ (rom.R @ q0)
    assert np.abs(run.inputs[0] - first).max() <= 1e-10 * np.abs(first).max()  # q0 through to_full and back
    assert run.plans is None and run.predicted_outputs is None  # the LQR gives no plan: none recorded
    assert is_stable(run) or np.abs(run.v2).max() <= 1.05 * abs(run.v2[0])


def test_controller_entries_are_checked():
    assert parse_controllers(f"linear,{USER}") == ["linear", USER]
    with pytest.raises(ConfigError) as error:
        parse_controllers("tests.campaigns.nowhere:make")
    assert error.value.path == "--controllers"
    with pytest.raises(ConfigError):
        parse_controllers("6dof")  # a tracking controller in a disturbance campaign
    assert parse_controllers("6dof", "tracking") == ["6dof"]


TRACK_SHORT = [
    "--set", "turns.omega_T_rad_s=[-0.025,0.0,0.025]", "--set", "turns.v_T_m_s=[0.0]",
    "--set", "tracking.omega_limit_rad_s=0.025", "--set", "tracking.max_duration_s=1.0",
]


def test_user_lqr_flies_vfa_track(tmp_path_factory):
    """The same user controller on the tracking campaign of the shipped quick flying wing (1-s flight)."""
    out = tmp_path_factory.mktemp("track_user")
    payload = _json("track", "--config", str(CONFIGS / "flying_wing_quick.yaml"), "--out", str(out), "--radius-m",
                    "1000", "--controllers", USER, "--jobs", "1", *TRACK_SHORT)
    (run,) = payload["runs"]
    assert run["controller"] == USER and run["status"] == "completed"
    assert run["duration_s"] == pytest.approx(1.0)


def test_user_controller_from_the_config(chain, case):
    config, out = case
    payload = _json("disturbance", "--config", str(config), "--out", str(out), "--jobs", "1",
                    "--set", f"control.controllers=[{USER}]")
    assert payload["controllers"] == [USER, "linear_system"]
    assert payload["runs"][USER][0]["status"] == "completed"


def test_worked_example_lqr_is_the_same_controller(python_case):
    """examples/lqr_controller.py (the documented example) gives the test's gain on the free wing."""
    from examples.lqr_controller import make_lqr as example_lqr
    from vfapipe.campaigns.closed_loop import controller_context

    cfg, perturbation, rom, art = python_case
    weights = mpc_weights(cfg.control, OUTPUTS, CHANNELS, [o["quantity"] for o in FREE_WING["outputs"]],
                          ["rad", "rad", "N"])
    context = controller_context(perturbation, rom, cfg.control.dt_s, cfg.control.horizon_steps, weights,
                                 linear_model=(art["S_A"], art["S_B"], art["S_C"]))
    example, user = example_lqr(), make_lqr()
    example.reset(context)
    user.reset(context)
    np.testing.assert_allclose(example.gain, user.K, rtol=1e-9, atol=1e-12 * np.abs(user.K).max())


def test_editing_a_user_controller_recomputes_its_cached_runs(chain, case, tmp_path, monkeypatch):
    """The cached runs of a user controller are keyed on its module's source: rerunning with nothing changed reuses
    them, an edit of the file recomputes them (and only them: the built-in controller's runs stay cached)."""
    from pathlib import Path

    from vfapipe.control.interface import controller_source_digest

    config, out = case
    module = tmp_path / "edited_user_lqr.py"
    source = Path(__file__).with_name("lqr_user.py").read_text()
    module.write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    entry = "edited_user_lqr:make_lqr"
    args = ("disturbance", "--config", str(config), "--out", str(out), "--jobs", "1",
            "--set", "control.q11_amplitudes=[0.5]", "--controllers", f"linear,{entry}")
    first = _json(*args)
    assert first["runs"][entry][0]["status"] == "completed"
    assert _json(*args)["runs_computed"] == 0
    digest = controller_source_digest(entry)
    module.write_text(source + "\n# an edit of the controller's code\n")
    assert controller_source_digest(entry) != digest
    assert _json(*args)["runs_computed"] == 1  # the user controller's run; the linear MPC's is reused
    assert controller_source_digest("linear") is None and controller_source_digest("nowhere_module:make") is None
