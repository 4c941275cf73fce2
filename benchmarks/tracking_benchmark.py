"""Tracking benchmarks (issue 12): turn-library build time, MPC step time with references (median µs) for the
three controllers, and optionally (``--flights``) the wall time of one full 300-m circle and of the 1500-m square
under the nonlinear MPC (both long: the plant takes several wall seconds per simulated second).

    python benchmarks/tracking_benchmark.py --out results/tracking_benchmark.json [--flights] [--grid coarse]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from vfapipe.campaigns.tracking import TrackingPoint, make_controller  # noqa: E402
from vfapipe.config.loader import load_config  # noqa: E402
from vfapipe.control.mpc import MPCWeights  # noqa: E402
from vfapipe.pipeline import tracking_case  # noqa: E402

FLYING_WING = REPO / "configs" / "flying_wing.yaml"
COARSE = ["turns.omega_T_rad_s=[-0.1,-0.075,-0.05,-0.025,0.0,0.025,0.05,0.075,0.1]", "turns.v_T_m_s=[-1.0,0.0,1.0]"]
MPC_STEPS = 50


def mpc_step_times(case, name: str) -> float:
    """Median wall time [µs] of ``mpc.step(s, y_ref, u_ref)`` at states along a steady 0.05 rad/s turn."""
    control = case.cfg.control
    controller = make_controller(name, case.perturbation, case.rom, control.dt_s, control.horizon_steps,
                                 MPCWeights.paper(), case.six_dof)
    turn = case.perturbation.from_full(case.library.states[-1, case.library.v_T.size // 2])
    y_ref, u_ref = case.library.references(0.05, 0.0)
    times = []
    for k in range(MPC_STEPS):
        s = controller.project(turn * (k / MPC_STEPS))
        tic = time.perf_counter()
        controller.mpc.step(s, y_ref, u_ref)
        times.append(time.perf_counter() - tic)
    return 1e6 * statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=REPO / "results" / "tracking_benchmark.json")
    parser.add_argument("--flights", action="store_true", help="also fly the 300-m circle and the square")
    parser.add_argument("--grid", choices=("default", "coarse"), default="coarse")
    args = parser.parse_args(argv)
    cfg = load_config(FLYING_WING, COARSE if args.grid == "coarse" else [])
    report: dict = {"grid": args.grid}
    with threadpool_limits(1, "blas"), tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        from vfapipe.pipeline import stage_reduce, stage_turns

        stage_reduce(cfg, out, log=lambda m: None)
        tic = time.perf_counter()
        stage_turns(cfg, out, log=lambda m: None)
        report["library_build_s"] = time.perf_counter() - tic
        report["library_points"] = len(cfg.turns.omega_T_rad_s) * len(cfg.turns.v_T_m_s)
        case = tracking_case(cfg, out, need_six_dof=True)
        report["mpc_step_median_us"] = {name: mpc_step_times(case, name) for name in ("nonlinear", "linear", "6dof")}
        if args.flights:
            for label, point in (("circle_300m_one_lap", TrackingPoint("nonlinear", "circle", 300.0)),
                                 ("square_1500m", TrackingPoint("nonlinear", "square", 1500.0))):
                tic = time.perf_counter()
                result = case.run(point)
                report[label] = {"wall_s": time.perf_counter() - tic, "status": result.status,
                                 "simulated_s": float(result.t[-1]), "max_error_m": result.max_error}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2, default=lambda o: np.asarray(o).tolist()))
    print(json.dumps(report, indent=2, default=lambda o: np.asarray(o).tolist()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
