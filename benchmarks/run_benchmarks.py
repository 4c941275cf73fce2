"""Speed benchmarks of the structural model (``make bench``); speed is measured here, never in unit tests.

1. Quadratic terms of seed eq. (2) for the flying wing at N = 50, 100 and all modes: nodal-space
   evaluation (:func:`couplings.nonlinear_terms`, cost ~ N x nodes) against the dense tensors
   (:func:`couplings.nonlinear_terms_dense`, cost ~ N^3; THEORY §2.5), and the full structural
   right-hand side ``StructuralSystem.rhs`` with gravity (strain integration, eqs. (5)–(8)).
   Criterion: nodal >= 20x faster than dense at the largest mode count (exit status 1 on FAIL).
2. Stage timings: ``build_structural_model`` at 120 and all modes, Gamma1 + Gamma2 assembly at 120 modes.
3. Plant integrator (issue 10): a 25-s closed loop of the full flying wing (nonlinear MPC, q11(0) = 1) with the old
   DOP853 path and the exponential integrator in the same run (``closed_loop_25s_wall_s``, with the speed-up), and
   a 500-s open-loop flight from level trim (inputs at trim) with the exponential integrator (``flight_500s_wall_s``).
4. Tracking (issue 12, ``benchmarks/tracking_benchmark.py``, key ``tracking``): turn-library build, MPC step with
   references (median µs), and (not ``--quick``) one full 300-m lap and the 1500-m square under the nonlinear MPC.
5. Plant cost (issue 11, ``benchmarks/plant_benchmarks.py``, key ``plant``): fused against term-by-term plant RHS
   (µs, ratio) and one 25-s far-from-trim Fig. 11 run with the code path before issue 11 and now, in the same run.
6. Gust encounter (``benchmarks/gust_benchmark.py``, key ``gust``): fused gust RHS against the still-air and the
   term-by-term ones, a 20-s 1-cos encounter under the linear MPC, without and with preview (goal 2 s), and the
   default `vfa gust` campaign on 2 cores (goal 5 min).
7. Stiff vibration (``benchmarks/vibration_benchmarks.py``, key ``vibration``): the right-angle frame at 200 modes,
   DOP853 against the modal exponential integrator (`auto`) over the first 5 s, and the whole 30 s with `auto`.

Timing: ``time.perf_counter``; each figure is the median over >= 5 repeats of an inner loop sized to
take >= 0.2 s, after warm-up calls.  BLAS is capped to one thread (recorded in the JSON).

    python benchmarks/run_benchmarks.py --out results/benchmarks.json [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

# numpy and scipy each ship their own OpenBLAS: both must be loaded before the thread cap is applied.
import numpy as np
import scipy
import scipy.linalg  # noqa: F401  (loads scipy's BLAS so that threadpool_limits sees it)
from threadpoolctl import threadpool_info, threadpool_limits

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.gust_benchmark import gust_report  # noqa: E402
from benchmarks.jacobian_benchmarks import jacobian_report, print_jacobian_report  # noqa: E402
from benchmarks.plant_benchmarks import plant_report  # noqa: E402
from benchmarks.tracking_benchmark import tracking_report  # noqa: E402
from benchmarks.vibration_benchmarks import print_vibration_report, vibration_report  # noqa: E402
from vfapipe.config.loader import load_config  # noqa: E402
from vfapipe.config.schema import ModelConfig  # noqa: E402
from vfapipe.structure import couplings  # noqa: E402
from vfapipe.structure.dynamics import build_structural_system  # noqa: E402
from vfapipe.structure.model import StructuralModel, build_structural_model  # noqa: E402

FLYING_WING = REPO / "configs" / "flying_wing.yaml"
ALL_MODES = 10_000  # more than the FE has independent DOFs: capped to all modes by normal_modes
GRAVITY = 9.80665  # m/s^2
SPEEDUP_THRESHOLD = 20.0
STATE_SCALE = 1e-2  # std of the random q1, q2 [sqrt(kg) m/s]
INNER_LOOP_SECONDS = 0.2
REPEATS = 5
SEED = 20240613


@dataclass(frozen=True)
class Timing:
    """Per-call wall time [s]: median and spread over ``repeats`` loops of ``inner_calls`` calls."""

    median_s: float
    min_s: float
    max_s: float
    inner_calls: int
    repeats: int


def time_per_call(
    func: Callable[[], object], repeats: int = REPEATS, loop_seconds: float = INNER_LOOP_SECONDS
) -> Timing:
    """Median per-call time of ``func``: warm-up, inner loop doubled until it takes >= ``loop_seconds``."""
    func()
    func()
    inner = 1
    while True:
        start = time.perf_counter()
        for _ in range(inner):
            func()
        if time.perf_counter() - start >= loop_seconds:
            break
        inner *= 2
    per_call = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(inner):
            func()
        per_call.append((time.perf_counter() - start) / inner)
    return Timing(statistics.median(per_call), min(per_call), max(per_call), inner, repeats)


def wall_time(func: Callable[[], object]) -> tuple[float, object]:
    """(seconds, result) of one call."""
    start = time.perf_counter()
    result = func()
    return time.perf_counter() - start, result


def flying_wing(n_modes: int) -> ModelConfig:
    return load_config(FLYING_WING, [f"modes.n_modes={n_modes}"])


def mode_label(requested: int) -> str:
    return "all" if requested >= ALL_MODES else str(requested)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> list[float] | None:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return None


def environment(quick: bool) -> dict:
    """Machine, library versions and the BLAS thread setting actually in force."""
    return {
        "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "quick": quick,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
        "n_cpus": os.cpu_count(),
        "load_average_start": load_average(),
        "blas_thread_limit": 1,
        "threadpools": [
            {k: d.get(k) for k in ("internal_api", "num_threads", "version", "filepath")}
            for d in threadpool_info()
        ],
        "env_threads": {
            k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
        },
        "timing": {
            "method": "time.perf_counter, median per call",
            "repeats": REPEATS,
            "inner_loop_s": INNER_LOOP_SECONDS,
        },
    }


def random_modal_state(
    n_modes: int, n_elastic: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """q1 (N,), q2 (N_el,) with entries ~ STATE_SCALE."""
    return STATE_SCALE * rng.standard_normal(n_modes), STATE_SCALE * rng.standard_normal(n_elastic)


def quadratic_terms_case(requested: int, model: StructuralModel, rng: np.random.Generator) -> dict:
    """Nodal vs dense quadratic terms and the full structural rhs for one mode count (benchmark 1)."""
    modes, mesh = model.modes, model.mesh
    basis = couplings.ModalBasis.from_modes(modes, mesh.length)
    t_gamma1, g1 = wall_time(lambda: couplings.gamma1(modes))
    t_gamma2, g2 = wall_time(lambda: couplings.gamma2(modes, mesh.length))
    q1, q2 = random_modal_state(modes.n_modes, modes.n_elastic, rng)

    nodal = couplings.nonlinear_terms(basis, q1, q2)
    dense = couplings.nonlinear_terms_dense(g1, g2, modes.n_rigid, q1, q2)
    rel_diff = max(
        float(np.max(np.abs(a - b)) / np.max(np.abs(b))) for a, b in zip(nodal, dense, strict=True)
    )

    t_nodal = time_per_call(lambda: couplings.nonlinear_terms(basis, q1, q2))
    t_dense = time_per_call(lambda: couplings.nonlinear_terms_dense(g1, g2, modes.n_rigid, q1, q2))

    system = build_structural_system(mesh, modes, GRAVITY)
    y = system.initial_state(q1, q2, quat=[1.0, 0.0, 0.0, 0.0])
    t_rhs = time_per_call(lambda: system.rhs(y))
    return {
        "n_modes_requested": mode_label(requested),
        "n_modes": int(modes.n_modes),
        "n_rigid": int(modes.n_rigid),
        "n_nodes": int(mesh.n_nodes),
        "n_elements": int(mesh.n_elements),
        "gamma_assembly_s": {"gamma1": t_gamma1, "gamma2": t_gamma2, "total": t_gamma1 + t_gamma2},
        "nodal": asdict(t_nodal),
        "dense": asdict(t_dense),
        "speedup_dense_over_nodal": t_dense.median_s / t_nodal.median_s,
        "max_rel_diff_nodal_vs_dense": rel_diff,
        "rhs_with_gravity": asdict(t_rhs),
        "gravity_m_s2": GRAVITY,
    }


def timed_build(requested: int) -> tuple[dict, StructuralModel]:
    """``build_structural_model`` wall time: one run after one warm-up (benchmark 2)."""
    cfg = flying_wing(requested)
    build_structural_model(cfg)
    seconds, model = wall_time(lambda: build_structural_model(cfg))
    return {
        "n_modes_requested": mode_label(requested),
        "n_modes": int(model.modes.n_modes),
        "wall_s": seconds,
    }, model


def timed_gamma_assembly(model: StructuralModel) -> dict:
    """Gamma1 + Gamma2 assembly wall time (one run; the einsum paths are warm from benchmark 1)."""
    t_gamma1, _ = wall_time(lambda: couplings.gamma1(model.modes))
    t_gamma2, _ = wall_time(lambda: couplings.gamma2(model.modes, model.mesh.length))
    return {
        "n_modes": int(model.modes.n_modes),
        "gamma1_s": t_gamma1,
        "gamma2_s": t_gamma2,
        "total_s": t_gamma1 + t_gamma2,
    }


def speedup_criterion(cases: list[dict], full_set: bool) -> dict:
    """Nodal >= SPEEDUP_THRESHOLD x faster than dense at the largest mode count (full run only)."""
    largest = max(cases, key=lambda c: c["n_modes"])
    speedup = largest["speedup_dense_over_nodal"]
    passed = speedup >= SPEEDUP_THRESHOLD if full_set else None
    return {
        "description": f"nodal quadratic terms >= {SPEEDUP_THRESHOLD:g}x faster than dense at the largest mode count",
        "threshold": SPEEDUP_THRESHOLD,
        "n_modes": largest["n_modes"],
        "speedup": speedup,
        "evaluated": full_set,
        "passed": passed,
        "status": "SKIP" if passed is None else ("PASS" if passed else "FAIL"),
    }


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:10.3f}"


def print_report(report: dict) -> None:
    env = report["environment"]
    print(
        f"\nvfapipe benchmarks  ({env['cpu_model']}, {env['n_cpus']} CPUs, numpy {env['numpy']}, "
        f"BLAS threads {[p['num_threads'] for p in env['threadpools']]}, load {env['load_average_start']})"
    )
    print("\n1. Quadratic terms of eq. (2), flying wing  [ms per call, median]")
    print(
        f"{'N':>5} {'nodal':>10} {'dense':>10} {'speed-up':>9} {'rel.diff':>9} {'rhs(g)':>10} {'G1+G2 [s]':>10}"
    )
    for c in report["quadratic_terms"]:
        print(
            f"{c['n_modes']:>5} {_ms(c['nodal']['median_s'])} {_ms(c['dense']['median_s'])} "
            f"{c['speedup_dense_over_nodal']:8.1f}x {c['max_rel_diff_nodal_vs_dense']:9.1e} "
            f"{_ms(c['rhs_with_gravity']['median_s'])} {c['gamma_assembly_s']['total']:10.2f}"
        )
    crit = report["criterion"]
    print(
        f"   criterion: {crit['description']}: N = {crit['n_modes']}, "
        f"speed-up {crit['speedup']:.1f}x -> {crit['status']}"
    )
    aero = report["aeroelastic"]
    print(
        f"\naeroelastic flying wing, {aero['n_modes']} modes, {aero['n_states']} states: RHS {aero['rhs_ms']:.3f} ms, "
        f"trim {aero['trim_wall_s']:.2f} s, {aero['open_loop_duration_s']:g}-s open-loop simulation "
        f"{aero['open_loop_wall_s']:.1f} s ({aero['open_loop_rhs_evaluations']} RHS calls)"
    )
    rom = report["rom"]
    print(f"reduce ({rom['n_modes']} modes): {rom['reduce_wall_s']:.1f} s; " + "; ".join(
        f"ROM {r['size']}: RHS {r['rhs_us']:.1f} us, eq. (19) re-linearisation {r['relinearise_ms']:.3f} ms"
        f" (with control coupling: N_r {r['coupling_tensor_s']:.1f} s, RHS {r['rhs_coupled_us']:.1f} us,"
        f" eq. (19) {r['relinearise_coupled_ms']:.3f} ms)"
        for r in rom["roms"]))
    print(f"perturbation-model RHS {rom['exact_rhs_ms']:.2f} ms; full-quadratic RHS {rom['full_quadratic_rhs_ms']:.2f} ms")
    rti = (rom.get("mpc") or {}).get("rti") or {}
    if rti.get("transient"):
        tr = rti["transient"]
        print(f"full-order RTI step along a {tr['steps']}-step closed loop (median / max CPU ms): former "
              f"{tr['full_reference_step_ms']:.0f} / {tr['full_reference_step_max_ms']:.0f} (first "
              f"{tr['reference_steps']} steps), fast {tr['full_fast_step_ms']:.0f} / {tr['full_fast_step_max_ms']:.0f} "
              f"({tr['ratio_fast_to_reference']:.2f}x of former, plans {tr['full_reference_plan_difference']:.0e}), "
              f"stage reuse {tr['full_reuse_step_ms']:.0f} / {tr['full_reuse_step_max_ms']:.0f} "
              f"({tr['ratio_reuse_to_reference']:.2f}x, plans {tr['full_reuse_plan_difference']:.0e}); projected RTI "
              f"{tr['projected_step_ms']:.0f} / {tr['projected_step_max_ms']:.0f}, with stage reuse "
              f"{tr['projected_reuse_step_ms']:.0f} / {tr['projected_reuse_step_max_ms']:.0f}")
    est = report.get("estimation") or {}
    if est:
        print(f"estimators (15-state ROM, 10 outputs): KF update {est['kf_update_us']:.1f} µs (target 20), EKF update "
              f"{est['ekf_update_us']:.0f} µs (target 150), time-varying KF {est['kf_time_varying_update_us']:.0f} µs")
    stages = report["stages"]
    print("\n2. Stage timings, flying wing  [s wall]")
    for b in stages["build_structural_model"]:
        print(
            f"   build_structural_model  N = {b['n_modes']:>4} ({b['n_modes_requested']:>3} requested): "
            f"{b['wall_s']:8.2f}"
        )
    g = stages["gamma_assembly"]
    print(
        f"   gamma1 + gamma2         N = {g['n_modes']:>4}: {g['total_s']:8.2f}  "
        f"(gamma1 {g['gamma1_s']:.2f}, gamma2 {g['gamma2_s']:.2f})"
    )
    print_jacobian_report(report)
    c, f = report["closed_loop_25s_wall_s"], report["flight_500s_wall_s"]
    print(f"\nplant integrator: {c['duration_s']:g}-s closed loop (nonlinear MPC, q11(0) = 1): DOP853 "
          f"{c['dop853']:.1f} s ({c['n_rhs']['dop853']} RHS), exponential {c['exponential']:.1f} s "
          f"({c['n_rhs']['exponential']} RHS), speed-up {c['speedup']:.1f}x; {f['duration_s']:g}-s open-loop "
          f"flight: {f['exponential']:.1f} s ({f['status']} at {f['reached_s']:.1f} s, {f['n_rhs']} RHS)")
    if report.get("plant", {}).get("closed_loop"):
        rhs = report["plant"]["rhs"]
        print(f"\nplant RHS (fused / term by term): trim {rhs['trim']['fused_us']:.0f} / {rhs['trim']['terms_us']:.0f} µs "
              f"({rhs['trim']['ratio']:.1f}x), far from trim {rhs['far_from_trim']['ratio']:.1f}x; compiled / numpy "
              f"fused {rhs['trim']['fused_us']:.0f} / {rhs['trim']['fused_numpy_us']:.0f} µs "
              f"({rhs['trim']['compiled_ratio']:.1f}x); bound (closed loop) {rhs['trim']['bound_us']:.0f} µs")
        for key in ("closed_loop", "closed_loop_stable"):
            r = report["plant"][key]
            print(f"   Fig. 11 run {r['point']}: now / before {r['now_s']:.2f} / {r['before_s']:.2f} s ({r['ratio']:.1f}x), "
                  f"RHS {r['n_rhs']['now']} / {r['n_rhs']['before']}, {r['status']['now']} / {r['status']['before']}")
        sample = report["plant"].get("sweep_sample")
        if sample:
            sweep = sample["extrapolated_sweep_2_workers_s"]
            print(f"   grid sample ({len(sample['points'])} runs): {sample['ratio']:.1f}x; 8 x 8 sweep extrapolated to 2 "
                  f"workers: now {sweep['now']:.0f} s, before {sweep['before']:.0f} s")
    print(f"\ntotal benchmark wall time {report['total_wall_s']:.1f} s")


def aeroelastic_case(quick: bool) -> dict:
    """Flying wing (shipped config, 120 modes): full-order aeroelastic RHS, trim, open-loop simulation."""
    from vfapipe.aero.model import build_aeroelastic_system, input_mixing
    from vfapipe.campaigns.open_loop import simulate_full, smooth_pulse
    from vfapipe.trim.solver import solve_trim

    cfg = flying_wing(50 if quick else 120)
    model = build_structural_model(cfg)
    system = build_aeroelastic_system(cfg, model)
    trim_s, result = wall_time(lambda: solve_trim(cfg, system, model.mass_properties.mass))
    trim = result.trim
    rhs = time_per_call(lambda: system.rhs(trim.state, trim.flaps, trim.thrust))
    g_delta, g_thrust, _ = input_mixing(cfg, system.flap_names, list(system.engines.names))
    pulse = smooth_pulse(np.deg2rad(2.0))
    duration = 2.0 if quick else 25.0
    t_eval = np.linspace(0.0, duration, 11)
    sim_s, history = wall_time(
        lambda: simulate_full(
            system, trim, g_delta, g_thrust, lambda t: np.array([pulse(t), 0, 0, 0, 0, 0]), duration, t_eval
        )
    )
    return {
        "n_modes": int(model.modes.n_modes),
        "n_states": int(system.size),
        "rhs_ms": rhs.median_s * 1e3,
        "trim_wall_s": trim_s,
        "open_loop_duration_s": duration,
        "open_loop_wall_s": sim_s,
        "open_loop_rhs_evaluations": int(history.n_rhs),
    }


def rom_case(quick: bool) -> dict:
    """`vfa reduce` on the flying wing (wall time), ROM right-hand sides and eq. (19) re-linearisations."""
    import tempfile
    from pathlib import Path

    from vfapipe.pipeline import stage_reduce
    from vfapipe.rom.discrete import relinearised_discrete_model

    cfg = flying_wing(50 if quick else 120)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        from vfapipe.pipeline import stage_trim

        stage_trim(cfg, out, log=lambda m: None)
        reduce_s, (_, _, perturbation, result) = wall_time(lambda: stage_reduce(cfg, out, log=lambda m: None))
        from dataclasses import replace

        from vfapipe.pipeline import rom_from_artefact
        from vfapipe.rom.quadratic import full_quadratic_rhs, reduced_input_coupling_tensor

        record = {"n_modes": int(cfg.modes.n_modes), "reduce_wall_s": reduce_s, "roms": []}
        rng = np.random.default_rng(SEED)
        scales = perturbation.state_scales()
        for size in result.artefact.attrs["rom_sizes"]:
            rom = rom_from_artefact(result.artefact, size)
            s = 1e-2 * rng.normal(size=size)
            u = 1e-2 * rng.normal(size=rom.B_r.shape[1])
            rhs = time_per_call(lambda rom=rom, s=s, u=u: rom.rhs(s, u))
            disc = time_per_call(lambda rom=rom, s=s: relinearised_discrete_model(rom, s, 0.2))
            coupling_s, N_r = wall_time(lambda rom=rom: reduced_input_coupling_tensor(
                perturbation.rhs, rom.R, rom.R_pinv, perturbation.n_inputs, scale=scales))
            coupled = replace(rom, N_r=N_r)
            rhs_c = time_per_call(lambda rom=coupled, s=s, u=u: rom.rhs(s, u))
            disc_c = time_per_call(lambda rom=coupled, s=s, u=u: relinearised_discrete_model(rom, s, 0.2, u))
            if size == 15:  # MPC step pieces (benchmarks/mpc_benchmarks.py), medians [µs], as top-level mpc_* keys
                from benchmarks.mpc_benchmarks import measure

                record["mpc"] = {f"mpc_{key}": value for key, value in measure(rom, calls=100).items()}
                from benchmarks.mpc_benchmarks import measure_rti  # the "rti" controller's step [ms]

                record["mpc"]["rti"] = measure_rti(perturbation, rom, result.artefact["S_A"], calls=3 if quick else 10)
                from benchmarks.mpc_benchmarks import measure_rti_transient  # former / fast / reuse, one run

                record["mpc"]["rti"]["transient"] = measure_rti_transient(
                    perturbation, rom, result.artefact["S_A"], steps=5 if quick else 126, reference_steps=5 if quick else 20)
                from benchmarks.estimation_benchmarks import measure as measure_estimation

                record["estimation"] = measure_estimation(rom, calls=100 if quick else 300)
            record["roms"].append({"size": int(size), "rhs_us": rhs.median_s * 1e6, "relinearise_ms": disc.median_s * 1e3,
                                   "coupling_tensor_s": coupling_s, "rhs_coupled_us": rhs_c.median_s * 1e6,
                                   "relinearise_coupled_ms": disc_c.median_s * 1e3})
        art = result.artefact
        q = 1e-3 * scales * rng.normal(size=perturbation.size)
        u = 1e-2 * rng.normal(size=perturbation.n_inputs)
        quadratic = full_quadratic_rhs(perturbation.rhs, art["S_A"], art["S_B"], scale=scales)
        record["exact_rhs_ms"] = time_per_call(lambda: perturbation.rhs(q, u)).median_s * 1e3
        record["full_quadratic_rhs_ms"] = time_per_call(lambda: quadratic(q, u)).median_s * 1e3
    return record


def machine() -> dict:
    """The machine a figure was measured on (with the load average at the time: the machine may be shared)."""
    return {"cpu_model": cpu_model(), "n_cpus": os.cpu_count(), "platform": platform.platform(),
            "load_average": load_average(), "blas_thread_limit": 1}


def plant_integrator_case(quick: bool) -> dict:
    """Issue 10: the full-order plant (shipped flying wing, 227 kg trim) under the old (DOP853, rtol 1e-7) and the
    exponential plant integrator: a 25-s closed loop (nonlinear MPC, q11(0) = 1) with each in the same run, and a
    500-s open-loop flight from level trim (inputs at trim) with the exponential one: the unstable phugoid grows
    from round-off and leaves the linear range after ~300 s (``first_time_abs_v2_above_1_m_s``)."""
    import tempfile

    from vfapipe.campaigns.closed_loop import closed_loop, phugoid_initial_condition
    from vfapipe.campaigns.open_loop import simulate_full
    from vfapipe.campaigns.rom_validation import nrmse
    from vfapipe.config.schema import IntegratorConfig
    from vfapipe.pipeline import rom_from_artefact, stage_reduce
    from vfapipe.trim.perturbation import OUTPUT_NAMES

    with tempfile.TemporaryDirectory() as tmp:
        _, _, perturbation, result = stage_reduce(load_config(FLYING_WING, []), Path(tmp), log=lambda m: None)
        rom = rom_from_artefact(result.artefact, 15)
        S_A = np.asarray(result.artefact["S_A"])
    q0 = phugoid_initial_condition(perturbation, S_A, 1.0)
    duration = 2.0 if quick else 25.0
    runs = {
        name: closed_loop(perturbation, rom, q0, "nonlinear", duration=duration, integrator=settings)
        for name, settings in (("dop853", IntegratorConfig(method="DOP853", rtol=1e-7, atol=1e-9)),
                               ("exponential", IntegratorConfig(method="exponential")))
    }
    old, new = runs["dop853"], runs["exponential"]
    closed = {
        "duration_s": duration,
        "dop853": old.wall_time_s,
        "exponential": new.wall_time_s,
        "speedup": old.wall_time_s / new.wall_time_s,
        "n_rhs": {"dop853": int(old.n_rhs), "exponential": int(new.n_rhs)},
        "status": {"dop853": old.status, "exponential": new.status},
        "nrmse_exponential_vs_dop853_max": float(np.nanmax(nrmse(new.outputs, old.outputs))),
        "machine": machine(),
    }
    flight_duration = 20.0 if quick else 500.0
    t_eval = np.arange(0.0, flight_duration + 1e-9, 0.5)
    flight_s, history = wall_time(lambda: simulate_full(
        perturbation.system, perturbation.trim, perturbation.G_delta, perturbation.G_thrust,
        lambda t: np.zeros(perturbation.n_inputs), flight_duration, t_eval,
        integrator=IntegratorConfig(method="exponential")))
    S_C = perturbation.outputs_matrix()
    v2 = np.array([S_C[OUTPUT_NAMES.index("v2")] @ perturbation.from_full(y) for y in history.y])
    flight = {
        "duration_s": flight_duration,
        "exponential": flight_s,
        "status": history.message,
        "reached_s": float(history.t_end) if history.t_end is not None else None,
        "n_rhs": int(history.n_rhs),
        "first_time_abs_v2_above_1_m_s": float(t_eval[np.argmax(np.abs(v2) > 1.0)]) if np.any(np.abs(v2) > 1.0)
        else None,
        "machine": machine(),
    }
    return {"closed_loop_25s_wall_s": closed, "flight_500s_wall_s": flight}


def run(quick: bool) -> dict:
    start = time.perf_counter()
    rng = np.random.default_rng(SEED)
    term_modes = [50] if quick else [50, 100, ALL_MODES]
    build_modes = [50] if quick else [120, ALL_MODES]
    gamma_modes = 50 if quick else 120

    builds, built = [], {}
    for requested in build_modes:
        record, model = timed_build(requested)
        builds.append(record)
        built[requested] = model

    cases = []
    for requested in term_modes:
        model = built[requested] if requested in built else build_structural_model(flying_wing(requested))
        cases.append(quadratic_terms_case(requested, model, rng))

    gamma_model = (
        built[gamma_modes] if gamma_modes in built else build_structural_model(flying_wing(gamma_modes))
    )
    gamma = timed_gamma_assembly(gamma_model)
    aero = aeroelastic_case(quick)
    rom = rom_case(quick)
    jacobians = jacobian_report(quick)
    plant = plant_integrator_case(quick)
    tracking = tracking_report(quick)
    plant_cost = plant_report(quick)
    gust = gust_report(quick)
    vibration = vibration_report(quick)
    return {
        "gust": gust,
        "vibration": vibration,
        "tracking": tracking,
        "plant": plant_cost,
        **jacobians,
        **plant,
        **rom.pop("mpc", {}),
        "estimation": rom.pop("estimation", {}),
        "aeroelastic": aero,
        "rom": rom,
        "quadratic_terms": cases,
        "criterion": speedup_criterion(cases, full_set=not quick),
        "stages": {"build_structural_model": builds, "gamma_assembly": gamma},
        "total_wall_s": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=REPO / "results" / "benchmarks.json", help="JSON output file"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="reduced set (N = 50 only, < 30 s); the 20x criterion is not evaluated",
    )
    args = parser.parse_args(argv)

    threadpool_limits(1, "blas")  # process-wide, before any timing
    report = {"environment": environment(args.quick), **run(args.quick)}
    report["environment"]["load_average_end"] = load_average()

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print_report(report)
    print_vibration_report(report["vibration"])
    print(f"written {args.out}")
    return 1 if report["criterion"]["passed"] is False else 0


if __name__ == "__main__":
    sys.exit(main())
