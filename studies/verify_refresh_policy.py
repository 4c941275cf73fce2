"""Check that the exponential integrator's Jacobian refresh policy (REFRESH_LEVEL) leaves the Fig. 11 stability
classification unchanged: re-run points of the default 8 x 8 grid with the current code and compare status and
`stable` with reference records of a sweep made before the change (per-point JSON of sweeps/stability_regions/).

    python studies/verify_refresh_policy.py REFERENCE_DIR OUT.jsonl [--case results/flying_wing]
        [--set dotted.path=VALUE ...] [--status mpc_failed ...]

``--set``: the config overrides of the reference sweep (e.g. input bounds); ``--status``: re-run only points
whose reference status is one of these (e.g. to redo the "mpc_failed" points after a solver fix).

Points are taken next to each controller's stability boundary first (the largest stable and the smallest
unstable v2(0) of every M2(0) row), then the rest, cheapest first; one JSON line per finished point.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from threadpoolctl import threadpool_limits  # noqa: E402

from vfapipe.campaigns.mpc_campaigns import ClosedLoopPoint, is_stable  # noqa: E402
from vfapipe.io.artefacts import read_content_digest  # noqa: E402
from vfapipe.pipeline import closed_loop_case  # noqa: E402


def reference_records(directory: Path, overrides: list[str] | None = None) -> dict[tuple[str, float, float], dict]:
    """{(controller, v2, M2): record} of the newest record per point in ``directory`` made with the config
    ``overrides`` (default none)."""
    records = {}
    for path in sorted(directory.glob("*.json"), key=lambda p: p.stat().st_mtime):
        record = json.loads(path.read_text())
        fields = dict(item[1:].split("=", 1) for item in record["_overrides"] if item.startswith("@"))
        if "v2_m_s" in fields and [o for o in record["_overrides"] if not o.startswith("@")] == (overrides or []):
            records[(fields["controller"], float(fields["v2_m_s"]), float(fields["M2_kNm"]))] = record
    return records


def ordered_points(records: dict) -> list[tuple[str, float, float]]:
    """Boundary points first (per controller and M2 row: largest stable, smallest unstable v2), then the rest;
    each group cheapest first (reference wall time)."""
    boundary = set()
    for controller in {key[0] for key in records}:
        for m2 in {key[2] for key in records}:
            row = sorted((key for key in records if key[0] == controller and key[2] == m2), key=lambda k: k[1])
            flags = [records[key]["stable"] for key in row]
            for k in range(len(row) - 1):
                if flags[k] != flags[k + 1]:
                    boundary.update((row[k], row[k + 1]))
    cost = lambda key: records[key]["wall_time_s"]  # noqa: E731
    return sorted(boundary, key=cost) + sorted(set(records) - boundary, key=cost)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reference", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--case", type=Path, default=Path("results/flying_wing"))
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--status", action="append", default=[])
    args = parser.parse_args()
    threadpool_limits(1)
    records = reference_records(args.reference, args.overrides)
    if args.status:
        records = {key: record for key, record in records.items() if record["status"] in args.status}
    case = closed_loop_case(str(REPO / "configs" / "flying_wing.yaml"), tuple(args.overrides), str(args.case),
                            read_content_digest(args.case / "rom.h5"))
    done = set()
    if args.out.exists():
        done = {tuple(json.loads(line)["point"]) for line in args.out.read_text().splitlines() if line}
    for key in ordered_points(records):
        if tuple(key) in done:
            continue
        started = time.perf_counter()
        result = case.run(ClosedLoopPoint(key[0], v2_m_s=key[1], M2_kNm=key[2]))
        reference = records[key]
        line = {
            "point": list(key), "status": result.status, "stable": is_stable(result),
            "reference_status": reference["status"], "reference_stable": reference["stable"],
            "same": result.status == reference["status"] and is_stable(result) == reference["stable"],
            "n_rhs": result.n_rhs, "bounds_reached": None if result.bounds_active is None else bool(
                result.bounds_active.any()), "reference_n_rhs": reference["n_rhs"],
            "final_time_s": float(result.t[-1]) if result.t.size else None,
            "reference_final_time_s": float(reference["t"][-1]) if reference["t"] else None,
            "wall_time_s": time.perf_counter() - started, "reference_wall_time_s": reference["wall_time_s"],
        }
        with args.out.open("a") as handle:
            handle.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
