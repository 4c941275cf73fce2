"""The ``vfa`` command line.

Every stage command takes ``--config PATH`` (YAML), repeatable ``--set dotted.path=VALUE``
overrides, ``--out DIR`` (default ``results/<case name>/``), ``--force`` and ``--json``
(the last line printed is then one JSON object with the key figures).
Exit codes: 0 ok, 2 bad input (config/usage), 1 numerical failure.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from vfapipe.config.errors import ConfigError
from vfapipe.errors import NumericalFailure

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="vfapipe: nonlinear aeroelastic modelling and MPC of very flexible aircraft.",
    pretty_exceptions_enable=False,
    context_settings={"max_content_width": 100},
    rich_markup_mode=None,  # plain help: "[deg]" and other units in help texts stay as written
)
console = Console()
err_console = Console(stderr=True)

ConfigOpt = Annotated[Path, typer.Option("--config", "-c", help="Model/case YAML file.")]
SetOpt = Annotated[
    list[str] | None, typer.Option("--set", help="Override a config value: dotted.path=VALUE (repeatable).")
]
OutOpt = Annotated[Path | None, typer.Option("--out", help="Output directory (default results/<case name>/).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one final JSON line with the key figures.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Recompute even if cached artefacts are up to date.")]


def _example(command_line: str) -> str:
    """Epilog of a command's help: one example command line, kept as written (click's \\b: no rewrapping)."""
    return f"\b\nExample:\n  {command_line}"


def _version(value: bool) -> None:
    if value:
        from vfapipe import __version__

        sys.stdout.write(f"vfa (vfapipe) {__version__}\n")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the vfapipe version and exit.")
    ] = False,
) -> None:
    """vfapipe: nonlinear aeroelastic modelling and MPC of very flexible aircraft.

    Every stage command reads a case YAML (--config), writes its artefacts under --out (default
    results/<case name>/) and reuses them while their inputs are unchanged. See docs/index.md.
    """


def _table(title: str, rows: list[tuple[str, str]]) -> Table:
    """A two-column summary table (labels may contain [units]: markup is escaped)."""
    table = Table(title=escape(title))
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for label, value in rows:
        table.add_row(escape(label), escape(value))
    return table


def _log(message: str) -> None:
    err_console.print(f"[dim]{message}[/dim]")


def _limit_blas_threads() -> None:
    """One BLAS thread per process: dense eig/schur at n~2000 are ~10x slower with 2 on 2 cores."""
    try:
        from threadpoolctl import threadpool_limits

        global _BLAS_LIMIT
        _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
    except Exception:  # pragma: no cover - threadpoolctl is a declared dependency
        pass


_BLAS_LIMIT: Any = None


def command(func: Callable) -> Callable:
    """Turn user errors into one readable line and an exit code, never a traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except ConfigError as error:
            sys.stderr.write(f"error: {error}\n")
            raise typer.Exit(2) from None
        except NumericalFailure as error:  # ModalAnalysisError among them
            sys.stderr.write(f"numerical failure: {error}\n")
            raise typer.Exit(1) from None

    return wrapper


def _load(config: Path, overrides: list[str] | None):
    from vfapipe.config.loader import load_config

    return load_config(config, overrides or [])


def _emit_json(payload: dict, enabled: bool) -> None:
    if enabled:
        sys.stdout.write(json.dumps(payload, default=_json_default) + "\n")
        sys.stdout.flush()


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj)}")


@app.command("build-model", epilog=_example("vfa build-model --config configs/cantilever.yaml --json"))
@command
def build_model(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Linear FE model -> normal modes -> intrinsic modes (modes.h5)."""
    from vfapipe.pipeline import case_directory, stage_modes
    from vfapipe.structure.model import summary

    cfg = _load(config, set_)
    out_dir = case_directory(cfg, out)
    start = time.perf_counter()
    model, result = stage_modes(cfg, out_dir, force=force, log=_log)
    elapsed = time.perf_counter() - start
    info = summary(model)
    inertia = model.mass_properties.inertia_cg
    rows = [
        ("nodes / elements", f"{info['n_nodes']} / {info['n_elements']}"),
        ("modes kept (rigid)", f"{info['n_modes']} ({info['n_rigid']})"),
        ("mass [kg]", f"{info['mass_kg']:.3f}"),
        ("centre of mass [m]", "[" + ", ".join(f"{c:.4f}" for c in info["center_of_mass_m"]) + "]"),
        ("Ixx, Iyy, Izz about CG [kg m^2]", f"{inertia[0, 0]:.4g}, {inertia[1, 1]:.4g}, {inertia[2, 2]:.4g}"),
    ]
    r = model.modes.n_rigid
    for k, w in enumerate(model.modes.omega[r : r + 8], start=r + 1):
        rows.append((f"mode {k}", f"{w:.4f} rad/s  ({w / (2 * np.pi):.4f} Hz)"))
    rows += _stage_rows(result, start)
    table = _table(f"{cfg.name}: structural model", rows)
    console.print(table)
    _emit_json(
        {
            **info,
            "artefact": str(result.artefact.path),
            "recomputed": result.recomputed,
            "wall_time_s": elapsed,
        },
        json_,
    )


@app.command("assemble", epilog=_example("vfa assemble --config configs/cantilever.yaml --set modes.n_modes=20"))
@command
def assemble_cmd(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Dense coupling tensors Gamma1, Gamma2 of eq. (2) (intrinsic.h5)."""
    from vfapipe.pipeline import case_directory, stage_intrinsic

    cfg = _load(config, set_)
    out_dir = case_directory(cfg, out)
    start = time.perf_counter()
    model, tensors, result = stage_intrinsic(cfg, out_dir, force=force, log=_log)
    elapsed = time.perf_counter() - start
    rows = [
        ("modes", str(model.modes.n_modes)),
        ("|Gamma1| max", f"{abs(tensors['gamma1']).max():.4g}"),
        ("|Gamma2| max", f"{abs(tensors['gamma2']).max():.4g}"),
    ] + _stage_rows(result, start)
    table = _table(f"{cfg.name}: intrinsic coupling tensors", rows)
    console.print(table)
    _emit_json(
        {
            "n_modes": int(model.modes.n_modes),
            "artefact": str(result.artefact.path),
            "recomputed": result.recomputed,
            "wall_time_s": elapsed,
        },
        json_,
    )


@app.command("static", epilog=_example("vfa static --config configs/cantilever.yaml --set 'loads.0.force_N=[0,0,-1000]'"))
@command
def static_cmd(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Nonlinear static solution under the config's loads and gravity (clamped structures; static.h5)."""
    from vfapipe.pipeline import case_directory, stage_static

    cfg = _load(config, set_)
    start = time.perf_counter()
    model, result = stage_static(cfg, case_directory(cfg, out), force=force, log=_log)
    a = result.artefact.attrs
    rows = [
        ("converged", str(a["converged"])),
        ("Newton iterations", str(a["iterations"])),
        ("max |R|", f"{a['residual']:.3e}"),
    ]
    for name, d in a["displacements_m"].items():
        rows.append((f"{name} displacement [m]", "[" + ", ".join(f"{x:.5f}" for x in d) + "]"))
    rows += _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: static solution", rows))
    keys = ("converged", "iterations", "residual", "displacements_m", "rotations_rad")
    payload = {k: a[k] for k in keys} | {"n_modes": int(model.modes.n_modes)}
    payload["warnings"] = _warn(a.get("warnings", []))
    _emit_json(payload | {"artefact": str(result.artefact.path), "recomputed": result.recomputed}, json_)
    if not a["converged"]:
        sys.stderr.write("numerical failure: the static solution did not converge (see the residual history)\n")
        raise typer.Exit(1)


@app.command("vibrate", epilog=_example("vfa vibrate --config configs/cantilever.yaml --json"))
@command
def vibrate_cmd(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Undamped free vibration from the config's `vibration` section (vibration.h5)."""
    from vfapipe.pipeline import case_directory, stage_vibration

    cfg = _load(config, set_)
    start = time.perf_counter()
    _, result = stage_vibration(cfg, case_directory(cfg, out), force=force, log=_log)
    a = result.artefact.attrs
    rows = [
        ("status", a["status"]),
        ("simulated time [s]", f"{a['final_time_s']:.3f}"),
        ("initial energy [J]", f"{a['energy_initial_J']:.6g}"),
        ("max relative energy drift", "-" if a.get("energy_relative_drift") is None
         else f"{a['energy_relative_drift']:.3e}"),
        ("energy balance error (E - E0 - W)", f"{a.get('energy_balance_error', float('nan')):.3e}"),
        ("RHS evaluations", str(a["rhs_evaluations"])),
    ] + _stage_rows(result, start)
    if "load_path_moment_error" in a:
        rows.insert(-2, ("load path: unbalanced internal moments", f"{a['load_path_moment_error']:.3g} "
                         f"(worst at t = {a['load_path_worst_time_s']:.3g} s)"))
    console.print(_table(f"{cfg.name}: free vibration", rows))
    payload = dict(a) | {"artefact": str(result.artefact.path), "recomputed": result.recomputed}
    payload["warnings"] = _warn(a.get("warnings", []))
    _emit_json(payload | {"wall_time_s": time.perf_counter() - start}, json_)


def _warn(warnings: list[str]) -> list[str]:
    """Print each warning to stderr (one line each) and return the list for the JSON ``warnings`` field."""
    for text in warnings:
        sys.stderr.write(f"warning: {text}\n")
    return list(warnings)


def _stage_rows(result, start: float) -> list[tuple[str, str]]:
    elapsed = time.perf_counter() - start
    return [
        ("artefact", str(result.artefact.path)),
        ("wall time [s]", f"{elapsed:.2f}" + ("" if result.recomputed else " (cached)")),
    ]


@app.command("trim", epilog=_example("vfa trim --config configs/flying_wing.yaml --set masses.payload.mass_kg=227"))
@command
def trim_cmd(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Straight level trim at flight.speed: structure, lag states, pitch, flap and thrust (trim.h5)."""
    from vfapipe.pipeline import case_directory, stage_trim

    cfg = _load(config, set_)
    start = time.perf_counter()
    _, result = stage_trim(cfg, case_directory(cfg, out), force=force, log=_log)
    a = result.artefact.attrs
    power = a["power_W"]
    rows = [
        ("payload [kg] / total mass [kg]", f"{a['payload_kg']:.2f} / {a['mass_kg']:.2f}"),
        ("root angle of attack [deg]", f"{a['alpha_deg']:.4f}"),
        ("flap [deg]", f"{a['flap_deg']:.4f}"),
        ("thrust per engine [N]", f"{a['thrust_per_engine_N']:.3f}"),
        (f"tip deflection ({a['tip_node']}) [m]", f"{a['tip_deflection_m']:.3f}"),
        ("max |R|", f"{a['residual']:.2e}"),
        ("power aero / gravity / thrust [W]", f"{power['aerodynamic']:.1f} / {power['gravity']:.2f} / {power['thrust']:.1f}"),
    ] + _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: trim", rows))
    keys = ("alpha_deg", "flap_deg", "thrust_per_engine_N", "tip_deflection_m", "residual", "payload_kg", "mass_kg")
    payload = {k: a[k] for k in keys} | {"power_W": power, "iterations": a["iterations"]}
    payload |= {"n_modes": a.get("n_modes"), "warnings": _warn(a.get("warnings", []))}
    _emit_json(payload | {"artefact": str(result.artefact.path), "recomputed": result.recomputed}, json_)


def _parse_sweep(text: str) -> tuple[str, np.ndarray]:
    """'name=START:STOP:STEP' (STOP inclusive) -> (name, values)."""
    try:
        name, spec = text.split("=", 1)
        start, stop, step = (float(v) for v in spec.split(":"))
    except ValueError:
        raise ConfigError("--sweep", f"cannot read '{text}'", "write e.g. --sweep speed=20:40:2") from None
    if step <= 0 or stop < start:
        raise ConfigError("--sweep", f"empty range in '{text}'", "use START <= STOP and STEP > 0")
    values = np.arange(start, stop + 0.5 * step, step)
    return name.strip(), values


@app.command("stability", epilog=_example("vfa stability --config configs/hale_wing.yaml --sweep speed=20:40:2"))
@command
def stability_cmd(
    config: ConfigOpt,
    set_: SetOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
    force: ForceOpt = False,
    sweep: Annotated[
        str | None, typer.Option("--sweep", help="speed=START:STOP:STEP (clamped or free) or payload=... (free).")
    ] = None,
    about: Annotated[
        str, typer.Option("--about", help="Clamped wings: linearise about the 'undeformed' or 'static' state.")
    ] = "undeformed",
    jobs: Annotated[int, typer.Option("--jobs", help="Parallel workers for free-aircraft sweeps (joblib).")] = 2,
    dask_scheduler: Annotated[
        str | None, typer.Option("--dask-scheduler", help="Run the sweep on a dask.distributed cluster (address).")
    ] = None,
) -> None:
    """Linear stability: eigenvalues and flight modes at trim, or flutter/divergence of a clamped wing
    (stability.json; a sweep writes stability_<name>.json)."""
    from vfapipe.pipeline import case_directory

    cfg = _load(config, set_)
    out_dir = case_directory(cfg, out)
    if about not in ("undeformed", "static"):
        raise ConfigError("--about", f"unknown value '{about}'", "use undeformed or static")
    if not any(segment.aero is not None for segment in cfg.structure.segments):
        raise ConfigError("structure.segments", "no segment has an aero section: there is no aeroelastic "
                          "stability to assess", "give the lifting segments an `aero` section")
    if cfg.structure.boundary.kind == "clamped":
        _clamped_stability(cfg, out_dir, sweep, about, json_, force)
    else:
        _free_stability(cfg, config, set_ or [], out_dir, sweep, json_, force, jobs, dask_scheduler)


def _bracketed(speed: float, bracket: str | None, values: np.ndarray) -> str:
    """Table text of a flutter/divergence onset: the speed, or where it lies relative to the sweep."""
    if bracket == "below_range":
        return f"below range (unstable at {values[0]:g})"
    if bracket == "above_range":
        return f"above range (stable to {values[-1]:g})"
    return f"{speed:.4f}"


def _finite_or_none(values: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]


def _clamped_stability(cfg, out_dir: Path, sweep: str | None, about: str, json_: bool, force: bool) -> None:
    from vfapipe.io.artefacts import StageEvent, record_stage_event, save_json_sidecar
    from vfapipe.io.hashing import code_version, stable_hash, to_plain_data
    from vfapipe.pipeline import stage_modes

    values = None
    if sweep is not None:
        name, values = _parse_sweep(sweep)
        if name != "speed":
            raise ConfigError("--sweep", f"a clamped wing sweeps 'speed', not '{name}'", "use --sweep speed=...")
    model, modes_result = stage_modes(cfg, out_dir, force=force, log=_log)
    path = out_dir / stability_file(sweep)
    key = stable_hash({"config": to_plain_data(cfg), "modes.h5": modes_result.artefact.digest, "sweep": sweep,
                       "about": about, "code": code_version("vfapipe.cli:_clamped_stability")})
    payload = None if force else _read_json_file(path)
    stage = "stability" if sweep is None else f"stability_{name}"
    if payload is not None and payload.get("input_key") == key:  # same config, modes and code: nothing to solve
        _log(f"{stage}: up to date, reusing {path}")
        record_stage_event(StageEvent(stage, path, False, "up to date"))
        _warn(payload.get("warnings", []))
    else:
        record_stage_event(StageEvent(stage, path, True, "forced" if force else "missing or inputs changed"))
        payload = _clamped_stability_payload(cfg, model, values, about) | {"input_key": key}
        save_json_sidecar(path, payload)
    if sweep is None:
        real = [re for re, _ in payload["eigenvalues"]]
        console.print(_table(f"{cfg.name}: eigenvalues at {cfg.flight.speed:g} m/s",
                             [("largest real part [1/s]", f"{max(real):.4g}"), ("states", str(len(real)))]))
    else:
        nan = lambda v: float("nan") if v is None else v  # noqa: E731 -- JSON null of a non-finite value
        damping = payload["least_damping_ratio"]
        rows = [
            ("flutter speed [m/s]", _bracketed(nan(payload["flutter_speed_m_s"]), payload["flutter_bracket"], values)),
            ("flutter frequency [rad/s]",
             _bracketed(nan(payload["flutter_frequency_rad_s"]), payload["flutter_bracket"], values)),
            ("divergence speed [m/s]",
             _bracketed(nan(payload["divergence_speed_m_s"]), payload["divergence_bracket"], values)),
            ("least damping ratio, first/last", f"{nan(damping[0]):.4g} / {nan(damping[-1]):.4g}"),
            ("linearised about", about),
        ]
        console.print(_table(f"{cfg.name}: flutter sweep", rows))
    _emit_json(payload, json_)


def _read_json_file(path: Path) -> dict | None:
    try:
        payload = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return payload if isinstance(payload, dict) else None


def _clamped_stability_payload(cfg, model, values: np.ndarray | None, about: str) -> dict:
    """The eigenvalues at flight.speed (``values`` None) or the flutter/divergence sweep over the speeds
    ``values`` of a clamped wing, as `vfa stability` writes them."""
    from vfapipe.aero.model import build_aeroelastic_system
    from vfapipe.aero.stability import eigen_analysis
    from vfapipe.campaigns.flutter import flutter_sweep, state_matrix_about
    from vfapipe.structure.convergence import solution_warnings

    system = build_aeroelastic_system(cfg, model)
    start = time.perf_counter()
    if values is None:
        a_at, _, _ = state_matrix_about(system, about)  # type: ignore[arg-type]
        eig = eigen_analysis(a_at(cfg.flight.speed))
        payload = {"eigenvalues": [[float(z.real), float(z.imag)] for z in eig], "speed_m_s": cfg.flight.speed}
    else:
        result = flutter_sweep(system, values, about=about).result  # type: ignore[arg-type]
        payload = {
            "flutter_speed_m_s": result.flutter_speed,
            "flutter_frequency_rad_s": result.flutter_frequency,
            "flutter_bracket": result.flutter_bracket,
            "divergence_speed_m_s": result.divergence_speed,
            "divergence_bracket": result.divergence_bracket,
            "about": about,
            "speeds_m_s": result.speeds.tolist(),
            "least_damping_ratio": _finite_or_none(result.damping_ratio),
            "least_damped_frequency_rad_s": _finite_or_none(result.damping_frequency),
        }
    payload = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in payload.items()}
    payload["n_modes"] = int(model.modes.n_modes)
    payload["warnings"] = _warn(solution_warnings(cfg.modes.n_modes, model, None))
    payload["wall_time_s"] = time.perf_counter() - start
    return payload


def stability_file(sweep: str | None) -> str:
    """``stability.json`` of a plain `vfa stability`, ``stability_<name>.json`` of a ``--sweep name=...`` (a sweep
    never overwrites the plain result, nor a sweep of another parameter)."""
    return "stability.json" if sweep is None else f"stability_{sweep.split('=', 1)[0].strip()}.json"


def _free_stability(cfg, config_path, overrides, out_dir, sweep, json_, force, jobs, dask_scheduler=None) -> None:
    from vfapipe.campaigns.flight_stability import (
        STABILITY_SECTIONS,
        SWEEP_KEYS,
        instability_onset,
        stability_point,
    )
    from vfapipe.io.artefacts import save_json_sidecar
    from vfapipe.pipeline import stage_code
    from vfapipe.trim.sweep import run_sweep, section_point_key

    start = time.perf_counter()
    if sweep is None:  # one cached point (sweeps/stability/): a rerun of `vfa paper` does not re-trim
        key = section_point_key(str(config_path), overrides, STABILITY_SECTIONS, stage_code("stability"))
        point_dir = out_dir / "sweeps" / "stability"
        if force:
            (point_dir / f"{key}.json").unlink(missing_ok=True)
        result = run_sweep(stability_point, config_path, [overrides], point_dir, 1, keys=[key])[0]
        payload = {name: value for name, value in result.items() if not name.startswith("_")}
        rows = [(f"{name} [1/s]", f"{re:+.4f} {im:+.4f}i") for name, (re, im) in payload["flight_modes"].items()]
        rows.append(("largest real part [1/s]", f"{payload['max_real_part']:.4g}"))
        console.print(_table(f"{cfg.name}: flight modes at trim", rows))
        _warn(payload["warnings"])
    else:
        name, values = _parse_sweep(sweep)
        if name not in SWEEP_KEYS:
            raise ConfigError("--sweep", f"unknown sweep parameter '{name}'", f"use one of {sorted(SWEEP_KEYS)}")
        points = [[*overrides, f"{SWEEP_KEYS[name]}={float(v)!r}"] for v in values]
        backend = None
        if dask_scheduler is not None:
            from vfapipe.trim.sweep import dask_backend

            try:
                dask_backend(dask_scheduler)
            except Exception as error:
                raise ConfigError("--dask-scheduler", f"cannot use the dask scheduler: {error}") from None
            backend = "dask"
        sweep_dir = out_dir / "sweeps" / f"stability_{name}"
        keys = [section_point_key(str(config_path), p, STABILITY_SECTIONS, stage_code("stability")) for p in points]
        if force:  # --force recomputes the sweep points too
            for key in keys:
                (sweep_dir / f"{key}.json").unlink(missing_ok=True)
        results = run_sweep(stability_point, config_path, points, sweep_dir, jobs, backend=backend, keys=keys)
        phugoid = np.array([r["flight_modes"].get("phugoid", [np.nan, np.nan])[0] for r in results])
        onset = instability_onset(values, phugoid)
        payload = {
            "sweep": name,
            "values": values.tolist(),
            "points": results,
            "phugoid": [r["flight_modes"].get("phugoid") for r in results],
            f"phugoid_unstable_above_{name}": onset,
            "phugoid_bracket": None if onset is not None else (
                "below_range" if np.isfinite(phugoid[0]) and phugoid[0] >= 0.0 else "above_range"),
            "n_modes": results[0].get("n_modes") if results else None,
            "warnings": _warn([f"{name} = {v:g}: {w}" for v, r in zip(values, results, strict=True)
                               for w in r.get("warnings", [])]),
        }
        rows = [(f"{name} = {v:g}", f"phugoid {p[0]:+.4f} {p[1]:+.4f}i") for v, p in zip(values, payload["phugoid"], strict=True)]
        rows.append((f"phugoid unstable above {name}", "never" if onset is None else f"{onset:.2f}"))
        console.print(_table(f"{cfg.name}: stability sweep", rows))
    payload["wall_time_s"] = time.perf_counter() - start
    save_json_sidecar(out_dir / stability_file(sweep), payload)
    _emit_json(payload, json_)


def _balancing_text(balancing: str | float) -> str:
    return balancing if isinstance(balancing, str) else f"limited to |omega| <= {balancing:g} rad/s"


@app.command("reduce", epilog=_example("vfa reduce --config configs/flying_wing.yaml --json"))
@command
def reduce_cmd(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Quadratic model around trim, balanced truncation and nonlinear ROMs (rom.h5)."""
    from vfapipe.pipeline import case_directory, rom_balancing, stage_reduce

    cfg = _load(config, set_)
    start = time.perf_counter()
    _, _, _, result = stage_reduce(cfg, case_directory(cfg, out), force=force, log=_log)
    art = result.artefact
    a = art.attrs
    poles = art["full_poles"]
    unstable = poles[poles.real >= -cfg.reduction.unstable_margin]
    rows = [
        ("full-order states", str(a["n_full_states"])),
        ("ROM sizes", ", ".join(str(n) for n in a["rom_sizes"])),
        ("balancing", ", ".join(f"ROM {n}: {_balancing_text(rom_balancing(art, n))}" for n in a["rom_sizes"])),
        ("modes kept exactly (Re >= -margin)", str(a["n_unstable"])),
        ("first Hankel singular values", ", ".join(f"{v:.3g}" for v in art["hankel_singular_values"][:6])),
    ]
    for size, errors in a["bode_errors"].items():
        for pair, e in errors.items():
            rows.append((f"ROM {size} {pair} below {cfg.reduction.bode_max_frequency_rad_s:g} rad/s",
                         f"{e['max_magnitude_error_db']:.3f} dB, {e['max_phase_error_deg']:.2f} deg"))
    rows += _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: reduced-order models", rows))
    payload = {
        "n_full_states": a["n_full_states"],
        "rom_sizes": a["rom_sizes"],
        "roms": [{"size": n, "balancing": rom_balancing(art, n)} for n in a["rom_sizes"]],
        "hankel_singular_values": art["hankel_singular_values"][:60].tolist(),
        "unstable_poles": [[float(z.real), float(z.imag)] for z in unstable],
        "bode_max_error_db_below_1_rad_s": {
            size: max(e["max_magnitude_error_db"] for e in errors.values()) for size, errors in a["bode_errors"].items()
        },
        "bode_max_phase_error_deg_below_1_rad_s": {
            size: max(e["max_phase_error_deg"] for e in errors.values()) for size, errors in a["bode_errors"].items()
        },
        "bode_errors": a["bode_errors"],
        "artefact": str(art.path),
        "recomputed": result.recomputed,
    }
    _emit_json(payload, json_)


@app.command("simulate", epilog=_example("vfa simulate --config configs/flying_wing.yaml --model rom --rom-size 15 --input ds --amplitude-deg 2 --compare"))
@command
def simulate_cmd(
    config: ConfigOpt,
    set_: SetOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
    force: ForceOpt = False,
    model: Annotated[str, typer.Option("--model", help="full, full-linear, full-quadratic, rom or rom-linear.")] = "full",
    rom_size: Annotated[int | None, typer.Option("--rom-size", help="ROM size (default: the smallest).")] = None,
    input_: Annotated[str, typer.Option("--input", help="Input channel (delta_s or ds, delta_a or da, ...).")] = "ds",
    amplitude_deg: Annotated[
        float | None, typer.Option("--amplitude-deg", help="Peak of the 1-cos pulse for flap channels [deg].")
    ] = None,
    amplitude_n: Annotated[
        float | None, typer.Option("--amplitude-n", help="Peak of the 1-cos pulse for thrust channels [N].")
    ] = None,
    compare: Annotated[bool, typer.Option("--compare", help="NRMSE against the full nonlinear model.")] = False,
) -> None:
    """Open-loop response to a 1-cos input pulse; writes simulations/<model>_<input>_<amplitude>.h5."""
    from vfapipe.campaigns.rom_validation import CHANNEL_ALIASES, nrmse
    from vfapipe.pipeline import case_directory, stage_simulation

    cfg = _load(config, set_)
    out_dir = case_directory(cfg, out)
    channel = CHANNEL_ALIASES.get(input_.lower(), input_)
    if channel not in cfg.inputs:
        raise ConfigError("--input", f"unknown input channel '{channel}'",
                          f"use one of {', '.join(cfg.inputs) or '(none: define `inputs`)'}")
    if cfg.inputs[channel].unit == "N":
        if amplitude_n is None:
            raise ConfigError("--amplitude-n", f"thrust channel '{channel}' needs --amplitude-n (N)")
        amplitude = float(amplitude_n)
    else:
        if amplitude_deg is None:
            raise ConfigError("--amplitude-deg", f"flap channel '{channel}' needs --amplitude-deg (deg)")
        amplitude = float(np.deg2rad(amplitude_deg))
    start = time.perf_counter()
    result = stage_simulation(cfg, out_dir, model, rom_size, channel, amplitude, force=force, log=_log)
    art = result.artefact
    names = art.attrs["output_names"]
    outputs = art["outputs"]
    payload = {
        "model": model,
        "rom_size": art.attrs["rom_size"] or None,
        "input": channel,
        "amplitude": amplitude,
        "status": art.attrs["status"],
        "peak_outputs": {n: float(np.nanmax(np.abs(outputs[:, k]))) for k, n in enumerate(names)},
        "artefact": str(art.path),
        "warnings": _warn(art.attrs.get("warnings", [])),
    }
    if "load_path_moment_error" in art.attrs:
        payload["load_path_moment_error"] = art.attrs["load_path_moment_error"]
    rows = [("status", art.attrs["status"])] + [
        (f"peak |{n}|", f"{v:.4g}") for n, v in payload["peak_outputs"].items()
    ]
    if compare:
        reference = stage_simulation(cfg, out_dir, "full", None, channel, amplitude, force=False, log=_log).artefact
        errors = nrmse(outputs, reference["outputs"])
        payload["nrmse"] = {n: (None if not np.isfinite(e) else float(e)) for n, e in zip(names, errors, strict=True)}
        rows += [(f"NRMSE {n} vs full", "-" if not np.isfinite(e) else f"{e:.3e}") for n, e in zip(names, errors, strict=True)]
    rows += _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: open-loop {model} response to {channel}", rows))
    _emit_json(payload, json_)


ControllersOpt = Annotated[
    str | None, typer.Option("--controllers", help="Comma list of controllers on the full plant: nonlinear, linear, "
                 "rti (trajectory-linearised, beyond the seed), open, or user controllers as module:factory "
                 "(default: control.controllers, else nonlinear,linear).")
]


def _controllers(cfg, given: str | None, default: str, campaign: str = "disturbance") -> list[str]:
    """The controller names of a campaign: --controllers, else `control.controllers`, else ``default``."""
    from vfapipe.campaigns.controllers import parse_controllers

    if given is None and cfg.control.controllers:
        return parse_controllers(cfg.control.controllers, campaign, "control.controllers")
    return parse_controllers(given or default, campaign)
JobsOpt = Annotated[int, typer.Option("--jobs", help="Parallel closed-loop runs (joblib workers).")]
DaskOpt = Annotated[
    str | None, typer.Option("--dask-scheduler", help="Run the runs on a dask.distributed cluster (address).")
]


def _sweep_backend(dask_scheduler: str | None) -> str | None:
    """joblib backend of a sweep: None (loky) or "dask" after connecting to the scheduler."""
    if dask_scheduler is None:
        return None
    from vfapipe.trim.sweep import dask_backend

    try:
        dask_backend(dask_scheduler)
    except Exception as error:
        raise ConfigError("--dask-scheduler", f"cannot use the dask scheduler: {error}") from None
    return "dask"


def _basis_text(basis: dict | None) -> str:
    """"15 states, classical" of a campaign's ``rom_basis`` attribute ("-" for an artefact written without it)."""
    return "-" if basis is None else f"{basis['size']} states, {_balancing_text(basis['balancing'])}"


def _range_text(pair: list) -> str:
    return "-" if pair[0] is None else f"[{pair[0]:+.2f}, {pair[1]:+.2f}]"


@app.command("disturbance", epilog=_example("vfa disturbance --config configs/flying_wing.yaml --controllers nonlinear,linear --jobs 2"))
@command
def disturbance_cmd(
    config: ConfigOpt,
    set_: SetOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
    force: ForceOpt = False,
    controllers: ControllersOpt = None,
    jobs: JobsOpt = 2,
    dask_scheduler: DaskOpt = None,
) -> None:
    """Closed-loop phugoid-disturbance rejection, linear vs re-linearising MPC (seed Figs. 9-10;
    closed_loop/disturbance.h5)."""
    from vfapipe.pipeline import case_directory, stage_disturbance

    cfg = _load(config, set_)
    names = _controllers(cfg, controllers, "nonlinear,linear")
    backend = _sweep_backend(dask_scheduler)
    start = time.perf_counter()
    result, computed = stage_disturbance(
        cfg, config, set_ or [], case_directory(cfg, out), names, jobs, backend, force, _log
    )
    art = result.artefact
    summary = art.attrs["summary"]
    rows = []
    for name, runs in summary.items():
        for run in runs:
            stable = "stable" if run["stable"] else "unstable"
            ranges = ", ".join(f"{key.rsplit('_', 1)[0]} [{key.rsplit('_', 1)[1]}] {_range_text(value)}"
                               for key, value in run.items() if key.endswith(("_deg", "_N")))
            rows.append((f"{name} q11={run['q11']:g}", f"{run['status']}, {stable}, {ranges}"))
    rows.append(("ROM basis", _basis_text(art.attrs.get("rom_basis"))))
    rows += _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: closed-loop disturbance rejection", rows))
    payload = {
        "q11_amplitudes": art["q11_amplitudes"].tolist(),
        "controllers": art.attrs["controllers"],
        "rom_basis": art.attrs.get("rom_basis"),
        "runs": summary,
        "max_stable_q11": art.attrs["max_stable_q11"],
        "input_ranges_at_q11_1": art.attrs["input_ranges_at_q11_1"],
        "max_stable_q11_within_validity": art.attrs.get("max_stable_q11_within_validity"),
        "validity": art.attrs.get("validity"),
        "output_feedback": art.attrs.get("output_feedback"),
        "artefact": str(art.path),
        "recomputed": result.recomputed,
        "runs_computed": computed,
        "wall_time_s": time.perf_counter() - start,
    }
    _emit_json(payload, json_)


@app.command("gust", epilog=_example("vfa gust --config configs/flying_wing_quick.yaml --json"))
@command
def gust_cmd(
    config: ConfigOpt,
    set_: SetOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
    force: ForceOpt = False,
    controllers: Annotated[str, typer.Option(
        "--controllers", help="Comma list of open, linear, nonlinear (the seed's re-linearising MPC), rti; the open "
        "loop always runs (the alleviation reference).")] = "open,linear,nonlinear",
    preview: Annotated[bool, typer.Option("--preview/--no-preview", help="Also run every MPC with gust preview "
                                          "(gusts.preview_steps).")] = True,
    jobs: JobsOpt = 2,
    dask_scheduler: DaskOpt = None,
) -> None:
    """Gust encounters (1-cos grid and turbulence seeds of `gusts`) open loop and under the MPCs, with input
    saturation, with and without preview (closed_loop/gust.h5, figures/gust_*.png)."""
    from vfapipe.campaigns.gust import parse_gust_controllers
    from vfapipe.pipeline import case_directory, stage_gust

    cfg = _load(config, set_)
    names = parse_gust_controllers(controllers)
    backend = _sweep_backend(dask_scheduler)
    start = time.perf_counter()
    out_dir = case_directory(cfg, out)
    result, computed = stage_gust(cfg, config, set_ or [], out_dir, names, preview, jobs, backend, force, _log)
    art = result.artefact
    runs = art.attrs["runs"]
    rows = []
    for run in runs:
        gust = run["gust"]
        label = f"H={gust['H_m']:g} m" if gust["kind"] == "one_minus_cos" else f"{gust['kind']} seed {gust['seed']}"
        ratio = run["alleviation_ratio"]
        moment = run["incremental_root_moment_kNm"]
        rows.append((f"{run['controller']}{' +preview' if run['preview'] else ''} {label} {gust['amplitude_m_s']:g} m/s",
                     f"{run['status']}, dM2 {'-' if moment is None else f'{moment:.3f}'} kNm, alleviation "
                     f"{'-' if ratio is None else f'{ratio:+.2f}'}"))
    rows += _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: gust encounters", rows))
    _emit_json({"runs": runs, "output_feedback": art.attrs.get("output_feedback"), "artefact": str(art.path),
                "runs_computed": computed,
                "figures": [str(out_dir / "figures" / f"gust_{name}.png") for name in ("histories", "alleviation")],
                "recomputed": result.recomputed, "wall_time_s": time.perf_counter() - start}, json_)


@app.command("sweep-stability", epilog=_example("vfa sweep-stability --config configs/flying_wing_quick.yaml --jobs 2"))
@command
def sweep_stability_cmd(
    config: ConfigOpt,
    set_: SetOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
    force: ForceOpt = False,
    controllers: ControllersOpt = None,
    jobs: JobsOpt = 2,
    dask_scheduler: DaskOpt = None,
) -> None:
    """Closed-loop stability regions over combined v2(0) x M2(0) initial conditions (seed Fig. 11;
    closed_loop/stability_regions.h5)."""
    from vfapipe.pipeline import case_directory, stage_stability_regions

    cfg = _load(config, set_)
    names = _controllers(cfg, controllers, "linear,nonlinear")
    backend = _sweep_backend(dask_scheduler)
    start = time.perf_counter()
    result, computed = stage_stability_regions(
        cfg, config, set_ or [], case_directory(cfg, out), names, jobs, backend, force, _log
    )
    art = result.artefact
    v2_grid, m2_grid = art["v2_amplitudes_m_s"].tolist(), art["M2_amplitudes_kNm"].tolist()
    rows = []
    for name in art.attrs["controllers"]:
        for m2, row, largest in zip(m2_grid, art.attrs["stable"][name], art.attrs["largest_stable_v2_m_s"][name],
                                    strict=True):
            marks = " ".join("S" if ok else "x" for ok in row)
            rows.append((f"{name} M2(0)={m2:g} kNm", f"{marks}  (largest stable v2(0): "
                         f"{'none' if largest is None else f'{largest:g} m/s'})"))
    rows.append(("v2(0) columns [m/s]", " ".join(f"{v:g}" for v in v2_grid)))
    rows.append(("ROM basis", _basis_text(art.attrs.get("rom_basis"))))
    rows += _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: closed-loop stability regions (S stable, x unstable)", rows))
    payload = {
        "v2_amplitudes_m_s": v2_grid,
        "M2_amplitudes_kNm": m2_grid,
        "controllers": art.attrs["controllers"],
        "rom_basis": art.attrs.get("rom_basis"),
        "stable": art.attrs["stable"],
        "status": art.attrs["status"],
        "largest_stable_v2_m_s": art.attrs["largest_stable_v2_m_s"],
        "peak_flap_deg": art.attrs["peak_flap_deg"],
        "peak_thrust_N": art.attrs["peak_thrust_N"],
        "stable_area_fraction": art.attrs["stable_area_fraction"],
        "area_ratio_nonlinear_to_linear": art.attrs["area_ratio_nonlinear_to_linear"],
        "stable_area_fraction_within_validity": art.attrs.get("stable_area_fraction_within_validity"),
        "validity": art.attrs.get("validity"),
        "output_feedback": art.attrs.get("output_feedback"),
        "area_ratio_rti_to_linear": art.attrs.get("area_ratio_rti_to_linear"),
        "unbracketed": art.attrs["unbracketed"],
        "bounds_reached": art.attrs["bounds_reached"],
        "artefact": str(art.path),
        "recomputed": result.recomputed,
        "runs_computed": computed,
        "wall_time_s": time.perf_counter() - start,
    }
    _emit_json(payload, json_)


@app.command("turns", epilog=_example("vfa turns --config configs/flying_wing.yaml --json"))
@command
def turns_cmd(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Steady climbing-turn trim library over the `turns` grid, by continuation from level trim (turns.h5)."""
    from vfapipe.pipeline import case_directory, stage_turns

    cfg = _load(config, set_)
    start = time.perf_counter()
    _, library, result = stage_turns(cfg, case_directory(cfg, out), force=force, log=_log)
    a = result.artefact.attrs
    j0 = int(np.flatnonzero(library.v_T == 0.0)[0])
    rows = [
        ("grid omega_T x v_T", f"{library.omega_T.size} x {library.v_T.size}"),
        ("converged points", f"{a['n_converged']} / {a['n_points']}"),
        ("bank at the largest left turn, level [deg]", f"{np.degrees(library.bank[-1, j0]):.3f}"),
        ("build time [s]", f"{a['build_time_s']:.1f}"),
    ] + _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: steady-turn library", rows))
    payload = {
        "omega_T_rad_s": library.omega_T.tolist(),
        "v_T_m_s": library.v_T.tolist(),
        "converged": library.converged.tolist(),
        "bank_deg": [[None if not np.isfinite(b) else float(np.degrees(b)) for b in row] for row in library.bank],
        "n_converged": a["n_converged"],
        "n_points": a["n_points"],
        "build_time_s": a["build_time_s"],
        "artefact": str(result.artefact.path),
        "recomputed": result.recomputed,
    }
    _emit_json(payload, json_)


def _sizes(text: str | None, option: str) -> list[float]:
    """'1000,600' -> [1000.0, 600.0] (ConfigError naming ``option``)."""
    try:
        values = [float(v) for v in (text or "").split(",") if v.strip()]
    except ValueError:
        raise ConfigError(option, f"cannot read '{text}'", "give metres, e.g. 300 or 1000,600,300") from None
    if not values:
        raise ConfigError(option, "missing", "give at least one value in m")
    return values


@app.command("track", epilog=_example("vfa track --config configs/flying_wing.yaml --trajectory circle --radius-m 1000,600"))
@command
def track_cmd(
    config: ConfigOpt,
    trajectory: Annotated[str, typer.Option(
        "--trajectory", help="circle, square or polyline, or a comma list (circle,square: Figs. 13-16 in one artefact)."
    )] = "circle",
    radius_m: Annotated[str | None, typer.Option("--radius-m", help="Circle radius [m] (comma list).")] = None,
    side_m: Annotated[str | None, typer.Option("--side-m", help="Square side [m] (comma list).")] = None,
    points: Annotated[str | None, typer.Option("--points", help="Polyline 'x,y;x,y;...' [m].")] = None,
    controllers: Annotated[str | None, typer.Option(
        "--controllers", help="Comma list of nonlinear, linear, 6dof or module:factory (default: control.controllers, "
        "else nonlinear,linear,6dof).")] = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
    force: ForceOpt = False,
    jobs: JobsOpt = 2,
    dask_scheduler: DaskOpt = None,
) -> None:
    """Trajectory tracking of the full plant under the MPCs with the seed's guidance (Figs. 13-16;
    closed_loop/tracking.h5)."""
    from vfapipe.campaigns.tracking import TrackingPoint, check_tracking, flight_status, parse_points
    from vfapipe.pipeline import case_directory, stage_tracking

    cfg = _load(config, set_)
    names = _controllers(cfg, controllers, "nonlinear,linear,6dof", "tracking")
    runs = []
    for kind in dict.fromkeys(t.strip() for t in trajectory.split(",")):  # several kinds: one artefact
        if kind == "circle":
            runs += [TrackingPoint(n, "circle", r) for r in _sizes(radius_m, "--radius-m") for n in names]
        elif kind == "square":
            runs += [TrackingPoint(n, "square", L) for L in _sizes(side_m, "--side-m") for n in names]
        elif kind == "polyline":
            try:
                vertices = parse_points(points or "")
            except ValueError:
                raise ConfigError("--points", f"cannot read '{points}'", "give 'x,y;x,y;...' in m") from None
            runs += [TrackingPoint(n, "polyline", 0.0, vertices) for n in names]
        else:
            raise ConfigError("--trajectory", f"unknown trajectory '{kind}'",
                              "use circle, square or polyline (or a comma list of them)")
    check_tracking(cfg, runs)
    backend = _sweep_backend(dask_scheduler)
    start = time.perf_counter()
    result, computed = stage_tracking(cfg, config, set_ or [], case_directory(cfg, out), runs, jobs, backend, force,
                                      _log)
    art = result.artefact
    rows = []
    for run in art.attrs["runs"]:
        size = run.get("radius_m", run.get("side_m", ""))
        error = "-" if run["max_error_m"] is None else f"{run['rms_error_m']:.1f} / {run['max_error_m']:.1f}"
        rows.append((f"{run['controller']} {run['trajectory']} {size} m",
                     f"{flight_status(run, art.attrs['dt_s'])}, rms/max error {error} m"))
    rows += _stage_rows(result, start)
    console.print(_table(f"{cfg.name}: trajectory tracking", rows))
    payload = {"runs": art.attrs["runs"], "artefact": str(art.path), "recomputed": result.recomputed,
               "runs_computed": computed, "wall_time_s": time.perf_counter() - start}
    _emit_json(payload, json_)


@app.command("report", epilog=_example("vfa report --config configs/flying_wing.yaml"))
@command
def report_cmd(
    config: ConfigOpt, set_: SetOpt = None, out: OutOpt = None, json_: JsonOpt = False, force: ForceOpt = False
) -> None:
    """Seed figures figures/figNN.png/.pdf and REPORT.md from the artefacts present (nothing is recomputed)."""
    from vfapipe.pipeline import case_directory
    from vfapipe.reports.report import cached_report
    from vfapipe.reports.seed_figures import ReportContext

    cfg = _load(config, set_)
    ctx = ReportContext(cfg, case_directory(cfg, out), str(config), tuple(set_ or []))
    summary, recomputed = cached_report(ctx, force=force)  # nothing redrawn when inputs are unchanged
    verdicts, figures = summary["verdicts"], summary["figures"]
    rows = [(name, f"{verdict}: {figures[name]}") for name, verdict in verdicts.items()]
    rows += [(m["figure"], f"missing: {m['command']}") for m in summary["missing"]]
    rows += [("figure", path) for name, path in figures.items() if name not in verdicts]
    rows += [("report", summary["report"]), ("redrawn", "yes" if recomputed else "no (inputs unchanged)")]
    console.print(_table(f"{cfg.name}: report", rows))
    _emit_json(summary, json_)


@app.command("paper", epilog=_example("vfa paper --config configs/flying_wing_quick.yaml --out results/flying_wing_quick"))
@command
def paper_cmd(
    config: ConfigOpt,
    set_: SetOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
    force: Annotated[bool, typer.Option("--force", help="Recompute every stage, sweep point and the report.")] = False,
    stability_sweep: Annotated[
        str | None, typer.Option("--stability-sweep", help="Payload/speed sweep of `vfa stability` ('' to skip; "
                                 "default `paper.stability_sweep`, for a clamped wing speed 0.5-2 x flight.speed).")
    ] = None,
    jobs: JobsOpt = 2,
    dask_scheduler: DaskOpt = None,
) -> None:
    """Every stage of the case in order through the cache, then `vfa report` (`make paper`): a clamped wing's
    modes, static solution and flutter sweep, or a free aircraft's trim, flight modes, ROM and closed loop."""
    from typer.main import get_command

    from vfapipe.campaigns.paper import check_paper, paper_steps, recomputed_stages, run_paper
    from vfapipe.io.artefacts import reusing_verified_artefacts, save_json_sidecar
    from vfapipe.pipeline import case_directory

    cfg = _load(config, set_)
    check_paper(cfg)
    if dask_scheduler is not None:
        _sweep_backend(dask_scheduler)  # a bad address is one error line before any stage runs
    out_dir = case_directory(cfg, out)
    available = list(get_command(app).commands)  # type: ignore[attr-defined]
    steps = paper_steps(cfg, available, stability_sweep, jobs, dask_scheduler)
    common = ["--config", str(config), "--out", str(out_dir)] + [w for o in set_ or [] for w in ("--set", o)]
    common += ["--force"] if force else []
    log_path = out_dir / "paper_log.json"
    try:
        previous = {s["command"]: s["wall_time_s"] for s in json.loads(log_path.read_text())["steps"]}
    except (OSError, ValueError, KeyError, TypeError):
        previous = None
    start = time.perf_counter()
    cli = get_command(app)  # built once: every step runs in this process
    with reusing_verified_artefacts():  # each upstream artefact read and verified once, not once per step
        results = run_paper(steps, lambda argv: cli.main(argv, standalone_mode=False, prog_name="vfa"), common,
                            previous)
    payload = {
        "steps": [r.as_dict() for r in results],
        "recomputed": recomputed_stages(results),
        "report": str(out_dir / "REPORT.md"),
        "wall_time_s": time.perf_counter() - start,
    }
    save_json_sidecar(log_path, payload)
    _emit_json(payload, json_)
    failed = [r for r in results if r.exit_code]
    if failed:
        raise typer.Exit(failed[0].exit_code)


@app.command("batch", epilog=_example("vfa batch 'build-model --config configs/cantilever.yaml' "
                                      "'static --config configs/cantilever.yaml'"))
def batch_cmd(
    command_lines: Annotated[list[str], typer.Argument(
        help="vfa command lines without the leading `vfa`, one per (quoted) argument.", show_default=False)],
) -> None:
    """Run several vfa commands in order in one process, stopping at the first that fails (with its exit code):
    what `make paper` does, paying the imports, compiled kernels and code versions once instead of per command.
    Each command reads and writes exactly what it would on its own."""
    from typer.main import get_command

    from vfapipe.io.artefacts import reusing_verified_artefacts

    cli = get_command(app)
    with reusing_verified_artefacts():
        _run_batch(cli, command_lines)


def _run_batch(cli, command_lines: list[str]) -> None:
    import shlex

    for line in command_lines:
        argv = shlex.split(line)
        if argv[:1] == ["vfa"]:
            argv = argv[1:]
        if not argv or argv[0] == "batch":
            sys.stderr.write(f"error: COMMAND_LINES: '{line}' is not a vfa command (give e.g. 'report --config ...')\n")
            raise typer.Exit(2)
        err_console.print(f"[bold]== vfa {escape(shlex.join(argv))}[/bold]")
        try:
            code = cli.main(argv, prog_name="vfa", standalone_mode=True)
        except SystemExit as done:  # standalone mode: usage errors printed by the parser, exit codes as usual
            code = done.code
        if code:
            raise typer.Exit(code if isinstance(code, int) else 1)


def main() -> None:
    """Console-script entry point."""
    _limit_blas_threads()
    app()


if __name__ == "__main__":
    main()
