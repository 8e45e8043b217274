"""Benchmark of warm IK along a trajectory on the continuum Stewart-Gough robot (`problems/parallel_robot.toml`).

The platform follows a circle of radius ``--radius`` about the published target
(0, 0, 0.4) m, tilted 10 degrees about y as in that target, with ``--points``
poses ``--step`` apart along it (position and orientation targets). Each IK is
warm-started from the previous point's result, the first from an IK of the
published target. The baseline, in the same process: warm forward solves
along the rod lengths the IK found (what a controller that knew the rod
lengths would pay per point). Medians over the points, in ms per point.

    python scripts/bench_pcr_ik.py [--points 50] [--step 1e-3] [--radius 0.02] [--methods reduced_space,nlp]
    python scripts/bench_pcr_ik.py --profile        # where the reduced-space IK's time goes (cProfile)
    python scripts/bench_pcr_ik.py --plain-steps    # also plain chord steps (SolverOptions(broyden=False)), in turn
    python scripts/bench_pcr_ik.py --compiled       # the compiled residual and Jacobian, where compiled already
    python scripts/bench_pcr_ik.py --superlu        # also every row with SuperLU of the whole Jacobian

Target (docs/benchmarks.md): at most 2 ms per point.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from rodbot import SolverOptions, load_problem
from rodbot.formulation.chord_newton import NewtonTimings
from rodbot.results.inverse import IKResult
from rodbot.tasks.inverse import IKTarget, InverseSolver

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "parallel_robot.toml"
METHODS = ("reduced_space", "square", "nlp")
CENTRE = np.array([0.0, 0.0, 0.4])
TILT = Rotation.from_rotvec([0.0, np.radians(10.0), 0.0]).as_matrix()


def trajectory(points: int, step: float, radius: float) -> list[IKTarget]:
    """`points` platform poses `step` apart [m] on a circle of `radius` [m] about the published target."""
    angles = np.arange(1, points + 1) * step / radius
    return [IKTarget(CENTRE + radius * np.array([np.cos(a) - 1.0, np.sin(a), 0.0]), TILT) for a in angles]


def follow(solver: InverseSolver, method: str, targets: list[IKTarget],
           assembly: TimedResults) -> tuple[list[IKResult], float]:
    """Warm IK along `targets`; returns the results and the time of the first (cold) IK [s].

    The chord Newton timings are reset after the first IK, so that they count the warm points only.
    """
    first = solver.solve(IKTarget(CENTRE, TILT), method=method)  # type: ignore[arg-type]
    for timings in newton_timings(solver, targets[0]):
        timings.reset()
    assembly.reset()
    results, previous = [], first
    for target in targets:
        previous = solver.solve(target, warm_start=previous, method=method)  # type: ignore[arg-type]
        results.append(previous)
    return results, first.solve_time


def newton_timings(solver: InverseSolver, target: IKTarget) -> list[NewtonTimings]:
    """The chord Newton timings of the forward solver and (where the IK is square) of the square system."""
    timings = [solver.forward.newton_timings]
    if solver.square_applies(target):
        timings.append(solver.square(target).timings)
    return timings


class TimedResults:
    """Wraps a forward solver's ``result_at`` (the square IK's result of each point) and sums its time."""

    def __init__(self, solver: InverseSolver) -> None:
        self.seconds, self.calls = 0.0, 0
        self._inner = solver.forward.result_at
        solver.forward.result_at = self  # type: ignore[method-assign]

    def __call__(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        start = time.perf_counter()
        try:
            return self._inner(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - start
            self.calls += 1

    def reset(self) -> None:
        self.seconds, self.calls = 0.0, 0


def breakdown(name: str, timings: list[NewtonTimings], results: list[IKResult], assembly: TimedResults) -> str:
    """One line: ms per warm point in each part of the chord Newton solves (calls per point), and the rest."""
    count = len(results)
    total = sum(r.solve_time for r in results)
    seconds: dict[str, float] = {"result": assembly.seconds}
    calls: dict[str, int] = {"result": assembly.calls}
    for part in timings:
        for key, value in part.seconds.items():
            seconds[key] = seconds.get(key, 0.0) + value
            calls[key] = calls.get(key, 0) + part.calls[key]
    seconds["factorisation"] = sum(seconds.pop(key, 0.0) for key in ("jacobian", "assembly", "factorisation"))
    calls["factorisation"] = calls.pop("factorisation", 0)
    calls.pop("jacobian", None), calls.pop("assembly", None)
    counted = sum(seconds.values())
    parts = "  ".join(f"{key} {1e3 * seconds.get(key, 0.0) / count:.2f} ({calls.get(key, 0) / count:.2f})"
                      for key in ("residual", "back_substitution", "factorisation", "result"))
    return f"{name:>22}  {parts}  rest {1e3 * (total - counted) / count:.2f}  (mean {1e3 * total / count:.2f})"


def forward_baseline(solver: InverseSolver, results: list[IKResult]) -> list[float]:
    """Warm forward solve times [s] along the rod lengths of `results`, each from the previous solution."""
    problem = solver.problem
    state = solver.forward.solve(problem.with_rod_lengths(results[0].rod_lengths))
    times = []
    for result in results[1:]:
        state = solver.forward.solve(problem.with_rod_lengths(result.rod_lengths), warm_start=state)
        times.append(state.solve_time)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=50)
    parser.add_argument("--step", type=float, default=1e-3, help="distance between poses [m]")
    parser.add_argument("--radius", type=float, default=0.02, help="radius of the circle [m]")
    parser.add_argument("--methods", default="reduced_space,square", help=f"comma-separated, of {', '.join(METHODS)}")
    parser.add_argument("--profile", action="store_true", help="profile the reduced-space trajectory")
    parser.add_argument("--plain-steps", action="store_true",
                        help="add reduced-space rows whose chord Newton takes plain chord steps instead of the "
                             "default Broyden steps, in turn")
    parser.add_argument("--compiled", action="store_true",
                        help="evaluate with the compiled library of the build (SolverOptions(compiled=True)); "
                             "its first use starts the compile in the background (minutes), the rows say which")
    parser.add_argument("--superlu", action="store_true",
                        help="also every row with SuperLU of the whole Jacobian (SolverOptions(condensed_lu=False)), "
                             "after the condensed default's, in one process")
    args = parser.parse_args()
    methods = [name.strip() for name in args.methods.split(",") if name.strip()]
    if not methods or any(name not in METHODS for name in methods):
        parser.error(f"--methods: choose from {', '.join(METHODS)}")
    problem = load_problem(PROBLEM)
    targets = trajectory(args.points, args.step, args.radius)
    print(f"{PROBLEM.name}: {args.points} poses {1e3 * args.step:g} mm apart on a circle of {1e3 * args.radius:g} mm "
          f"about (0, 0, 0.4) m, tilted 10 deg about y; medians per point")
    print()
    print(f"{'method':>22} {'build s':>8} {'first ms':>9} {'reached':>8} {'iters':>6} {'median ms':>10} "
          f"{'worst ms':>9} {'fwd ms':>7} {'IK/fwd':>7}")
    # (method, Broyden steps or None for the default, condensed factorisation)
    runs: list[tuple[str, bool | None, bool]] = [(method, None, True) for method in methods]
    lines = []
    if args.plain_steps and "reduced_space" in methods:
        runs += [("reduced_space", False, True), ("reduced_space", None, True), ("reduced_space", False, True)]
    if args.superlu:
        runs += [(method, broyden, False) for method, broyden, _ in runs]
    for method, broyden, condensed in runs:
        start = time.perf_counter()
        steps = {} if broyden is None else {"broyden": broyden}
        options = SolverOptions(verify=False, compiled=args.compiled, condensed_lu=condensed, **steps)
        solver = InverseSolver(problem, method=method, options=options)  # type: ignore[arg-type]
        build = time.perf_counter() - start
        if args.profile and method == "reduced_space":
            profiler = cProfile.Profile()
            profiler.enable()
        assembly = TimedResults(solver)
        results, first = follow(solver, method, targets, assembly)
        if args.profile and method == "reduced_space":
            profiler.disable()
        times = np.array([r.solve_time for r in results])
        name = (("rs, plain steps" if broyden is False else method) + (" (compiled)" if solver.forward.compiled else "")
                + ("" if condensed else ", SuperLU"))
        lines.append(breakdown(name, newton_timings(solver, targets[0]), results, assembly))
        fallbacks = sum("the square solve" in r.message for r in results)
        forward = float(np.median(forward_baseline(solver, results)))
        reached = sum(r.reached for r in results)
        iterations = float(np.median([r.iterations for r in results]))
        print(f"{name:>22} {build:8.2f} {1e3 * first:9.1f} {reached:>4}/{len(results):<3} {iterations:6.0f} "
              f"{1e3 * np.median(times):10.2f} {1e3 * times.max():9.2f} {1e3 * forward:7.2f} "
              f"{np.median(times) / forward:7.2f}" + (f"  ({fallbacks} points by a fallback)" if fallbacks else ""),
              flush=True)
        if args.profile and method == "reduced_space":
            stream = io.StringIO()
            pstats.Stats(profiler, stream=stream).sort_stats("tottime").print_stats(18)
            print(stream.getvalue())
    print("\nfwd ms: warm forward solves along the IK's rod lengths (the baseline, this process); target <= 2 ms "
          "per point")
    print("\nper warm point, ms (calls): chord Newton parts of the forward and square solves (factorisation: with "
          "the Jacobian's evaluation and assembly), the square IK's StaticsResult (result: ForwardSolver.result_at); "
          "rest: Python, limit checks")
    for line in lines:
        print(line)


if __name__ == "__main__":
    main()
