"""Plant cost of the closed loop (docs/studies/plant_integrator.md §7, docs/studies/closed_loop_performance.md §4):
the fused full-order right-hand side (vfapipe/aero/fused.py; compiled, vfapipe/aero/fused_kernel.py, and its numpy
reference) against the term-by-term one and as the closed loop calls it (inputs bound once per interval), and
closed-loop runs of the Fig. 11 grid with the previous plant-integrator path and now, in the same process (ratios
are what this shared machine measures reliably): the 25-s far-from-trim runs v2(0) = 5 m/s, M2(0) = 40 kNm and
v2(0) = 0.5 m/s, M2(0) = 40 kNm under the linear MPC, and a sample of the default 8 x 8 grid (both controllers) from
which the sweep's cost on 2 workers is extrapolated.

"Before" is the path of the previous release: the component-wise error scale, J evaluated at each run's first
state with the refresh rules (3 levels, REFRESH_LEVEL), step matrices computed per run, the RHS through
``AeroelasticSystem.rhs``. "Now": J at trim once per process with the step matrices shared by all runs, the modal
coordinates as one error group, no refresh in the closed loop, the kernel's inputs bound once per interval.

    python benchmarks/plant_benchmarks.py [--quick] [--no-sample] [--out results/plant_benchmarks.json]

``--quick``: the RHS timings of the 50-mode flying wing only (seconds; no closed-loop run); ``--rhs-only``: those
of the 120-mode flying wing (the default model; no closed-loop run).

``run_benchmarks.py`` reports the same dictionary under the key ``plant``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from vfapipe.config.loader import load_config  # noqa: E402

FLYING_WING = REPO / "configs" / "flying_wing.yaml"
POINT = {"controller": "linear", "v2_m_s": 5.0, "M2_kNm": 40.0}
"""The far-from-trim point of the default Fig. 11 grid named by the performance target (diverges after 2.4 s with
the classical-balancing control ROM)."""
STABLE_POINT = {"controller": "linear", "v2_m_s": 0.5, "M2_kNm": 40.0}
"""The most expensive run of the default grid that completes its 25 s (the previous path's 19 800 RHS)."""
SWEEP_SAMPLE = [(controller, v2, m2) for controller in ("linear", "nonlinear")
                for v2, m2 in ((0.5, 0.0), (2.0, 10.0), (1.0, 30.0), (4.0, 20.0), (6.0, 50.0))]
"""(controller, v2(0) [m/s], M2(0) [kNm]) of the grid sample: near trim, inside the stable region, near each
boundary and beyond it, both controllers (the 128 runs of the default sweep are extrapolated from these 10)."""


def _per_call(func, calls: int) -> float:
    func()
    started = time.perf_counter()
    for _ in range(calls):
        func()
    return (time.perf_counter() - started) / calls


def rhs_times(system, states: dict[str, np.ndarray], flaps, thrust, rounds: int = 5, calls: int = 200) -> dict:
    """Median per-call time [µs] of the fused RHS (through ``system.rhs``; ``bound``: as the closed loop calls it,
    :meth:`~vfapipe.aero.fused.FusedRhs.bound`; ``bound_dense``: the same with the dense operands, the fall-back
    of the nodal form, vfapipe/aero/fused.py), its numpy reference and the term-by-term RHS at each state,
    interleaved round by round, and the largest relative difference between them."""
    from vfapipe.aero.fused import FusedRhs

    out = {}
    system.rhs(next(iter(states.values())), flaps, thrust)  # builds the fused RHS (and compiles its kernel)
    dense = FusedRhs.from_system(system, nodal=False)
    for name, y in states.items():
        fused, terms, numpy_fused, bound, bound_dense = [], [], [], [], []
        interval, dense_interval = system.fused.bound(flaps, thrust), dense.bound(flaps, thrust)
        for _ in range(rounds):
            fused.append(_per_call(lambda y=y: system.rhs(y, flaps, thrust), calls))
            bound.append(_per_call(lambda y=y, f=interval: f(y), calls))
            bound_dense.append(_per_call(lambda y=y, f=dense_interval: f(y), calls))
            terms.append(_per_call(lambda y=y: system.rhs_terms(y, flaps, thrust), calls))
            numpy_fused.append(_per_call(lambda y=y: system.fused.numpy_rhs(y, flaps, thrust), calls))
        reference = system.rhs_terms(y, flaps, thrust)
        numpy_value = system.fused.numpy_rhs(y, flaps, thrust)
        out[name] = {"fused_us": 1e6 * float(np.median(fused)), "terms_us": 1e6 * float(np.median(terms)),
                     "bound_us": 1e6 * float(np.median(bound)),
                     "nodal_form": bool(system.fused.nodal),
                     "bound_dense_us": 1e6 * float(np.median(bound_dense)),
                     "dense_over_nodal": float(np.median(bound_dense) / np.median(bound)),
                     "nodal_vs_dense_max_rel_difference": float(
                         np.abs(interval(y) - dense_interval(y)).max() / np.abs(dense_interval(y)).max()),
                     "fused_numpy_us": 1e6 * float(np.median(numpy_fused)),
                     "ratio": float(np.median(terms) / np.median(fused)),
                     "compiled_ratio": float(np.median(numpy_fused) / np.median(fused)),
                     "max_rel_difference": float(np.abs(system.rhs(y, flaps, thrust) - reference).max()
                                                 / np.abs(reference).max()),
                     "compiled_vs_numpy_max_rel_difference": float(
                         np.abs(system.rhs(y, flaps, thrust) - numpy_value).max() / np.abs(numpy_value).max())}
    return out


@contextmanager
def previous_path(active: bool):
    """The plant-integrator path of the previous release while ``active`` (module docstring): monkeypatches
    ``closed_loop.plant_linearisation`` (a new component-wise, lazily anchored Linearisation with the refresh rules
    per run) and ``closed_loop.interval_rhs`` (``system.rhs`` per call), to time both paths in the same process."""
    from vfapipe.campaigns import closed_loop
    from vfapipe.campaigns.open_loop import plant_jacobian
    from vfapipe.structure.exponential import Linearisation

    saved = closed_loop.plant_linearisation, closed_loop.interval_rhs
    if active:
        closed_loop.plant_linearisation = lambda system, trim, refresh=True: Linearisation(
            plant_jacobian(system, trim.flaps, trim.thrust))
        closed_loop.interval_rhs = lambda system, flaps, thrust: (lambda _t, x: system.rhs(x, flaps, thrust))
    try:
        yield
    finally:
        closed_loop.plant_linearisation, closed_loop.interval_rhs = saved


def output_difference(outputs: np.ndarray, reference: np.ndarray) -> dict | None:
    """max_t |Δy| / max_t |y_ref| per symmetric Table 3 output (M2, v2, v3, ω1, ψ1) of two runs (T, 10), and the
    largest |Δy| of the antisymmetric ones (round-off in these symmetric runs) over the largest symmetric peak."""
    if outputs.shape != reference.shape:
        return None
    from vfapipe.trim.perturbation import OUTPUT_NAMES

    difference, peak = np.abs(outputs - reference).max(axis=0), np.abs(reference).max(axis=0)
    symmetric = {name: float(difference[k] / peak[k]) for k, name in enumerate(OUTPUT_NAMES[:5])}
    return {**symmetric, "antisymmetric_over_symmetric_peak": float(difference[5:].max() / peak[:5].max())}


def quick_report(n_modes: int = 50, rounds: int = 3, calls: int = 50) -> dict:
    """``--quick``: the two RHS at trim and at a perturbed state of the 50-mode flying wing (no closed loop);
    ``--rhs-only``: the same at 120 modes with the rounds of the full report."""
    from vfapipe.aero.model import build_aeroelastic_system
    from vfapipe.structure.model import build_structural_model
    from vfapipe.trim.solver import solve_trim

    cfg = load_config(FLYING_WING, [f"modes.n_modes={n_modes}"])
    model = build_structural_model(cfg)
    system = build_aeroelastic_system(cfg, model)
    trim = solve_trim(cfg, system, model.mass_properties.mass).trim
    perturbed = trim.state.copy()
    perturbed[system.structure.layout.q1] += 2.0 * np.random.default_rng(0).normal(size=model.modes.n_modes)
    return {"rhs": rhs_times(system, {"trim": trim.state, "far_from_trim": perturbed}, trim.flaps, trim.thrust,
                             rounds=rounds, calls=calls), "point": None, "closed_loop": None}


def _timed_runs(case, points, before: bool) -> list[tuple[float, object]]:
    """(wall [s], ClosedLoopResult) of each point (ClosedLoopPoint) in turn on the previous or the current path."""
    out = []
    with previous_path(before):
        for point in points:
            started = time.perf_counter()
            run = case.run(point)
            out.append((time.perf_counter() - started, run))
    return out


def _comparison(case, point, before, now) -> dict:
    (before_s, old), (now_s, new) = before, now
    return {"point": point, "duration_s": case.control.duration_s, "now_s": now_s, "before_s": before_s,
            "ratio": before_s / now_s, "n_rhs": {"now": int(new.n_rhs), "before": int(old.n_rhs)},
            "status": {"now": new.status, "before": old.status},
            "samples": {"now": int(new.t.size), "before": int(old.t.size)},
            "max_output_difference_over_peak": output_difference(new.outputs, old.outputs)}


def plant_report(quick: bool = False, sample: bool = True, rhs_only: bool = False) -> dict:
    from vfapipe.campaigns.closed_loop import is_stable
    from vfapipe.campaigns.mpc_campaigns import ClosedLoopPoint, case_from_artefact
    from vfapipe.pipeline import rom_from_artefact, stage_reduce

    if quick:
        return quick_report()
    if rhs_only:
        return quick_report(120, rounds=5, calls=200)
    cfg = load_config(FLYING_WING, [])
    with tempfile.TemporaryDirectory() as tmp:
        _, _, perturbation, result = stage_reduce(cfg, Path(tmp), log=lambda m: None)
        rom = rom_from_artefact(result.artefact, cfg.control.rom_size)
        case = case_from_artefact(perturbation, rom, result.artefact, cfg.control, cfg.integrator)
    point = ClosedLoopPoint(POINT["controller"], v2_m_s=POINT["v2_m_s"], M2_kNm=POINT["M2_kNm"])
    q0 = point.initial_state(perturbation, case.S_A, cfg.control.v2_per_q11_m_s)
    system = perturbation.system
    flaps, thrust = perturbation.inputs_to_full(None)
    system.rhs(perturbation.to_full(q0), flaps, thrust)  # builds the fused RHS
    report = {"rhs": rhs_times(system, {"trim": perturbation.to_full(np.zeros(perturbation.size)),
                                        "far_from_trim": perturbation.to_full(q0)}, flaps, thrust),
              "point": POINT}
    stable = ClosedLoopPoint(STABLE_POINT["controller"], v2_m_s=STABLE_POINT["v2_m_s"], M2_kNm=STABLE_POINT["M2_kNm"])
    # "now" first: its one-per-process J and step matrices are then included in its time
    now, before = _timed_runs(case, [point, stable], False), _timed_runs(case, [point, stable], True)
    report["closed_loop"] = _comparison(case, POINT, before[0], now[0])
    report["closed_loop_stable"] = _comparison(case, STABLE_POINT, before[1], now[1])
    if sample:
        points = [ClosedLoopPoint(c, v2_m_s=v2, M2_kNm=m2) for c, v2, m2 in SWEEP_SAMPLE]
        runs = {"now": _timed_runs(case, points, False), "before": _timed_runs(case, points, True)}
        n_grid = 2 * len(cfg.control.v2_amplitudes_m_s) * len(cfg.control.M2_amplitudes_kNm)
        report["sweep_sample"] = {
            "points": SWEEP_SAMPLE,
            **{f"{name}_s": [wall for wall, _ in r] for name, r in runs.items()},
            "n_rhs": {name: [int(run.n_rhs) for _, run in r] for name, r in runs.items()},
            "status": {name: [run.status for _, run in r] for name, r in runs.items()},
            "stable": {name: [is_stable(run) for _, run in r] for name, r in runs.items()},
            "samples": {name: [int(run.t.size) for _, run in r] for name, r in runs.items()},
            "ratio": sum(w for w, _ in runs["before"]) / sum(w for w, _ in runs["now"]),
            "extrapolated_sweep_2_workers_s": {
                name: n_grid * float(np.mean([w for w, _ in r])) / 2 for name, r in runs.items()},
        }
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--no-sample", action="store_true", help="skip the sample of the Fig. 11 grid")
    parser.add_argument("--rhs-only", action="store_true", help="the RHS timings at 120 modes only")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    with threadpool_limits(1):
        report = plant_report(args.quick, sample=not args.no_sample, rhs_only=args.rhs_only)
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
