"""Continuous turbulence on the full nonlinear plant (docs/theory_gusts.md): the power spectral density of the root
bending moment against the linear frequency-domain prediction |H(iω)|² Φ(ω/V)/V.

The flying wing (configs/flying_wing_quick.yaml) flies through a von Kármán field (σ_w = 0.77 m/s, L_w = 30.5 m,
seed 7, frozen, penetration delays, Küssner lag) under a continuous LQR state feedback u = −K q (the open-loop
phugoid is unstable: no stationary response without a controller); the plant is the full-order nonlinear model
(fused RHS with the gust, exponential integrator). The prediction uses only the linearisation at trim:
H = C (iω − S_A + S_B K)⁻¹ S_E G(iω), G the strips' delays e^{−iωΔ_s/V} and the Küssner response
1 − Σ A ik/(ik + β). Welch PSD (100-s segments after a 100-s settling time), band powers over 0.2–15 rad/s;
the issue's criterion is 10 %. The same realisation on the linearised plant (exact hold) is reported beside it:
its scatter about 1 is the statistical error of the finite record, which the nonlinear run shares.

    python benchmarks/gust_psd_benchmark.py [--duration 1200] [--sigma 0.77] [--rtol R] [--out results/gust_psd.json]

About 0.15–0.25 s of wall time per simulated second (2 cores shared); not part of ``run_benchmarks.py``.
Measured: σ_w = 0.077 m/s, 600 s: band ratios 0.93–1.09 against the prediction, nonlinear / linearised
0.993–1.003 (the linear regime: what is left is the record's statistical error); σ_w = 0.77 m/s, 1200 s:
0.98, 0.98, 1.06, 1.19, 1.03 (the linearised plant on the same realisation: 0.94–1.06), i.e. at the light
turbulence intensity of MIL-F-8785C the nonlinear plant puts 19 % more power into 4–8 rad/s than the linear
prediction. The integrator's error control (rtol 10⁻³ of the full state, trim included) is not the cause: it is
ten times coarser relative to the response at σ_w = 0.077 m/s, where the match is exact.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from vfapipe.config.loader import load_config  # noqa: E402

BANDS_RAD_S = ((0.2, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 15.0))
SIGMA_M_S, LENGTH_M, SEED = 0.77, 30.48, 7
SAMPLE_S, SETTLE_S, SEGMENT_S = 0.02, 100.0, 100.0


def exact_hold_response(A: np.ndarray, E: np.ndarray, d: np.ndarray, step: float) -> np.ndarray:
    """States (K, n) of ẋ = A x + E d(t) from rest, d (K, m) linear between samples ``step`` apart (first-order
    hold, one matrix exponential)."""
    n, m = E.shape
    generator = np.zeros((n + 2 * m, n + 2 * m))
    generator[:n, :n], generator[:n, n: n + m], generator[n: n + m, n + m:] = A, E, np.eye(m)
    transition = sla.expm(step * generator)
    Phi, B0, B1 = transition[:n, :n], transition[:n, n: n + m], transition[:n, n + m:]
    states = np.zeros((d.shape[0], n))
    for k in range(d.shape[0] - 1):  # one matrix-vector step per sample
        states[k + 1] = Phi @ states[k] + B0 @ d[k] + B1 @ (d[k + 1] - d[k]) / step
    return states


def band_ratios(moment: np.ndarray, predicted_psd, dt: float) -> list[float]:
    """Measured / predicted band powers of the Welch PSD of ``moment`` (after the settling time) over
    :data:`BANDS_RAD_S`; ``predicted_psd(omega)`` one-sided per rad/s."""
    from scipy.signal import welch

    frequency, power = welch(moment[int(SETTLE_S / dt):], fs=1 / dt, nperseg=int(SEGMENT_S / dt))
    omega, measured = 2 * np.pi * frequency[1:], power[1:] / (2 * np.pi)
    predicted = predicted_psd(omega)
    ratios = []
    for low, high in BANDS_RAD_S:
        band = (omega >= low) & (omega < high)
        ratios.append(float(np.trapezoid(measured[band], omega[band]) / np.trapezoid(predicted[band], omega[band])))
    return ratios


def psd_report(duration_s: float = 1200.0, sigma_m_s: float = SIGMA_M_S, rtol: float | None = None) -> dict:
    """The benchmark's dictionary (module docstring); ``rtol`` of the plant integrator (None: the config's)."""
    from dataclasses import replace

    from vfapipe.aero import gusts
    from vfapipe.campaigns.gust import GustCase
    from vfapipe.campaigns.open_loop import PLANT_METHOD, plant_linearisation
    from vfapipe.pipeline import rom_from_artefact, stage_reduce
    from vfapipe.structure.solvers import integrate_with
    from vfapipe.trim.perturbation import SIGNAL_NAMES

    cfg = load_config(REPO / "configs" / "flying_wing_quick.yaml")
    with tempfile.TemporaryDirectory() as out, threadpool_limits(1, "blas"):
        _, system, p, result = stage_reduce(cfg, Path(out), log=lambda message: None)
        artefact = result.artefact
        case = GustCase.build(p, rom_from_artefact(artefact, cfg.control.rom_size), cfg.control, cfg.gusts,
                              cfg.integrator)
        S_A, S_B, S_C = artefact["S_A"], artefact["S_B"], artefact["S_C"]
        root_moment = p.signals_matrix()[SIGNAL_NAMES.index("M2")]  # kNm per perturbation state
        gain = S_B.T @ sla.solve_continuous_are(S_A, S_B, S_C.T @ S_C + 1e-4 * np.eye(S_A.shape[0]),
                                                np.eye(S_B.shape[1]))
        A_cl = S_A - S_B @ gain
        geometry, speed = case.geometry, case.geometry.speed
        kussner = gusts.kussner_coefficients(cfg.gusts.kussner, cfg.gusts.kussner_terms)
        t = np.arange(0.0, duration_s, SAMPLE_S)
        up = np.array([0.0, 0.0, 1.0])
        field = gusts.encounter(
            lambda xi: np.where(xi >= 0, gusts.turbulence_realisation(xi, sigma_m_s, LENGTH_M, "von_karman", SEED), 0.0),
            geometry, t, up, 0.0, kussner=kussner)

        def rhs(time_s: float, y: np.ndarray) -> np.ndarray:
            flaps, thrust = p.inputs_to_full(-gain @ p.from_full(y))
            g, lagged = field.at(time_s)
            return system.rhs(y, flaps, thrust, gust=g, gust_lagged=lagged)

        started = time.perf_counter()
        settings = cfg.integrator if rtol is None else replace(cfg.integrator, rtol=rtol)
        history = integrate_with(settings, rhs, p.to_full(np.zeros(p.size)), t[-1], t,
                                 jacobian=plant_linearisation(system, p.trim), auto=PLANT_METHOD)
        wall = time.perf_counter() - started
        nonlinear = p.from_full(history.y) @ root_moment
        linear = exact_hold_response(A_cl, case.S_E, field.inputs(t), SAMPLE_S) @ root_moment
        semichord = system.strips.semichord

        def predicted(omega: np.ndarray) -> np.ndarray:
            values = np.empty(omega.size)
            for k, w in enumerate(omega):  # one complex solve per frequency
                delayed = np.exp(-1j * w * geometry.delay_m / speed)[:, None] * up
                lagged = delayed * gusts.rational_sears(w * semichord / speed, *kussner)[:, None]
                response = root_moment @ np.linalg.solve(1j * w * np.eye(A_cl.shape[0]) - A_cl,
                                                         case.S_E @ np.concatenate([delayed.ravel(), lagged.ravel()]))
                values[k] = abs(response) ** 2 * gusts.turbulence_psd(w / speed, sigma_m_s, LENGTH_M) / speed
            return values

        ratios_nonlinear = band_ratios(nonlinear, predicted, SAMPLE_S) if history.success else None
        ratios_linear = band_ratios(linear, predicted, SAMPLE_S)
    return {"config": "flying_wing_quick", "duration_s": duration_s, "sigma_m_s": sigma_m_s, "rtol": rtol,
            "length_m": LENGTH_M,
            "seed": SEED, "bands_rad_s": [list(band) for band in BANDS_RAD_S], "status": history.message,
            "nonlinear_band_ratios": ratios_nonlinear, "linearised_band_ratios": ratios_linear,
            "rms_root_moment_kNm": {"nonlinear": float(np.std(nonlinear)), "linearised": float(np.std(linear))},
            "nonlinear_over_linearised": None if ratios_nonlinear is None else
            [a / b for a, b in zip(ratios_nonlinear, ratios_linear, strict=True)],
            "within_10_percent": bool(ratios_nonlinear and max(abs(r - 1.0) for r in ratios_nonlinear) <= 0.10),
            "plant_wall_s": wall, "rhs_calls": int(history.n_rhs)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1200.0, help="simulated seconds (default 1200)")
    parser.add_argument("--sigma", type=float, default=SIGMA_M_S, help="turbulence intensity σ_w [m/s]")
    parser.add_argument("--rtol", type=float, default=None, help="plant integrator rtol (default: the config's)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    report = psd_report(args.duration, args.sigma, args.rtol)
    print(json.dumps(report, indent=2))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
