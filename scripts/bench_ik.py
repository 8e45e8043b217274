"""Benchmark of inverse kinematics on the paper's robot against warm forward solves.

Cold IK to a reachable target, then warm IK along a short straight-line tip
trajectory (each point warm-started from the previous), and, as the baseline in
the same process, warm forward solves along the rod lengths IK found. Medians.

    python scripts/bench_ik.py [--disks 8] [--points 10]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rodbot import load_problem
from rodbot.tasks.inverse import IKTarget, InverseSolver

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--points", type=int, default=10)
    args = parser.parse_args()
    # frictionless: with friction the statics depend on the path, and IK targets are poses, not paths
    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}",
                                     "friction.enabled=false"])
    solver = InverseSolver(problem)
    start = solver.forward.solve(problem)
    known = solver.forward.solve(problem.with_rod_lengths(problem.rod_lengths + 1e-3 * np.array([1, -1, 0, 1, 0, -1])))
    cold = solver.solve(IKTarget(known.tip_position))
    print(f"{args.disks} disks per module; build {solver.build_time:.2f} s; cold IK {1e3 * cold.solve_time:.0f} ms, "
          f"{cold.iterations} iterations, reached {cold.reached}")
    previous, ik_times, forward_times, reached = cold, [], [], []
    for k in range(1, args.points + 1):
        target = known.tip_position + np.array([1e-3 * k, 0.5e-3 * k, 0.0])
        previous = solver.solve(IKTarget(target), warm_start=previous)
        ik_times.append(previous.solve_time)
        reached.append(previous.reached)
    result = start
    for k in range(1, args.points + 1):
        step = problem.with_rod_lengths(problem.rod_lengths + 1e-4 * k * np.array([1, -1, 0, 1, 0, -1]))
        result = solver.forward.solve(step, warm_start=result)
        forward_times.append(result.solve_time)
    ik, forward = np.median(ik_times), np.median(forward_times)
    print(f"warm IK along {args.points} targets 1.1 mm apart: median {1e3 * ik:.1f} ms, reached {sum(reached)}/"
          f"{len(reached)}")
    print(f"warm forward solves along 0.1 mm rod-length steps (baseline): median {1e3 * forward:.1f} ms")
    print(f"ratio IK / forward: {ik / forward:.1f} (target <= 3)")


if __name__ == "__main__":
    main()
