"""The ``rodbot`` command line: ``rodbot solve PROBLEM.toml ...`` and ``rodbot ik PROBLEM.toml --target ...``."""

from __future__ import annotations

import argparse
import sys

from rodbot.description.errors import ProblemError


def _solve(args: argparse.Namespace) -> int:
    from rodbot.description.problem_file import load_problem
    from rodbot.plotting import plot_result
    from rodbot.tasks.forward import ForwardSolver, SolverOptions

    problem = load_problem(args.problem, args.set or [])
    if args.method == "shooting":
        from rodbot.tasks.shooting import ShootingSolver

        result = ShootingSolver(problem).solve()
        report = None
    else:
        solver = ForwardSolver(problem, SolverOptions(print_level=5 if args.verbose else 0))
        result = solver.solve()
        report = None
        if result.success and not args.no_stability:
            from rodbot.tasks.stability import stability

            report = stability(solver, result, problem)
    print(f"problem: {problem.name} ({problem.robot.disk_count - 1} disks, {problem.robot.rod_count} rods)")
    print(result.summary())
    if report is not None:
        print(report.summary())
    if args.json:
        result.write_json(args.json)
        print(f"result written to {args.json}")
    if args.plot:
        radius = max(m.disk_radius for m in problem.robot.modules)
        plot_result(result, args.plot, disk_radius=radius)
        print(f"figure written to {args.plot}")
    return 0 if result.success else 1


def _vector(text: str, name: str) -> "np.ndarray":
    import numpy as np

    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (3,):
        raise ProblemError(name, f"must be three comma-separated numbers, got {text!r}")
    return values


def _inverse(args: argparse.Namespace) -> int:
    from scipy.spatial.transform import Rotation

    from rodbot.description.problem_file import load_problem
    from rodbot.tasks.inverse import ActuationBounds, IKTarget, InverseSolver

    problem = load_problem(args.problem, args.set or [])
    rotation = None if args.orientation is None else Rotation.from_rotvec(
        _vector(args.orientation, "--orientation")).as_matrix()
    target = IKTarget(_vector(args.target, "--target"), rotation)
    solver = InverseSolver(problem)
    bounds = None
    if args.stroke is not None or args.force_limit is not None:
        stroke = args.stroke if args.stroke is not None else solver.default_bounds().length_upper.max()
        bounds = ActuationBounds.stroke(problem, stroke, args.force_limit)
    result = solver.solve(target, bounds)
    print(f"problem: {problem.name}")
    print(f"{'reached' if result.reached else 'NOT reached'}: {result.message} ({result.iterations} iterations, "
          f"{result.solve_time:.2f} s)")
    print("rod lengths [mm]: " + "  ".join(f"{n}={1e3 * v:.4f}" for n, v in zip(solver.names, result.rod_lengths)))
    print("active bounds: " + (", ".join(result.active_bounds) or "none"))
    print(result.statics.summary())
    return 0 if result.success else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``rodbot`` command."""
    parser = argparse.ArgumentParser(prog="rodbot", description="Statics of rod-driven continuum robots")
    commands = parser.add_subparsers(dest="command", required=True)
    solve = commands.add_parser("solve", help="forward statics of a problem file")
    solve.add_argument("problem", help="TOML problem file (docs/problem-format.md)")
    solve.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a field, e.g. --set 'loads[0].mass=0.2' (value in TOML syntax)")
    solve.add_argument("--json", metavar="OUT.json", help="write the full result as JSON")
    solve.add_argument("--plot", metavar="OUT.png", help="write a figure of the solved robot")
    solve.add_argument("--method", choices=("collocation", "shooting"), default="collocation",
                       help="collocation NLP (default), or the paper's shooting method (slow; see docs/benchmarks.md)")
    solve.add_argument("--verbose", action="store_true", help="show Ipopt's iteration log")
    solve.add_argument("--no-stability", action="store_true",
                       help="skip the stability check of the solved equilibrium (collocation only)")
    solve.set_defaults(run=_solve)
    inverse = commands.add_parser("ik", help="inverse kinematics: rod lengths for a tip target")
    inverse.add_argument("problem", help="TOML problem file (loads, gravity; its actuation is the start)")
    inverse.add_argument("--target", required=True, metavar="X,Y,Z", help="tip position [m]")
    inverse.add_argument("--orientation", metavar="RX,RY,RZ", help="tip orientation as a rotation vector [rad]")
    inverse.add_argument("--stroke", type=float, metavar="M", help="each rod within +-M of its straight length")
    inverse.add_argument("--force-limit", type=float, metavar="N", help="|rod base force| <= N")
    inverse.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem field")
    inverse.set_defaults(run=_inverse)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (1 if a solve did not converge, 2 for bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ProblemError as error:
        print(f"rodbot: invalid problem: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
