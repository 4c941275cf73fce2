"""Share of a whole 25-s closed-loop run's wall time spent in the MPC (issue 11, "Performance").

Runs the default disturbance (q11(0) = 1, seed weights, full nonlinear plant) under the re-linearising MPC twice:
with the compiled step kernels (vfapipe.jit) and with the numpy reference (``compiled=False``), timing every
``RelinearisingMPC.step`` call (CPU time of the thread and wall time). One process, one BLAS thread.

    python studies/mpc_step_share.py [--case results/flying_wing] [--q11 1.0] [--controller nonlinear]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from vfapipe.campaigns import closed_loop as closed_loop_module  # noqa: E402
from vfapipe.campaigns.mpc_campaigns import ClosedLoopPoint  # noqa: E402
from vfapipe.control.mpc import RelinearisingMPC  # noqa: E402
from vfapipe.pipeline import closed_loop_case  # noqa: E402
from vfapipe.rom.discrete import DiscreteModelBuilder  # noqa: E402


def timed_run(case, point: ClosedLoopPoint, compiled: bool) -> dict:
    """One closed-loop run with every MPC step timed; the MPC is built with ``compiled`` (model and solver)."""
    step_cpu, step_wall, kinds = [], [], []
    original_step = RelinearisingMPC.step

    def step(self, *args, **kwargs):
        started_cpu, started_wall = time.thread_time(), time.perf_counter()
        value = original_step(self, *args, **kwargs)
        step_cpu.append(time.thread_time() - started_cpu)
        step_wall.append(time.perf_counter() - started_wall)
        kinds.append(type(self.qp).__name__)
        return value

    def controller(rom, dt, H, weights, update, bounds=None):
        return RelinearisingMPC(DiscreteModelBuilder(rom, dt, compiled=compiled), rom.C_r, weights, H, update=update,
                                bounds=bounds, compiled=compiled)

    original_controller = closed_loop_module.mpc_controller
    RelinearisingMPC.step, closed_loop_module.mpc_controller = step, controller
    try:
        started, started_cpu = time.perf_counter(), time.thread_time()
        result = case.run(point)
        wall, cpu = time.perf_counter() - started, time.thread_time() - started_cpu
    finally:
        RelinearisingMPC.step, closed_loop_module.mpc_controller = original_step, original_controller
    return {
        "compiled": compiled,
        "status": result.status,
        "run_wall_s": wall,
        "run_cpu_s": cpu,
        "mpc_steps": len(step_cpu),
        "mpc_first_step_cpu_s": step_cpu[0],  # includes loading the compiled kernels (numba cache) once per process
        "mpc_cpu_s": float(np.sum(step_cpu)),
        "mpc_cpu_s_after_first": float(np.sum(step_cpu[1:])),
        "mpc_share_of_cpu": float(np.sum(step_cpu) / cpu),
        "mpc_share_of_cpu_after_first": float(np.sum(step_cpu[1:]) / cpu),
        "mpc_wall_s": float(np.sum(step_wall)),
        "mpc_share_of_wall": float(np.sum(step_wall) / wall),
        "mpc_step_median_us": 1e6 * statistics.median(step_cpu),
        "mpc_step_mean_after_first_us": 1e6 * float(np.mean(step_cpu[1:])),
        "riccati_fallback_steps": kinds.count("RiccatiFactor"),
        "inputs": result.inputs,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=Path, default=REPO / "results" / "flying_wing")
    parser.add_argument("--q11", type=float, default=1.0)
    parser.add_argument("--controller", default="nonlinear")
    parser.add_argument("--numpy-first", action="store_true", help="run the numpy reference first")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    threadpool_limits(1)
    case = closed_loop_case(str(REPO / "configs" / "flying_wing.yaml"), (), str(args.case), "")
    point = ClosedLoopPoint(args.controller, q11=args.q11)
    order = (False, True) if args.numpy_first else (True, False)
    runs = sorted((timed_run(case, point, compiled) for compiled in order), key=lambda run: not run["compiled"])
    difference = float(np.abs(runs[0]["inputs"] - runs[1]["inputs"]).max() / np.abs(runs[1]["inputs"]).max())
    for run in runs:
        run.pop("inputs")
    report = {"q11": args.q11, "controller": args.controller, "runs": runs,
              "max_input_difference_relative": difference}
    text = json.dumps(report, indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
