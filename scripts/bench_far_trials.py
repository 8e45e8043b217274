"""The far IK's trial points by full Newton steps against chord Newton, paired target by target.

``scripts/bench_ik.py``'s ten unreachable targets (seed 1, drawn as its ``--reachable 0`` draws
them; 8 disks per module, frictionless, the default strokes and material limits), each solved
cold by the reduced space twice in a row in one process: with its far search's trial points
solved by full Newton steps (``rodbot.tasks.inverse.FAR_FULL_STEPS``, the default) and by chord
Newton (before), the order alternating from target to target and round to round. One row per
solve, then the medians, the median of the per-target ratios, and whether the two answers agree.

    python scripts/bench_far_trials.py [--rounds 2] [--disks 8]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from rodbot import load_problem
from rodbot.tasks import inverse
from rodbot.tasks.inverse import IKTarget, InverseSolver

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"
WAYS = {"full": True, "chord": False}  # name -> FAR_FULL_STEPS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}",
                                     "friction.enabled=false"])
    print(f"load average at the start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    solver = InverseSolver(problem, method="nlp")  # the optimiser too: the curvature of the far search
    bounds = solver.default_bounds()
    directions = np.random.default_rng(args.seed).normal(size=(10, 3))
    directions[:, 2] = np.abs(directions[:, 2])
    targets = [1.2 * problem.robot.length * d / np.linalg.norm(d) for d in directions]
    solver.solve(IKTarget(targets[0]), bounds, method="reduced_space")  # first-call costs out of the rows
    times: dict[str, dict[int, list[float]]] = {way: {i: [] for i in range(len(targets))} for way in WAYS}
    errors: dict[str, dict[int, float]] = {way: {} for way in WAYS}
    print("| target | trials | converged | iterations | time [s] | tip error [mm] |")
    print("|---|---|---|---|---|---|")
    for round_ in range(args.rounds):
        for i, target in enumerate(targets):
            order = list(WAYS) if (i + round_) % 2 == 0 else list(WAYS)[::-1]
            for way in order:
                inverse.FAR_FULL_STEPS = WAYS[way]
                start = time.perf_counter()
                result = solver.solve(IKTarget(target), bounds, method="reduced_space")
                times[way][i].append(time.perf_counter() - start)
                errors[way][i] = result.position_error
                print(f"| {i} | {way} | {result.success} | {result.iterations} | {times[way][i][-1]:.3f} | "
                      f"{1e3 * result.position_error:.6f} |", flush=True)
    inverse.FAR_FULL_STEPS = True
    medians = {way: float(np.median([t for ts in times[way].values() for t in ts])) for way in WAYS}
    ratios = [a / b for i in times["full"] for a, b in zip(times["full"][i], times["chord"][i])]
    same = [i for i in errors["full"] if abs(errors["full"][i] - errors["chord"][i]) <= 1e-9]
    print(f"\nmedian time: full Newton steps {medians['full']:.3f} s, chord Newton {medians['chord']:.3f} s; "
          f"median of the per-solve ratios full / chord {np.median(ratios):.3f}")
    print(f"the two ways end at the same distance from the target (to 1e-6 mm) on {len(same)} of {len(targets)} "
          f"targets; not on {[i for i in errors['full'] if i not in same]}")
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
