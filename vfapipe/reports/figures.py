"""Figures from stage artefacts (matplotlib, Agg backend; PNG files)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vfapipe.io.artefacts import Artefact  # noqa: E402


def plot_frequencies(modes: Artefact, path: Path) -> Path:
    """Natural frequencies of the kept elastic modes (rad/s, log scale)."""
    omega = modes["omega"]
    n_rigid = int(modes.attrs["n_rigid"])
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    ax.semilogy(np.arange(n_rigid + 1, omega.size + 1), omega[n_rigid:], "o", ms=3)
    ax.set_xlabel("mode number")
    ax.set_ylabel("natural frequency [rad/s]")
    ax.set_title("Elastic natural frequencies")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_mode_shapes(modes: Artefact, path: Path, n_shapes: int = 6, scale: float = 0.15) -> Path:
    """First elastic mode shapes: undeformed (grey) and scaled displacement (front view x–z and plan x–y)."""
    xyz = modes["mesh/node_xyz"]
    parent, child = modes["mesh/parent"], modes["mesh/child"]
    shapes = modes["mode_shapes"]
    omega = modes["omega"]
    n_rigid = int(modes.attrs["n_rigid"])
    span = np.ptp(xyz, axis=0).max()
    picks = range(n_rigid, min(n_rigid + n_shapes, omega.size))
    fig, axes = plt.subplots(len(picks), 2, figsize=(9, 1.6 * len(picks)), squeeze=False)
    for row, k in zip(axes, picks, strict=False):
        u = shapes[k][:, :3]
        u = u * scale * span / max(np.abs(u).max(), 1e-300)
        for ax, (i, j, label) in zip(row, ((0, 2, "z"), (0, 1, "y")), strict=True):
            for e in range(parent.size):
                p, c = parent[e], child[e]
                ax.plot(xyz[[p, c], i], xyz[[p, c], j], color="0.8", lw=1)
                ax.plot(xyz[[p, c], i] + u[[p, c], i], xyz[[p, c], j] + u[[p, c], j], color="C0", lw=1.3)
            ax.set_ylabel(f"{label} [m]")
            ax.set_aspect("auto")
        row[0].set_title(f"mode {k + 1}: {omega[k]:.3f} rad/s", fontsize=9, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel("x [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
