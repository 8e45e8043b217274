"""The ``rodbot`` command line: ``rodbot solve``, ``rodbot ik`` and ``rodbot path`` on a problem file."""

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


def _read_waypoints(path: str, rod_names: list[str]) -> tuple["np.ndarray", "np.ndarray | None"]:
    """Rod-length changes (and tip forces) of every row of a waypoint CSV file."""
    import csv

    import numpy as np

    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(line for line in handle if not line.lstrip().startswith("#")))
    except FileNotFoundError:
        raise ProblemError(path, "file not found") from None
    if not rows:
        raise ProblemError(path, "has no waypoint rows (a header line, then one row per waypoint)")
    forces = ("tip_fx", "tip_fy", "tip_fz")
    unknown = sorted(set(rows[0]) - set(rod_names) - set(forces))
    if unknown:
        raise ProblemError(f"{path}: column {unknown[0]!r}", f"unknown; columns are rod names "
                           f"({', '.join(rod_names)}, length changes in m) and tip_fx, tip_fy, tip_fz (N)")
    changes = np.zeros((len(rows), len(rod_names)))
    tip_forces = np.zeros((len(rows), 3))
    for i, row in enumerate(rows):
        for column, text in row.items():
            try:
                value = float(text)
            except (TypeError, ValueError):
                raise ProblemError(f"{path}: row {i + 1}, column {column!r}", f"must be a number, got {text!r}") \
                    from None
            if column in forces:
                tip_forces[i, forces.index(column)] = value
            else:
                changes[i, rod_names.index(column)] = value
    return changes, (tip_forces if any(f in rows[0] for f in forces) else None)


def _path(args: argparse.Namespace) -> int:
    import numpy as np

    from rodbot.description.problem_file import load_problem
    from rodbot.model.topology import build_topology
    from rodbot.plotting import plot_path
    from rodbot.tasks.forward import ForwardSolver, SolverOptions
    from rodbot.tasks.path import solve_path, waypoint_problems

    problem = load_problem(args.problem, args.set or [])
    names = [rod.name for rod in build_topology(problem.robot, problem.discretization, problem.strain_model).rods
             if rod.kind == "actuation"]
    changes, tip_forces = _read_waypoints(args.waypoints, names)
    if args.substeps < 1:
        raise ProblemError("--substeps", f"must be at least 1, got {args.substeps}")
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    steps = [problem] + waypoint_problems(problem, changes, args.substeps, tip_forces)
    result = solve_path(solver, steps)
    friction = "off" if problem.friction is None else f"coefficient {problem.friction.coefficient:g}"
    print(f"problem: {problem.name}, path of {len(steps)} steps (friction {friction})")
    print(result.table())
    print(f"{'converged' if result.success else 'FAILED'}: {result.message} ({result.solve_time:.2f} s)")
    if args.csv:
        header = "step,tip_x,tip_y,tip_z," + ",".join(f"{n}_length" for n in names) + "," + \
            ",".join(f"{n}_base_force" for n in names)
        rows = [[k, *step.tip_position, *step.rod_lengths, *(r.base_axial_force for r in step.actuation_rods)]
                for k, step in enumerate(result.steps)]
        np.savetxt(args.csv, np.array(rows, dtype=float).reshape(-1, 4 + 2 * len(names)), delimiter=",",
                   header=header, comments="", fmt="%.12g")
        print(f"path written to {args.csv}")
    if args.plot and result.steps:
        plot_path(result, args.plot)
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
    solve.add_argument("--no-stability", action="store_true",
                       help="skip the stability check of the solved equilibrium (collocation only)")
    solve.set_defaults(run=_solve)
    inverse = commands.add_parser("ik", help="inverse kinematics: rod lengths for a tip target")
    inverse.add_argument("problem", help="TOML problem file (loads, gravity; its actuation is the start)")
    inverse.add_argument("--target", required=True, metavar="X,Y,Z",
                         help="tip position [m]; write --target=-0.2,0,0.4 when it starts with a minus")
    inverse.add_argument("--orientation", metavar="RX,RY,RZ", help="tip orientation as a rotation vector [rad]")
    inverse.add_argument("--stroke", type=float, metavar="M", help="each rod within +-M of its straight length")
    inverse.add_argument("--force-limit", type=float, metavar="N", help="|rod base force| <= N")
    inverse.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem field")
    inverse.set_defaults(run=_inverse)
    path = commands.add_parser("path", help="quasi-static path through actuation/load waypoints (friction, hysteresis)")
    path.add_argument("problem", help="TOML problem file: the path's start")
    path.add_argument("--waypoints", required=True, metavar="W.csv",
                      help="CSV: a header of rod names (length changes from the file's actuation, m) and optional "
                           "tip_fx, tip_fy, tip_fz (N added on the tip); one row per waypoint")
    path.add_argument("--substeps", type=int, default=4, help="steps between consecutive waypoints (default 4)")
    path.add_argument("--csv", metavar="OUT.csv", help="write tip positions, rod lengths and forces per step")
    path.add_argument("--plot", metavar="OUT.png", help="write a figure of the tip along the path")
    path.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem field")
    path.set_defaults(run=_path)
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
