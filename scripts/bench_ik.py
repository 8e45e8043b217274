"""Benchmark of inverse kinematics on the paper's robot: in the NLP and in the reduced space.

Both methods, in the same process, on the same targets:

- reachable targets: tips of forward solves at random configurations
  (beta in [0, pi/4], phi in [0, 2 pi) per module), each IK started cold
  from the file's actuation;
- unreachable targets: points 1.2 robot lengths from the base, in random
  directions above the base plane;
- a trajectory: targets along a straight line, each IK warm-started from the
  previous one, against warm forward solves along the rod lengths found (the
  baseline).

- load capacity: the hanging tip mass before a 10 mm deflection, at random
  configurations (a :class:`CapacitySolver` built once), median time per
  configuration.

Limits: the default strokes (r pi/2 per module crossed); with ``--force-limit``
also every rod's base force. A limit counts as violated beyond 1e-6 of its
scale. Prints medians and worst times, success shares and ratios against the
baselines (cold and warm forward solves) measured in the same process.

    python scripts/bench_ik.py [--disks 8] [--reachable 50] [--unreachable 10] [--points 10] [--capacity 10]
    python scripts/bench_ik.py --quick      # 5 reachable, 2 unreachable, 4 trajectory points, 3 capacities
    python scripts/bench_ik.py --parts trajectory --force-limit 30   # one part only
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from rodbot import configuration_to_rod_lengths, load_problem
from rodbot.results.inverse import IKResult
from rodbot.tasks.capacity import CapacityCriteria, CapacitySolver
from rodbot.tasks.inverse import ActuationBounds, IKTarget, InverseSolver
from rodbot.tasks.optimise import OptimiserOptions

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"
METHODS = ("nlp", "reduced_space")
PARTS = ("reachable", "unreachable", "trajectory", "capacity")
BASELINE_SOLVES = 10  # cold forward solves of the baseline when no reachable targets are drawn


def violation(result: IKResult, bounds: ActuationBounds) -> float:
    """Largest violation of a stroke [m, relative to 1 mm] or force limit [relative to the limit], or
    of any limit as the solver measured it (``limit_violation``, relative to the rows' scales)."""
    worst = max(float(np.max(bounds.length_lower - result.rod_lengths, initial=0.0)),
                float(np.max(result.rod_lengths - bounds.length_upper, initial=0.0))) / 1e-3
    if bounds.force_upper is not None and result.statics.success:
        forces = np.array([rod.base_axial_force for rod in result.statics.actuation_rods])
        worst = max(worst, float(np.max((np.abs(forces) - bounds.force_upper) / bounds.force_upper, initial=0.0)))
    if np.isfinite(result.limit_violation):
        worst = max(worst, result.limit_violation)
    return worst


def row(name: str, results: list[IKResult], bounds: ActuationBounds, baseline: float) -> str:
    times = np.array([r.solve_time for r in results])
    reached = sum(r.reached for r in results)
    converged = sum(r.success for r in results)
    violated = sum(violation(r, bounds) > 1e-6 for r in results)
    return (f"| {name} | {len(results)} | {reached} | {converged} | {violated} | {1e3 * np.median(times):.0f} | "
            f"{1e3 * times.max():.0f} | {np.median(times) / baseline:.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--reachable", type=int, default=50)
    parser.add_argument("--unreachable", type=int, default=10)
    parser.add_argument("--points", type=int, default=10)
    parser.add_argument("--force-limit", type=float, default=None)
    parser.add_argument("--capacity", type=int, default=10, help="configurations of the capacity timing")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="5 reachable, 2 unreachable, 4 points, 3 capacities")
    parser.add_argument("--methods", default=",".join(METHODS), help="IK methods to run, comma-separated")
    parser.add_argument("--parts", default=",".join(PARTS), help="parts to run, comma-separated: " + ", ".join(PARTS))
    args = parser.parse_args()
    parts = [name.strip() for name in args.parts.split(",") if name.strip()]
    if any(name not in PARTS for name in parts):
        parser.error(f"--parts: choose from {', '.join(PARTS)}")
    if args.quick:
        args.reachable, args.unreachable, args.points, args.capacity = 5, 2, 4, 3
    methods = [name.strip() for name in args.methods.split(",") if name.strip()]
    if not methods or any(name not in METHODS for name in methods):
        parser.error(f"--methods: choose from {', '.join(METHODS)}")
    # frictionless: with friction the statics depend on the path, and IK targets are poses, not paths
    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}",
                                     "friction.enabled=false"])
    print(f"load average at the start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    start = time.perf_counter()
    solver = InverseSolver(problem, method="nlp")
    print(f"{args.disks} disks per module; build {time.perf_counter() - start:.1f} s (forward and optimisation NLPs)")
    bounds = solver.default_bounds()
    if args.force_limit is not None:
        bounds = ActuationBounds(bounds.length_lower, bounds.length_upper, np.full(problem.robot.rod_count,
                                 -args.force_limit), np.full(problem.robot.rod_count, args.force_limit))
    rng = np.random.default_rng(args.seed)
    cold_forward = []
    targets = []
    for _ in range(args.reachable):
        configuration = np.column_stack([rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)])
        solver.forward.discard_factorisation()
        pose = solver.forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot,
                                                                                          configuration)))
        cold_forward.append(pose.solve_time)
        if pose.success:
            targets.append(pose.tip_position)
    directions = rng.normal(size=(args.unreachable, 3))
    directions[:, 2] = np.abs(directions[:, 2])
    far = [1.2 * problem.robot.length * d / np.linalg.norm(d) for d in directions]
    if not cold_forward:
        # no reachable targets: the baseline's cold solves from configurations of another stream, so
        # that the unreachable targets stay those drawn after `--reachable` configurations
        baseline = np.random.default_rng(args.seed + 1)
        for _ in range(BASELINE_SOLVES):
            configuration = np.column_stack([baseline.uniform(0, np.pi / 4, 2), baseline.uniform(0, 2 * np.pi, 2)])
            solver.forward.discard_factorisation()
            cold_forward.append(solver.forward.solve(problem.with_rod_lengths(
                configuration_to_rod_lengths(problem.robot, configuration))).solve_time)
    cold = float(np.median(cold_forward))
    print(f"cold forward solve (baseline): median {1e3 * cold:.0f} ms over {len(cold_forward)} configurations")
    print()
    print("| targets, method | count | reached | converged | limits violated | median [ms] | worst [ms] | "
          "median / cold forward |")
    print("|---|---|---|---|---|---|---|---|")
    for kind, points in (("reachable", targets), ("unreachable", far)):
        if kind not in parts:
            continue
        for method in methods:
            results = [solver.solve(IKTarget(t), bounds, method=method) for t in points]
            print(row(f"{kind}, {method}", results, bounds, cold), flush=True)
            missed = [f"{1e3 * r.position_error:.3g} mm ({r.message})" for r in results
                      if kind == "reachable" and not r.reached]
            if missed:
                print(f"  not reached: {'; '.join(missed)}", flush=True)

    # ---- a trajectory, warm ----
    if "trajectory" not in parts:
        methods = []
    known = solver.forward.solve(problem.with_rod_lengths(problem.rod_lengths + 1e-3 * np.array([1, -1, 0, 1, 0, -1])))
    print()
    print("| trajectory, method | points | reached | limits violated | median [ms] | worst [ms] | median / warm forward |")
    print("|---|---|---|---|---|---|---|")
    forward_times: list[float] = []
    lines = []
    for method in methods:
        previous = solver.solve(IKTarget(known.tip_position), bounds, method=method)
        times, reached, lengths, violated = [], [], [], 0
        for k in range(1, args.points + 1):
            target = known.tip_position + np.array([1e-3 * k, 0.5e-3 * k, 0.0])
            previous = solver.solve(IKTarget(target), bounds, warm_start=previous, method=method)
            times.append(previous.solve_time)
            reached.append(previous.reached)
            lengths.append(previous.rod_lengths)
            violated += violation(previous, bounds) > 1e-6
        if not forward_times:  # the baseline: warm forward solves along the rod lengths IK found
            result = solver.forward.solve(problem.with_rod_lengths(lengths[0]))
            for step in lengths[1:]:
                result = solver.forward.solve(problem.with_rod_lengths(step), warm_start=result)
                forward_times.append(result.solve_time)
        lines.append((method, times, reached, violated))
    forward = float(np.median(forward_times)) if forward_times else float("nan")
    for method, times, reached, violated in lines:
        print(f"| {method} | {len(times)} | {sum(reached)} | {violated} | {1e3 * np.median(times):.1f} | "
              f"{1e3 * max(times):.1f} | {np.median(times) / forward:.1f} |")
    print(f"\nwarm forward solve (baseline): median {1e3 * forward:.1f} ms; targets: reachable 100 % reached, "
          f"trajectory <= 3 x warm forward, unreachable <= 10 x cold forward", flush=True)

    # ---- load capacity: median time per configuration ----
    if args.capacity and "capacity" in parts:
        start = time.perf_counter()
        capacity = CapacitySolver(problem, options=OptimiserOptions(check_stability=False))
        build = time.perf_counter() - start
        criteria = CapacityCriteria(deflection=0.01, stress=False, stability=True)
        times, found = [], 0
        for _ in range(args.capacity):
            configuration = np.column_stack([rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)])
            result = capacity.solve(criteria, problem.with_rod_lengths(configuration_to_rod_lengths(
                problem.robot, configuration)))
            times.append(result.solve_time)
            found += result.success
        print(f"\ncapacity (hanging tip mass before a 10 mm deflection, stability checked): build {build:.1f} s; "
              f"{found}/{args.capacity} found; median {1e3 * np.median(times):.0f} ms per configuration "
              f"(worst {1e3 * max(times):.0f} ms); {np.median(times) / cold:.1f} x the cold forward solve")
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
