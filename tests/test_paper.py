"""End to end on configs/flying_wing_quick.yaml: `vfa paper` runs every stage (build-model, trim, stability sweep,
reduce, simulate, disturbance, sweep-stability, turns, track, report) through the cache; every seed figure is drawn
or listed as missing with its command; every number in REPORT.md equals the value recomputed here from the
artefacts (NRMSE, pole distances, stability limits, input ranges, tracking errors and turn rates with numpy,
independently of vfapipe.reports); a rerun is all cache hits with byte-identical figures; a control change re-runs
only the control stages (closed-loop campaigns and tracking flights) and a structural change re-runs every stage
(from the stage log of `vfa paper --json`).
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.helpers import CONFIGS
from vfapipe.campaigns.mpc_campaigns import grid_cell_areas
from vfapipe.cli import app
from vfapipe.config.loader import load_config
from vfapipe.io.artefacts import read_artefact
from vfapipe.reports.seed_figures import REGISTRY

CONFIG = str(CONFIGS / "flying_wing_quick.yaml")
V2_ROW = 1  # v2 in the Table 3 output order (M2, v2, v3, ...)
PAPER = ["paper", "--config", CONFIG, "--stability-sweep", "payload=0:225:225", "--json"]
SEED_FIGURES = ("fig04", "fig05", "fig07", "fig08", "fig09", "fig10", "fig11", "fig13", "fig14", "fig15", "fig16")
CLASSICAL_15 = "15 states, classical balanced truncation"  # how REPORT.md names the quick config's control ROM
runner = CliRunner()


def paper(out_dir, *extra: str) -> dict:
    result = runner.invoke(app, [*PAPER, "--out", str(out_dir), *extra], catch_exceptions=False)
    assert result.exit_code == 0, result.output[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("paper") / "quick"
    payload = paper(out_dir)
    figures = {p.name: p.read_bytes() for p in sorted((out_dir / "figures").iterdir())}
    return out_dir, payload, figures, (out_dir / "REPORT.md").read_text()


def test_every_stage_runs_and_every_seed_figure_is_drawn_or_missing(first):
    out_dir, payload, _, _ = first
    stages = [step["command"].split()[0] for step in payload["steps"]]
    for stage in ("build-model", "trim", "stability", "reduce", "simulate", "disturbance", "sweep-stability", "turns",
                  "track", "report"):
        assert stage in stages, stage
    track = next(step["command"] for step in payload["steps"] if step["command"].startswith("track "))
    assert track.startswith("track --trajectory circle,square --radius-m 1000,300 --side-m 400 "
                            "--controllers nonlinear,linear,6dof")  # configs/flying_wing_quick.yaml `paper:`
    assert all(step["exit_code"] == 0 for step in payload["steps"])
    summary = json.loads(runner.invoke(app, ["report", "--config", CONFIG, "--out", str(out_dir), "--json"])
                         .stdout.strip().splitlines()[-1])
    for figure in SEED_FIGURES:
        assert summary["figures"][figure] == str(out_dir / "figures" / f"{figure}.png")
        for suffix in (".png", ".pdf"):
            assert (out_dir / "figures" / f"{figure}{suffix}").stat().st_size > 5_000, (figure, suffix)
    assert summary["missing"] == [] and set(summary["figures"]) >= {f.figure for f in REGISTRY}
    assert summary["report"] == str(out_dir / "REPORT.md")
    runs = read_artefact(out_dir / "closed_loop" / "tracking.h5").attrs["runs"]
    flown = {(r["controller"], r["trajectory"], r.get("radius_m", r.get("side_m"))) for r in runs}
    assert flown == {(c, t, size) for c in ("nonlinear", "linear", "6dof")
                     for t, size in (("circle", 1000.0), ("circle", 300.0), ("square", 400.0))}


def _tables(text: str) -> dict[str, dict[str, str]]:
    """{"fig04": {quantity: measured text}} from the per-figure tables of REPORT.md."""
    tables, figure = {}, None
    for line in text.splitlines():
        heading = re.match(r"## Fig\. (\d+):", line)
        if heading:
            figure = f"fig{int(heading.group(1)):02d}"
            tables[figure] = {}
        elif figure and line.startswith("| ") and not line.startswith("| quantity"):
            cells = [c.replace("\0", "|") for c in line.replace("\\|", "\0").strip("|").split(" | ")]
            tables[figure][cells[0].strip()] = cells[1].strip()
    return tables


def _nrmse(run, full, channels) -> float:
    names = list(full.attrs["output_names"])
    k = [names.index(c) for c in channels]
    y, ref = run["outputs"][:, k], full["outputs"][:, k]
    return float(np.mean(np.sqrt(np.mean((y - ref) ** 2, axis=0)) / np.ptp(ref, axis=0)))


def _expected(out_dir) -> dict[str, dict[str, float | str]]:
    """Every number of REPORT.md, computed here from the artefacts."""
    cfg = load_config(CONFIG)
    rom = read_artefact(out_dir / "rom.h5")
    band = f"{cfg.reduction.bode_max_frequency_rad_s:g}"
    fig04 = {}
    for pair, e in rom.attrs["bode_errors"]["15"].items():
        fig04[f"ROM 15: max |magnitude error| of {pair} below {band} rad/s"] = e["max_magnitude_error_db"]
        fig04[f"ROM 15: max |phase error| of {pair} below {band} rad/s"] = e["max_phase_error_deg"]
    assert rom.attrs["frequency_limits_rad_s"]["15"] is None  # the quick config balances classically, as the seed
    fig04["ROM 15: balancing"] = CLASSICAL_15
    poles = rom["full_poles"]
    pair = poles[(poles.real > cfg.reduction.unstable_margin) & (poles.imag > 0)]
    rom_poles = rom["rom_15/poles"]
    fig05 = {"unstable oscillatory pole pairs of the full linear model": pair.size,
             "full model: unstable pair, real part": pair[0].real,
             "full model: unstable pair, imaginary part": pair[0].imag,
             "ROM 15: nearest pole, relative distance": np.min(np.abs(rom_poles - pair[0])) / abs(pair[0])}
    expected = {"fig04": fig04, "fig05": fig05}
    for figure, tag, channels in (("fig07", "delta_s_0.0349066", ("v2", "v3", "psi1", "M2")),
                                  ("fig08", "delta_a_0.174533", ("v2", "v3"))):
        full = read_artefact(out_dir / "simulations" / f"full_{tag}.h5")
        rows: dict[str, float | str] = {"full model status": full.attrs["status"]}
        for prefix, label in (("full-linear", "full-linear"), ("rom_15", "rom 15"), ("rom_30", "rom 30"),
                              ("rom-linear_15", "rom-linear 15"), ("rom-linear_30", "rom-linear 30")):
            run = read_artefact(out_dir / "simulations" / f"{prefix}_{tag}.h5")
            rows[f"{label}: mean NRMSE of {', '.join(channels)} vs full"] = _nrmse(run, full, channels)
        expected[figure] = rows
    dist = read_artefact(out_dir / "closed_loop" / "disturbance.h5")
    q11 = dist["q11_amplitudes"]
    assert dist.attrs["rom_basis"] == {"size": 15, "balancing": "classical"}
    fig09: dict[str, float | str] = {"largest q11(0) tried": q11.max(), "MPC internal model (ROM basis)": CLASSICAL_15}
    for name in ("nonlinear", "linear"):
        stable = dist[f"{name}/stable"][np.argsort(q11)]
        n_ok = len(stable) if stable.all() else int(np.argmin(stable))
        fig09[f"{name} MPC: stability limit q11(0)"] = np.sort(q11)[n_ok - 1] if n_ok else "—"
    cfg = load_config(CONFIG)
    trim_flaps = read_artefact(out_dir / "trim.h5")["flaps"]
    assert np.ptp(trim_flaps) < 1e-9  # symmetric trim: one deflection for every flap, so flap order is immaterial
    flap_names = sorted({f for channel in cfg.inputs.values() for f in channel.flaps})
    mixing = np.array([[cfg.inputs[name].flaps.get(f, 0.0) for name in dist.attrs["input_names"]] for f in flap_names])

    def outside(inputs, outputs):  # per run: a flap segment beyond 30 deg or airspeed below half the flight speed
        segments = np.degrees(np.abs(trim_flaps[0] + np.einsum("fc,rtc->rtf", mixing, inputs)))
        speed = (cfg.flight.speed + outputs[:, :, V2_ROW]) / cfg.flight.speed
        return (np.nanmax(segments, axis=(1, 2)) > cfg.control.validity_flap_deg) | (
            np.nanmin(speed, axis=1) < cfg.control.validity_min_speed_ratio)

    for name in ("nonlinear", "linear"):
        ok = dist[f"{name}/stable"] & ~outside(dist[f"{name}/inputs"], dist[f"{name}/outputs"])
        ok = ok[np.argsort(q11)]
        n_ok = len(ok) if ok.all() else int(np.argmin(ok))
        fig09[f"{name} MPC: stability limit q11(0) within the aerodynamic model's validity"] = (
            np.sort(q11)[n_ok - 1] if n_ok else "—")
    expected["fig09"] = fig09
    at_1 = int(np.flatnonzero(np.isclose(q11, 1.0))[0])
    names = list(dist.attrs["input_names"])
    fig10 = {}
    for channel, scale in (("delta_s", 180 / np.pi), ("delta_d", 180 / np.pi), ("F_s", 1.0), ("F_d", 1.0)):
        values = scale * dist["nonlinear/inputs"][at_1][:, names.index(channel)]
        fig10[f"nonlinear MPC, q11(0) = 1: min {channel}"] = values.min()
        fig10[f"nonlinear MPC, q11(0) = 1: max {channel}"] = values.max()
    expected["fig10"] = fig10
    regions = read_artefact(out_dir / "closed_loop" / "stability_regions.h5")
    weights = grid_cell_areas(regions["v2_amplitudes_m_s"], regions["M2_amplitudes_kNm"])
    fractions = {name: (weights * regions[f"{name}/stable"]).sum() / weights.sum() for name in ("linear", "nonlinear")}
    assert regions.attrs["rom_basis"] == {"size": 15, "balancing": "classical"}
    expected["fig11"] = {"grid points": regions["linear/stable"].size,
                         "stable area ratio nonlinear / linear": fractions["nonlinear"] / fractions["linear"],
                         "grid points stable under the linear MPC only":
                             int(np.sum(regions["linear/stable"] & ~regions["nonlinear/stable"])),
                         "MPC internal model (ROM basis)": CLASSICAL_15}
    for name in ("linear", "nonlinear"):
        expected["fig11"][f"{name} MPC: stable area fraction of the v2(0) x M2(0) grid"] = fractions[name]
        expected["fig11"][f"{name} MPC: stable grid points"] = int(regions[f"{name}/stable"].sum())
        inside = ~regions[f"{name}/outside_validity"]  # the map itself; the per-run check is recomputed for Fig. 9
        expected["fig11"][f"{name} MPC: stable area fraction within the aerodynamic model's validity"] = (
            (weights * (regions[f"{name}/stable"] & inside)).sum() / weights.sum())
    expected.update(_expected_tracking(read_artefact(out_dir / "closed_loop" / "tracking.h5")))
    return expected


def _expected_tracking(art) -> dict[str, dict[str, float | str | None]]:
    """Figs. 13-16 from the tracking histories: distance to the path (rms, max over the finite samples), the
    smallest radius completed within 50 m and the largest failed one per controller, and over the first turn of
    the square (10 s before to 60 s after the first |omega_T| > 1e-3 rad/s) the turn-rate error and peak inputs."""
    from vfapipe.campaigns.tracking import flight_status

    runs, t = art.attrs["runs"], art["t"]
    status = [flight_status(r, art.attrs["dt_s"]) for r in runs]  # "flown 30 of 258 s": capped flights
    errors = [e[np.isfinite(e)] for e in art["errors"]]
    rms = [float(np.sqrt(np.mean(e**2))) for e in errors]
    peak = [float(e.max()) for e in errors]
    controllers = ("nonlinear", "linear", "6dof")
    fig13: dict[str, float | str | None] = {}
    for c in controllers:
        mine = [(r["radius_m"], r["status"], peak[k]) for k, r in enumerate(runs)
                if r["controller"] == c and r["trajectory"] == "circle"]
        ok = [radius for radius, status, worst in mine if status == "completed" and worst < 50.0]
        bad = [radius for radius, status, _ in mine if status != "completed"]
        fig13[f"{c}: smallest radius tracked (max error < 50 m)"] = min(ok) if ok else "—"
        fig13[f"{c}: largest radius that diverged or failed"] = max(bad) if bad else "—"
    fig14: dict[str, float | str | None] = {}
    fig15: dict[str, float | str | None] = {}
    fig16: dict[str, float | str | None] = {}
    names = list(art.attrs["input_names"])
    for k, r in enumerate(runs):
        c = r["controller"]
        if r["trajectory"] == "circle":
            label = f"{c}, R = {r['radius_m']:g} m"
            fig13 |= {f"{label}: status": status[k], f"{label}: rms distance to the path": rms[k],
                      f"{label}: max distance to the path": peak[k]}
            continue
        fig14 |= {f"{c}: square {status[k]}, max distance to the path": peak[k],
                  f"{c}: square, rms distance to the path": rms[k]}
        omega = art["omega_cmd"][k]
        start = t[np.flatnonzero(np.abs(np.nan_to_num(omega)) > 1e-3)[0]]
        window = (t > start - 10.0 - 1e-9) & (t < start + 60.0 + 1e-9) & np.isfinite(omega)
        rate_error = art["yaw_rate"][k][window] - omega[window]
        fig15 |= {f"{c}: status on the square": status[k],
                  f"{c}: first turn, rms turn-rate error (actual - commanded)": np.sqrt(np.mean(rate_error**2)),
                  f"{c}: first turn, peak |actual turn rate|": np.abs(art["yaw_rate"][k][window]).max()}
        for j, name in enumerate(names):
            scale = 1.0 if name.startswith("F_") else 180.0 / np.pi
            fig16[f"{c}: first turn, peak |{name}|"] = scale * np.abs(art["inputs"][k][window, j]).max()
    return {"fig13": fig13, "fig14": fig14, "fig15": fig15, "fig16": fig16}


def test_every_number_in_the_report_equals_the_artefact_value(first):
    out_dir, _, _, text = first
    tables, expected = _tables(text), _expected(out_dir)
    assert set(tables) == set(expected)
    for figure, rows in expected.items():
        assert set(tables[figure]) == set(rows), figure  # no number in REPORT.md left unchecked
        for quantity, value in rows.items():
            shown = tables[figure][quantity]
            if isinstance(value, str):
                assert shown == value, (figure, quantity)
            else:
                assert float(shown) == pytest.approx(float(value), rel=6e-4, abs=1e-15), (figure, quantity)
    assert "![Fig. 4](figures/fig04.png)" in text and "![Fig. 16](figures/fig16.png)" in text  # pictures linked


def test_the_quick_report_is_a_smoke_run_with_no_verdict_on_partial_flights(first):
    """configs/flying_wing_quick.yaml is `paper.seed_case: smoke`: the title and a note say it is a smoke run on a
    coarse model, not the reproduction; its flights are capped at tracking.max_duration_s = 30 s, so each says
    "flown 30 of Y s" (Y: laps x path length / trim speed) and Figs. 13-15 get "not assessed", never yes/no."""
    from vfapipe.campaigns.tracking import is_partial

    out_dir, _, _, text = first
    assert text.startswith("# flying_wing_quick: smoke run of the seed figures on a coarse model (not the "
                           "reproduction)") and "seed figures reproduced" not in text
    assert "not the reproduction" in text.split("## Summary")[0]
    tracking = read_artefact(out_dir / "closed_loop" / "tracking.h5")
    runs, dt = tracking.attrs["runs"], tracking.attrs["dt_s"]
    speed = load_config(CONFIG).flight.speed
    for run in runs:
        length = 2 * np.pi * run["radius_m"] if run["trajectory"] == "circle" else 4 * run["side_m"]
        laps = load_config(CONFIG).tracking.laps
        assert run["planned_duration_s"] == pytest.approx(laps * length / speed, rel=0.02)  # trim speed ~ flight
        if run["status"] == "completed":  # every flight that did not fail was cut at 30 s
            assert run["duration_s"] == pytest.approx(30.0, abs=dt) and is_partial(run, dt)
    tables = _tables(text)
    statuses = [v for k, v in tables["fig13"].items() if k.endswith(": status")] + [
        v for k, v in tables["fig15"].items() if k.endswith("status on the square")]
    assert len(statuses) == len(runs) and "flown 30 of " in " ".join(statuses)
    assert all(re.fullmatch(r"flown 30 of \d+ s|diverged|mpc_failed", v) for v in statuses), statuses
    assert not any(k.startswith(("nonlinear: square completed", "linear: square completed")) for k in tables["fig14"])
    summary = json.loads(runner.invoke(app, ["report", "--config", CONFIG, "--out", str(out_dir), "--json"])
                         .stdout.strip().splitlines()[-1])
    assert {f: summary["verdicts"][f] for f in ("fig13", "fig14", "fig15")} == dict.fromkeys(
        ("fig13", "fig14", "fig15"), "not assessed")
    assert text.count("capped by tracking.max_duration_s") >= 3


def test_second_run_is_all_cache_hits_with_identical_files(first):
    out_dir, _, figures, text = first
    again = paper(out_dir)
    assert again["recomputed"] == []
    events = [e for step in again["steps"] for e in step["stages"]]
    assert events and not any(e["recomputed"] for e in events)
    assert (out_dir / "REPORT.md").read_text() == text
    assert {p.name: p.read_bytes() for p in sorted((out_dir / "figures").iterdir())} == figures  # byte-identical
    # the report is redrawn (byte-identical, metadata date-free) once its cached inputs' key no longer holds
    (out_dir / "figures" / "fig13.png").unlink()
    redrawn = runner.invoke(app, ["report", "--config", CONFIG, "--out", str(out_dir), "--json"])
    assert json.loads(redrawn.stdout.strip().splitlines()[-1])["figures"]["fig13"] == str(out_dir / "figures" / "fig13.png")
    assert {p.name: p.read_bytes() for p in sorted((out_dir / "figures").iterdir())} == figures


def test_control_change_reruns_only_the_control_stages(first, tmp_path):
    out_dir = tmp_path / "quick"
    shutil.copytree(first[0], out_dir)
    changed = paper(out_dir, "--set", "control.horizon_steps=8")
    assert set(changed["recomputed"]) == {"disturbance", "stability_regions", "sweep disturbance",
                                          "sweep stability_regions", "track", "sweep tracking", "report"}


@pytest.mark.slow
def test_structural_change_reruns_every_stage(first, tmp_path):
    out_dir = tmp_path / "quick"
    shutil.copytree(first[0], out_dir)
    changed = paper(out_dir, "--set", "structure.sections.wing.GJ=1.7e5")
    cached = {e["stage"] for step in first[1]["steps"] for e in step["stages"]}
    assert set(changed["recomputed"]) == cached  # every stage and sweep of the first run
    assert {"build-model", "trim", "reduce", "disturbance", "stability_regions", "sweep stability_payload", "turns",
            "track", "sweep tracking"} <= cached
    assert sum(name.startswith("simulate ") for name in cached) == 12


def test_readme_table_is_generated_from_the_report(first):
    from vfapipe.reports.readme_table import BEGIN, END, results_table, update_readme

    text = first[3]
    table = results_table(text, "results/flying_wing_quick/REPORT.md")
    readme = update_readme(f"intro\n{BEGIN}\nold\n{END}\nrest\n", table)
    assert readme.startswith(f"intro\n{BEGIN}\nGenerated from") and readme.endswith(f"{END}\nrest\n")
    rows = [line for line in table.splitlines() if line.startswith("| Fig. ")]
    assert [row.split(" | ")[0] for row in rows] == [f"| Fig. {f.number}" for f in REGISTRY]
    # the classical 15-state ROM misses ω3/δa (tests/rom/test_rom_basis.py, Bode trade-off): Fig. 4 says "no"
    assert "| Fig. 4 | Below 1 rad/s" in table and rows[0].endswith("| no |")


def test_stage_graph_follows_the_stage_definitions(tmp_path):
    """The README picture is drawn from STAGES: depth = longest upstream chain; each box's sections are the ones
    its cache key adds (reduce adds aerodynamics, reduction and outputs to the trim sections)."""
    from vfapipe.campaigns.paper import STAGES
    from vfapipe.reports.stage_graph import depths, draw_stage_graph, own_sections

    depth = depths(STAGES)
    assert [depth[name] for name in ("build-model", "trim", "reduce", "disturbance", "report")] == [0, 1, 2, 3, 4]
    by_name = {stage.name: stage for stage in STAGES}
    assert own_sections(by_name["reduce"], STAGES) == ["aerodynamics", "reduction", "outputs"]
    assert own_sections(by_name["disturbance"], STAGES) == ["control"]
    path = draw_stage_graph(STAGES, tmp_path / "graph.png")
    assert path.read_bytes() == draw_stage_graph(STAGES, tmp_path / "again.png").read_bytes()
    assert (CONFIGS.parent / "docs" / "stage_graph.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("override, field", [
    ("modes.n_modes=0", "modes.n_modes"),
    ("paper.tracking_circles_m=[1000.0,90.0]", "paper.tracking_circles_m[1]"),  # below R_g/2 = 100 m
    ("paper.tracking_controllers=[nonlinear,pid]", "paper.tracking_controllers[1]"),
    ("paper.tracking_controllers=[linear,tests.nowhere:make]", "paper.tracking_controllers[1]"),
    ("tracking.omega_limit_rad_s=0.1", "tracking.omega_limit_rad_s"),  # outside the quick turn grid (0.075)
])
def test_bad_input_to_paper_exits_2_naming_the_field_before_any_stage(tmp_path, override, field):
    result = runner.invoke(app, ["paper", "--config", CONFIG, "--out", str(tmp_path), "--set", override])
    assert result.exit_code == 2 and field in result.stderr and "Traceback" not in result.output
    assert not any(tmp_path.iterdir())


def test_paper_steps_follow_the_paper_section_and_the_dask_switch():
    """The turn library and the flights run only when `paper` lists a path; --dask-scheduler reaches every sweep."""
    from typer.main import get_command

    from vfapipe.campaigns.paper import paper_steps
    from vfapipe.cli import app as cli_app

    available = list(get_command(cli_app).commands)
    steps = paper_steps(load_config(CONFIG), available, dask_scheduler="tcp://127.0.0.1:8786")
    sweeps = [s.argv for s in steps if s.stage in ("stability", "disturbance", "sweep-stability", "track")
              and s.argv != ("stability",)]  # the plain `vfa stability` (flight modes at trim) is no sweep
    assert len(sweeps) == 4 and all(a[-2:] == ("--dask-scheduler", "tcp://127.0.0.1:8786") for a in sweeps)
    assert [s.stage for s in steps][-3:] == ["turns", "track", "report"]
    squares_only = load_config(CONFIG, ["paper.tracking_circles_m=[]"])
    track = [s.argv for s in paper_steps(squares_only, available) if s.stage == "track"]
    assert track == [("track", "--trajectory", "square", "--side-m", "400", "--controllers", "nonlinear,linear,6dof",
                      "--jobs", "2")]
    nothing = load_config(CONFIG, ["paper.tracking_circles_m=[]", "paper.tracking_squares_m=[]"])
    assert not {"turns", "track"} & {s.stage for s in paper_steps(nothing, available)}


def test_missing_tracking_figures_name_the_one_command_of_the_campaign(tmp_path):
    """Without closed_loop/tracking.h5, Figs. 13-16 are missing with the `vfa track` call `vfa paper` makes."""
    from vfapipe.reports.report import Missing, seed_figure
    from vfapipe.reports.seed_figures import ReportContext

    ctx = ReportContext(load_config(CONFIG), tmp_path, CONFIG)
    expected = (f"vfa track --trajectory circle,square --radius-m 1000,300 --side-m 400 --controllers "
                f"nonlinear,linear,6dof --config {CONFIG} --out {tmp_path}")
    for figure in (f for f in REGISTRY if f.number >= 13):
        missing = seed_figure(figure, ctx, tmp_path)
        assert isinstance(missing, Missing) and missing.command == expected, figure.figure


def test_progress_lines_extrapolate_the_computed_points(monkeypatch):
    """ETA = mean time of the points computed so far x points left to compute (cached ones are free)."""
    import time

    from vfapipe.io.progress import Progress, duration_text

    lines: list[str] = []
    progress = Progress("sweep x", total=5, cached=1, write=lines.append, start=0.0)
    clock = iter([10.0, 20.0])
    monkeypatch.setattr(time, "perf_counter", lambda: next(clock))
    progress.step(was_cached=True)  # t = 10: the cached point, nothing computed yet -> no ETA
    progress.step()  # t = 20: 1 point computed in 20 s, 3 left -> 60 s
    assert lines == ["sweep x: 1/5 done (1 cached), 10 s elapsed\n",
                     "sweep x: 2/5 done (1 cached), 20 s elapsed, ETA 1 min 00 s\n"]
    assert duration_text(3725) == "1 h 02 min"


def test_every_report_figure_keeps_its_title_and_legend_inside_the_canvas(first, tmp_path):
    """Every figure `vfa report` writes for the flying wing (seed Figs. 4-16 and the project's own) is readable at
    its saved size: titles, axis labels and legends inside the canvas, no legend over grid points."""
    from tests.test_figure_layout import report_layout_warnings

    out_dir = tmp_path / "quick"
    shutil.copytree(first[0], out_dir)
    assert report_layout_warnings(out_dir, CONFIG) == []


def test_free_aircraft_artefacts_match_the_artefact_reference(first):
    """docs/reference/artefacts.md lists exactly what the writers of trim, reduce, simulate, the campaigns, the
    turn library and the tracking flights write."""
    from tests.io.test_artefact_reference import check_against_reference

    check_against_reference([first[0]], ("modes.h5", "trim.h5", "rom.h5", "simulations/*.h5",
                                         "closed_loop/disturbance.h5", "closed_loop/stability_regions.h5",
                                         "turns.h5", "closed_loop/tracking.h5"))


def test_paper_flies_a_user_controller_listed_in_the_paper_section():
    from vfapipe.campaigns.paper import check_paper, tracking_argv

    cfg = load_config(CONFIG, ["paper.tracking_controllers=[linear,tests.campaigns.lqr_user:make_lqr]"])
    check_paper(cfg)  # accepted: an importable module:factory
    assert tracking_argv(cfg)[-2:] == ("--controllers", "linear,tests.campaigns.lqr_user:make_lqr")
