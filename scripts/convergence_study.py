"""Convergence study of the collocation on the paper's robot (docs/model.md).

Tip and disk position error against a much finer discretisation, for several
collocation degrees and element densities, with NLP size and solve time.

    python scripts/convergence_study.py [--configuration Conf2] [--disks 8]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from rodbot import Discretization, ForwardSolver, SolverOptions, load_problem

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"
CONFIGURATIONS = {"Conf1": "[[0.5235987755982988, 3.141592653589793], [0.5235987755982988, 3.141592653589793]]",
                  "Conf2": "[[0.6283185307179586, 3.141592653589793], [0.7853981633974483, 0.0]]"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--configuration", default="Conf2", choices=sorted(CONFIGURATIONS))
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--friction", action="store_true",
                        help="keep the file's friction (default off: the study isolates the discretisation "
                             "error from the friction law's relaxation)")
    args = parser.parse_args()
    overrides = [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}",
                 f"actuation.configuration={CONFIGURATIONS[args.configuration]}"]
    problem = load_problem(PROBLEM, overrides + ([] if args.friction else ["friction.enabled=false"]))
    length = problem.robot.length
    reference = ForwardSolver(replace(problem, discretization=Discretization(6, 64)),
                              SolverOptions(verify=False)).solve()
    assert reference.success
    print(f"{args.configuration}, {args.disks} disks per module, gravity +x, 100 g tip weight; "
          f"reference: degree 6, 64 elements per length")
    print(f"{'degree':>6} {'el/len':>6} {'vars':>6} {'tip err / L':>12} {'disk err / L':>13} "
          f"{'reinteg. / L':>13} {'solve ms':>9}")
    for degree in (2, 3, 4, 5):
        for elements in (8, 16, 32):
            solver = ForwardSolver(replace(problem, discretization=Discretization(degree, elements)))
            result = solver.solve()
            tip = np.linalg.norm(result.tip_position - reference.tip_position) / length
            disks = np.max(np.linalg.norm(result.disk_positions - reference.disk_positions, axis=0)) / length
            print(f"{degree:>6} {elements:>6} {solver.nlp.variable_count:>6} {tip:>12.2e} {disks:>13.2e} "
                  f"{result.verification_deviation / length:>13.2e} {1e3 * result.solve_time:>9.1f}")


if __name__ == "__main__":
    main()
