"""Reproduce the paper's studies on its robot: workspace (Fig. 4), in-plane shapes (Fig. 6),
configurations under loads (Figs. 7-9). Figures go to --out; tables are printed.

    python scripts/paper_studies.py shapes [--grid 5]
    python scripts/paper_studies.py configurations
    python scripts/paper_studies.py workspace [--grid 4]

The robot and its gravity come from problems/paper_robot.toml (gravity along +x); the
workspace is computed without gravity or loads.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rodbot import ForwardSolver, SolverOptions, load_problem  # noqa: E402
from rodbot.studies import configurations_under_loads, in_plane_deflection, workspace  # noqa: E402

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def shapes(solver: ForwardSolver, grid: int, out: Path) -> None:
    betas = np.linspace(0.0, np.pi / 4, grid)
    deflections = in_plane_deflection(solver, betas)
    figure, axes = plt.subplots(1, 4, figsize=(15, 3.8), sharey=True)
    limit = np.nanmax([np.nanmax(np.abs(d)) for d in deflections.values()]) * 1e3
    print("tip deflection along x [mm] under 100 g, rows beta_1, columns beta_2 =",
          np.round(np.degrees(betas), 1), "deg")
    for ax, (name, deflection) in zip(axes, deflections.items()):
        print(f"{name}: mean {1e3 * np.nanmean(deflection):.2f} mm\n{np.round(1e3 * deflection, 2)}")
        image = ax.imshow(1e3 * deflection, origin="lower", vmin=0, vmax=limit, cmap="viridis",
                          extent=[0, 45, 0, 45])
        ax.set_title(f"{name}: mean {1e3 * np.nanmean(deflection):.1f} mm")
        ax.set_xlabel("beta_2 [deg]")
    axes[0].set_ylabel("beta_1 [deg]")
    figure.colorbar(image, ax=axes, label="tip deflection along x [mm]")
    figure.savefig(out / "in_plane_shapes.png", dpi=120)
    print(f"figure: {out / 'in_plane_shapes.png'}")


def configurations(solver: ForwardSolver, out: Path) -> None:
    results = configurations_under_loads(solver)
    figure, axes = plt.subplots(1, 6, figsize=(18, 4.5), sharey=True)
    for ax, (name, series) in zip(axes, results.items()):
        for mass, result in series:
            backbone = 1e3 * result.rod("backbone").position
            ax.plot(backbone[0], backbone[2], label=f"{1e3 * mass:+.0f} g" + ("" if result.success else " FAILED"))
            print(f"{name} {1e3 * mass:+5.0f} g: tip [mm] {np.round(1e3 * result.tip_position, 2)} "
                  f"({'ok' if result.success else 'FAILED'})")
        ax.set_title(name)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("z [mm]")
    figure.tight_layout()
    figure.savefig(out / "configurations.png", dpi=120)
    print(f"figure: {out / 'configurations.png'}")


def reachable(solver: ForwardSolver, grid: int, out: Path) -> None:
    free = ForwardSolver(replace(solver.problem, gravity=np.zeros(3), loads=()), solver.options)
    tips = workspace(free, np.linspace(0.0, np.pi / 2, grid), np.linspace(0.0, 2 * np.pi, 2 * grid, endpoint=False))
    figure = plt.figure(figsize=(7, 6))
    ax = figure.add_subplot(projection="3d")
    ax.scatter(*(1e3 * tips), s=2, c=tips[2], cmap="viridis")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    figure.savefig(out / "workspace.png", dpi=120)
    print(f"{tips.shape[1]} tip positions; z from {1e3 * tips[2].min():.1f} to {1e3 * tips[2].max():.1f} mm; "
          f"figure: {out / 'workspace.png'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("study", choices=("shapes", "configurations", "workspace"))
    parser.add_argument("--grid", type=int, default=5, help="grid points per angle")
    parser.add_argument("--out", type=Path, default=Path("out"), help="folder for the figures")
    parser.add_argument("--frictionless", action="store_true",
                        help="turn the file's friction off (docs/studies.md records both)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    overrides = ["friction.enabled=false"] if args.frictionless else []
    solver = ForwardSolver(load_problem(PROBLEM, overrides), SolverOptions(verify=False))
    {"shapes": lambda: shapes(solver, args.grid, args.out),
     "configurations": lambda: configurations(solver, args.out),
     "workspace": lambda: reachable(solver, args.grid, args.out)}[args.study]()


if __name__ == "__main__":
    main()
