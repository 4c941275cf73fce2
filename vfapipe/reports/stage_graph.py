"""The stage graph as a picture, drawn from :data:`vfapipe.campaigns.paper.STAGES` (not by hand).

    python -m vfapipe.reports.stage_graph docs/stage_graph.png

Stages are placed in columns by their depth (longest chain of upstream stages); each box shows the `vfa` command,
the artefact it writes and the config sections its cache key covers; arrows run from upstream to downstream.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402

from vfapipe.campaigns.paper import STAGES, StageDef  # noqa: E402
from vfapipe.reports.figures import save_figure  # noqa: E402


def depths(stages: Sequence[StageDef]) -> dict[str, int]:
    """Longest chain of upstream stages of each stage (roots: 0); unknown upstream names are ignored."""
    by_name = {s.name: s for s in stages}
    depth: dict[str, int] = {}

    def visit(name: str) -> int:
        if name not in depth:
            depth[name] = 1 + max((visit(n) for n in by_name[name].needs if n in by_name), default=-1)
        return depth[name]

    for stage in stages:
        visit(stage.name)
    return depth


def own_sections(stage: StageDef, stages: Sequence[StageDef]) -> list[str]:
    """The config sections in ``stage``'s cache key that none of its upstream stages (recursively) has."""
    by_name = {s.name: s for s in stages}
    inherited: set[str] = set()
    pending = list(stage.needs)
    while pending:
        upstream = by_name.get(pending.pop())
        if upstream is not None:
            inherited |= set(upstream.sections)
            pending += list(upstream.needs)
    return [name for name in stage.sections if name not in inherited]


def draw_stage_graph(stages: Sequence[StageDef], path: Path | Sequence[Path]) -> Path:
    depth = depths(stages)
    columns: dict[int, list[StageDef]] = {}
    for stage in stages:
        columns.setdefault(depth[stage.name], []).append(stage)
    width, height, dx, dy = 2.6, 1.25, 3.3, 1.65
    position = {}
    for column, members in columns.items():
        for row, stage in enumerate(members):
            position[stage.name] = (column * dx, -(row - (len(members) - 1) / 2) * dy)
    fig, ax = plt.subplots(figsize=(2.9 * len(columns) + 0.5, 1.45 * max(len(m) for m in columns.values()) + 0.8))
    for stage in stages:
        x, y = position[stage.name]
        style = "--" if stage.optional else "-"
        ax.add_patch(FancyBboxPatch((x - width / 2, y - height / 2), width, height, boxstyle="round,pad=0.04",
                                    fc="#eef3fb" if stage.name != "report" else "#fdf1e4", ec="0.3", ls=style))
        ax.text(x, y + 0.36, f"vfa {stage.name}", ha="center", va="center", fontsize=9.5, weight="bold")
        ax.text(x, y - 0.02, stage.artefact, ha="center", va="center", fontsize=7.5, family="monospace")
        sections = ", ".join(own_sections(stage, stages))
        if sections:
            ax.text(x, y - 0.47, sections if len(sections) < 44 else sections[:41] + "...", ha="center",
                    va="center", fontsize=6, color="0.35")
        for upstream in stage.needs:
            if upstream in position:
                ux, uy = position[upstream]
                ax.annotate("", xy=(x - width / 2, y), xytext=(ux + width / 2, uy),
                            arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 1.0})
    xs = [p[0] for p in position.values()]
    ys = [p[1] for p in position.values()]
    ax.set_xlim(min(xs) - width / 2 - 0.2, max(xs) + width / 2 + 0.2)
    ax.set_ylim(min(ys) - height / 2 - 0.2, max(ys) + height / 2 + 0.2)
    ax.set_axis_off()
    plug_in = " (dashed: plug-in stage)" if any(stage.optional for stage in stages) else ""
    ax.set_title(f"vfapipe stage graph: command, artefact, config sections its cache key adds to its upstreams'"
                 f"{plug_in}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def main(argv: Sequence[str] | None = None) -> None:
    args = list(sys.argv[1:] if argv is None else argv)
    target = Path(args[0]) if args else Path("docs/stage_graph.png")
    target.parent.mkdir(parents=True, exist_ok=True)
    print(draw_stage_graph(STAGES, target))


if __name__ == "__main__":
    main()
