"""Figures of a solved robot: a 3-D view and an x-z view (matplotlib)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rodbot.results.result import StaticsResult  # noqa: E402


def _disk_outline(result: StaticsResult, disk: int, radius: float, points: int = 40) -> np.ndarray:
    angle = np.linspace(0.0, 2.0 * np.pi, points)
    circle = radius * np.vstack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    return result.disk_positions[:, disk:disk + 1] + result.disk_rotations[:, :, disk] @ circle


def plot_result(result: StaticsResult, path: str | Path, disk_radius: float = 0.018,
                title: str | None = None) -> None:
    """Write a two-panel figure (3-D and x-z projection) of `result` to `path`.

    Parameters
    ----------
    result : StaticsResult
        A solved robot.
    path : str or Path
        Output image file (format from the suffix, e.g. ``.png``).
    disk_radius : float
        Radius of the drawn disks [m].
    title : str, optional
        Figure title; by default the tip position and solver status.
    """
    figure = plt.figure(figsize=(11, 5.5))
    ax3d = figure.add_subplot(1, 2, 1, projection="3d")
    axxz = figure.add_subplot(1, 2, 2)
    for rod in result.rods:
        style = {"color": "black", "linewidth": 2.0} if rod.kind == "backbone" else {"linewidth": 0.9}
        p = 1e3 * rod.position
        ax3d.plot(p[0], p[1], p[2], **style)
        axxz.plot(p[0], p[2], **style)
    for disk in range(result.disk_positions.shape[1]):
        outline = 1e3 * _disk_outline(result, disk, disk_radius)
        ax3d.plot(outline[0], outline[1], outline[2], color="tab:gray", linewidth=0.7)
        axxz.plot(outline[0], outline[2], color="tab:gray", linewidth=0.7)
    tip = 1e3 * result.tip_position
    axxz.plot(tip[0], tip[2], "o", color="tab:red")
    ax3d.set_xlabel("x [mm]")
    ax3d.set_ylabel("y [mm]")
    ax3d.set_zlabel("z [mm]")
    extent = 1e3 * np.abs(result.disk_positions).max() + 1e3 * disk_radius
    ax3d.set_xlim(-extent / 2, extent / 2)
    ax3d.set_ylim(-extent / 2, extent / 2)
    ax3d.set_zlim(0, extent)
    axxz.set_xlabel("x [mm]")
    axxz.set_ylabel("z [mm]")
    axxz.set_aspect("equal")
    axxz.grid(True, linewidth=0.3)
    status = "converged" if result.success else "NOT CONVERGED"
    figure.suptitle(title or f"tip [{tip[0]:.1f}, {tip[1]:.1f}, {tip[2]:.1f}] mm ({status}, {result.method})")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
