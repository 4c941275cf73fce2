"""Trajectory-tracking figures of seed Figs. 13–16 from ``closed_loop/tracking.h5`` (plotting only: every
number comes from the artefact written by `vfa track`).

* :func:`plot_tracking_circles` — Fig. 13: circles per radius (rows) and controller (columns), reference red,
  actual blue;
* :func:`plot_tracking_square` — Fig. 14: the square per controller;
* :func:`plot_first_turn` — Fig. 15: first turn of the square, trajectories of all controllers and commanded vs
  actual turn rate;
* :func:`plot_first_turn_inputs` — Fig. 16: the six inputs during the first turn.

Each returns the written path, or None when the artefact holds no run of that trajectory.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vfapipe.campaigns.tracking import make_path  # noqa: E402
from vfapipe.io.artefacts import Artefact  # noqa: E402

CONTROLLER_COLOURS = {"nonlinear": "tab:blue", "linear": "tab:orange", "6dof": "tab:green"}
FIRST_TURN_MARGIN_S = (10.0, 60.0)  # window around the first commanded turn [s before, s after]
TURN_THRESHOLD = 1e-3  # rad/s: the first |omega_T| above it starts the first turn


def _runs(tracking: Artefact, trajectory: str) -> list[tuple[int, dict]]:
    return [(k, run) for k, run in enumerate(tracking.attrs["runs"]) if run["trajectory"] == trajectory]


def _reference_xy(run: dict, n: int = 400) -> np.ndarray:
    size = run.get("radius_m", run.get("side_m"))
    path = make_path(run["trajectory"], float(size))
    return np.array([path.point_at(s)[:2] for s in np.linspace(0.0, path.length, n)])


def _finite(values: np.ndarray) -> np.ndarray:
    return values[np.all(np.isfinite(values.reshape(values.shape[0], -1)), axis=1)]


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _plan(ax, tracking: Artefact, k: int, run: dict) -> None:
    reference = _reference_xy(run)
    ax.plot(reference[:, 0], reference[:, 1], "r-", lw=1.0, label="reference")
    xy = _finite(tracking["positions"][k])[:, :2]
    ax.plot(xy[:, 0], xy[:, 1], "b-", lw=1.0, label="actual")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    error = run["max_error_m"]
    ax.set_title(f"{run['controller']}: {run['status']}" + ("" if error is None else f", max {error:.0f} m"),
                 fontsize=8)


def plot_tracking_circles(tracking: Artefact, path: Path) -> Path | None:
    """Seed Fig. 13: plan view x–y [m] of every circle run, rows = radii (descending), columns = controllers."""
    runs = _runs(tracking, "circle")
    if not runs:
        return None
    radii = sorted({run["radius_m"] for _, run in runs}, reverse=True)
    controllers = list(dict.fromkeys(run["controller"] for _, run in runs))
    fig, axes = plt.subplots(len(radii), len(controllers), figsize=(3.0 * len(controllers), 2.8 * len(radii)),
                             squeeze=False)
    for k, run in runs:
        ax = axes[radii.index(run["radius_m"]), controllers.index(run["controller"])]
        _plan(ax, tracking, k, run)
        ax.set_ylabel(f"R = {run['radius_m']:g} m\ny [m]", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("x [m]")
    return _save(fig, path)


def plot_tracking_square(tracking: Artefact, path: Path) -> Path | None:
    """Seed Fig. 14: plan view x–y [m] of the square runs, one panel per controller."""
    runs = _runs(tracking, "square")
    if not runs:
        return None
    fig, axes = plt.subplots(1, len(runs), figsize=(4.0 * len(runs), 4.0), squeeze=False)
    for ax, (k, run) in zip(axes[0], runs, strict=True):
        _plan(ax, tracking, k, run)
        ax.set_xlabel("x [m]")
    axes[0, 0].set_ylabel("y [m]")
    axes[0, 0].legend(fontsize=7)
    return _save(fig, path)


def first_turn_window(tracking: Artefact, k: int) -> np.ndarray:
    """Boolean mask (T,) of the first-turn window of run k (from the first |ω_T| > TURN_THRESHOLD)."""
    t, omega = tracking["t"], tracking["omega_cmd"][k]
    turning = np.flatnonzero(np.abs(np.nan_to_num(omega)) > TURN_THRESHOLD)
    start = t[turning[0]] if turning.size else 0.0
    slack = 1e-6 * max(float(t[-1]) if t.size else 1.0, 1.0)  # sample times are k dt: compare with round-off slack
    inside = (t >= start - FIRST_TURN_MARGIN_S[0] - slack) & (t <= start + FIRST_TURN_MARGIN_S[1] + slack)
    return inside & np.isfinite(omega)


def plot_first_turn(tracking: Artefact, path: Path) -> Path | None:
    """Seed Fig. 15: first turn of the square — trajectories of all controllers (reference red) and the commanded
    (dashed) and actual (solid) turn rates [rad/s] vs time."""
    runs = _runs(tracking, "square")
    if not runs:
        return None
    fig, (plan, rate) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    reference = _reference_xy(runs[0][1], 2000)
    t = tracking["t"]
    windows = [first_turn_window(tracking, k) for k, _ in runs]
    xy_all = np.concatenate([tracking["positions"][k][w][:, :2] for (k, _), w in zip(runs, windows, strict=True)])
    if xy_all.size:
        low, high = xy_all.min(axis=0) - 50.0, xy_all.max(axis=0) + 50.0
        near = np.all((reference >= low) & (reference <= high), axis=1)
        plan.plot(reference[near, 0], reference[near, 1], "r.", ms=1.5, label="reference")
    for (k, run), window in zip(runs, windows, strict=True):
        colour = CONTROLLER_COLOURS.get(run["controller"])
        xy = tracking["positions"][k][window]
        plan.plot(xy[:, 0], xy[:, 1], color=colour, label=run["controller"])
        rate.plot(t[window], tracking["yaw_rate"][k][window], color=colour, label=f"{run['controller']} actual")
        rate.plot(t[window], tracking["omega_cmd"][k][window], "--", color=colour, label=f"{run['controller']} command")
    plan.set_aspect("equal", adjustable="datalim")
    plan.set_xlabel("x [m]")
    plan.set_ylabel("y [m]")
    plan.legend(fontsize=7)
    rate.set_xlabel("t [s]")
    rate.set_ylabel("turn rate [rad/s]")
    rate.legend(fontsize=6)
    for ax in (plan, rate):
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_first_turn_inputs(tracking: Artefact, path: Path) -> Path | None:
    """Seed Fig. 16: the six inputs (Table 2, increments w.r.t. level trim; flaps in deg, thrust in N per engine)
    during the first turn of the square, all controllers."""
    runs = _runs(tracking, "square")
    if not runs:
        return None
    names = list(tracking.attrs["input_names"])
    fig, axes = plt.subplots(3, 2, figsize=(9.0, 7.0), sharex=True)
    t = tracking["t"]
    for k, run in runs:
        window = first_turn_window(tracking, k)
        inputs = tracking["inputs"][k][window]
        for j, (ax, name) in enumerate(zip(axes.T.ravel(), names, strict=False)):
            scale = 1.0 if name.startswith("F_") else np.degrees(1.0)
            ax.plot(t[window], scale * inputs[:, j], color=CONTROLLER_COLOURS.get(run["controller"]),
                    label=run["controller"])
    for ax, name in zip(axes.T.ravel(), names, strict=False):
        ax.set_ylabel(f"{name} [{'N' if name.startswith('F_') else 'deg'}]")
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    return _save(fig, path)
