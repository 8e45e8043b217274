"""Robustness of cold solves over the paper robot's configuration space.

Cold solves (constant-curvature guess, continuation if that fails) over a grid of
bending angles beta_1, beta_2 in {0, pi/4, pi/2}, with bending-plane angles phi_1,
phi_2 drawn over the circle and tip loads of 0-500 g in random directions (seeded,
so every run draws the same cases). Prints, for the frictionless model and for
the model with the problem file's friction (docs/friction.md), also with the
normal force from the rope's clamping only, the share that
converges, how many needed continuation, and the median and largest solve time.

    python scripts/bench_robustness.py [--cases-per-pair 4] [--disks 8] [--no-friction]
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np

from rodbot import DiskLoad, ForwardSolver, SolverOptions, load_problem
from rodbot.studies import configured

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def grid(problem, cases_per_pair: int) -> list[tuple[str, object]]:
    """The seeded cases: (label, problem) over beta pairs, random planes, loads and directions."""
    rng = np.random.default_rng(0)
    cases = []
    for beta_1, beta_2 in itertools.product([0.0, np.pi / 4, np.pi / 2], repeat=2):
        for _ in range(cases_per_pair):
            phi_1, phi_2 = rng.uniform(0.0, 2 * np.pi, 2)
            mass = rng.choice([0.0, 0.2, 0.5])
            direction = rng.normal(size=3)
            case = configured(problem, (beta_1, phi_1, beta_2, phi_2))
            load = DiskLoad(case.robot.disk_count - 1, mass * 9.80665 * direction / np.linalg.norm(direction))
            label = f"beta=({beta_1:.3f}, {beta_2:.3f}) phi=({phi_1:.3f}, {phi_2:.3f}) {mass} kg"
            cases.append((label, case.with_loads((load,))))
    return cases


def collocation_column(name: str, problem, cases) -> str:
    """Cold collocation solves of every case; one summary line."""
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    rows = []
    for label, case in cases:
        result = solver.solve(case)
        rows.append((result.success, result.continuation_steps > 0, result.solve_time))
        if not result.success:
            print(f"{name} failed: {label}: {result.message}")
    success = np.array([r[0] for r in rows])
    continued = np.array([r[1] for r in rows])
    times = np.array([r[2] for r in rows])
    return (f"{name:<32} {len(rows):5d}  {100 * success.mean():5.1f} %  {continued.sum():12d}  "
            f"{1e3 * np.median(times):8.0f} ms  {times.max():8.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases-per-pair", type=int, default=4)
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--no-friction", action="store_true", help="skip the column with friction")
    args = parser.parse_args()
    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}"])
    frictionless = problem.with_friction(None)
    lines = [collocation_column("collocation, frictionless", frictionless, grid(frictionless, args.cases_per_pair))]
    if not args.no_friction:
        name = f"collocation, friction {problem.friction.coefficient:g}"
        lines.append(collocation_column(name, problem, grid(problem, args.cases_per_pair)))
        rope_only = problem.with_friction(replace(problem.friction, contact_friction=False))
        lines.append(collocation_column(name + ", rope only", rope_only, grid(rope_only, args.cases_per_pair)))
    print(f"\ncold solves, paper robot with {args.disks} disks per module")
    print(f"{'method':<32} {'cases':>5}  {'success':>7}  {'continuation':>12}  {'median':>11}  {'largest':>10}")
    print("\n".join(lines))
    print("shooting: not run (it does not converge on this robot yet; docs/benchmarks.md)")


if __name__ == "__main__":
    main()
