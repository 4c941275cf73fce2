"""Tracking benchmarks (issue 12): turn-library build time, MPC step time with references (median µs) for the
three controllers and the "projected" internal model, and (not in ``--quick``) the wall time of the 300-m circle
and of the 1500-m square under the nonlinear MPC, with the seed's internal model (which diverges at 300 m within
seconds and at the first corner of the square: its wall time is that of the flight until the divergence, recorded
with the status) and with ``tracking.internal_model = projected`` (which flies both paths). Each flight is flown
for ``--fraction`` of its path time (default 1/4, ``make bench``) and the whole-path wall time extrapolated
linearly; ``--fraction 1`` flies the whole lap and square. Flights use the exponential plant integrator (the
config default) and one BLAS thread.

    python benchmarks/tracking_benchmark.py --out results/tracking_benchmark.json [--quick] [--grid default]
        [--fraction 1]

``run_benchmarks.py`` includes :func:`tracking_report` under the key ``tracking``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from vfapipe.campaigns.mpc_campaigns import mpc_weights  # noqa: E402
from vfapipe.campaigns.tracking import TrackingPoint, make_controller  # noqa: E402
from vfapipe.config.loader import load_config  # noqa: E402
from vfapipe.pipeline import tracking_case  # noqa: E402

FLYING_WING = REPO / "configs" / "flying_wing.yaml"
COARSE = ["turns.omega_T_rad_s=[-0.1,-0.075,-0.05,-0.025,0.0,0.025,0.05,0.075,0.1]", "turns.v_T_m_s=[-1.0,0.0,1.0]"]
MPC_STEPS = 50
STEP_CASES = (("nonlinear", "seed"), ("linear", "seed"), ("6dof", "seed"), ("nonlinear", "projected"))
FLIGHTS = (("circle_300m_one_lap", "circle", 300.0), ("square_1500m", "square", 1500.0))
FLIGHT_FRACTION = 0.25  # of the path time flown in `make bench` (the whole square takes minutes even unloaded)


def mpc_step_times(case, name: str, internal_model: str = "seed") -> float:
    """Median wall time [µs] of the MPC step with references (``update_reference`` included) at states along
    the way from level trim to the steady 0.05 rad/s turn."""
    control = case.cfg.control
    controller = make_controller(name, case.perturbation, case.rom, control.dt_s, control.horizon_steps,
                                 mpc_weights(control), case.six_dof, internal_model, case.library)
    j = int(np.flatnonzero(case.library.v_T == 0.0)[0])
    i = int(np.argmin(np.abs(case.library.omega_T - 0.05)))
    turn = case.perturbation.from_full(case.library.states[i, j])
    y_ref, u_ref = case.library.references(0.05, 0.0)
    if controller.update_reference is not None:
        controller.update_reference(0.05, 0.0, u_ref)  # warm-up: the first use linearises the library corners
    times = []
    for k in range(MPC_STEPS):
        s = controller.project(turn * (k / MPC_STEPS))
        tic = time.perf_counter()
        if controller.update_reference is not None:
            controller.update_reference(0.05, 0.0, u_ref)
        controller.mpc.step(s, y_ref, u_ref)
        times.append(time.perf_counter() - tic)
    return 1e6 * statistics.median(times)


def tracking_report(quick: bool, grid: str = "coarse", fraction: float = FLIGHT_FRACTION) -> dict:
    """Library build [s], MPC step medians [µs] and, unless ``quick``, the two nonlinear-MPC flights per internal
    model, each flown for ``fraction`` of its path time (wall [s], simulated [s], status, max error [m], and for a
    flight that completed its fraction the wall time of the whole path extrapolated linearly in simulated time,
    ``path_wall_extrapolated_s``)."""
    cfg = load_config(FLYING_WING, COARSE if grid == "coarse" else [])
    report: dict = {"grid": grid, "library_points": len(cfg.turns.omega_T_rad_s) * len(cfg.turns.v_T_m_s)}
    with threadpool_limits(1, "blas"), tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        from vfapipe.pipeline import stage_reduce, stage_turns

        stage_reduce(cfg, out, log=lambda m: None)
        tic = time.perf_counter()
        stage_turns(cfg, out, log=lambda m: None)
        report["library_build_s"] = time.perf_counter() - tic
        case = tracking_case(cfg, out, need_six_dof=True)
        report["mpc_step_median_us"] = {f"{name}_{model}": mpc_step_times(case, name, model)
                                        for name, model in STEP_CASES}
        if not quick:
            for model in ("seed", "projected"):
                for label, trajectory, size in FLIGHTS:
                    point = TrackingPoint("nonlinear", trajectory, size)
                    path_time = case.duration(point.path())
                    tracking = replace(cfg.tracking, internal_model=model, max_duration_s=fraction * path_time)
                    tic = time.perf_counter()
                    result = replace(case, cfg=replace(cfg, tracking=tracking)).run(point)
                    wall = time.perf_counter() - tic
                    simulated = float(result.t[-1])
                    report[f"{label}_{model}"] = {
                        "wall_s": wall, "status": result.status, "simulated_s": simulated,
                        "max_error_m": result.max_error, "path_time_s": path_time, "fraction": fraction,
                        "path_wall_extrapolated_s": wall * path_time / simulated
                        if result.status == "completed" and simulated > 0 else None,
                    }
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "results" / "tracking_benchmark.json")
    parser.add_argument("--quick", action="store_true", help="library and MPC steps only (no flights)")
    parser.add_argument("--grid", choices=("default", "coarse"), default="coarse")
    parser.add_argument("--fraction", type=float, default=FLIGHT_FRACTION, help="of each path flown (1: whole)")
    args = parser.parse_args(argv)
    report = tracking_report(args.quick, args.grid, args.fraction)
    text = json.dumps(report, indent=2, default=lambda o: np.asarray(o).tolist())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
