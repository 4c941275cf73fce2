"""The paper campaign (`vfa paper`, `make paper`): every stage of one case in order, through the cache, then the
report; and the stage graph these steps follow.

:data:`STAGES` defines the graph (stage -> artefact, upstream stages, config sections its cache key covers);
:func:`paper_steps` lists the `vfa` commands that run it for a config; :func:`run_paper` runs them in-process and
returns the stage log (which cached stage or sweep was reused or recomputed, from
:func:`vfapipe.io.artefacts.recording_stages`). A second run with nothing changed is all cache hits.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from vfapipe.campaigns.flight_stability import STABILITY_SECTIONS
from vfapipe.config.sections import MODES_SECTIONS, REDUCE_SECTIONS, TRIM_SECTIONS, TURNS_SECTIONS
from vfapipe.io.artefacts import StageEvent, recording_stages
from vfapipe.io.progress import duration_text


@dataclass(frozen=True)
class StageDef:
    """One node of the stage graph: the `vfa` command, what it writes, what it reads, what its cache key covers."""

    name: str
    artefact: str
    needs: tuple[str, ...]
    sections: tuple[str, ...]
    optional: bool = False  # run only if the command exists (plugged in by another module)


STAGES: tuple[StageDef, ...] = (
    StageDef("build-model", "modes.h5", (), MODES_SECTIONS),
    StageDef("trim", "trim.h5", ("build-model",), TRIM_SECTIONS),
    StageDef("stability", "stability.json, stability_*.json\nsweeps/stability_*/", ("build-model",),
             STABILITY_SECTIONS),
    StageDef("reduce", "rom.h5", ("trim",), REDUCE_SECTIONS),
    StageDef("simulate", "simulations/*.h5", ("reduce",), ("simulation",)),
    StageDef("disturbance", "closed_loop/disturbance.h5\nsweeps/disturbance/", ("reduce",), ("control",)),
    StageDef("sweep-stability", "closed_loop/stability_regions.h5\nsweeps/stability_regions/", ("reduce",),
             ("control",)),
    StageDef("turns", "turns.h5", ("trim",), TURNS_SECTIONS),
    StageDef("track", "closed_loop/tracking.h5\nsweeps/tracking/, six_dof/", ("reduce", "turns"),
             ("control", "tracking")),
    StageDef("report", "REPORT.md\nfigures/figNN.png|.pdf",
             ("stability", "simulate", "disturbance", "sweep-stability", "track"), ()),
)

# the seed's open-loop cases (Figs. 7-8): input channel and pulse peak [deg]
OPEN_LOOP_CASES = (("ds", 2.0), ("da", 10.0))


@dataclass(frozen=True)
class Step:
    stage: str
    argv: tuple[str, ...]  # the `vfa` command line without --config/--out/--set

    @property
    def label(self) -> str:
        return " ".join(self.argv)


@dataclass
class StepResult:
    step: Step
    exit_code: int
    wall_time_s: float
    events: list[StageEvent] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"stage": self.step.stage, "command": self.step.label, "exit_code": self.exit_code,
                "wall_time_s": self.wall_time_s, "stages": [e.as_dict() for e in self.events]}


def _sizes_text(values: Sequence[float]) -> str:
    return ",".join(f"{v:g}" for v in values)


def tracking_argv(cfg) -> tuple[str, ...] | None:
    """The one `vfa track` command line (without --config/--out/--jobs) that flies the `paper` tracking campaign:
    every circle and square of `paper.tracking_circles_m` / `paper.tracking_squares_m` under every
    `paper.tracking_controllers` MPC, into one ``closed_loop/tracking.h5`` (Figs. 13–16). None: nothing to fly."""
    paper = cfg.paper
    kinds = [kind for kind, sizes in (("circle", paper.tracking_circles_m), ("square", paper.tracking_squares_m))
             if sizes]
    if not kinds or not paper.tracking_controllers:
        return None
    argv = ["track", "--trajectory", ",".join(kinds)]
    if paper.tracking_circles_m:
        argv += ["--radius-m", _sizes_text(paper.tracking_circles_m)]
    if paper.tracking_squares_m:
        argv += ["--side-m", _sizes_text(paper.tracking_squares_m)]
    return (*argv, "--controllers", ",".join(dict.fromkeys(paper.tracking_controllers)))


def check_stability_sweep(cfg) -> None:
    """`paper.stability_sweep` is 'name=START:STOP:STEP' with STOP >= START, STEP > 0 and a name the case can sweep
    (speed for a clamped wing; payload or speed for a free aircraft), else ConfigError naming the field."""
    from vfapipe.campaigns.flight_stability import SWEEP_KEYS
    from vfapipe.config.errors import ConfigError

    text = cfg.paper.stability_sweep
    if not text:
        return
    names = ["speed"] if cfg.structure.boundary.kind == "clamped" else sorted(SWEEP_KEYS)
    name, _, spec = text.partition("=")
    try:
        start, stop, step = (float(v) for v in spec.split(":"))
    except ValueError:
        raise ConfigError("paper.stability_sweep", f"cannot read '{text}'", "write e.g. payload=0:225:25") from None
    if name.strip() not in names:
        raise ConfigError("paper.stability_sweep", f"this case cannot sweep '{name.strip()}'", f"use one of {names}")
    if not (step > 0.0 and stop >= start):
        raise ConfigError("paper.stability_sweep", f"empty range in '{text}'", "use START <= STOP and STEP > 0")


def check_paper(cfg) -> None:
    """Bad `paper` input -> ConfigError naming the field, before any stage runs: an unreadable stability sweep, a
    circle the guidance cannot fly (radius below R_g/2), or a turn-rate limit outside the turn-library grid
    (``tracking.omega_limit_rad_s``)."""
    from vfapipe.campaigns.controllers import parse_controllers
    from vfapipe.campaigns.tracking import TrackingPoint, check_tracking
    from vfapipe.config.errors import ConfigError

    check_stability_sweep(cfg)
    if tracking_argv(cfg) is None or cfg.structure.boundary.kind == "clamped":
        return
    for k, name in enumerate(cfg.paper.tracking_controllers):  # a built-in tracking MPC or a user controller
        parse_controllers([name], "tracking", f"paper.tracking_controllers[{k}]")
    radius_g = cfg.tracking.guidance_radius_m
    for k, radius in enumerate(cfg.paper.tracking_circles_m):
        if radius < 0.5 * radius_g:
            raise ConfigError(f"paper.tracking_circles_m[{k}]", f"a {radius:g} m circle is below the minimum turning "
                              f"radius R_g/2 = {0.5 * radius_g:g} m of the guidance",
                              "use a larger radius or a smaller tracking.guidance_radius_m")
    points = [TrackingPoint(c, "circle", r) for r in cfg.paper.tracking_circles_m for c in cfg.paper.tracking_controllers]
    points += [TrackingPoint(c, "square", L) for L in cfg.paper.tracking_squares_m for c in cfg.paper.tracking_controllers]
    check_tracking(cfg, points)


def clamped_speed_sweep(cfg) -> str:
    """The default flutter/divergence search of a clamped wing: speed from flight.speed / 2 to 2 flight.speed in 30
    steps (the crossings are bisected between grid points, so the grid only has to bracket them)."""
    speed = float(cfg.flight.speed)
    return f"speed={0.5 * speed:.6g}:{2.0 * speed:.6g}:{1.5 * speed / 30:.6g}"


def has_aerodynamics(cfg) -> bool:
    """True if a segment carries an `aero` section (without one there is no aeroelastic stability to assess)."""
    return any(segment.aero is not None for segment in cfg.structure.segments)


def stability_sweep_of(cfg, stability_sweep: str | None = None) -> str | None:
    """The `vfa stability --sweep` argument `vfa paper` runs: ``stability_sweep`` if given ('' = none), else
    `paper.stability_sweep`, else for a clamped wing in an airflow (flight.speed > 0) :func:`clamped_speed_sweep`;
    None: no sweep."""
    sweep = stability_sweep if stability_sweep is not None else cfg.paper.stability_sweep
    if sweep is None and cfg.structure.boundary.kind == "clamped" and cfg.flight.speed > 0.0:
        sweep = clamped_speed_sweep(cfg)
    return sweep or None


def has_static_loads(cfg) -> bool:
    """True if the static stage has something to solve: a point load that is not zero, or gravity."""
    loads = any(any(load.force_N) or any(load.moment_Nm) for load in cfg.loads)
    return bool(loads or cfg.flight.gravity)


def paper_steps(cfg, available: Sequence[str], stability_sweep: str | None = None,
                jobs: int = 2, dask_scheduler: str | None = None) -> list[Step]:
    """The `vfa` commands of one case in stage-graph order (commands not in ``available`` are left out).

    A clamped wing: build-model, static (if loaded, :func:`has_static_loads`), the eigenvalues at flight.speed and
    the flutter/divergence sweep (if it has aerodynamics, :func:`has_aerodynamics`), report. A free aircraft: build-model, trim, flight modes, the stability sweep
    (:func:`stability_sweep_of`), reduce, the seed's open-loop pulses (seed cases only: `paper.seed_case`), the
    closed-loop campaigns, the turn library and flights (if `paper` lists paths), report.
    ``dask_scheduler``: address of a dask.distributed scheduler handed (``--dask-scheduler``) to every sweep
    command (stability, disturbance, sweep-stability, track); None runs them on joblib's loky workers."""
    sizes = sorted(spec.size for spec in cfg.reduction.roms)
    parallel = ("--jobs", str(jobs)) + (("--dask-scheduler", dask_scheduler) if dask_scheduler else ())
    sweep = stability_sweep_of(cfg, stability_sweep)
    steps = [Step("build-model", ("build-model",))]
    if cfg.structure.boundary.kind == "clamped":
        if has_static_loads(cfg):
            steps.append(Step("static", ("static",)))
        if has_aerodynamics(cfg):  # a beam without aero sections: modes (and static) only
            steps.append(Step("stability", ("stability",)))
            if sweep:
                steps.append(Step("stability", ("stability", "--sweep", sweep)))
        steps.append(Step("report", ("report",)))
        return [step for step in steps if step.argv[0] in available]
    steps += [Step("trim", ("trim",)), Step("stability", ("stability",))]
    if sweep:
        steps.append(Step("stability", ("stability", "--sweep", sweep, *parallel)))
    steps.append(Step("reduce", ("reduce",)))
    if cfg.paper.seed_case != "none":  # seed Figs. 7-8: pulses on the seed's channels
        for channel, amplitude in OPEN_LOOP_CASES:
            pulse = ("--input", channel, "--amplitude-deg", f"{amplitude:g}", "--compare")
            steps += [Step("simulate", ("simulate", "--model", model, *pulse)) for model in ("full", "full-linear")]
            steps += [Step("simulate", ("simulate", "--model", model, "--rom-size", str(size), *pulse))
                      for size in sizes for model in ("rom", "rom-linear")]
    steps += [Step("disturbance", ("disturbance", *parallel)),
              Step("sweep-stability", ("sweep-stability", *parallel))]
    track = tracking_argv(cfg)
    if track is not None:
        steps += [Step("turns", ("turns",)), Step("track", (*track, *parallel))]
    steps.append(Step("report", ("report",)))
    return [step for step in steps if step.argv[0] in available]


def run_paper(
    steps: Sequence[Step],
    invoke: Callable[[list[str]], int],
    common: Sequence[str],
    previous: dict[str, float] | None = None,
    write: Callable[[str], object] | None = None,
) -> list[StepResult]:
    """Run ``steps`` in order with ``invoke(argv + common)`` (exit code), stopping at the first failure.

    One progress line per step on stderr; when ``previous`` (step label -> wall time of the last run) knows the
    remaining steps, the line carries an ETA (the sweeps print their own per-point ETA)."""
    write = write or (lambda text: sys.stderr.write(text))  # the stderr of the moment (tests swap it)
    results: list[StepResult] = []
    start = time.perf_counter()
    for k, step in enumerate(steps, start=1):
        rest = [previous.get(s.label) for s in steps[k - 1:]] if previous else [None]
        eta = f", ETA {duration_text(sum(rest))} (last run)" if all(t is not None for t in rest) else ""
        write(f"paper [{k}/{len(steps)}] {step.label}{eta}\n")
        t0 = time.perf_counter()
        with recording_stages() as events:
            code = invoke([*step.argv, *common])
        results.append(StepResult(step, int(code or 0), time.perf_counter() - t0, list(events)))
        recomputed = sorted({e.stage for e in events if e.recomputed})
        elapsed = time.perf_counter() - start
        write(f"paper [{k}/{len(steps)}] {step.label}: {duration_text(results[-1].wall_time_s)}"
              f"{', recomputed ' + ', '.join(recomputed) if recomputed else ', no stage recomputed'}"
              f" ({duration_text(elapsed)} elapsed)\n")
        if code:
            write(f"paper: `vfa {step.label}` failed with exit code {code}; stopping\n")
            break
    return results


def recomputed_stages(results: Sequence[StepResult]) -> list[str]:
    """Stage-log names recomputed in a paper run (stage families: 'simulate full_delta_s_...' -> 'simulate')."""
    names = {event.stage for result in results for event in result.events if event.recomputed}
    return sorted(names)
