"""Gust encounter cost (`vfa gust`, docs/theory_gusts.md): the plant RHS with a gust (fused, Küssner route) against
the still-air fused RHS and the term-by-term RHS, one 20-s 1-cos encounter (H = 12 m, 1 m/s) of the full plant
under the linear MPC with input saturation, without and with preview (the first run of the process and a second,
warm one), and the default campaign `vfa gust --config configs/flying_wing_quick.yaml` (20 runs, 2 jobs).

    python benchmarks/gust_benchmark.py [--quick] [--no-campaign] [--out results/gust_benchmark.json]

``--quick``: configs/flying_wing_quick.yaml (coarse mesh) for the RHS and the encounter; otherwise
configs/flying_wing.yaml. ``run_benchmarks.py`` reports the same dictionary under the key ``gust``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from vfapipe.config.loader import load_config  # noqa: E402

TARGET_S = 2.0
"""Wall-time goal of the 20-s encounter under the linear MPC."""
CAMPAIGN_TARGET_S = 300.0
"""Wall-time goal of the default `vfa gust` campaign on 2 cores."""
CAMPAIGN_CONFIG = "flying_wing_quick"


def _per_call_us(func, calls: int = 50) -> float:
    func()
    started = time.perf_counter()
    for _ in range(calls):
        func()
    return (time.perf_counter() - started) / calls * 1e6


def gust_report(quick: bool = False, campaign: bool = True) -> dict:
    """{"rhs": {...}, "encounter_20s": {...}, "campaign": {...}} (µs per RHS call, seconds per encounter and
    campaign)."""
    from dataclasses import replace

    from vfapipe.aero.gusts import GustSpec
    from vfapipe.campaigns.gust import GustCase, GustPoint
    from vfapipe.pipeline import rom_from_artefact, stage_reduce

    name = "flying_wing_quick" if quick else "flying_wing"
    cfg = load_config(REPO / "configs" / f"{name}.yaml")
    with tempfile.TemporaryDirectory() as out, threadpool_limits(1, "blas"):
        _, system, perturbation, result = stage_reduce(cfg, Path(out), log=lambda message: None)
        rom = rom_from_artefact(result.artefact, cfg.control.rom_size)
        case = GustCase.build(perturbation, rom, cfg.control, replace(cfg.gusts, duration_s=20.0), cfg.integrator)
        y = perturbation.to_full(np.zeros(perturbation.size))
        flaps, thrust = perturbation.inputs_to_full(None)
        gust = np.tile([0.0, 0.0, 0.5], (system.strips.n_strips, 1))
        fused = _per_call_us(lambda: system.rhs(y, flaps, thrust))
        gusty = _per_call_us(lambda: system.rhs(y, flaps, thrust, gust=gust, gust_lagged=gust))
        terms = _per_call_us(lambda: system.rhs_terms(y, flaps, thrust, gust, gust_lagged=gust))
        spec = GustSpec("one_minus_cos", 12.0, 1.0)
        encounter = {}
        for preview in (False, True):
            timings = []
            for _ in range(2):  # the first run of the process, then a warm one
                started = time.perf_counter()
                run = case.run(GustPoint("linear", spec, preview))
                timings.append(time.perf_counter() - started)
            encounter["preview" if preview else "no_preview"] = {"first_run_s": timings[0], "wall_s": timings[1],
                                                                 "status": run.status}
    report = {"config": name, "rhs": {"fused_still_air_us": fused, "fused_gust_us": gusty, "term_by_term_gust_us": terms,
                                      "ratio_to_still_air": gusty / fused},
              "encounter_20s": {**encounter, "target_s": TARGET_S,
                                "meets_target": encounter["no_preview"]["wall_s"] <= TARGET_S}}
    if campaign:
        report["campaign"] = campaign_report()
    return report


def campaign_report(n_jobs: int = 2) -> dict:
    """Wall time of the default campaign (:data:`CAMPAIGN_CONFIG`, every default controller, with preview) in a fresh
    output directory: the upstream stages (modes, trim, ROMs) and the gust runs."""
    from vfapipe.campaigns.gust import DEFAULT_CONTROLLERS
    from vfapipe.pipeline import stage_gust, stage_reduce

    path = REPO / "configs" / f"{CAMPAIGN_CONFIG}.yaml"
    cfg = load_config(path)
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        stage_reduce(cfg, Path(out), log=lambda message: None)
        upstream = time.perf_counter() - started
        result, computed = stage_gust(cfg, path, [], Path(out), list(DEFAULT_CONTROLLERS), True, n_jobs,
                                      log=lambda message: None)
        total = time.perf_counter() - started
        runs = result.artefact.attrs["runs"]
        run_walls = result.artefact.attrs["wall_time_s"]
    return {"config": CAMPAIGN_CONFIG, "jobs": n_jobs, "runs": computed, "upstream_stages_s": upstream,
            "gust_runs_s": total - upstream, "total_s": total, "mean_run_s": float(np.mean(run_walls)),
            "completed": sum(run["status"] == "completed" for run in runs), "target_s": CAMPAIGN_TARGET_S,
            "meets_target": total <= CAMPAIGN_TARGET_S}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--no-campaign", action="store_true", help="skip the default campaign (a few minutes)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    report = gust_report(args.quick, campaign=not args.no_campaign)
    print(json.dumps(report, indent=2))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
