"""End to end on configs/flying_wing_quick.yaml: `vfa paper` runs every stage (build-model, trim, stability sweep,
reduce, simulate, disturbance, sweep-stability, report) through the cache; every seed figure is drawn or listed as
missing with its command; every number in REPORT.md equals the value recomputed here from the artefacts (NRMSE,
pole distances, stability limits and input ranges with numpy, independently of vfapipe.reports); a rerun is all
cache hits with byte-identical figures; a control change re-runs only the control stages and a structural change
re-runs every stage (from the stage log of `vfa paper --json`).
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.helpers import CONFIGS
from vfapipe.cli import app
from vfapipe.config.loader import load_config
from vfapipe.io.artefacts import read_artefact
from vfapipe.reports.seed_figures import REGISTRY

CONFIG = str(CONFIGS / "flying_wing_quick.yaml")
PAPER = ["paper", "--config", CONFIG, "--stability-sweep", "payload=0:225:225", "--json"]
SEED_FIGURES = ("fig04", "fig05", "fig07", "fig08", "fig09", "fig10", "fig11")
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
    for stage in ("build-model", "trim", "stability", "reduce", "simulate", "disturbance", "sweep-stability", "report"):
        assert stage in stages, stage
    assert all(step["exit_code"] == 0 for step in payload["steps"])
    summary = json.loads(runner.invoke(app, ["report", "--config", CONFIG, "--out", str(out_dir), "--json"])
                         .stdout.strip().splitlines()[-1])
    for figure in SEED_FIGURES:
        assert summary["figures"][figure] == str(out_dir / "figures" / f"{figure}.png")
        for suffix in (".png", ".pdf"):
            assert (out_dir / "figures" / f"{figure}{suffix}").stat().st_size > 5_000, (figure, suffix)
    missing = {m["figure"]: m["command"] for m in summary["missing"]}
    assert set(summary["figures"]) | set(missing) >= {f.figure for f in REGISTRY}  # none skipped silently
    for figure in ("fig13", "fig14", "fig15", "fig16"):
        assert figure in summary["figures"] or missing[figure].startswith("vfa track --trajectory")
    assert summary["report"] == str(out_dir / "REPORT.md")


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
    fig09: dict[str, float | str] = {"largest q11(0) tried": q11.max()}
    for name in ("nonlinear", "linear"):
        stable = dist[f"{name}/stable"][np.argsort(q11)]
        n_ok = len(stable) if stable.all() else int(np.argmin(stable))
        fig09[f"{name} MPC: stability limit q11(0)"] = np.sort(q11)[n_ok - 1] if n_ok else "—"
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
    fractions = {name: regions[f"{name}/stable"].mean() for name in ("linear", "nonlinear")}
    expected["fig11"] = {"linear MPC: stable fraction of the v2(0) x M2(0) grid": fractions["linear"],
                         "nonlinear MPC: stable fraction of the v2(0) x M2(0) grid": fractions["nonlinear"],
                         "grid points": regions["linear/stable"].size,
                         "stable area ratio nonlinear / linear": fractions["nonlinear"] / fractions["linear"]}
    return expected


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
    assert "![Fig. 4](figures/fig04.png)" in text and "| Fig. 13 |" in text  # picture linked; tracking missing


def test_second_run_is_all_cache_hits_with_identical_files(first):
    out_dir, _, figures, text = first
    again = paper(out_dir)
    assert again["recomputed"] == []
    events = [e for step in again["steps"] for e in step["stages"]]
    assert events and not any(e["recomputed"] for e in events)
    assert (out_dir / "REPORT.md").read_text() == text
    assert {p.name: p.read_bytes() for p in sorted((out_dir / "figures").iterdir())} == figures  # byte-identical


def test_control_change_reruns_only_the_control_stages(first, tmp_path):
    out_dir = tmp_path / "quick"
    shutil.copytree(first[0], out_dir)
    changed = paper(out_dir, "--set", "control.horizon_steps=8")
    assert set(changed["recomputed"]) == {"disturbance", "stability_regions", "sweep disturbance",
                                          "sweep stability_regions"}


@pytest.mark.slow
def test_structural_change_reruns_every_stage(first, tmp_path):
    out_dir = tmp_path / "quick"
    shutil.copytree(first[0], out_dir)
    changed = paper(out_dir, "--set", "structure.sections.wing.GJ=1.7e5")
    cached = {e["stage"] for step in first[1]["steps"] for e in step["stages"]}
    assert set(changed["recomputed"]) == cached  # every stage and sweep of the first run
    assert {"build-model", "trim", "reduce", "disturbance", "stability_regions", "sweep stability_payload"} <= cached
    assert sum(name.startswith("simulate ") for name in cached) == 12


def test_readme_table_is_generated_from_the_report(first):
    from vfapipe.reports.readme_table import BEGIN, END, results_table, update_readme

    text = first[3]
    table = results_table(text, "results/flying_wing_quick/REPORT.md")
    readme = update_readme(f"intro\n{BEGIN}\nold\n{END}\nrest\n", table)
    assert readme.startswith(f"intro\n{BEGIN}\nGenerated from") and readme.endswith(f"{END}\nrest\n")
    rows = [line for line in table.splitlines() if line.startswith("| Fig. ")]
    assert [row.split(" | ")[0] for row in rows] == [f"| Fig. {f.number}" for f in REGISTRY]
    assert "| Fig. 4 | Below 1 rad/s" in table and rows[0].endswith("| yes |")


def test_stage_graph_follows_the_stage_definitions(tmp_path):
    """The README picture is drawn from STAGES: depth = longest upstream chain; each box's sections are the ones
    its cache key adds (reduce adds aerodynamics and reduction to the trim sections)."""
    from vfapipe.campaigns.paper import STAGES
    from vfapipe.reports.stage_graph import depths, draw_stage_graph, own_sections

    depth = depths(STAGES)
    assert [depth[name] for name in ("build-model", "trim", "reduce", "disturbance", "report")] == [0, 1, 2, 3, 4]
    by_name = {stage.name: stage for stage in STAGES}
    assert own_sections(by_name["reduce"], STAGES) == ["aerodynamics", "reduction"]
    assert own_sections(by_name["disturbance"], STAGES) == ["control"]
    path = draw_stage_graph(STAGES, tmp_path / "graph.png")
    assert path.read_bytes() == draw_stage_graph(STAGES, tmp_path / "again.png").read_bytes()
    assert (CONFIGS.parent / "docs" / "stage_graph.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_to_paper_exits_2_naming_the_field_before_any_stage(tmp_path):
    result = runner.invoke(app, ["paper", "--config", CONFIG, "--out", str(tmp_path), "--set", "modes.n_modes=0"])
    assert result.exit_code == 2 and "modes.n_modes" in result.stderr and "Traceback" not in result.output
    assert not any(tmp_path.iterdir())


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
