"""Load capacity of the paper's in-plane shapes S1, S2, C1 and C2 (Table 3) as maps over beta_1, beta_2.

phi = 0; beta_1 and beta_2 over [0, pi/4] on a grid; for every shape and
configuration the largest hanging tip mass (along gravity, +x) before the
first criterion fails: the tip deflection from the unloaded pose above
``--deflection`` (the measure of the paper's Fig. 6), the NiTi strain above
``--strain`` (every rod), or loss of stability. Prints one table per shape
(capacity in grams, and the limiting criterion), the medians per shape, the
time per configuration, and writes a figure of the maps.

With ``--best``, the best-configuration demo instead: for a few tip positions
(the tips of a C1, an S1 and an out-of-plane configuration), the one-parameter
family of configurations that reach it (traced by continuation from the
configuration [0.3, 0.1, 0.3, -0.1] rad, :mod:`rodbot.tasks.best_configuration`),
each member's capacity under the same criteria and its tip compliance along
gravity, and the member with the largest capacity, refined between its
traced neighbours to the maximum along the family; a figure of capacity
along each family.

    python scripts/load_capacity.py [--disks 4] [--grid 5] [--deflection 0.01] [--strain 0.02]
                                    [--figure docs/figures/capacity_maps.png]
    python scripts/load_capacity.py --best [--step 0.15] [--members 15] [--within M [--trials N]]
                                    [--targets C1,S1,out] [--figure docs/figures/best_configuration.png]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from rodbot import load_problem
from rodbot.description.problem import Problem
from rodbot.studies import IN_PLANE_SHAPES, configured
from rodbot.tasks.best_configuration import BestConfigurationSolver
from rodbot.tasks.capacity import CapacityCriteria, CapacitySolver
from rodbot.tasks.optimise import OptimiserOptions

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"
LETTER = {"deflection": "d", "stress": "s", "force": "f", "stability": "b", "none": "-"}
# the demo's targets: the tips of these configurations [beta_1, phi_1, beta_2, phi_2] (no added load)
BEST_TARGETS = {"C1 (pi/8, pi/8)": (np.pi / 8, 0.0, np.pi / 8, 0.0),
                "S1 (pi/4, pi/8)": (np.pi / 4, 0.0, np.pi / 8, np.pi),
                "out of plane": (np.pi / 6, np.pi / 3, np.pi / 8, -np.pi / 4)}
# where the demo's family search starts
BEST_START = (0.3, 0.1, 0.3, -0.1)


def best_configurations(problem: Problem, criteria: CapacityCriteria, step: float, members: int,
                        figure: str | None, within: float | None = None, trials: int = 100,
                        targets: list[str] | None = None) -> None:
    """The best-configuration demo: the family reaching each of BEST_TARGETS (or those whose names start
    with one of `targets`), rated, and its winner; with `within` [m], then the largest capacity with the
    tip anywhere in a box of that half-width around the target (at most `trials` trial configurations)."""
    start = time.perf_counter()
    solver = BestConfigurationSolver(configured(problem, BEST_START))
    print(f"{problem.robot.disk_count} disks, degree {problem.discretization.degree}, "
          f"{problem.discretization.elements_per_length} elements per length; build {time.perf_counter() - start:.1f} s "
          "(forward NLP, and one optimisation NLP with the configuration and the load as unknowns)")
    results = {}
    for name, quadruple in BEST_TARGETS.items():
        if targets and not any(name.startswith(prefix) for prefix in targets):
            continue
        target = solver.forward.solve(configured(problem, quadruple)).tip_position
        result = solver.solve(target, criteria, "capacity", step, members, configured(problem, BEST_START),
                              within=within, trials=trials)
        results[name] = result
        print(f"\n{name}: target = tip of [{', '.join(f'{v:.4f}' for v in quadruple)}] rad; "
              f"{result.solve_time:.0f} s")
        print(result.summary())
        if result.success:
            capacities = result.capacities
            assert result.capacity is not None  # a success has the winner's capacity
            print(f"capacity along the family: {1e3 * np.nanmin(capacities) / 9.80665:.1f} to "
                  f"{1e3 * np.nanmax(capacities) / 9.80665:.1f} g (hanging); winner "
                  f"[{', '.join(f'{v:.4f}' for v in result.configuration.ravel())}] rad, "
                  f"{1e3 * result.capacity.capacity / 9.80665:.2f} g"
                  + (f" (the region's best: the tip {1e3 * np.abs(result.region_tip - target).max():.2f} mm off "
                     "the target along an axis)" if result.region_tip is not None else ""))
    if figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        axes_figure, axes = plt.subplots(1, len(results), figsize=(4.6 * len(results), 3.4), constrained_layout=True)
        for axis, (name, result) in zip(np.atleast_1d(axes), results.items()):
            if result.arc.size:
                grams = 1e3 * result.capacities / 9.80665
                axis.plot(result.arc, grams, "o-", ms=3)
                if result.success:
                    axis.plot(result.arc[result.best], grams[result.best], "r*", ms=12, label="best member")
                    if result.refined_configuration is not None:
                        axis.plot(result.refined_arc, 1e3 * result.refined_load / 9.80665, "kx", ms=9,
                                  label="refined")
                    if result.region_configuration is not None and result.capacity is not None:
                        axis.axhline(1e3 * result.capacity.capacity / 9.80665, color="g", ls="--",
                                     label=f"best within {1e3 * result.within:g} mm")
                    axis.legend()
            axis.set_title(name)
            axis.set_xlabel("arc along the family [rad]")
            axis.set_ylabel("hanging tip mass capacity [g]")
        axes_figure.savefig(figure, dpi=120)
        print(f"figure written to {figure}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--disks", type=int, default=4)
    parser.add_argument("--grid", type=int, default=5)
    parser.add_argument("--deflection", type=float, default=0.01, help="deflection limit [m]")
    parser.add_argument("--strain", type=float, default=0.02, help="allowable strain of the NiTi rods [-]")
    parser.add_argument("--no-stability", action="store_true")
    parser.add_argument("--figure", default=None)
    parser.add_argument("--best", action="store_true", help="the best-configuration demo instead of the maps")
    parser.add_argument("--elements", type=int, default=None, help="discretization.elements_per_length")
    parser.add_argument("--degree", type=int, default=None, help="discretization.degree")
    parser.add_argument("--step", type=float, default=0.15, help="--best: step along each family [rad]")
    parser.add_argument("--members", type=int, default=15, help="--best: largest number of members per family")
    parser.add_argument("--within", type=float, default=None,
                        help="--best: then the largest capacity with the tip within this half-width [m] of the target")
    parser.add_argument("--trials", type=int, default=100, help="--best --within: the region search's budget")
    parser.add_argument("--targets", default=None, help="--best: comma-separated name prefixes (C1, S1, out)")
    args = parser.parse_args()
    overrides = [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}", "friction.enabled=false",
                 f"materials.niti.allowable_strain={args.strain!r}"]
    overrides += [f"discretization.{key}={value}" for key, value in (("elements_per_length", args.elements),
                                                                   ("degree", args.degree)) if value is not None]
    problem = load_problem(PROBLEM, overrides)
    if args.best:
        criteria = CapacityCriteria(deflection=args.deflection, stress=True, stability=not args.no_stability)
        best_configurations(problem, criteria, args.step, args.members, args.figure, args.within, args.trials,
                            args.targets.split(",") if args.targets else None)
        return
    betas = np.linspace(0.0, np.pi / 4, args.grid)
    start = time.perf_counter()
    solver = CapacitySolver(configured(problem, (0.0, 0.0, 0.0, 0.0)),
                            options=OptimiserOptions(check_stability=False))
    print(f"{args.disks} disks per module; build {time.perf_counter() - start:.1f} s; criteria: deflection "
          f"<= {1e3 * args.deflection:g} mm, strain <= {args.strain:g}, stability {not args.no_stability}")
    criteria = CapacityCriteria(deflection=args.deflection, stress=True, stability=not args.no_stability)
    maps: dict[str, np.ndarray] = {}
    times = []
    for name, (offset_1, offset_2) in IN_PLANE_SHAPES.items():
        capacity = np.full((betas.size, betas.size), np.nan)
        limits = np.full((betas.size, betas.size), "?", dtype=object)
        for i, beta_1 in enumerate(betas):
            for j, beta_2 in enumerate(betas):
                result = solver.solve(criteria, configured(problem, (beta_1, offset_1, beta_2, offset_2)))
                times.append(result.solve_time)
                if result.success:
                    capacity[i, j] = 1e3 * result.capacity_mass
                    limits[i, j] = LETTER[result.criterion]
        maps[name] = capacity
        print(f"\n{name}: hanging tip mass capacity [g] (criterion: d deflection, s strain, b stability); "
              f"rows beta_1, columns beta_2 = {np.round(np.degrees(betas), 1)} deg")
        for i in range(betas.size):
            print("  " + "  ".join(f"{capacity[i, j]:8.1f} {limits[i, j]}" for j in range(betas.size)))
    print("\n| shape | median capacity [g] | smallest [g] | largest [g] |")
    print("|---|---|---|---|")
    for name, capacity in maps.items():
        print(f"| {name} | {np.nanmedian(capacity):.1f} | {np.nanmin(capacity):.1f} | {np.nanmax(capacity):.1f} |")
    c_shapes = np.concatenate([maps["C1"].ravel(), maps["C2"].ravel()])
    s_shapes = np.concatenate([maps["S1"].ravel(), maps["S2"].ravel()])
    share = float(np.mean(np.nanmedian(c_shapes) > s_shapes))
    print(f"\nmedian time per configuration: {1e3 * np.median(times):.0f} ms (worst {1e3 * max(times):.0f} ms)")
    print(f"median capacity C1, C2: {np.nanmedian(c_shapes):.1f} g; S1, S2: {np.nanmedian(s_shapes):.1f} g; "
          f"S configurations below the C median: {100 * share:.0f} %")
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        figure, axes = plt.subplots(1, 4, figsize=(14, 3.4), constrained_layout=True)
        top = max(np.nanmax(m) for m in maps.values())
        for axis, (name, capacity) in zip(axes, maps.items()):
            image = axis.imshow(capacity, origin="lower", vmin=0, vmax=top, cmap="viridis",
                                extent=[0, 45, 0, 45], aspect="equal")
            axis.set_title(name)
            axis.set_xlabel("beta_2 [deg]")
            axis.set_ylabel("beta_1 [deg]")
        figure.colorbar(image, ax=axes, label="hanging tip mass capacity [g]")
        figure.savefig(args.figure, dpi=120)
        print(f"figure written to {args.figure}")


if __name__ == "__main__":
    main()
