"""The case's own results in REPORT.md, from its artefacts (nothing recomputed), whatever the aircraft: the modes;
for a clamped wing the static solution and the flutter/divergence sweep; for a free aircraft the trim, flight modes,
stability sweep, ROMs and closed-loop campaigns. Numbers only, no verdict: a verdict needs a claim, and only the
seed's case has one (:mod:`vfapipe.reports.seed_figures`).

:func:`case_results` returns the markdown lines and, for each result whose artefact is not there, a "missing" entry
with the command that makes it (`vfa report --json` lists them under ``missing``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vfapipe.io.artefacts import Artefact
from vfapipe.reports.estimation_figures import CAMPAIGNS as FEEDBACK_CAMPAIGNS
from vfapipe.reports.estimation_figures import output_feedback_section
from vfapipe.reports.seed_figures import ReportContext, fmt

ELASTIC_MODES_SHOWN = 8


def read_json(path: Path) -> dict | None:
    """The JSON object in ``path``, None if it is missing, unreadable or not an object."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def stability_sweeps(out_dir: Path) -> dict[str, dict]:
    """{"stability_payload.json": sweep, ...}: the `vfa stability --sweep` results of a case (``stability.json``,
    the plain result, is not a sweep)."""
    found = {path.name: read_json(path) for path in sorted(out_dir.glob("stability_*.json"))}
    return {name: sweep for name, sweep in found.items() if sweep is not None}


def _table(rows: list[tuple[str, object, str, str]]) -> list[str]:
    """A markdown table of (quantity, value, unit, source) rows."""
    lines = ["| quantity | value | unit | source |", "|---|---|---|---|"]
    for quantity, value, unit, source in rows:
        text = value if isinstance(value, str) else fmt(value)
        lines.append(f"| {quantity} | {text} | {unit} | {source} |".replace("\n", " "))
    return lines


def _figure(extra: list[Path], stem: str, out_dir: Path, caption: str) -> list[str]:
    paths = [p for p in extra if p.stem == stem]
    return ["", f"![{caption}]({paths[0].relative_to(out_dir).as_posix()})"] if paths else []


def _missing(name: str, reason: str, command: str) -> dict[str, str]:
    return {"figure": name, "command": command, "reason": reason}


def modes_section(modes: Artefact | None, extra: list[Path], out_dir: Path) -> list[str]:
    """Natural frequencies of the first elastic modes, the frequency and mode-shape figures."""
    if modes is None:
        return []
    omega, n_rigid = modes["omega"], int(modes.attrs["n_rigid"])
    rows = [("modes kept (rigid)", f"{omega.size} ({n_rigid})", "", "modes.h5 omega")]
    for k in range(n_rigid, min(omega.size, n_rigid + ELASTIC_MODES_SHOWN)):
        rows.append((f"elastic mode {k - n_rigid + 1}: frequency", f"{fmt(float(omega[k]))} rad/s = "
                     f"{fmt(float(omega[k]) / (2 * np.pi))} Hz", "", "modes.h5 omega"))
    return (["", "## Structural modes", "", *_table(rows)]
            + _figure(extra, "frequencies", out_dir, "natural frequencies")
            + _figure(extra, "mode_shapes", out_dir, "mode shapes"))


def static_section(static: Artefact | None) -> list[str]:
    if static is None:
        return []
    a = static.attrs
    rows = [("converged", bool(a["converged"]), "", "static.h5 attrs"),
            ("Newton iterations", int(a["iterations"]), "", "static.h5 attrs"),
            ("max residual", float(a["residual"]), "", "static.h5 attrs")]
    for node, d in a.get("displacements_m", {}).items():
        rows.append((f"{node}: displacement (x, y, z)", ", ".join(fmt(float(x)) for x in d), "m",
                     "static.h5 attrs displacements_m"))
    return ["", "## Static solution", "", *_table(rows)]


def _onset(speed: float | None, bracket: str | None, speeds: list[float]) -> str:
    if speed is not None:
        return fmt(float(speed))
    if bracket == "below_range":
        return f"below the sweep (unstable at {fmt(speeds[0])})"
    return f"above the sweep (stable to {fmt(speeds[-1])})" if speeds else "—"


def flutter_section(plain: dict | None, sweeps: dict[str, dict], extra: list[Path], out_dir: Path) -> list[str]:
    """Eigenvalues at flight.speed and the flutter/divergence sweep of a clamped wing (damping-vs-speed figure)."""
    lines: list[str] = []
    if plain is not None and "eigenvalues" in plain:
        real = max((z[0] for z in plain["eigenvalues"]), default=float("nan"))
        lines += ["", "## Linear stability at the flight speed", "",
                  *_table([("speed", plain.get("speed_m_s"), "m/s", "stability.json"),
                           ("largest real part of the eigenvalues", real, "1/s", "stability.json eigenvalues"),
                           ("states", len(plain["eigenvalues"]), "", "stability.json eigenvalues")])]
    for name, sweep in sweeps.items():
        if "least_damping_ratio" not in sweep:
            continue
        speeds = sweep["speeds_m_s"]
        frequency = sweep.get("flutter_frequency_rad_s")
        rows = [("flutter speed", _onset(sweep.get("flutter_speed_m_s"), sweep.get("flutter_bracket"), speeds),
                 "m/s", f"{name} flutter_speed_m_s"),
                ("flutter frequency", "—" if frequency is None else f"{fmt(frequency)} rad/s = "
                 f"{fmt(frequency / (2 * np.pi))} Hz", "", f"{name} flutter_frequency_rad_s"),
                ("divergence speed", _onset(sweep.get("divergence_speed_m_s"), sweep.get("divergence_bracket"),
                                            speeds), "m/s", f"{name} divergence_speed_m_s"),
                ("speeds swept", f"{fmt(speeds[0])} to {fmt(speeds[-1])} ({len(speeds)} points)", "m/s", name),
                ("linearised about", str(sweep.get("about", "")), "", name)]
        lines += ["", "## Flutter and divergence", "", *_table(rows),
                  *_figure(extra, "flutter_sweep", out_dir, "least damping ratio vs speed")]
    return lines


def trim_section(trim: Artefact | None) -> list[str]:
    if trim is None:
        return []
    a = trim.attrs
    rows = [("mass", a.get("mass_kg"), "kg", "trim.h5 attrs"),
            ("root angle of attack", a.get("alpha_deg"), "deg", "trim.h5 attrs"),
            ("flap", a.get("flap_deg"), "deg", "trim.h5 attrs"),
            ("thrust per engine", a.get("thrust_per_engine_N"), "N", "trim.h5 attrs"),
            (f"tip deflection ({a.get('tip_node', '')})", a.get("tip_deflection_m"), "m", "trim.h5 attrs"),
            ("max residual", a.get("residual"), "", "trim.h5 attrs")]
    return ["", "## Trim", "", *_table(rows)]


def flight_modes_section(plain: dict | None, sweeps: dict[str, dict], extra: list[Path], out_dir: Path) -> list[str]:
    lines: list[str] = []
    if plain is not None and "flight_modes" in plain:
        rows = [(f"{name}: eigenvalue", f"{fmt(re)} {'+' if im >= 0 else '-'} {fmt(abs(im))}i", "1/s",
                 "stability.json flight_modes") for name, (re, im) in plain["flight_modes"].items()]
        rows.append(("largest real part", plain.get("max_real_part"), "1/s", "stability.json"))
        lines += ["", "## Flight modes at trim", "", *_table(rows)]
    for name, sweep in sweeps.items():
        if "phugoid" not in sweep:
            continue
        parameter = sweep["sweep"]
        onset = sweep.get(f"phugoid_unstable_above_{parameter}")
        bracket = sweep.get("phugoid_bracket")
        values = sweep.get("values", [])
        text = fmt(onset) if onset is not None else ("unstable over the whole sweep" if bracket == "below_range"
                                                    else "stable over the whole sweep")
        lines += ["", f"## Stability sweep over {parameter}", "",
                  *_table([(f"phugoid unstable above {parameter}", text, "", f"{name}"),
                           (f"{parameter} swept", f"{fmt(values[0])} to {fmt(values[-1])} ({len(values)} points)"
                            if values else "—", "", name)]),
                  *_figure(extra, f"stability_{parameter}", out_dir, f"stability sweep over {parameter}")]
    return lines


def rom_section(rom: Artefact | None) -> list[str]:
    if rom is None:
        return []
    a = rom.attrs
    rows = [("full-order states", a["n_full_states"], "", "rom.h5 attrs"),
            ("ROM sizes", ", ".join(str(n) for n in a["rom_sizes"]), "", "rom.h5 attrs"),
            ("poles kept exactly (Re >= -margin)", a["n_unstable"], "", "rom.h5 attrs")]
    for size, errors in a["bode_errors"].items():
        if errors:
            rows.append((f"ROM {size}: worst magnitude / phase error over the Bode band",
                         f"{fmt(max(e['max_magnitude_error_db'] for e in errors.values()))} dB / "
                         f"{fmt(max(e['max_phase_error_deg'] for e in errors.values()))} deg", "",
                         f"rom.h5 attrs bode_errors/{size}"))
    return ["", "## Reduced-order models", "", *_table(rows)]


def _feedback_note(art: Artefact) -> str:
    """' (estimated feedback, noise seed N)' for a campaign run on estimated states (its main runs are that seed's)."""
    feedback = art.attrs.get("output_feedback")
    return f" (estimated feedback, noise seed {feedback['seeds'][0]})" if feedback and feedback.get("seeds") else ""


def closed_loop_section(disturbance: Artefact | None, regions: Artefact | None, tracking: Artefact | None) -> list[str]:
    from vfapipe.campaigns.tracking import flight_status

    rows: list[tuple[str, object, str, str]] = []
    if disturbance is not None:
        note = _feedback_note(disturbance)
        for name, q11 in disturbance.attrs.get("max_stable_q11", {}).items():
            label = f"{name}: largest stable q11(0) of the disturbance runs{note if name != 'linear_system' else ''}"
            rows.append((label, "none stable" if q11 is None else q11, "",
                         "closed_loop/disturbance.h5 attrs max_stable_q11"))
    if regions is not None:
        note = _feedback_note(regions)
        for name, fraction in regions.attrs.get("stable_area_fraction", {}).items():
            rows.append((f"{name}: stable area fraction of the v2(0) x M2(0) grid{note}", fraction, "",
                         "closed_loop/stability_regions.h5 attrs stable_area_fraction"))
    if tracking is not None:
        dt = float(tracking.attrs["dt_s"])
        for run in tracking.attrs["runs"]:
            size = run.get("radius_m", run.get("side_m", ""))
            error = "—" if run["max_error_m"] is None else f"{fmt(run['rms_error_m'])} / {fmt(run['max_error_m'])} m"
            rows.append((f"{run['controller']}, {run['trajectory']} {fmt(size)} m", f"{flight_status(run, dt)}, "
                         f"rms / max distance to the path {error}", "", "closed_loop/tracking.h5 attrs runs"))
    return ["", "## Closed loop", "", *_table(rows)] if rows else []


def _gust_label(gust: dict) -> str:
    if gust["kind"] == "one_minus_cos":
        return f"1-cos H = {fmt(gust['H_m'])} m, {fmt(gust['amplitude_m_s'])} m/s"
    if gust["kind"] == "turbulence":
        return f"turbulence seed {gust['seed']}, σ {fmt(gust['amplitude_m_s'])} m/s"
    return gust["kind"]


def _controller_label(run: dict) -> str:
    return run["controller"] + (" + preview" if run["preview"] else "")


def gust_findings(runs: list[dict]) -> list[str]:
    """Sentences on what the gust runs show, each computed from the runs: the best alleviation per gust, preview's
    effect on each MPC (mean alleviation over the discrete gusts with and without), the runs that amplify the root
    moment, the runs that did not complete and the cost in tip deflection."""
    closed = [r for r in runs if r["controller"] != "open" and r["alleviation_ratio"] is not None]
    findings = []
    for key in dict.fromkeys(_gust_label(r["gust"]) for r in closed):
        best = max((r for r in closed if _gust_label(r["gust"]) == key), key=lambda r: r["alleviation_ratio"])
        findings.append(f"{key}: the largest alleviation is {_controller_label(best)}'s, "
                        f"{100 * best['alleviation_ratio']:.0f} % of the open-loop root-moment increment.")
    discrete = [r for r in closed if r["gust"]["kind"] == "one_minus_cos"]
    for name in dict.fromkeys(r["controller"] for r in discrete):
        means = {preview: [r["alleviation_ratio"] for r in discrete if r["controller"] == name and r["preview"] == preview]
                 for preview in (False, True)}
        if means[False] and means[True]:
            findings.append(f"Preview changes the {name} MPC's mean alleviation over the discrete gusts from "
                            f"{100 * np.mean(means[False]):.0f} % to {100 * np.mean(means[True]):.0f} %.")
    amplified = [r for r in closed if r["alleviation_ratio"] < 0.0]
    if amplified:
        findings.append("Amplified root-moment increment (alleviation < 0): " + "; ".join(
            f"{_controller_label(r)}, {_gust_label(r['gust'])} ({1.0 - r['alleviation_ratio']:.2f} × open loop)"
            for r in amplified) + ".")
    failed = [r for r in runs if r["status"] != "completed"]
    if failed:
        findings.append("Not completed: " + "; ".join(f"{_controller_label(r)}, {_gust_label(r['gust'])} ({r['status']})"
                                                      for r in failed) + ".")
    open_tip = {_gust_label(r["gust"]): r["peak_tip_deflection_m"] for r in runs if r["controller"] == "open"}
    ratios = [r["peak_tip_deflection_m"] / open_tip[_gust_label(r["gust"])] for r in closed
              if open_tip.get(_gust_label(r["gust"]))]
    if ratios:
        findings.append(f"Peak tip deflection of the closed loops: {min(ratios):.2f} to {max(ratios):.2f} times the "
                        "open loop's.")
    return findings


def gust_section(gust: Artefact | None, extra: list[Path], out_dir: Path) -> list[str]:
    """`vfa gust`: the alleviation ratio against the gradient H per controller, every run's root moment, tip
    deflection, load factor and bounds, and :func:`gust_findings` (nothing when closed_loop/gust.h5 is absent)."""
    if gust is None:
        return []
    a = gust.attrs
    runs = a["runs"]
    source = "closed_loop/gust.h5 attrs runs"
    lines = ["", "## Gust encounters", "",
             f"{len(runs)} runs of `vfa gust` from trim ({a['aerodynamics']} gust aerodynamics"
             + (f", {a['kussner']} Küssner approximation" if a["aerodynamics"] == "kussner" else "")
             + f"; input saturation {'on' if a['saturation'] else 'off'}; preview over {a['preview_steps']} steps"
             + (f"; {a['rom_size']}-state ROM" if "rom_size" in a else "") + "). Alleviation ratio = 1 − ΔM2 closed "
             "/ ΔM2 open (incremental root bending moment)."]
    discrete = [r for r in runs if r["gust"]["kind"] == "one_minus_cos"]
    gradients = sorted({r["gust"]["H_m"] for r in discrete})
    amplitudes = sorted({r["gust"]["amplitude_m_s"] for r in discrete})
    if gradients:
        for amplitude in amplitudes:
            lines += ["", f"Alleviation ratio against the gradient H ({fmt(amplitude)} m/s 1-cos gusts):", "",
                      "| controller | " + " | ".join(f"H = {fmt(h)} m" for h in gradients) + " |",
                      "|---|" + "---|" * len(gradients)]
            closed = [r for r in discrete if r["controller"] != "open" and r["gust"]["amplitude_m_s"] == amplitude]
            for label in dict.fromkeys(_controller_label(r) for r in closed):
                cells = []
                for h in gradients:
                    found = [r for r in closed if _controller_label(r) == label and r["gust"]["H_m"] == h]
                    ratio = found[0]["alleviation_ratio"] if found else None
                    cells.append("—" if ratio is None else f"{ratio:+.2f}")
                lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "| gust | controller | status | peak M2 [kNm] | ΔM2 [kNm] | alleviation | tip [m] | n peak | bounds |",
              "|---|---|---|---|---|---|---|---|---|"]
    for run in runs:
        ratio, bounds = run["alleviation_ratio"], run["bounds_reached"]
        lines.append(f"| {_gust_label(run['gust'])} | {_controller_label(run)} | {run['status']} | "
                     f"{fmt(run['peak_root_moment_kNm'])} | {fmt(run['incremental_root_moment_kNm'])} | "
                     f"{'—' if ratio is None else f'{ratio:+.2f}'} | {fmt(run['peak_tip_deflection_m'])} | "
                     f"{fmt(run['peak_load_factor'])} | {'—' if bounds is None else ('yes' if bounds else 'no')} |")
    lines += ["", f"Source: {source}.", "", "What the runs show:", "", *(f"* {text}" for text in gust_findings(runs))]
    lines += _figure(extra, "gust_alleviation", out_dir, "alleviation ratio against the gust gradient")
    lines += _figure(extra, "gust_histories", out_dir, "root moment and tip deflection through a gust")
    return lines


def case_results(ctx: ReportContext, extra: list[Path]) -> tuple[list[str], list[dict[str, str]]]:
    """(markdown lines, missing results) of the case's own results; "missing" only for a case that is not the
    seed's (the seed's case lists its missing seed figures instead)."""
    from vfapipe.campaigns.paper import has_aerodynamics, has_static_loads, stability_sweep_of

    out_dir, cfg = ctx.out_dir, ctx.cfg
    plain, sweeps = read_json(out_dir / "stability.json"), stability_sweeps(out_dir)
    lines = ["", "## Case results", "", "Numbers read from the case's artefacts; no verdicts (this case has no seed "
             "claim to compare with)." if cfg.paper.seed_case == "none" else
             "Numbers read from the case's artefacts (the seed figures below carry the comparisons)."]
    lines += modes_section(ctx.artefact("modes.h5"), extra, out_dir)
    missing: list[dict[str, str]] = []
    sweep = stability_sweep_of(cfg)
    if cfg.structure.boundary.kind == "clamped":
        lines += static_section(ctx.artefact("static.h5"))
        lines += flutter_section(plain, sweeps, extra, out_dir)
        if has_static_loads(cfg) and ctx.artefact("static.h5") is None:
            missing.append(_missing("static", "no valid static.h5", ctx.command("static")))
        if sweep and has_aerodynamics(cfg) and not any("least_damping_ratio" in s for s in sweeps.values()):
            missing.append(_missing("flutter_sweep", "no flutter sweep (stability_speed.json)",
                                    ctx.command("stability", "--sweep", sweep)))
    else:
        artefacts = {name: ctx.artefact(name) for name in ("trim.h5", "rom.h5", "closed_loop/disturbance.h5",
                                                           "closed_loop/stability_regions.h5",
                                                           "closed_loop/tracking.h5")}
        lines += trim_section(artefacts["trim.h5"])
        lines += flight_modes_section(plain, sweeps, extra, out_dir)
        lines += rom_section(artefacts["rom.h5"])
        lines += closed_loop_section(artefacts["closed_loop/disturbance.h5"],
                                     artefacts["closed_loop/stability_regions.h5"], artefacts["closed_loop/tracking.h5"])
        lines += gust_section(ctx.artefact("closed_loop/gust.h5"), extra, out_dir)
        lines += output_feedback_section({name: ctx.artefact(name) for name, _ in FEEDBACK_CAMPAIGNS}, extra, out_dir)
        commands = {"trim.h5": "trim", "rom.h5": "reduce", "closed_loop/disturbance.h5": "disturbance",
                    "closed_loop/stability_regions.h5": "sweep-stability"}
        missing += [_missing(Path(name).stem, f"no valid {name}", ctx.command(command))
                    for name, command in commands.items() if artefacts[name] is None]
        if plain is None or "flight_modes" not in plain:
            missing.append(_missing("flight_modes", "no flight modes (stability.json)", ctx.command("stability")))
    return lines, missing if cfg.paper.seed_case == "none" else []
