"""Point loads with a time history (issue 9, item 7): F(t) = f(t) F in `vfa vibrate`.

Independent reference: the linear modal solution of the same FE model (scipy eigh of the reduced K, M; the
same lowest modes), x_i'' + w_i^2 x_i = phi_i(tip) F f(t): closed form 1 - cos(w_i t) for a step, and an
independent ODE integration (solve_ivp) for the 1-cos pulse.  Small load (tip deflection ~1e-4 L): the
nonlinear intrinsic solution must agree with the linear one to 1e-3 of the peak.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from tests.helpers import CONFIGS, shipped
from tests.test_cli import run
from vfapipe.structure.cases import run_vibration
from vfapipe.structure.load_history import history_factor
from vfapipe.structure.model import build_structural_model

N_MODES, FORCE, DURATION = 8, -0.1, 2.0


def _case(history: str):
    cfg = shipped("cantilever", f"modes.n_modes={N_MODES}", f"loads.0.force_N=[0,0,{FORCE}]",
                  f"loads.0.history={history}", f"vibration.duration_s={DURATION}", "vibration.output_dt_s=0.05")
    model = build_structural_model(cfg)
    case = run_vibration(cfg, model)
    assert case.history.success
    return cfg, model, case.history.t, case.node_displacements[:, case.tip_names.index("tip"), 2]


def _linear_modes(model):
    t = model.fe.constraint
    k, m = t.T @ model.fe.stiffness @ t, t.T @ model.fe.mass @ t
    # M is singular (no rotary inertia in bending): solve M v = mu K v, mu = 1/w^2, largest mu first
    mu, vec = scipy.linalg.eigh(m, k, subset_by_index=[m.shape[0] - N_MODES, m.shape[0] - 1])
    mu, vec = mu[::-1], vec[:, ::-1]
    vec = vec / np.sqrt(np.einsum("ij,ik,kj->j", vec, m, vec))  # mass-normalised
    tip_w = 6 * model.mesh.node_names["tip"] + 2
    return 1.0 / np.sqrt(mu), (t @ vec)[tip_w]  # frequencies (N,), phi_i at the tip w dof (N,)


def test_history_factors():
    from vfapipe.config.schema import LoadHistoryConfig as H

    assert [history_factor(H("step", start_s=1.0), t) for t in (0.5, 1.0, 2.0)] == [0.0, 1.0, 1.0]
    assert [history_factor(H("ramp", 1.0, 2.0), t) for t in (0.5, 2.0, 4.0)] == [0.0, 0.5, 1.0]
    pulse = [history_factor(H("one_minus_cos", 0.0, 2.0), t) for t in (0.5, 1.0, 2.5)]
    np.testing.assert_allclose(pulse, [0.5, 1.0, 0.0], atol=1e-15)
    assert history_factor(H("table", times_s=[0.0, 1.0], factors=[0.0, 4.0]), 0.25) == 1.0
    assert history_factor(None, 3.0) == 1.0


def test_step_tip_load_matches_linear_modal_superposition():
    _, model, t, w = _case("{kind: step}")
    omega, phi = _linear_modes(model)
    expected = (phi**2 * FORCE / omega**2) @ (1.0 - np.cos(np.outer(omega, t)))
    assert np.abs(w - expected).max() < 1e-3 * np.abs(expected).max()


def test_one_minus_cos_pulse_matches_an_independent_modal_integration():
    _, model, t, w = _case("{kind: one_minus_cos, start_s: 0.2, duration_s: 0.5}")
    omega, phi = _linear_modes(model)

    def rhs(time, x):
        f = 0.5 * (1 - np.cos(2 * np.pi * (time - 0.2) / 0.5)) if 0.2 <= time <= 0.7 else 0.0
        return np.concatenate([x[N_MODES:], -omega**2 * x[:N_MODES] + phi * FORCE * f])

    sol = scipy.integrate.solve_ivp(rhs, (0, DURATION), np.zeros(2 * N_MODES), t_eval=t, rtol=1e-10, atol=1e-14,
                                    max_step=0.01)
    expected = phi @ sol.y[:N_MODES]
    assert np.abs(w - expected).max() < 1e-3 * np.abs(expected).max()
    assert np.abs(w[t < 0.2]).max() < 1e-12  # nothing before the pulse


@pytest.mark.parametrize("history, field", [
    ("{kind: ramp}", "loads[0].history.duration_s"),
    ("{kind: table, times_s: [0, 1], factors: [1]}", "loads[0].history.factors"),
    ("{kind: table, times_s: [1, 0], factors: [0, 1]}", "loads[0].history.times_s"),
    ("{kind: pulse}", "loads[0].history.kind"),
])
def test_bad_histories_are_config_errors(tmp_path, history, field):
    code, _, stderr = run("vibrate", "--config", str(CONFIGS / "cantilever.yaml"), "--out", str(tmp_path),
                          "--set", f"loads.0.history={history}")
    assert code == 2 and len(stderr.strip().splitlines()) == 1 and field in stderr
