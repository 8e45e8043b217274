"""Robustness of cold solves over the paper robot's configuration space, per method.

Cold solves (constant-curvature guess, continuation if that fails) over a grid of
bending angles beta_1, beta_2 in {0, pi/4, pi/2}, with bending-plane angles phi_1,
phi_2 drawn over the circle and tip loads of 0-500 g in random directions (seeded,
so every run draws the same cases). For each column (one function each): the
share that converges, how many needed continuation, and the median and largest
solve time. Columns: collocation (Ipopt for cold solves) and shooting on the frictionless model, and
collocation with the problem file's friction (docs/friction.md), also with the
normal force from the rope's clamping only (the file's reading), and with the earlier default
reading (contact reaction plus the clamping of T = 0.5 N, springs folded: column "contact"), the contact reaction
alone ("contact-only") and the rope alone at T = 2 N ("rope-2N"), all at the file's mu. Columns "newton" and
"fr-newton" are "collocation" and "friction" with chord Newton first from the guess (SolverOptions.cold_newton),
compared case by case with them (largest distance between the rods' centrelines, in robot lengths); column
"fr-default" is the default with friction (SolverOptions.cold_newton = None): chord Newton bounded in iterations
and factorisations, then Ipopt on the relaxed friction law and on to the requested relaxation; compared with
"friction" likewise.
Shooting solves are cut off after --shooting-time-limit seconds (reported as failures).

    python scripts/bench_robustness.py [--cases-per-pair 4] [--disks 8] [--methods collocation friction ...]
    python scripts/bench_robustness.py --quick     # 4 disks, beta in {0, pi/2}, one case per pair
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np

from rodbot import DiskLoad, ForwardSolver, Problem, SolverOptions, load_problem
from rodbot.results.result import StaticsResult
from rodbot.studies import configured
from rodbot.tasks.shooting import ShootingOptions, ShootingSolver

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def cases(problem: Problem, betas: list[float], per_pair: int) -> list[tuple[str, Problem]]:
    """The seeded grid: (label, problem) for every (beta_1, beta_2) pair and `per_pair` draws."""
    rng = np.random.default_rng(0)
    out = []
    for beta_1, beta_2 in itertools.product(betas, repeat=2):
        for _ in range(per_pair):
            phi_1, phi_2 = rng.uniform(0.0, 2 * np.pi, 2)
            mass = rng.choice([0.0, 0.2, 0.5])
            direction = rng.normal(size=3)
            case = configured(problem, (beta_1, phi_1, beta_2, phi_2))
            load = DiskLoad(case.robot.disk_count - 1, mass * 9.80665 * direction / np.linalg.norm(direction))
            label = f"beta=({beta_1:.3f}, {beta_2:.3f}) phi=({phi_1:.3f}, {phi_2:.3f}) {mass} kg"
            out.append((label, case.with_loads((load,))))
    return out


def _collocation(friction, cold_newton: bool | None, **options: object
                 ) -> Callable[[Problem, argparse.Namespace], Callable[[Problem], StaticsResult]]:
    def column(problem: Problem, args: argparse.Namespace) -> Callable[[Problem], StaticsResult]:
        solver = ForwardSolver(problem.with_friction(friction(problem)),
                               SolverOptions(verify=False, cold_newton=cold_newton, **options))  # type: ignore[arg-type]
        return lambda case: solver.solve(case.with_friction(friction(problem)))
    column.__doc__ = f"Cold collocation solves (rodbot.tasks.forward), cold_newton={cold_newton}, {options}."
    return column


def shooting_column(problem: Problem, args: argparse.Namespace) -> Callable[[Problem], StaticsResult]:
    """Cold shooting solves (the paper's method, rodbot.tasks.shooting), frictionless."""
    solver = ShootingSolver(problem.with_friction(None), ShootingOptions(max_time=args.shooting_time_limit))
    return lambda case: solver.solve(case.with_friction(None))


COLUMNS = {
    "collocation": _collocation(lambda problem: None, cold_newton=False),
    "newton": _collocation(lambda problem: None, cold_newton=True),
    # chord Newton alone before Ipopt, without the line-search Newton between them
    "newton-chord": _collocation(lambda problem: None, cold_newton=True, cold_line_search=False),
    "friction": _collocation(lambda problem: problem.friction, cold_newton=False),
    "fr-newton": _collocation(lambda problem: problem.friction, cold_newton=True),
    # the default with friction: bounded chord Newton, then Ipopt on the relaxed friction law
    "fr-default": _collocation(lambda problem: problem.friction, cold_newton=None),
    "rope-only": _collocation(lambda problem: replace(problem.friction, contact_friction=False), cold_newton=False),
    # the earlier default reading: contact reaction plus the clamping of T = 0.5 N, springs folded
    "contact": _collocation(lambda problem: replace(problem.friction, contact_friction=True, spring_tension=0.5,
                                                    spring_anchors="folded"), cold_newton=False),
    # the extremes of the other readings of docs/friction.md at the paper's mu = 1.5: the contact
    # reaction alone, and the rope alone at the largest clamping of the study (T = 2 N)
    "contact-only": _collocation(lambda problem: replace(problem.friction, contact_friction=True, spring_tension=0.0),
                                 cold_newton=False),
    "rope-2N": _collocation(lambda problem: replace(problem.friction, contact_friction=False, spring_tension=2.0),
                            cold_newton=False),
    "shooting": shooting_column,
}


# the column each chord-Newton column is compared with, case by case
BASELINES = {"newton": "collocation", "newton-chord": "collocation", "fr-newton": "friction",
             "fr-default": "friction"}


def run_column(name: str, solve: Callable[[Problem], StaticsResult],
               grid: list[tuple[str, Problem]]) -> tuple[str, list[StaticsResult]]:
    """Solve every case cold with `solve`; the summary line of the column and its results."""
    results = []
    for label, case in grid:
        result = solve(case)
        results.append(result)
        if not result.success:
            print(f"{name} failed: {label}: {result.message[:300]}")
    success = np.array([r.success for r in results])
    continued = np.array([r.continuation_steps > 0 for r in results])
    tried = [r for r in results if "cold start" in r.message and "chord Newton" in r.message]
    fell_back = sum("Ipopt" in r.message for r in tried)
    searched = sum("Newton with a line search" in r.message and "Ipopt" not in r.message for r in tried)
    times = np.array([r.solve_time for r in results])
    newton = (f", cold chord Newton alone {len(tried) - fell_back - searched}, then the line-search Newton "
              f"{searched}, then Ipopt {fell_back}" if tried else "")
    return (f"{name:>12}: {100 * success.mean():5.1f} % converged ({continued.sum()} by continuation{newton}); "
            f"solve time median {1e3 * np.median(times):.0f} ms, largest {times.max():.1f} s"), results


def largest_distance(a: StaticsResult, b: StaticsResult) -> float:
    """Largest distance between the rods' centrelines of two results of one robot [robot lengths]."""
    length = max(float(rod.arc_length[-1]) for rod in a.rods)
    return max(float(np.abs(ra.position - rb.position).max()) for ra, rb in zip(a.rods, b.rods)) / length


def comparison(name: str, results: list[StaticsResult], baseline: list[StaticsResult]) -> str:
    """Summary of a chord-Newton column against its baseline: same successes, largest shape difference."""
    both = [(r, b) for r, b in zip(results, baseline) if r.success and b.success]
    differ = sum(r.success != b.success for r, b in zip(results, baseline))
    largest = max((largest_distance(r, b) for r, b in both), default=float("nan"))
    alone = [r.solve_time / b.solve_time for r, b in both if "did not converge" not in r.message]
    searched = [r.solve_time / b.solve_time for r, b in both if "did not converge" in r.message
                and "Ipopt" not in r.message]
    fallback = [r.solve_time / b.solve_time for r, b in both if "Ipopt" in r.message]
    ratios = ", ".join(f"{np.median(t):.2f} over {len(t)} cases {kind}" for t, kind in
                       ((alone, "by chord Newton alone"), (searched, "by the line-search Newton"),
                        (fallback, "that fell back to Ipopt")) if t)
    return (f"{name:>12} against {BASELINES[name]}: {differ} cases converge in one only; largest centreline "
            f"distance {largest:.1e} robot lengths over {len(both)} cases; solve-time ratio median {ratios}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases-per-pair", type=int, default=4)
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--methods", nargs="+", choices=list(COLUMNS), default=list(COLUMNS))
    parser.add_argument("--shooting-time-limit", type=float, default=600.0, help="seconds per shooting solve")
    parser.add_argument("--quick", action="store_true", help="4 disks, beta in {0, pi/2}, one case per pair")
    args = parser.parse_args()
    betas = [0.0, np.pi / 4, np.pi / 2]
    if args.quick:
        args.disks, args.cases_per_pair, betas = 4, 1, [0.0, np.pi / 2]
    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}"])
    grid = cases(problem, betas, args.cases_per_pair)
    friction = problem.friction
    print(f"friction columns: coefficient {friction.coefficient:g}, rope clamping {friction.clamping_force:g} N")
    columns = {name: run_column(name, COLUMNS[name](problem, args), grid) for name in args.methods}
    print(f"\n{args.disks} disks per module, {len(grid)} cold solves per method")
    print("\n".join(summary for summary, _ in columns.values()))
    for name, baseline in BASELINES.items():
        if name in columns and baseline in columns:
            print(comparison(name, columns[name][1], columns[baseline][1]))


if __name__ == "__main__":
    main()
