"""The sweep engine: joblib backend switch, resumable per-point cache, corrupt points recomputed."""

from __future__ import annotations

import json

from tests.helpers import CONFIGS
from vfapipe.trim.sweep import point_key, run_sweep


def _square(config_path: str, overrides: list[str]) -> dict:
    value = float(overrides[0].split("=")[1])
    return {"value": value, "square": value**2}


def test_backends_give_the_same_results_and_points_resume(tmp_path):
    points = [[f"x={v}"] for v in (1.0, 2.0, 3.0)]
    config = CONFIGS / "cantilever.yaml"
    loky = run_sweep(_square, config, points, tmp_path / "a", n_jobs=2, backend="loky")
    threads = run_sweep(_square, config, points, None, n_jobs=2, backend="threading")
    assert [r["square"] for r in loky] == [r["square"] for r in threads] == [1.0, 4.0, 9.0]
    # a killed sweep: one point file lost, one corrupt -> only those two are recomputed
    files = {point_key(str(config), p): tmp_path / "a" / f"{point_key(str(config), p)}.json" for p in points}
    paths = list(files.values())
    paths[0].unlink()
    paths[1].write_text("{truncated")
    stamp = paths[2].stat().st_mtime_ns
    again = run_sweep(_square, config, points, tmp_path / "a", n_jobs=1)
    assert [r["square"] for r in again] == [1.0, 4.0, 9.0]
    assert paths[2].stat().st_mtime_ns == stamp and json.loads(paths[1].read_text())["square"] == 4.0
