"""Figures: a solved robot (3-D and x-z views) and the tip along quasi-static paths (matplotlib)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rodbot.results.result import StaticsResult  # noqa: E402

if TYPE_CHECKING:
    from rodbot.results.path import PathResult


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


def plot_path(paths: "PathResult | dict[str, PathResult]", path: str | Path, abscissa: np.ndarray | None = None,
              xlabel: str = "step", title: str | None = None) -> None:
    """Write the tip position along one or more quasi-static paths to `path`.

    Parameters
    ----------
    paths : PathResult or dict of str to PathResult
        One path, or several by label (e.g. with and without friction).
    path : str or Path
        Output image file.
    abscissa : numpy.ndarray, optional
        Value of every step to plot against, shape (steps,) (default: the
        step number). Every path must have that many steps.
    xlabel : str
        Label of the abscissa.
    title : str, optional
        Figure title.
    """
    paths = paths if isinstance(paths, dict) else {"": paths}
    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    for label, result in paths.items():
        tips = 1e3 * result.tip_positions
        x = np.arange(tips.shape[1]) if abscissa is None else np.asarray(abscissa)[:tips.shape[1]]
        for axis, row, name in ((axes[0], 0, "x"), (axes[1], 2, "z")):
            axis.plot(x, tips[row], marker=".", label=label or None)
            axis.set_xlabel(xlabel)
            axis.set_ylabel(f"tip {name} [mm]")
            axis.grid(True, alpha=0.3)
    if any(paths):
        axes[0].legend()
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
