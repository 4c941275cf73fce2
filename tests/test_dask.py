"""Sweeps on a dask.distributed cluster through joblib's backend switch (README "Sweeps on a dask cluster").

A local cluster of two worker processes listening on loopback only runs a two-point payload stability sweep of the
quick flying wing through `vfa stability --dask-scheduler ADDRESS`; the same sweep on joblib's default loky workers
is the reference. The points must run on the cluster's workers (the scheduler saw and finished them) and give the
loky results to 1e-12. Worker processes are spawned: pytest's own entry point is the `__main__` guard they need.
"""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from tests.helpers import CONFIGS
from vfapipe.cli import app

distributed = pytest.importorskip("distributed")

CONFIG = str(CONFIGS / "flying_wing_quick.yaml")
SWEEP = ["stability", "--config", CONFIG, "--sweep", "payload=0:225:225", "--json"]
runner = CliRunner()


def _sweep(out_dir, *extra: str) -> dict:
    result = runner.invoke(app, [*SWEEP, "--out", str(out_dir), *extra], catch_exceptions=False)
    assert result.exit_code == 0, result.output[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def _numbers(value, path: str = "") -> dict[str, float]:
    """Every number of a JSON value, by its path (strings and other leaves are compared as they are)."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in _numbers(item, f"{path}.{key}").items()}
    if isinstance(value, list):
        return {k: v for i, item in enumerate(value) for k, v in _numbers(item, f"{path}[{i}]").items()}
    return {path: value}


def test_a_sweep_on_a_loopback_dask_cluster_equals_the_loky_run(tmp_path):
    from vfapipe.trim.sweep import close_dask_clients

    loky = _sweep(tmp_path / "loky", "--jobs", "2")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        try:
            on_dask = _sweep(tmp_path / "dask", "--dask-scheduler", cluster.scheduler_address)
            prefixes = {name: dict(prefix.state_counts) for name, prefix in cluster.scheduler.task_prefixes.items()}
        finally:
            close_dask_clients()
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    ran = {name: counts for name, counts in prefixes.items() if "_cached_point" in name}
    assert ran and sum(counts.get("memory", 0) for counts in ran.values()) >= 2, prefixes  # both points on dask
    keys = ("points", "phugoid", "phugoid_unstable_above_payload", "phugoid_bracket")
    expected, got = _numbers({k: loky[k] for k in keys}), _numbers({k: on_dask[k] for k in keys})
    assert got.keys() == expected.keys() and len(expected) > 20
    for path, value in expected.items():
        if isinstance(value, float) and not isinstance(value, bool):
            assert math.isclose(got[path], value, rel_tol=1e-12, abs_tol=1e-12) or (
                math.isnan(value) and math.isnan(got[path])), path
        else:
            assert got[path] == value, path


def test_an_unreachable_scheduler_is_one_error_line_naming_the_option(tmp_path, monkeypatch):
    from vfapipe.trim import sweep

    monkeypatch.setattr(sweep, "DASK_CONNECT_TIMEOUT_S", 1.0)
    result = runner.invoke(app, [*SWEEP, "--out", str(tmp_path), "--dask-scheduler", "tcp://127.0.0.1:9"])
    assert result.exit_code == 2 and "--dask-scheduler" in result.stderr and "Traceback" not in result.output
