"""Cold IK with friction on the paper's robot: round trips to the tips of friction forward solves.

The targets are the tips of forward solves with the file's friction (8 disks per module, from the
straight state) at random configurations (beta in [0, pi/4], phi in [0, 2 pi], drawn as
``scripts/bench_ik.py`` draws its reachable ones, seed ``--seed``). Each IK is cold, from the file's
actuation, with the default strokes and the material limits. One row per target: reached,
converged, iterations, time, tip error, limit violation, method of the result and its message;
then the median and the worst time.

    python scripts/ik_friction.py                         # 20 targets, seed 11, the library's path
    python scripts/ik_friction.py --no-search             # the in-NLP IK from the file's actuation
    python scripts/ik_friction.py --method reduced_space
    python scripts/ik_friction.py 9 14 --levels ""        # the search at the law's own relaxation only

``--no-search`` switches off the reduced-space search that a cold in-NLP IK with friction runs
first (``rodbot.tasks.inverse.FRICTION_SEARCH``); ``--levels`` replaces the looser relaxations of
the friction law that the search goes through (``rodbot.tasks.inverse.RELAXATION_LEVELS``, metres,
comma-separated; empty: none).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from rodbot import configuration_to_rod_lengths, load_problem
from rodbot.tasks import inverse
from rodbot.tasks.inverse import IKTarget, InverseSolver
from rodbot.tasks.optimise import OptimiserOptions

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("targets", nargs="*", type=int, help="indices below --count; default all")
    parser.add_argument("--count", type=int, default=20, help="configurations drawn")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--method", default="nlp", choices=("nlp", "reduced_space"))
    parser.add_argument("--no-search", action="store_true", help="the in-NLP IK without the search first")
    parser.add_argument("--levels", default=None, help="looser relaxations [m] of the search, e.g. 1e-4,1e-6")
    args = parser.parse_args()
    if any(not 0 <= i < args.count for i in args.targets):
        parser.error(f"targets: indices from 0 to {args.count - 1} (--count)")
    inverse.FRICTION_SEARCH = not args.no_search
    if args.levels is not None:
        try:
            levels = tuple(float(v) for v in args.levels.split(",") if v.strip())
        except ValueError:
            parser.error(f"--levels: comma-separated lengths in metres, not {args.levels!r}")
        if any(not level > 0 for level in levels):
            parser.error("--levels: every relaxation length must be positive [m]")
        inverse.RELAXATION_LEVELS = levels
    print(f"load average at the start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)
    problem = load_problem(PROBLEM, ["modules[0].disks=8", "modules[1].disks=8"])
    ik = InverseSolver(problem, method=args.method, optimiser_options=OptimiserOptions(check_stability=False))
    print(f"method {args.method}; search first {inverse.FRICTION_SEARCH}; relaxations "
          f"{inverse.RELAXATION_LEVELS} m; build {ik.build_time:.1f} s", flush=True)
    bounds = ik.default_bounds()
    rng = np.random.default_rng(args.seed)
    configurations = [np.column_stack([rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)])
                      for _ in range(args.count)]
    print(f"{'target':>6} {'reached':>7} {'conv':>5} {'iters':>5} {'s':>7} {'error mm':>12} {'viol':>8} "
          f"{'method':>13}  message", flush=True)
    times = []
    for i in args.targets or range(args.count):
        ik.forward.discard_factorisation()
        pose = ik.forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot,
                                                                                      configurations[i])))
        if not pose.success:
            print(f"{i:>6} forward solve failed: not a target", flush=True)
            continue
        start = time.perf_counter()
        result = ik.solve(IKTarget(pose.tip_position), bounds)
        times.append(time.perf_counter() - start)
        print(f"{i:>6} {str(result.reached):>7} {str(result.success):>5} {result.iterations:>5} {times[-1]:7.2f} "
              f"{1e3 * result.position_error:12.6f} {result.limit_violation:8.1e} {result.method:>13}  "
              f"{result.message[:240]}", flush=True)
    if times:
        print(f"median {np.median(times):.2f} s, worst {max(times):.2f} s over {len(times)} targets", flush=True)
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)


if __name__ == "__main__":
    main()
