"""In-NLP IK times on bench_ik.py's reachable targets, to compare casadi (Ipopt, MUMPS) versions.

The targets are ``scripts/bench_ik.py``'s reachable ones (seed 1: tips of forward solves of
random configurations of the paper's robot, 8 disks per module, frictionless), each IK started
cold from the file's actuation with the default strokes. Run it with each casadi version
installed in its own environment and compare the rows; the version and its Ipopt and MUMPS are
printed first (what it showed for casadi 3.7.2 and 3.8.2: docs/optimisation.md, "casadi 3.8").

    python scripts/ik_casadi_versions.py                 # targets 19, 25, 27
    python scripts/ik_casadi_versions.py 0 1 2 ...       # others (0 to 49)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import casadi
import numpy as np

from rodbot import configuration_to_rod_lengths, load_problem
from rodbot.tasks.inverse import IKTarget, InverseSolver

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def ipopt_versions() -> str:
    """The Ipopt and MUMPS versions of the installed casadi (from one tiny solve's output)."""
    import contextlib
    import io

    x = casadi.SX.sym("x")
    solver = casadi.nlpsol("probe", "ipopt", {"x": x, "f": x**2}, {"ipopt": {"print_level": 5, "max_iter": 1}})
    output = io.StringIO()
    with contextlib.redirect_stdout(output):  # casadi writes Ipopt's output to Python's stdout
        solver(x0=1.0)
    line = next((text for text in output.getvalue().splitlines() if text.startswith("This is Ipopt")), "")
    return line.strip().removeprefix("This is ").rstrip(".")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("targets", nargs="*", type=int, default=[19, 25, 27], help="indices 0 to 49")
    args = parser.parse_args()
    if any(not 0 <= i < 50 for i in args.targets):
        parser.error("targets: indices 0 to 49")
    print(f"casadi {casadi.__version__}: {ipopt_versions()}")
    problem = load_problem(PROBLEM, ["modules[0].disks=8", "modules[1].disks=8", "friction.enabled=false"])
    solver = InverseSolver(problem, method="nlp")
    bounds = solver.default_bounds()
    rng = np.random.default_rng(1)  # bench_ik.py's seed and order of draws
    configurations = [np.column_stack([rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)]) for _ in range(50)]
    print(f"{'target':>6} {'configuration [rad]':>36} {'reached':>8} {'s':>7}  message")
    for i in args.targets:
        lengths = configuration_to_rod_lengths(problem.robot, configurations[i])
        tip = solver.forward.solve(problem.with_rod_lengths(lengths)).tip_position
        start = time.perf_counter()
        result = solver.solve(IKTarget(tip), bounds, method="nlp")
        print(f"{i:>6} {np.array2string(configurations[i].ravel(), precision=4):>36} {str(result.reached):>8} "
              f"{time.perf_counter() - start:7.1f}  {result.message[:120]}", flush=True)


if __name__ == "__main__":
    main()
