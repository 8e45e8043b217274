"""The ``rodbot`` command line: ``rodbot solve PROBLEM.toml [--set key=value ...]``."""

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
    else:
        result = ForwardSolver(problem, SolverOptions(print_level=5 if args.verbose else 0)).solve()
    print(f"problem: {problem.name} ({problem.robot.disk_count - 1} disks, {problem.robot.rod_count} rods)")
    print(result.summary())
    if args.json:
        result.write_json(args.json)
        print(f"result written to {args.json}")
    if args.plot:
        radius = max(m.disk_radius for m in problem.robot.modules)
        plot_result(result, args.plot, disk_radius=radius)
        print(f"figure written to {args.plot}")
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
    solve.set_defaults(run=_solve)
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
