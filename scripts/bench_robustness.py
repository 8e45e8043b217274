"""Robustness of cold solves over the paper robot's configuration space.

Cold solves (constant-curvature guess, continuation if that fails) over a grid of
bending angles beta_1, beta_2 in {0, pi/4, pi/2}, with bending-plane angles phi_1,
phi_2 drawn over the circle and tip loads of 0-500 g in random directions (seeded,
so every run draws the same cases). Prints the share that converges, how many
needed continuation, and the median and largest solve time.

    python scripts/bench_robustness.py [--cases-per-pair 4] [--disks 8]
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from rodbot import DiskLoad, ForwardSolver, SolverOptions, load_problem
from rodbot.studies import configured

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases-per-pair", type=int, default=4)
    parser.add_argument("--disks", type=int, default=8)
    args = parser.parse_args()
    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}"])
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    rng = np.random.default_rng(0)
    rows = []
    for beta_1, beta_2 in itertools.product([0.0, np.pi / 4, np.pi / 2], repeat=2):
        for _ in range(args.cases_per_pair):
            phi_1, phi_2 = rng.uniform(0.0, 2 * np.pi, 2)
            mass = rng.choice([0.0, 0.2, 0.5])
            direction = rng.normal(size=3)
            case = configured(problem, (beta_1, phi_1, beta_2, phi_2))
            load = DiskLoad(case.robot.disk_count - 1, mass * 9.80665 * direction / np.linalg.norm(direction))
            result = solver.solve(case.with_loads((load,)))
            rows.append((result.success, result.continuation_steps > 0, result.solve_time))
            if not result.success:
                print(f"failed: beta=({beta_1:.3f}, {beta_2:.3f}) phi=({phi_1:.3f}, {phi_2:.3f}) {mass} kg: "
                      f"{result.message}")
    success = np.array([r[0] for r in rows])
    continued = np.array([r[1] for r in rows])
    times = np.array([r[2] for r in rows])
    print(f"collocation, {args.disks} disks per module, {len(rows)} cold solves: "
          f"{100 * success.mean():.0f} % converged ({continued.sum()} by continuation); "
          f"solve time median {1e3 * np.median(times):.0f} ms, largest {times.max():.1f} s")
    print("shooting: not run (it does not converge on this robot yet; docs/benchmarks.md)")


if __name__ == "__main__":
    main()
