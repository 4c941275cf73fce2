"""Output-feedback figure from a closed-loop campaign artefact with estimated feedback (plotting only: the
numbers come from ``<controller>/estimation_error`` and :func:`~vfapipe.campaigns.output_feedback.output_error_envelope`).

:func:`plot_estimation_error` — output estimation error S_rC ŝ − S_C q against time at one campaign point, per
output (rows) and controller (colours): the root mean square over the noise seeds (line) and the 5–95 %
percentile band over the seeds (shaded).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vfapipe.campaigns.output_feedback import output_error_envelope
from vfapipe.io.artefacts import Artefact
from vfapipe.reports.seed_figures import fmt

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn (a cached report draws none)
    from vfapipe.reports.figures import FigurePath

COLOURS = {"nonlinear": "tab:blue", "linear": "tab:orange", "open": "tab:gray"}
FIGURE_OUTPUTS = ("v2", "v3", "psi1", "M2")  # the seed's Fig. 9 outputs


def _output_names(campaign: Artefact) -> list[str]:
    """The output names of a campaign without ``output_names`` attrs: those of its estimation RMS records."""
    runs = (campaign.attrs.get("output_feedback") or {}).get("runs", [])
    return next((list(run["estimation_rms"]) for run in runs if run.get("estimation_rms")), [])


def plot_estimation_error(campaign: Artefact, path: FigurePath, point: int = 0,
                          outputs: Sequence[str] = FIGURE_OUTPUTS) -> FigurePath | None:
    """Estimation error vs time at the campaign's ``point``-th point (index into its amplitude list or grid);
    None when the artefact has no estimated-feedback runs."""
    controllers = [name for name in campaign.attrs.get("controllers", []) if f"{name}/estimation_error" in campaign.datasets]
    if not controllers:
        return None
    names = list(campaign.attrs.get("output_names") or _output_names(campaign))
    t = np.asarray(campaign["t"])
    outputs = [output for output in outputs if output in names] or names[:4]
    from vfapipe.reports.figures import plt, save_figure

    fig, axes = plt.subplots(len(outputs), 1, figsize=(7.0, 1.8 * len(outputs)), sharex=True, squeeze=False)
    for name in controllers:
        errors = np.asarray(campaign[f"{name}/estimation_error"])[:, point]  # (S, T, P)
        envelope = output_error_envelope(errors)
        for ax, output in zip(axes[:, 0], outputs, strict=True):
            k = names.index(output)
            colour = COLOURS.get(name, None)
            ax.fill_between(t[: errors.shape[1]], envelope["p05"][:, k], envelope["p95"][:, k], color=colour,
                            alpha=0.25, linewidth=0)
            ax.plot(t[: errors.shape[1]], envelope["rms"][:, k], color=colour, label=f"{name} MPC (RMS over seeds)")
            ax.set_ylabel(f"{output} error")
    axes[0, 0].legend(fontsize=7)
    axes[0, 0].set_title(f"output estimation error, {errors.shape[0]} noise seeds (5-95 % band)")
    axes[-1, 0].set_xlabel("t [s]")
    fig.align_ylabels(axes[:, 0])
    fig.tight_layout()
    return save_figure(fig, path, 120)


# ---------------------------------------------------------------------------------------------- REPORT section
CAMPAIGNS = (("closed_loop/disturbance.h5", "disturbance ladder"), ("closed_loop/stability_regions.h5",
             "stability regions"), ("closed_loop/gust.h5", "gust encounters"))
"""The closed-loop artefacts whose ``output_feedback`` attrs the REPORT section reads, with their names."""


def _pm(values: dict | None) -> str:
    """'mean ± std' of a spread (:func:`~vfapipe.campaigns.output_feedback.spread`), '—' when it has no value."""
    if not values or not values.get("n"):
        return "—"
    return f"{fmt(values['mean'])} ± {fmt(values['std'])}"


def _span(values: dict | None) -> str:
    if not values or not values.get("n"):
        return "—"
    return f"{fmt(values['min'])}–{fmt(values['max'])}"


def _units(names: list[str]) -> dict[str, str]:
    from vfapipe.campaigns.output_feedback import output_units

    return output_units(names)


def _header(feedback: dict, source: str) -> list[str]:
    """What the estimated feedback of a campaign is (sensors, estimator, seeds, process noise, initial error)."""
    sensors = ", ".join(f"{name} (σ {fmt(entry['noise_std'])}{', bias ' + fmt(entry['bias']) if entry['bias'] else ''})"
                        for name, entry in feedback["sensors"].items())
    model = feedback.get("process_noise_model", "white")
    noise = (f"white, intensity {fmt(feedback['process_noise'])}" +
             (", plus the turbulence of the `gusts` section" if model == "turbulence" else ""))
    seeds = feedback["seeds"]
    lines = [f"Estimator `{feedback['estimator']}` on the ROM; sensors {sensors}, every {fmt(feedback['sample_s'])} s; "
             f"process noise {noise}; initial estimate error {fmt(feedback['initial_error'])} of the disturbance; "
             f"{len(seeds)} noise seeds ({', '.join(str(s) for s in seeds)}). Spreads are mean ± standard deviation over "
             f"the seeds. Source: `{source}` attrs output_feedback."]
    observability = feedback.get("observability") or {}
    lines += [f"Observability warning: {message}" for message in observability.get("warnings", [])]
    return lines


def _rms_table(rows: list[tuple[str, dict]], names: list[str]) -> list[str]:
    """Estimation RMS per output (rows: run label, {output: spread})."""
    units = _units(names)
    lines = ["| run | " + " | ".join(f"{n} [{units[n]}]" if n in units else n for n in names) + " |",
             "|---|" + "---|" * len(names)]
    lines += [f"| {label} | " + " | ".join(_pm(rms.get(n)) for n in names) + " |" for label, rms in rows]
    return lines


def _peaks(peaks: dict, reference: dict | None) -> str:
    return "; ".join(f"{key.rsplit('_', 1)[0]} {_pm(value)} / {fmt(None if reference is None else reference.get(key))} "
                     f"{key.rsplit('_', 1)[1]}" for key, value in peaks.items())


def _disturbance(feedback: dict) -> list[str]:
    summary = ["| controller | quantity | estimated: mean ± std | min–max | full state |", "|---|---|---|---|---|"]
    points = ["| controller | q11(0) | stable seeds | full state stable | peak input: estimated / full state |",
              "|---|---|---|---|---|"]
    rms_rows = []
    n_seeds = len(feedback["seeds"])
    for name, entry in feedback["controllers"].items():
        q11 = entry.get("max_stable_q11") or {}
        fraction = entry["stable_fraction"]
        summary.append(f"| {name} | largest stabilised q11(0) | {_pm(q11.get('spread'))} | {_span(q11.get('spread'))} | "
                       f"{fmt(q11.get('state_feedback'))} |")
        summary.append(f"| {name} | fraction of stable runs | {_pm(fraction['spread'])} | {_span(fraction['spread'])} | "
                       f"{fmt(fraction['state_feedback'])} |")
        for row in entry["points"]:
            label = fmt(row["point"].get("q11"))
            points.append(f"| {name} | {label} | {round(row['stable_fraction'] * n_seeds)} of {n_seeds} | "
                          f"{fmt(row['state_feedback_stable'])} | "
                          f"{_peaks(row['peak_inputs'], row['state_feedback_peak_inputs'])} |")
            rms_rows.append((f"{name}, q11(0) = {label}", row["estimation_rms"]))
    names = list(rms_rows[0][1]) if rms_rows else []
    return [*summary, "", "Per run (peak |input| over the run, channel units: deg, N):", "", *points, "",
            "Estimation RMS error per output (S_rC ŝ − S_C q over the run):", "", *_rms_table(rms_rows, names)]


def _stability(feedback: dict, v2_grid: list[float], m2_grid: list[float]) -> list[str]:
    """Stable-area fraction (grid-cell weights of the stability sweep) per seed against full state."""
    from vfapipe.campaigns.mpc_campaigns import grid_cell_areas
    from vfapipe.campaigns.output_feedback import spread

    weights = grid_cell_areas(v2_grid, m2_grid)
    cell = {(float(v2), float(m2)): weights[i, j] for i, m2 in enumerate(m2_grid) for j, v2 in enumerate(v2_grid)}
    total = float(weights.sum())
    lines = ["| controller | stable-area fraction, estimated: mean ± std | min–max | full state |",
             "|---|---|---|---|"]
    rms_rows = []
    for name in feedback["controllers"]:
        runs = [run for run in feedback["runs"] if run["controller"] == name]
        fractions, rms_by_seed = [], {}
        for seed in feedback["seeds"]:
            seeded = [run for run in runs if run["seed"] == seed]
            fractions.append(sum(cell[(run["v2_m_s"], run["M2_kNm"])] for run in seeded if run["stable"]) / total)
            rms_by_seed[seed] = [run["estimation_rms"] for run in seeded if run["estimation_rms"]]
        reference = [run for run in runs if run["seed"] is None]
        state = (sum(cell[(run["v2_m_s"], run["M2_kNm"])] for run in reference if run["stable"]) / total
                 if reference else None)
        values = spread(fractions)
        lines.append(f"| {name} | {_pm(values)} | {_span(values)} | {fmt(state)} |")
        outputs = next((list(r[0]) for r in rms_by_seed.values() if r), [])
        rms_rows.append((f"{name}, mean over the grid points", {
            output: spread([float(np.nanmean([r[output] for r in seeded])) if seeded else None
                            for seeded in rms_by_seed.values()]) for output in outputs}))
    names = next((list(rms) for _, rms in rms_rows if rms), [])
    return [*lines, "", "Estimation RMS error per output:", "", *_rms_table(rms_rows, names)]


def _gust(feedback: dict) -> list[str]:
    lines = ["| controller | gust | completed seeds | incremental root moment [kNm]: estimated / full state | "
             "alleviation ratio: estimated / full state | peak tip deflection [m]: estimated / full state |",
             "|---|---|---|---|---|---|"]
    rms_rows = []
    n_seeds = len(feedback["seeds"])
    for name, rows in feedback["controllers"].items():
        for row in rows:
            gust = row["gust"]
            label = (f"1-cos H {fmt(gust['H_m'])} m, {fmt(gust['amplitude_m_s'])} m/s" if gust["kind"] == "one_minus_cos"
                     else f"{gust['kind']} seed {gust['seed']}, {fmt(gust['amplitude_m_s'])} m/s")
            cells = [f"{_pm(row[key]['estimated'])} / {fmt(row[key]['state_feedback'])}"
                     for key in ("incremental_root_moment_kNm", "alleviation_ratio", "peak_tip_deflection_m")]
            completed = "—" if row["completed_fraction"] is None else round(row["completed_fraction"] * n_seeds)
            lines.append(f"| {name} | {label} | {completed} of {n_seeds} | " + " | ".join(cells) + " |")
            rms_rows.append((f"{name}, {label}", row["estimation_rms"]))
    names = next((list(rms) for _, rms in rms_rows if rms), [])
    return [*lines, "", "Estimation RMS error per output:", "", *_rms_table(rms_rows, names)]


def output_feedback_section(artefacts: dict[str, Artefact | None], extra: Sequence[Path], out_dir: Path) -> list[str]:
    """REPORT.md lines of the closed-loop campaigns run on estimated states (``artefacts`` by relative path, see
    :data:`CAMPAIGNS`; those without ``output_feedback`` attrs are skipped): per campaign the estimator and sensors,
    per controller the largest stabilised q11(0) / stable-area fraction / gust loads, peak inputs and the estimation
    RMS error per output, all as the spread over the noise seeds against full-state feedback, and the figure
    ``estimation_error`` (:func:`report_figures`). Empty when no campaign ran on estimated states."""
    lines: list[str] = []
    for relative, title in CAMPAIGNS:
        art = artefacts.get(relative)
        feedback = None if art is None else art.attrs.get("output_feedback")
        if not feedback:
            continue
        lines += ["", f"### {title.capitalize()} on estimated states", "", *_header(feedback, relative), ""]
        if relative.endswith("disturbance.h5"):
            lines += _disturbance(feedback)
        elif relative.endswith("stability_regions.h5"):
            lines += _stability(feedback, art["v2_amplitudes_m_s"].tolist(), art["M2_amplitudes_kNm"].tolist())
        else:
            lines += _gust(feedback)
        figures = [p for p in extra if p.stem == f"estimation_error_{Path(relative).stem}"]
        if figures:
            lines += ["", f"![output estimation error, {title}]({figures[0].relative_to(out_dir).as_posix()})"]
    if not lines:
        return []
    note = ("The campaigns' main results above (and any seed figure drawn from them) are the first noise seed's runs "
            "on estimated states; the tables here give all seeds and the full-state runs.")
    return ["", "## Output feedback (estimated states)", "", note, *lines]


def figure_point(campaign: Artefact) -> int:
    """The point of the estimation-error figure: q11(0) = 1 on the disturbance ladder if there, else the first."""
    if "q11_amplitudes" in campaign.datasets:
        amplitudes = np.asarray(campaign["q11_amplitudes"]).tolist()
        return amplitudes.index(1.0) if 1.0 in amplitudes else 0
    return 0


def report_figures(artefacts: dict[str, Artefact | None], directory: Path) -> list[Path]:
    """``estimation_error_<campaign>.png`` of every closed-loop artefact with estimation errors."""
    written = []
    for relative, _ in CAMPAIGNS:
        art = artefacts.get(relative)
        if art is None:
            continue
        path = plot_estimation_error(art, directory / f"estimation_error_{Path(relative).stem}.png", figure_point(art))
        if path is not None:
            written.append(Path(path))
    return written
