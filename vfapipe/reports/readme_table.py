"""The README's table of reproduced results, generated from a case's REPORT.md (never written by hand).

    python -m vfapipe.reports.readme_table results/flying_wing/REPORT.md README.md

replaces the text between the ``<!-- reproduced-results:begin -->`` and ``<!-- reproduced-results:end -->``
markers of the README with the summary table of the REPORT.md.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from pathlib import Path

from vfapipe.reports.report import parse_summary

BEGIN, END = "<!-- reproduced-results:begin -->", "<!-- reproduced-results:end -->"


def results_table(report_text: str, source: str) -> str:
    """Markdown table (figure, seed claim, our numbers, reproduces) of a REPORT.md, with its source line."""
    lines = [f"Generated from `{source}` by `python -m vfapipe.reports.readme_table`.", "",
             "| figure | seed claim | our number(s) | reproduces |", "|---|---|---|---|"]
    for row in parse_summary(report_text):
        figure = re.sub(r"\[(Fig\. \d+)\]\(#fig-\d+\)", r"\1", row["figure"])
        lines.append(f"| {figure} | {row['claim']} | {row['measured']} | {row['reproduces']} |")
    return "\n".join(lines)


def update_readme(readme_text: str, table: str) -> str:
    """``readme_text`` with the block between the markers replaced by ``table``."""
    start, end = readme_text.find(BEGIN), readme_text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"README has no {BEGIN} ... {END} block")
    return readme_text[: start + len(BEGIN)] + "\n" + table + "\n" + readme_text[end:]


def main(argv: Sequence[str] | None = None) -> None:
    args = list(sys.argv[1:] if argv is None else argv)
    report = Path(args[0]) if args else Path("results/flying_wing/REPORT.md")
    readme = Path(args[1]) if len(args) > 1 else Path("README.md")
    table = results_table(report.read_text(encoding="utf-8"), report.as_posix())
    readme.write_text(update_readme(readme.read_text(encoding="utf-8"), table), encoding="utf-8")
    print(f"{readme}: table of {report}")


if __name__ == "__main__":
    main()
