"""`vfa report`: ``REPORT.md`` of one case from the artefacts only (nothing is recomputed): the case's own results
(:mod:`vfapipe.reports.case_results`: modes, static solution, flutter or trim, flight modes, ROM, closed loop) and
the project's figures (modes, stability sweeps, other responses); for the seed's case (`paper.seed_case`
"reproduction", or "smoke" for a coarse smoke run) also the seed figures (``figures/figNN.png`` and ``.pdf``).

REPORT.md carries, for each registered seed figure (:mod:`vfapipe.reports.seed_figures`), the picture, the seed's
claim, our measured numbers with the artefact they were read from, and the verdict; a figure whose artefact is
missing is listed with the command that makes it. The text has no date, and figure metadata carry none, so a rerun
on the same artefacts writes byte-identical files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vfapipe.config.errors import ConfigError
from vfapipe.io.artefacts import ArtefactInvalid, read_artefact
from vfapipe.reports.case_results import case_results, read_json, stability_sweeps
from vfapipe.reports.seed_figures import REGISTRY, Finding, ReportContext, SeedFigure, fmt, resolve

REPORT_NAME = "REPORT.md"
SUMMARY_NUMBERS = 4  # measured numbers of a figure repeated in the summary table (all are in its own table)


@dataclass(frozen=True)
class SeedFigureResult:
    figure: SeedFigure
    paths: tuple[Path, ...]
    finding: Finding


@dataclass(frozen=True)
class Missing:
    figure: SeedFigure
    commands: list[str]
    reason: str

    @property
    def command(self) -> str:
        return " && ".join(self.commands)


@dataclass(frozen=True)
class Report:
    seed: list[SeedFigureResult]
    missing: list[Missing]
    extra: list[Path]
    path: Path
    own_missing: tuple[dict[str, str], ...] = ()  # the case's own results not there yet: {figure, command, reason}

    def figures(self) -> dict[str, str]:
        """{"fig04": "…/figures/fig04.png", …, "frequencies": …}: seed figures by number, the others by stem."""
        found = {r.figure.figure: str(r.paths[0]) for r in self.seed}
        return found | {p.stem: str(p) for p in self.extra}

    def summary(self) -> dict:
        return {
            "figures": self.figures(),
            "missing": [{"figure": m.figure.figure, "command": m.command, "reason": m.reason} for m in self.missing]
            + [dict(m) for m in self.own_missing],
            "report": str(self.path),
            "verdicts": {r.figure.figure: r.finding.verdict for r in self.seed},
        }


def seed_figure(figure: SeedFigure, ctx: ReportContext, directory: Path) -> SeedFigureResult | Missing:
    """Draw and measure one registered figure, or say why it is missing."""
    load, draw, measure = resolve(figure.load), resolve(figure.draw), resolve(figure.measure)
    if load is None or draw is None or measure is None:
        return Missing(figure, figure.commands(ctx), "its figure functions are not available yet")
    data = load(ctx)
    if data is None:
        return Missing(figure, figure.commands(ctx), f"no valid {', '.join(figure.artefacts)}")
    paths = (directory / f"{figure.figure}.png", directory / f"{figure.figure}.pdf")
    draw(data, paths)
    return SeedFigureResult(figure, paths, measure(data, ctx))


def extra_figures(ctx: ReportContext, directory: Path) -> list[Path]:
    """The project's own figures: modes, the open-loop responses of other input cases, the stability sweep."""
    from vfapipe.reports.figures import (
        plot_flutter_sweep,
        plot_frequencies,
        plot_mode_shapes,
        plot_responses,
        plot_stability_sweep,
    )
    from vfapipe.reports.seed_figures import FIG07, FIG08

    out_dir = ctx.out_dir
    try:
        modes = read_artefact(out_dir / "modes.h5")
    except ArtefactInvalid as error:
        raise ConfigError("--out", f"no valid modes.h5 in {out_dir} ({error.reason})", "run `vfa build-model` first") from None
    written = [plot_frequencies(modes, directory / "frequencies.png"), plot_mode_shapes(modes, directory / "mode_shapes.png")]
    seed_cases = {(case.channel, round(case.amplitude(), 9)) for case in (FIG07, FIG08)}
    groups: dict[tuple[str, float], list] = {}
    for path in sorted((out_dir / "simulations").glob("*.h5")):
        art = ctx.artefact(str(path.relative_to(out_dir)))
        if art is not None and (art.attrs["channel"], round(art.attrs["amplitude"], 9)) not in seed_cases:
            groups.setdefault((art.attrs["channel"], art.attrs["amplitude"]), []).append(art)
    for (channel, amplitude), arts in groups.items():
        arts.sort(key=lambda a: (a.attrs["model"] != "full", a.attrs["model"], a.attrs["rom_size"]))
        channels = ("v2", "v3", "psi1", "M2") if channel in ("delta_s", "F_s") else ("v2", "v3", "omega3", "psi2")
        outputs = list(arts[0].attrs["output_names"])
        channels = tuple(c for c in channels if c in outputs) or tuple(outputs[:4])
        name = f"response_{channel}_{np.rad2deg(amplitude) if channel.startswith('delta') else amplitude:.3g}.png"
        written.append(plot_responses(arts, directory / name, channels))
    for sweep in stability_sweeps(out_dir).values():
        if "phugoid" in sweep:
            written.append(plot_stability_sweep(sweep, directory / f"stability_{sweep['sweep']}.png"))
        elif "least_damping_ratio" in sweep:
            written.append(plot_flutter_sweep(sweep, directory / "flutter_sweep.png"))
    gust = ctx.artefact("closed_loop/gust.h5")
    if gust is not None:  # `vfa gust`: the figures of its REPORT section
        from vfapipe.reports.gust_figures import plot_alleviation, plot_gust_histories

        written += [plot_alleviation(gust, directory / "gust_alleviation.png"),
                    plot_gust_histories(gust, directory / "gust_histories.png")]
    from vfapipe.reports.estimation_figures import CAMPAIGNS, report_figures

    written += report_figures({name: ctx.artefact(name) for name, _ in CAMPAIGNS}, directory)
    return written


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


SMOKE_NOTE = ("This is a smoke run of the seed's figures on a coarse model with shortened runs, not the "
              "reproduction: it exercises every stage and figure; its numbers are not the seed's case, and a flight "
              "capped by tracking.max_duration_s gets no verdict. The reproduction is `configs/flying_wing.yaml`.")


def report_title(cfg) -> str:
    """The REPORT.md title: what the case is (`paper.seed_case`, clamped or free)."""
    seed_case = cfg.paper.seed_case
    if seed_case == "reproduction":
        return f"{cfg.name}: the seed's figures, reproduction case (verdicts per figure)"
    if seed_case == "smoke":
        return f"{cfg.name}: smoke run of the seed figures on a coarse model (not the reproduction)"
    if cfg.structure.boundary.kind == "clamped":
        from vfapipe.campaigns.paper import has_aerodynamics, has_static_loads

        parts = ["modes", *(["static solution"] if has_static_loads(cfg) else []),
                 *(["flutter and divergence"] if has_aerodynamics(cfg) else [])]
        return f"{cfg.name}: clamped {'wing' if has_aerodynamics(cfg) else 'structure'}, {', '.join(parts)}"
    return f"{cfg.name}: free aircraft, modes, trim, flight modes, ROM and closed loop"


def provenance_line(ctx: ReportContext) -> str:
    """Where the numbers come from: the package version and git commit stored in the case's first artefact
    (``modes.h5``, ``rom.h5`` or ``trim.h5``), and the SHA-256 digest of the config file's text."""
    import hashlib

    from vfapipe.io.artefacts import read_provenance

    stored = None
    for name in ("rom.h5", "trim.h5", "modes.h5"):
        if (ctx.out_dir / name).exists():
            try:
                stored = read_provenance(ctx.out_dir / name)
            except (ArtefactInvalid, OSError, KeyError, ValueError):  # no provenance: said below
                stored = None
            break
    config = Path(ctx.config_arg)
    digest = hashlib.sha256(config.read_bytes()).hexdigest()[:16] if config.is_file() else "unavailable"
    if stored is None:
        return f"Config `{ctx.config_arg}` (SHA-256 {digest}); no artefact provenance found."
    commit = stored.git_commit or "unknown (not a git checkout)"
    return (f"Artefacts computed by vfapipe {stored.package_version or '?'} at commit `{commit}`; config "
            f"`{ctx.config_arg}` (SHA-256 of its text {digest}).")


def markdown(ctx: ReportContext, seed: list[SeedFigureResult], missing: list[Missing], extra: list[Path],
             own: list[str] | None = None) -> str:
    """The text of REPORT.md (relative links into ``figures/``); ``own``: the case's own results (markdown lines,
    :func:`vfapipe.reports.case_results.case_results`), placed before the seed figures."""
    generated = (f"Generated by `{ctx.command('report')}` from the artefacts in `{ctx.out_dir}` (nothing is "
                 f"recomputed). {provenance_line(ctx)}")
    if ctx.cfg.paper.seed_case == "none":
        lines = [f"# {report_title(ctx.cfg)}", "", generated,
                 "The case is not the seed paper's (`paper.seed_case: none`): its own results, no seed figures or "
                 "verdicts."]
        lines += own or []
        if extra:
            lines += ["", "## Figures", ""]
            lines += [f"- [{p.stem}]({p.relative_to(ctx.out_dir).as_posix()})" for p in extra]
        return "\n".join(lines) + "\n"
    lines = [
        f"# {report_title(ctx.cfg)}",
        "",
        *([SMOKE_NOTE, ""] if ctx.cfg.paper.seed_case == "smoke" else []),
        generated,
        "Seed: *Nonlinear Aeroelastic Control of Very Flexible Aircraft Using Model Updating* (figure numbers as in "
        "the paper). Verdicts: yes, partly, no, inconclusive (the data cannot decide), not assessed.",
        "",
        "## Summary",
        "",
        "| figure | seed claim | our number(s) | reproduces |",
        "|---|---|---|---|",
    ]
    rows = sorted([(r.figure, r) for r in seed] + [(m.figure, m) for m in missing], key=lambda item: item[0].number)
    for figure, item in rows:
        link = f"[Fig. {figure.number}](#fig-{figure.number})"
        if isinstance(item, Missing):
            lines.append(f"| {link} | {_cell(figure.claim)} | missing | — |")
            continue
        numbers = "; ".join(f"{m.quantity} = {fmt(m.value)}{(' ' + m.unit) if m.unit else ''}"
                            for m in item.finding.measured[:SUMMARY_NUMBERS])
        lines.append(f"| {link} | {_cell(figure.claim)} | {_cell(numbers)} | {item.finding.verdict} |")
    if missing:
        lines += ["", "## Missing", "", "| figure | why | command |", "|---|---|---|"]
        for m in sorted(missing, key=lambda m: m.figure.number):
            commands = "<br>".join(f"`{c}`" for c in m.commands)
            lines.append(f"| Fig. {m.figure.number} | {_cell(m.reason)} | {commands} |")
    lines += own or []
    for result in sorted(seed, key=lambda r: r.figure.number):
        figure, finding = result.figure, result.finding
        png, pdf = (p.relative_to(ctx.out_dir) for p in result.paths)
        lines += [
            "",
            f'<a id="fig-{figure.number}"></a>',
            "",
            f"## Fig. {figure.number}: {figure.title}",
            "",
            f"![Fig. {figure.number}]({png.as_posix()}) ([PDF]({pdf.as_posix()}))",
            "",
            f"**Seed:** {figure.claim}",
            "",
            "| quantity | measured | unit | seed | source |",
            "|---|---|---|---|---|",
        ]
        for m in finding.measured:
            lines.append(f"| {_cell(m.quantity)} | {fmt(m.value)} | {_cell(m.unit)} | {_cell(m.seed)} | "
                         f"{_cell(m.source)} |")
        lines += ["", f"**Reproduces:** {finding.verdict} ({finding.reason})."]
    if extra:
        lines += ["", "## Other figures", ""]
        lines += [f"- [{p.stem}]({p.relative_to(ctx.out_dir).as_posix()})" for p in extra]
    return "\n".join(lines) + "\n"


def write_report(ctx: ReportContext) -> Report:
    """The case's own results and figures, the seed figures if it is the seed's case, and ``<case>/REPORT.md``."""
    directory = ctx.out_dir / "figures"
    directory.mkdir(parents=True, exist_ok=True)
    extra = extra_figures(ctx, directory)
    seed, missing = [], []
    for figure in REGISTRY if ctx.cfg.paper.seed_case != "none" else ():  # seed figures only for the seed's case
        result = seed_figure(figure, ctx, directory)
        (missing if isinstance(result, Missing) else seed).append(result)
    own, own_missing = case_results(ctx, extra)
    path = ctx.out_dir / REPORT_NAME
    path.write_text(markdown(ctx, seed, missing, extra, own), encoding="utf-8")
    return Report(seed, missing, extra, path, tuple(own_missing))


REPORT_KEY = "report_key.json"  # sidecar of the last report: its inputs' key, the files written and the summary


def report_inputs_key(ctx: ReportContext) -> str:
    """Hash of everything REPORT.md and the figures are drawn from: the stored content digest of every artefact of
    the case (``*.h5`` outside ``sweeps/``; an incomplete one counts as such), the content of ``stability.json`` and
    ``stability_*.json`` (but their wall time), the config and how the user named it (commands in the text), and the code version."""
    from vfapipe.io.artefacts import read_content_digest
    from vfapipe.io.hashing import code_version, stable_hash, to_plain_data

    digests = {}
    for path in sorted(ctx.out_dir.rglob("*.h5")):
        relative = path.relative_to(ctx.out_dir)
        if relative.parts[0] == "sweeps":
            continue
        try:
            digests[relative.as_posix()] = read_content_digest(path)
        except ArtefactInvalid:
            digests[relative.as_posix()] = "invalid"
    for path in sorted(ctx.out_dir.glob("stability*.json")):  # their wall time changes on every rerun, undrawn
        sweep = read_json(path)
        digests[path.name] = None if sweep is None else stable_hash({k: v for k, v in sweep.items()
                                                                      if k != "wall_time_s"})
    return stable_hash({"artefacts": digests, "config": to_plain_data(ctx.cfg), "config_arg": ctx.config_arg,
                        "overrides": list(ctx.overrides), "out_dir": str(ctx.out_dir), "code": code_version()})


def _written_files(report: Report) -> list[Path]:
    return [report.path, *(p for r in report.seed for p in r.paths), *report.extra]


def cached_report(ctx: ReportContext, force: bool = False) -> tuple[dict, bool]:
    """(summary of :meth:`Report.summary`, recomputed): :func:`write_report` unless the last report of this case
    was drawn from the same inputs (:func:`report_inputs_key`) and every file it wrote is still there unchanged,
    in which case nothing is redrawn (``force``: always redrawn). One stage-log event "report" either way."""
    from vfapipe.io.artefacts import StageEvent, record_stage_event, save_json_sidecar
    from vfapipe.io.hashing import file_digest

    key, sidecar = report_inputs_key(ctx), ctx.out_dir / REPORT_KEY
    try:
        last = json.loads(sidecar.read_text(encoding="utf-8"))
        unchanged = last["key"] == key and all(
            (ctx.out_dir / name).is_file() and file_digest(ctx.out_dir / name) == digest
            for name, digest in last["files"].items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        last, unchanged = None, False
    path = ctx.out_dir / REPORT_NAME
    if unchanged and last is not None and not force:
        record_stage_event(StageEvent("report", path, False, "artefacts, config and code unchanged"))
        return last["summary"], False
    report = write_report(ctx)
    files = {p.relative_to(ctx.out_dir).as_posix(): file_digest(p) for p in _written_files(report)}
    summary = json.loads(json.dumps(report.summary(), sort_keys=True))  # the order a cached summary has
    save_json_sidecar(sidecar, {"key": key, "files": files, "summary": summary})
    record_stage_event(StageEvent("report", path, True, "artefacts, config or code changed" if last else "missing"))
    return summary, True


def parse_summary(text: str) -> list[dict[str, str]]:
    """The rows of REPORT.md's summary table: [{"figure", "claim", "measured", "reproduces"}] (for the README)."""
    rows, inside = [], False
    for line in text.splitlines():
        if line.startswith("| figure | seed claim"):
            inside = True
            continue
        if inside:
            if not line.startswith("|"):
                break
            if line.startswith("|---"):
                continue
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            rows.append(dict(zip(("figure", "claim", "measured", "reproduces"), cells, strict=False)))
    return rows
