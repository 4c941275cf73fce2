"""Benchmarks of the closed-form Jacobians (issue 10), run by ``benchmarks/run_benchmarks.py`` (``make bench``).

* ``static_newton_45deg_bend_s``: pure Newton solve of the 45-degree bend (configs/bend45.yaml: 15 elements, all
  90 modes, 10 dead-load steps) with the analytic and the finite-difference Jacobian, on the same prebuilt
  system in the same run; the tip displacements must agree to 1e-8 relative. Targets: <= 20 ms, >= 20x.
* ``trim_wall_s``: trim of the flying wing at 227 kg (shipped config, 120 modes) with both Jacobians. Target
  <= 1 s.
* ``jacobian_cost``: one ``AeroelasticSystem.jacobian`` against one ``rhs`` at that trim (what an implicit
  plant integrator pays per Jacobian refresh), and S_A, S_B at trim analytic against central differences.

Every record carries the machine (platform, CPU count, load average) and wall and CPU (process) times: the
machine is shared, so the ratios measured in one run are the meaningful figures.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from vfapipe.config.loader import load_config

REPO = Path(__file__).resolve().parents[1]
BEND = REPO / "configs" / "bend45.yaml"
FLYING_WING = REPO / "configs" / "flying_wing.yaml"
BEND_TARGET_S = 0.020
BEND_SPEEDUP_TARGET = 20.0
TRIM_TARGET_S = 1.0


def machine() -> dict:
    """Where the figures were measured."""
    try:
        load = [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        load = None
    return {"platform": platform.platform(), "cpu_count": os.cpu_count(), "processor": platform.processor(),
            "load_average": load}


def timed(func: Callable[[], object], repeats: int) -> tuple[dict, object]:
    """({'wall_s': median, 'cpu_s': median, 'wall_min_s': min, 'repeats'}, last result) over ``repeats`` calls."""
    walls, cpus, result = [], [], None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        result = func()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return {"wall_s": statistics.median(walls), "cpu_s": statistics.median(cpus), "wall_min_s": min(walls),
            "repeats": repeats}, result


def static_newton_bend_case(quick: bool) -> dict:
    from vfapipe.structure.cases import system_from_config
    from vfapipe.structure.model import build_structural_model
    from vfapipe.structure.solvers import solve_static

    cfg = load_config(BEND)
    model = build_structural_model(cfg)
    system = system_from_config(cfg, model)
    settings = cfg.static
    record: dict = {"n_modes": int(model.modes.n_modes), "n_elements": int(model.mesh.n_elements),
                    "load_steps": settings.load_steps}
    tips = {}
    for method, repeats in (("analytic", 3 if quick else 7), ("finite_difference", 1 if quick else 2)):
        solve = lambda m=method: solve_static(  # noqa: E731
            system, settings.load_steps, settings.tolerance, settings.max_iterations, jacobian=m)
        if method == "analytic" or not quick:
            solve()  # warm-up
        timing, solution = timed(solve, repeats)
        positions = system.shape(solution.q2, np.eye(3), system.root_position).positions
        tips[method] = positions[-1] - model.mesh.node_xyz[-1]
        record[method] = timing["wall_s"]
        record[f"{method}_timing"] = {**timing, "newton_iterations": int(solution.iterations),
                                      "converged": bool(solution.converged)}
    record["speedup"] = record["finite_difference"] / record["analytic"]
    record["speedup_cpu"] = (record["finite_difference_timing"]["cpu_s"] / record["analytic_timing"]["cpu_s"])
    record["tip_displacement"] = tips["analytic"].tolist()
    record["tip_relative_difference"] = float(
        np.linalg.norm(tips["analytic"] - tips["finite_difference"]) / np.linalg.norm(tips["analytic"]))
    record["targets"] = {"analytic_max_s": BEND_TARGET_S, "speedup_min": BEND_SPEEDUP_TARGET,
                         "tip_relative_difference_max": 1e-8}
    record["machine"] = machine()
    return record


def trim_case(quick: bool) -> dict:
    from vfapipe.aero.model import build_aeroelastic_system
    from vfapipe.structure.model import build_structural_model
    from vfapipe.trim.solver import solve_trim

    n_modes = 24 if quick else 120
    record: dict = {"n_modes": n_modes, "payload_kg": 227.0}
    results = {}
    for method in ("analytic", "finite_difference"):
        cfg = load_config(FLYING_WING, [f"modes.n_modes={n_modes}", f"trim.jacobian={method}"])
        model = build_structural_model(cfg)
        system = build_aeroelastic_system(cfg, model)
        timing, result = timed(lambda c=cfg, s=system, m=model: solve_trim(c, s, m.mass_properties.mass),
                               1 if method == "finite_difference" else 3)
        results[method] = result
        record[method] = timing["wall_s"]
        record[f"{method}_timing"] = {**timing, "newton_iterations": int(result.iterations)}
        record["n_states"] = int(system.size)
    record["speedup"] = record["finite_difference"] / record["analytic"]
    state_a, state_f = results["analytic"].trim.state, results["finite_difference"].trim.state
    record["state_relative_difference"] = float(np.max(np.abs(state_a - state_f)) / np.max(np.abs(state_a)))
    record["alpha_deg"] = results["analytic"].alpha_deg
    record["target_analytic_max_s"] = TRIM_TARGET_S
    record["machine"] = machine()
    return record


def jacobian_cost_case(quick: bool) -> dict:
    """One full-order Jacobian against one RHS at trim (flying wing, default config), and S_A, S_B at trim."""
    from vfapipe.aero.model import build_aeroelastic_system, input_mixing
    from vfapipe.structure.model import build_structural_model
    from vfapipe.trim.perturbation import PerturbationModel
    from vfapipe.trim.solver import solve_trim

    cfg = load_config(FLYING_WING, ["modes.n_modes=24"] if quick else [])
    model = build_structural_model(cfg)
    system = build_aeroelastic_system(cfg, model)
    trim = solve_trim(cfg, system, model.mass_properties.mass).trim
    repeats = 20 if quick else 100
    rhs, _ = timed(lambda: system.rhs(trim.state, trim.flaps, trim.thrust), repeats)
    jac, _ = timed(lambda: system.jacobian(trim.state, trim.flaps, trim.thrust), repeats)
    g_delta, g_thrust, names = input_mixing(cfg, system.flap_names, list(system.engines.names))
    perturbation = PerturbationModel(system, trim, g_delta, g_thrust, names)
    lin_a, _ = timed(lambda: perturbation.linearise(method="analytic"), 3)
    lin_cd, _ = timed(lambda: perturbation.linearise(method="finite_difference"), 1)
    return {
        "n_modes": int(model.modes.n_modes), "n_states": int(system.size),
        "rhs_ms": 1e3 * rhs["wall_s"], "jacobian_ms": 1e3 * jac["wall_s"],
        "jacobian_over_rhs": jac["wall_s"] / rhs["wall_s"],
        "jacobian_over_rhs_cpu": jac["cpu_s"] / rhs["cpu_s"],
        "linearise_analytic_s": lin_a["wall_s"], "linearise_central_difference_s": lin_cd["wall_s"],
        "linearise_speedup": lin_cd["wall_s"] / lin_a["wall_s"],
        "machine": machine(),
    }


def jacobian_report(quick: bool) -> dict:
    """The three records above under their benchmark keys."""
    return {
        "static_newton_45deg_bend_s": static_newton_bend_case(quick),
        "trim_wall_s": trim_case(quick),
        "jacobian_cost": jacobian_cost_case(quick),
    }


def print_jacobian_report(report: dict) -> None:
    bend, trim, cost = report["static_newton_45deg_bend_s"], report["trim_wall_s"], report["jacobian_cost"]
    a, f = bend["analytic_timing"], bend["finite_difference_timing"]
    print(f"\n3. Closed-form Jacobians (issue 10), load {bend['machine']['load_average']}")
    print(f"   45-deg bend Newton ({bend['n_elements']} elements, {bend['n_modes']} modes, {bend['load_steps']} "
          f"steps): analytic {1e3 * bend['analytic']:.1f} ms ({a['newton_iterations']} it., cpu "
          f"{1e3 * a['cpu_s']:.1f} ms), finite differences {1e3 * bend['finite_difference']:.0f} ms "
          f"({f['newton_iterations']} it.): {bend['speedup']:.1f}x (cpu {bend['speedup_cpu']:.1f}x); tip "
          f"{np.round(bend['tip_displacement'], 3).tolist()}, paths differ by {bend['tip_relative_difference']:.1e}")
    print(f"   trim ({trim['n_modes']} modes, {trim['n_states']} states): analytic {trim['analytic']:.2f} s "
          f"({trim['analytic_timing']['newton_iterations']} it.), finite differences {trim['finite_difference']:.2f} s:"
          f" {trim['speedup']:.1f}x; states differ by {trim['state_relative_difference']:.1e}")
    print(f"   one Jacobian {cost['jacobian_ms']:.2f} ms = {cost['jacobian_over_rhs']:.1f} RHS ({cost['rhs_ms']:.2f} ms)"
          f" at {cost['n_states']} states; S_A, S_B analytic {cost['linearise_analytic_s']:.3f} s vs central "
          f"differences {cost['linearise_central_difference_s']:.2f} s")
