"""Speed of one MPC step (re-linearise + solve) on the flying wing's 15-state ROM, H = 15 (issue 11).

Timed (median CPU time of single calls after warm-up, interleaved, BLAS capped to one thread; the machine may be
shared: CPU time excludes descheduled time, and the ratios within one run are reliable):
  relinearise        eq. (19)-(20) at a state s: DiscreteModelBuilder (own φ1, the MPC's model) / one scipy expm
                     of size 2 N_s + 6 (relinearised_discrete_model, the reference)
  condensed fast     CondensedSolver factor + solve (the default solver's fast path)
  condensed          condensed QP of eq. (21) built and solved (the seed's formulation)
  riccati            Riccati recursion of eq. (21) factorised and solved (the fallback)
  nonlinear step     RelinearisingMPC.step, update=True (relinearise + solve): default "auto", Riccati, the former
                     default (Riccati with the expm model), condensed
  linear step        RelinearisingMPC.step, update=False (solve only)
  constrained step   linear MPC step with input bounds active (OSQP on the sparse QP, its set-up reused)
  *_consecutive_us   the nonlinear step alone in a tight loop (warm caches), compiled and numpy
  rti                the "rti" controller's step on the full plant state (fast projected RTI and exact
                     full-order RTI, ms) and the exact RTI's pieces (:func:`measure_rti`); ``transient``: the
                     exact RTI's former path, fast path and fast path with stage reuse, and the projected RTI
                     (directional Jacobians) and its former path (dense J projected), without and with reuse,
                     stepped in turn through the states of one 25-s closed loop, with their ratios
                     (:func:`measure_rti_transient`)
With numba installed the default pieces run the compiled kernels (vfapipe.jit); the ``*_numpy_us`` entries are
the numpy reference implementations of the same pieces (``compiled=False``), measured in the same rounds.

    python benchmarks/mpc_benchmarks.py [--case results/flying_wing] [--out results/mpc_benchmarks.json]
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

from vfapipe.config.loader import load_config  # noqa: E402
from vfapipe.control.constraints import InputBounds  # noqa: E402
from vfapipe.control.mpc import (  # noqa: E402
    CondensedSolver,
    MPCWeights,
    RelinearisingMPC,
    condensed_qp,
    riccati_factor,
)
from vfapipe.control.rti import RTI_REUSE_TOLERANCE  # noqa: E402
from vfapipe.pipeline import rom_from_artefact, stage_reduce  # noqa: E402
from vfapipe.rom.discrete import DiscreteModelBuilder, relinearised_discrete_model  # noqa: E402

DT, H = 0.2, 15


def median_us(function, calls: int = 300) -> float:
    for _ in range(10):
        function()
    times = []
    for _ in range(calls):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return 1e6 * statistics.median(times)


def interleaved_medians_us(functions: dict, calls: int) -> dict:
    """{name: median µs of CPU time (``time.thread_time``: time the thread was descheduled on a shared machine
    does not count)} with the functions called in turn, one call each per round (load drifts affect every entry
    alike, so the ratios hold)."""
    times: dict = {name: [] for name in functions}
    for _ in range(10):
        for function in functions.values():
            function()
    for _ in range(calls):
        for name, function in functions.items():
            started = time.thread_time()
            function()
            times[name].append(time.thread_time() - started)
    return {name: 1e6 * statistics.median(values) for name, values in times.items()}


def consecutive_median_us(function, calls: int) -> float:
    """Median CPU time [µs] of ``calls`` consecutive calls after warm-up: the step with its data and code in the
    caches, as in a loop that does nothing else (the interleaved medians have every other piece in between)."""
    for _ in range(10):
        function()
    times = []
    for _ in range(calls):
        started = time.thread_time()
        function()
        times.append(time.thread_time() - started)
    return 1e6 * statistics.median(times)


def measure(rom, calls: int = 300) -> dict:
    """Medians [µs] of the MPC pieces on the 15-state ROM ``rom`` (keys as printed by :func:`main`)."""
    weights = MPCWeights.paper()
    s = 0.05 * np.random.default_rng(0).standard_normal(rom.n_states)  # a state a few % off trim
    fast_model = DiscreteModelBuilder(rom, DT)
    numpy_model = DiscreteModelBuilder(rom, DT, compiled=False)
    A, B = fast_model(s)

    def model_at(x):
        return relinearised_discrete_model(rom, x, DT)

    solvers = ("auto", "riccati", "condensed")
    nonlinear = {name: RelinearisingMPC(fast_model, rom.C_r, weights, H, update=True, solver=name) for name in solvers}
    nonlinear_expm = RelinearisingMPC(model_at, rom.C_r, weights, H, update=True, solver="riccati")  # the former default
    linear = {name: RelinearisingMPC(fast_model, rom.C_r, weights, H, update=False, solver=name) for name in solvers}
    peak = np.abs(linear["riccati"].step(s))
    linear["riccati"].reset()
    bounds = InputBounds(-0.5 * peak, 0.5 * peak, np.full(6, -np.inf), np.full(6, np.inf))
    constrained = RelinearisingMPC(fast_model, rom.C_r, weights, H, update=False, bounds=bounds)
    condensed_solver = CondensedSolver(rom.C_r, weights, H)
    numpy_solver = CondensedSolver(rom.C_r, weights, H, compiled=False)
    nonlinear_numpy = RelinearisingMPC(numpy_model, rom.C_r, weights, H, update=True, compiled=False)
    linear_numpy = RelinearisingMPC(numpy_model, rom.C_r, weights, H, update=False, compiled=False)
    pieces = {
        "relinearise_expm_us": lambda: model_at(s),
        "relinearise_us": lambda: fast_model(s),
        "relinearise_numpy_us": lambda: numpy_model(s),
        "condensed_fast_factor_solve_us": lambda: condensed_solver.factor(A, B).solve(s),
        "condensed_fast_factor_solve_numpy_us": lambda: numpy_solver.factor(A, B).solve(s),
        "condensed_build_solve_us": lambda: condensed_qp(A, B, rom.C_r, weights, H).solve(s),
        "riccati_factor_solve_us": lambda: riccati_factor(A, B, rom.C_r, weights, H).solve(s),
        "nonlinear_step_us": lambda: nonlinear["auto"].step(s),
        "nonlinear_step_numpy_us": lambda: nonlinear_numpy.step(s),
        "nonlinear_step_riccati_us": lambda: nonlinear["riccati"].step(s),
        "nonlinear_step_riccati_expm_us": lambda: nonlinear_expm.step(s),
        "nonlinear_step_condensed_us": lambda: nonlinear["condensed"].step(s),
        "linear_step_us": lambda: linear["auto"].step(s),
        "linear_step_numpy_us": lambda: linear_numpy.step(s),
        "linear_step_riccati_us": lambda: linear["riccati"].step(s),
        "linear_step_condensed_us": lambda: linear["condensed"].step(s),
    }
    results = interleaved_medians_us(pieces, calls)
    for name in ("nonlinear_step", "nonlinear_step_numpy"):  # the same step in a tight loop (warm caches)
        results[f"{name}_consecutive_us"] = consecutive_median_us(pieces[f"{name}_us"], calls)
    results["constrained_linear_step_us"] = median_us(lambda: (constrained.reset(), constrained.step(s)), calls=20)
    constrained.reset()
    constrained.step(s)
    results["constrained_step_bounds_active"] = bool(constrained.bounds_active)
    results["fast_path_taken"] = condensed_solver.factor(A, B) is not None
    results["speedup_nonlinear_step"] = results["nonlinear_step_riccati_expm_us"] / results["nonlinear_step_us"]
    results["speedup_compiled_nonlinear_step"] = results["nonlinear_step_numpy_us"] / results["nonlinear_step_us"]
    results["jit_enabled"] = bool(condensed_solver.compiled and fast_model.compiled)
    return results


def cpu_ms(function, calls: int) -> tuple[float, list[float]]:
    """(median CPU ms, all CPU ms) of ``calls`` calls of ``function``."""
    times = []
    for _ in range(calls):
        started = time.thread_time()
        function()
        times.append(1e3 * (time.thread_time() - started))
    return statistics.median(times), times


def measure_rti(perturbation, rom, S_A, calls: int = 10) -> dict:
    """The "rti" controller's step (``control.rti_model``: "projected", the fast RTI on ``rom``'s basis, and
    "full", the exact full-order RTI) on the full plant state of the default disturbance q11(0) = 2, CPU-time
    medians [ms] (repeated steps from the same state: after the first, the projected RTI's "shifted" schedule
    evaluates its 2 Jacobians per step), the first step (3 SQP iterations for "projected") and the pieces of
    the exact RTI's step: full-order Jacobian, right-hand side, augmented exponential of size N + 7 (scipy's expm,
    the reference, and the top-row Padé of :func:`~vfapipe.control.horizon.expm_pade13`, interleaved), the
    (N + 6)-state time-varying Riccati recursion and the condensed QP that replaces it (interleaved; both solved)."""
    from vfapipe.campaigns.closed_loop import phugoid_initial_condition
    from vfapipe.control.horizon import affine_zoh_pade, condensed_tv_solve
    from vfapipe.control.internal_models import affine_zoh, perturbation_jacobian
    from vfapipe.control.rti import rti_controller

    weights = MPCWeights.paper()
    q = phugoid_initial_condition(perturbation, S_A, 2.0)
    u = np.zeros(perturbation.n_inputs)
    result: dict = {}
    for kind, n in (("projected", calls), ("full", max(2, calls // 4))):
        mpc = rti_controller(kind, perturbation, rom, weights, H, DT)[0]
        result[f"{kind}_first_step_ms"] = cpu_ms(lambda mpc=mpc: mpc.step(q), 1)[0]
        result[f"{kind}_step_ms"] = cpu_ms(lambda mpc=mpc: mpc.step(q), n)[0]
    J, G = perturbation_jacobian(perturbation, q, u)
    r = perturbation.rhs(q, u) - J @ q
    A, B, c = affine_zoh(J, G, r, DT)
    result["jacobian_ms"] = cpu_ms(lambda: perturbation_jacobian(perturbation, q, u), calls)[0]
    result["rhs_ms"] = cpu_ms(lambda: perturbation.rhs(q, u), calls)[0]
    zoh = {"full_zoh_ms": lambda: affine_zoh(J, G, r, DT), "full_zoh_pade_ms": lambda: affine_zoh_pade(J, G, r, DT)}
    result.update({name: value / 1e3 for name, value in interleaved_medians_us(zoh, 3).items()})
    S_C = perturbation.outputs_matrix()
    A_h, B_h, c_h = np.stack([A] * H), np.stack([B] * H), np.stack([c] * H)
    condensed = CondensedSolver(S_C, weights, H, compiled=False)
    qp = {"full_riccati_ms": lambda: riccati_factor(A_h, B_h, S_C, weights, H).solve(q, None, None, u, c_h),
          "full_condensed_ms": lambda: condensed_tv_solve(A_h, B_h, c_h, condensed, q, None, None, u)}
    result.update({name: value / 1e3 for name, value in interleaved_medians_us(qp, 3).items()})
    result["full_condensed_accepted"] = qp["full_condensed_ms"]() is not None
    result["n_states_full"], result["n_states_basis"] = int(perturbation.size), int(rom.n_states)
    result["speedup_projected_vs_full"] = result["full_step_ms"] / result["projected_step_ms"]
    return result


def closed_loop_states(perturbation, rom, q0, steps: int) -> np.ndarray:
    """Perturbation states q_0..q_{steps−1} (steps, N_q) of the default full-order RTI's closed loop with the full plant
    from q0 (the states a controller meets in a transient: each step's nominal is the previous plan shifted)."""
    from vfapipe.campaigns.closed_loop import closed_loop

    result = closed_loop(perturbation, rom, q0, "rti", duration=DT * (steps - 1), rti_model="full")
    return np.array([perturbation.from_full(y) for y in result.plant_states])[:steps]


def replay_ms(controllers: dict, states: np.ndarray, limits: dict | None = None) -> dict:
    """Every controller of ``controllers`` ({name: MPC}) stepped through the same state sequence (steps, n_x) in
    turn, one step each per state (load drifts affect all alike), the controllers named in ``limits`` only through
    the first ``limits[name]`` states: {name: (CPU ms per step, plans (steps, H, n_u))}."""
    limits = limits or {}
    times: dict = {name: [] for name in controllers}
    plans: dict = {name: [] for name in controllers}
    for k, q in enumerate(states):
        for name, mpc in controllers.items():
            if k >= limits.get(name, len(states)):
                continue
            started = time.thread_time()
            mpc.step(q)
            times[name].append(1e3 * (time.thread_time() - started))
            plans[name].append(mpc.last_plan.copy())
    return {name: (np.array(times[name]), np.array(plans[name])) for name in controllers}


def measure_rti_transient(perturbation, rom, S_A, steps: int = 126, q11: float = 2.0,
                          reference_steps: int = 20) -> dict:
    """The full-order RTI along one closed loop (:func:`closed_loop_states`, default disturbance q11(0) = 2,
    ``steps`` control steps from t = 0, default the whole 25-s run): CPU ms per step (median; max, which includes
    the first step from the zero plan) of the fast exact path ("fast": Padé ZOH + condensed QP, every stage
    fresh), the fast path with stage reuse (:data:`~vfapipe.control.rti.RTI_REUSE_TOLERANCE`, the default) and the
    projected RTI without and with stage reuse (lean fused RHS, directional projected Jacobians) and its former path
    (``projected*_former``: PerturbationModel.rhs and the dense Jacobian projected, :func:`former_projected_rti`),
    all stepped in turn through the same states, and of the former exact path ("reference": scipy expm + Riccati)
    through the first ``reference_steps`` of them (its plans equal the fast path's to round-off;
    ``ratio_fast_to_reference`` compares the two over those steps). Also the mean stages linearised (Jacobians for
    the projected RTI) per step and the largest plan difference relative to its peak from the fast path (for the
    projected ones: from the former projected path with the same reuse tolerance)."""
    from vfapipe.campaigns.closed_loop import phugoid_initial_condition
    from vfapipe.control.rti import rti_controller

    weights = MPCWeights.paper()
    states = closed_loop_states(perturbation, rom, phugoid_initial_condition(perturbation, S_A, q11), steps)
    variants = {"reference": ("full", dict(method="reference", reuse_tolerance=0.0)),
                "fast": ("full", dict(method="fast", reuse_tolerance=0.0)),
                "reuse": ("full", dict(method="fast", reuse_tolerance=RTI_REUSE_TOLERANCE)),
                "projected": ("projected", dict(reuse_tolerance=0.0)),
                "projected_reuse": ("projected", dict(reuse_tolerance=RTI_REUSE_TOLERANCE))}
    controllers = {name: rti_controller(kind, perturbation, rom, weights, H, DT, **options)[0]
                   for name, (kind, options) in variants.items()}
    for tolerance, name in ((0.0, "projected_former"), (RTI_REUSE_TOLERANCE, "projected_reuse_former")):
        controllers[name] = former_projected_rti(perturbation, rom, weights, tolerance)
    first = min(reference_steps, len(states))
    replayed = replay_ms(controllers, states, {"reference": first})
    result: dict = {"q11": q11, "steps": int(len(states)), "reference_steps": first,
                    "reuse_tolerance": RTI_REUSE_TOLERANCE}
    for name, (times, plans) in replayed.items():
        prefix = name if name.startswith("projected") else f"full_{name}"
        base_name = "fast"
        if name.startswith("projected"):
            base_name = "projected_reuse_former" if "reuse" in name else "projected_former"
        base = replayed[base_name][1][: len(plans)]
        result[f"{prefix}_step_ms"] = float(np.median(times))
        result[f"{prefix}_step_max_ms"] = float(times.max())
        mpc = controllers[name]
        count = mpc.n_jacobians if name.startswith("projected") else mpc.n_linearisations
        result[f"{prefix}_linearisations_per_step"] = count / len(times)
        result[f"{prefix}_plan_difference"] = float(np.abs(plans - base).max() / np.abs(base).max())
    fast_first = float(np.median(replayed["fast"][0][:first]))
    result["full_fast_first_steps_ms"] = fast_first
    result["ratio_fast_to_reference"] = fast_first / result["full_reference_step_ms"]
    result["ratio_reuse_to_fast"] = result["full_reuse_step_ms"] / result["full_fast_step_ms"]
    result["ratio_reuse_to_reference"] = result["ratio_reuse_to_fast"] * result["ratio_fast_to_reference"]
    result["ratio_projected_reuse_to_projected"] = result["projected_reuse_step_ms"] / result["projected_step_ms"]
    result["ratio_projected_to_former"] = result["projected_step_ms"] / result["projected_former_step_ms"]
    result["ratio_projected_reuse_to_former"] = (result["projected_reuse_step_ms"]
                                                 / result["projected_reuse_former_step_ms"])
    return result


def former_projected_rti(perturbation, rom, weights, reuse_tolerance: float):
    """The projected RTI as it was before its directional Jacobians: the nominal on PerturbationModel.rhs and every
    stage's R J R⁺, R G from the dense full-order Jacobian (:func:`~vfapipe.control.internal_models.perturbation_jacobian`),
    the same linear part L; the reference of the ``projected*`` entries of :func:`measure_rti_transient`."""
    from vfapipe.control.internal_models import perturbation_jacobian
    from vfapipe.control.rti import ProjectedRTIMPC

    def jacobian(q, u):
        return perturbation_jacobian(perturbation, q, u)

    return ProjectedRTIMPC(perturbation.rhs, jacobian, rom.R, rom.R_pinv, perturbation.outputs_matrix(), weights, H,
                           DT, reuse_tolerance=reuse_tolerance)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=Path, default=Path("results/flying_wing"))
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    threadpool_limits(1)
    cfg = load_config(REPO / "configs" / "flying_wing.yaml")
    _, _, perturbation, reduced = stage_reduce(cfg, args.case, log=lambda message: None)
    rom = rom_from_artefact(reduced.artefact, 15)
    results = measure(rom)
    results["rti"] = measure_rti(perturbation, rom, reduced.artefact["S_A"])
    results["rti"]["transient"] = measure_rti_transient(perturbation, rom, reduced.artefact["S_A"])
    for key, value in [*results.items(), *results["rti"].items(), *results["rti"]["transient"].items()]:
        if key not in ("rti", "transient"):
            print(f"{key:32s} {value:10.4g}" if isinstance(value, float) else f"{key:32s} {value}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
