"""Cold and warm solve times of both tendon models on the two-segment TDCR, and cold robustness to tip loads.

For each tendon model (per-disk, continuous, and per-disk with friction along the
tendons) on ``problems/tdcr_two_segment.toml``: the build time, the median cold solve
(from the arc of the tendons' pull, with no factorisation kept from an earlier solve;
continuation if that fails) and warm solve (from the solved
state after a 0.1 N change of the tip load) over --repeats runs; then cold solves with
tip forces of 1-4 N along +-x, +-y, +-z (six directions), counting how many converge
and how many needed continuation.

The targets are printed with the table: a cold per-disk solve at least 10
times faster than the C++ per-disk model's 0.54-0.9 s per cold solve (measured on its
own machine, not in this process: the C++ suite is not part of this repository), and
100 % cold success on tip loads up to 4 N in six directions.

    python scripts/bench_tendons.py [--repeats 5] [--forces 1 2 3 4] [--friction 0.1]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np

from rodbot import DiskLoad, ForwardSolver, Problem, load_problem
from rodbot.description.problem import Friction

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "tdcr_two_segment.toml"
DIRECTIONS = np.vstack([np.eye(3), -np.eye(3)])
CPP_PER_DISK_COLD = (0.54, 0.9)  # s per cold solve of the C++ per-disk model on its two-segment robot (measured elsewhere)


def with_tip_force(problem: Problem, force: np.ndarray) -> Problem:
    """`problem` with `force` [N] on the tip disk."""
    return problem.with_loads((DiskLoad(problem.robot.disk_count - 1, np.asarray(force, dtype=float)),))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--forces", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0], help="tip forces [N]")
    parser.add_argument("--friction", type=float, default=0.1, help="tendon friction coefficient of the third row")
    args = parser.parse_args()
    print(f"load average at the start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"{'model':>16} {'vars':>6} {'build s':>8} {'cold ms':>8} {'warm ms':>8} {'x C++ cold':>11} "
          f"{'cold ok':>8} {'ok %':>6} {'continued':>9} {'worst cold ms':>13}")
    cases = [("per_disk", None), ("continuous", None), ("per_disk", Friction(args.friction))]
    for model, friction in cases:
        # tendon friction holds the pull along the tendon that the file's disk-plane convention drops
        overrides = [f"model.tendons={model}"] + ([] if friction is None else ["model.tendon_disk_force=resultant"])
        problem = load_problem(PROBLEM, overrides).with_friction(friction)
        start = time.perf_counter()
        solver = ForwardSolver(problem)
        build = time.perf_counter() - start
        cold, warm = [], []
        for _ in range(args.repeats):
            solver.discard_factorisation()  # cold: nothing kept from the last solve
            result = solver.solve(problem)
            cold.append(result.solve_time)
            nudged = solver.solve(with_tip_force(problem, [0.1, 0.0, 0.0]), warm_start=result)
            warm.append(nudged.solve_time)
            assert result.success and nudged.success, (result.message, nudged.message)
        ok = continued = 0
        worst = 0.0
        for magnitude in args.forces:
            for direction in DIRECTIONS:
                solver.discard_factorisation()
                result = solver.solve(with_tip_force(problem, magnitude * direction))
                ok += result.success
                continued += result.continuation_steps > 0
                worst = max(worst, result.solve_time)
        total = len(args.forces) * len(DIRECTIONS)
        median = statistics.median(cold)
        speedup = f"{CPP_PER_DISK_COLD[0] / median:.0f}-{CPP_PER_DISK_COLD[1] / median:.0f}"
        name = model if friction is None else f"{model} mu={friction.coefficient:g}"
        print(f"{name:>16} {solver.nlp.variable_count:>6} {build:>8.2f} {1e3 * median:>8.1f} "
              f"{1e3 * statistics.median(warm):>8.1f} {speedup:>11} {f'{ok}/{total}':>8} {100 * ok / total:>6.0f} "
              f"{continued:>9} {1e3 * worst:>13.1f}")
    print(f"targets: 'x C++ cold' >= 10 (the C++ per-disk model's {CPP_PER_DISK_COLD[0]}-{CPP_PER_DISK_COLD[1]} s "
          f"per cold solve over this cold median), 'ok %' = 100 up to {max(args.forces):g} N")
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
