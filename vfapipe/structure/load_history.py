"""Time-varying point loads (issue 9, item 7): F(t) = f(t) F for the dynamic stages (seed eq. (10) loads).

``loads[i].history`` (:class:`~vfapipe.config.schema.LoadHistoryConfig`) gives f(t): constant, step, ramp,
1-cos pulse or a linearly interpolated table.  Static stages use the loads at full value; `vfa vibrate` applies
the time-varying ones through the ``external`` term of the structural right-hand side.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from vfapipe.config.schema import LoadHistoryConfig, ModelConfig
from vfapipe.structure.dynamics import PointLoads
from vfapipe.structure.mesh import BeamMesh


def history_factor(history: LoadHistoryConfig | None, t: float) -> float:
    """f(t) of one load history (None: constant 1)."""
    if history is None or history.kind == "constant":
        return 1.0
    tau = t - history.start_s
    if history.kind == "step":
        return 1.0 if tau >= 0.0 else 0.0
    if history.kind == "ramp":
        return float(np.clip(tau / history.duration_s, 0.0, 1.0))
    if history.kind == "one_minus_cos":
        inside = 0.0 <= tau <= history.duration_s
        return float(0.5 * (1.0 - np.cos(2.0 * np.pi * tau / history.duration_s))) if inside else 0.0
    if history.kind == "table":
        return float(np.interp(t, history.times_s, history.factors))
    raise ValueError(f"unknown load history '{history.kind}'")


def _active(cfg: ModelConfig):
    return [ld for ld in cfg.loads if any(ld.force_N) or any(ld.moment_Nm)]


def _loads(selected: Sequence, mesh: BeamMesh) -> PointLoads:
    if not selected:
        return PointLoads.empty()
    return PointLoads(
        node=np.array([mesh.node_names[ld.node] for ld in selected], int),
        force=np.array([ld.force_N for ld in selected], float),
        moment=np.array([ld.moment_Nm for ld in selected], float),
        follower=np.array([ld.kind == "follower" for ld in selected], bool),
    )


def has_time_histories(cfg: ModelConfig) -> bool:
    return any(ld.history is not None and ld.history.kind != "constant" for ld in _active(cfg))


def split_point_loads(
    cfg: ModelConfig, mesh: BeamMesh
) -> tuple[PointLoads, PointLoads, Callable[[float], np.ndarray]]:
    """(constant loads, time-varying loads, t -> factors (L_t,)) of the configured point loads."""
    active = _active(cfg)
    varying = [ld for ld in active if ld.history is not None and ld.history.kind != "constant"]
    constant = [ld for ld in active if ld not in varying]
    histories = [ld.history for ld in varying]

    def factors(t: float) -> np.ndarray:
        return np.array([history_factor(h, t) for h in histories])

    return _loads(constant, mesh), _loads(varying, mesh), factors


def scaled_each(loads: PointLoads, factors: np.ndarray) -> PointLoads:
    """Loads with force and moment of load l scaled by factors[l]."""
    f = np.asarray(factors, float)[:, None]
    return PointLoads(loads.node, f * loads.force, f * loads.moment, loads.follower)
