"""Fig. 11 grid under the fast RTI (`--controllers rti`, `control.rti_model`), boundary rows first (issue 11).

Runs the points of `vfa sweep-stability` (same per-point cache keys and directory, so that a later
`vfa sweep-stability --controllers rti` with the same code reads them back) in the order M2(0) descending,
v2(0) descending: the rows where the linear MPC's boundary lies come first, so a partial run still brackets the
boundary (`--rows` chooses rows and their order). `--table` prints the stable map (S stable, x unstable, . not run yet) and, once complete, the
stable-area fraction (cell-area weights, as the sweep JSON) from the records found.

    python studies/rti_stability_grid.py CONFIG OUT_DIR [--set ...] [--table]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from vfapipe.campaigns.mpc_campaigns import grid_cell_areas, run_points, stability_points  # noqa: E402
from vfapipe.config.loader import load_config  # noqa: E402
from vfapipe.pipeline import closed_loop_case, stage_reduce  # noqa: E402


def table(sweep_dir: Path, v2_grid: list[float], m2_grid: list[float], controller: str) -> str:
    found = {}
    for path in sorted(sweep_dir.glob("*.json"), key=lambda p: p.stat().st_mtime):
        record = json.loads(path.read_text())
        fields = dict(item[1:].split("=", 1) for item in record.get("_overrides", []) if item.startswith("@"))
        if fields.get("controller") == controller and "v2_m_s" in fields:
            found[(float(fields["v2_m_s"]), float(fields["M2_kNm"]))] = record
    stable = np.full((len(m2_grid), len(v2_grid)), np.nan)
    lines = []
    for i, m2 in enumerate(m2_grid):
        marks = []
        for j, v2 in enumerate(v2_grid):
            record = found.get((v2, m2))
            if record is not None:
                stable[i, j] = float(record["stable"])
            marks.append("." if record is None else ("S" if record["stable"] else "x"))
        lines.append(f"M2(0) = {m2:4g} kNm: {''.join(marks)}")
    weights = grid_cell_areas(v2_grid, m2_grid)
    done = np.isfinite(stable)
    lines.append(f"{int(done.sum())} of {done.size} points run, {int(np.nansum(stable))} stable")
    if done.all():
        lines.append(f"stable area fraction {float((weights * stable).sum() / weights.sum()):.4f}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config")
    parser.add_argument("out", type=Path)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--table", action="store_true")
    parser.add_argument("--controller", default="rti")
    parser.add_argument("--rows", default=None, help="comma list of M2(0) rows to run, in this order (default all, "
                        "descending)")
    args = parser.parse_args()
    cfg = load_config(args.config, args.overrides)
    control = cfg.control
    sweep_dir = args.out / "sweeps" / "stability_regions"
    if not args.table:
        stage_reduce(cfg, args.out, log=print)
        points = sorted(stability_points(control, [args.controller]), key=lambda p: (-p.M2_kNm, -p.v2_m_s))
        if args.rows:
            order = [float(value) for value in args.rows.split(",")]
            points = sorted((p for p in points if p.M2_kNm in order), key=lambda p: (order.index(p.M2_kNm), p.v2_m_s))
        run_points(args.config, args.overrides, args.out, points, sweep_dir, closed_loop_case, n_jobs=1)
    print(table(sweep_dir, list(control.v2_amplitudes_m_s), list(control.M2_amplitudes_kNm), args.controller))


if __name__ == "__main__":
    main()
