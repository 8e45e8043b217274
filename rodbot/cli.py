"""The ``rodbot`` command line: ``solve``, ``ik``, ``capacity``, ``path``, ``sweep``, ``study``, ``check`` and ``problems``.

Exit codes: 0 converged, 1 not converged (the summary says why), 2 invalid
input (``rodbot: invalid problem: <field>: <reason>`` on stderr), 130
interrupted. Every input is checked before the NLP is built: the problem file,
the waypoint file, the output paths, the numeric options and the NLP size.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import math
import os
import sys
from typing import TYPE_CHECKING

from rodbot.description.errors import ProblemError

if TYPE_CHECKING:
    from collections.abc import Callable

    import numpy as np

    from rodbot.description.problem import Problem
    from rodbot.formulation.statics_nlp import BuildProgress
    from rodbot.results.serialisation import JsonResult
    from rodbot.results.sweep import SweepResult
    from rodbot.tasks.capacity import CapacityCriteria
    from rodbot.tasks.sweep import Sweep, SweepOptions


# ---------------------------------------------------------------------------- argument checks
def _positive_option(value: float | None, option: str) -> None:
    """Reject a numeric option that is not a finite number > 0."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ProblemError(option, f"must be a finite number > 0, got {value!r}")


def _non_negative_option(value: float | None, option: str) -> None:
    """Reject a numeric option that is not a finite number >= 0."""
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise ProblemError(option, f"must be a finite number >= 0, got {value!r}")


# NLPs from this many variables take tens of seconds to build: the build shows its progress
SHOW_BUILD_FROM = 10_000


def _check_size(problem: "Problem", allow_large: bool) -> "BuildProgress | None":
    """Print the NLP size; refuse a problem that takes minutes to build, unless --allow-large.

    Returns a progress printer for the build of a large NLP, else None.
    """
    from rodbot.formulation.size import checked_variable_count

    count = checked_variable_count(problem, allow_large, "--allow-large",
                                   announce=lambda count: print(f"NLP: {count} variables", flush=True))
    return _print_build_progress if count >= SHOW_BUILD_FROM else None


def _print_build_progress(stage: str, fraction: float) -> None:
    """One line per stage and step on stderr: the build of a large NLP takes a while."""
    label = {"equations": "building the equations", "derivatives": "deriving the Jacobian"}.get(stage, stage)
    print(f"{label}: {100 * fraction:.0f} %", file=sys.stderr, flush=True)


def _vector(text: str, name: str) -> "np.ndarray":
    """Three comma-separated finite numbers, shape (3,)."""
    import numpy as np

    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (3,):
        raise ProblemError(name, f"must be three comma-separated numbers, got {text!r}")
    if not np.all(np.isfinite(values)):
        raise ProblemError(name, f"must be finite numbers, got {text!r}")
    return values


def _target(text: str, problem: "Problem") -> "np.ndarray":
    """The --target position [m], shape (3,): finite and within TARGET_REACH robot lengths of the base."""
    from rodbot.description.ranges import TARGET_REACH, safe_norm

    position = _vector(text, "--target")
    reach = TARGET_REACH * problem.robot.length
    if safe_norm(position) > reach:
        raise ProblemError("--target", f"{text!r} is {safe_norm(position):g} m from the base, more than "
                           f"{TARGET_REACH:g} robot lengths ({reach:g} m)")
    return position


# ---------------------------------------------------------------------------- commands
def _solve(args: argparse.Namespace) -> int:
    from rodbot.description.files import check_output
    from rodbot.description.problem_file import load_problem
    from rodbot.tasks.forward import SolverOptions
    from rodbot.tasks.methods import Collocation, build_solver, method_named, stability_of

    problem = load_problem(args.problem, args.set or [])
    check_output(args.json, "--json")
    check_output(args.csv, "--csv")
    check_output(args.plot, "--plot", figure=True)
    method = method_named(args.method)
    if isinstance(method, Collocation):  # its options and its NLP's size; shooting has neither
        progress = _check_size(problem, args.allow_large)
        # one solve: the compiled Jacobian of a cached build loads in milliseconds (compiled in the background)
        method = Collocation(SolverOptions(print_level=5 if args.verbose else 0, compiled=True), progress)
    solver = build_solver(problem, method)
    result = solver.solve()
    report = None if args.no_stability else stability_of(solver, result, problem)
    print(f"problem: {problem.name} ({problem.robot.disk_count - 1} disks, {problem.robot.rod_count} rods)")
    print(result.summary())
    if report is not None:
        print(report.summary())
    _write(result, args)
    if args.plot:
        from rodbot.plotting import plot_result

        radius = max(m.disk_radius for m in problem.robot.modules)
        plot_result(result, args.plot, disk_radius=radius, problem=problem)
        print(f"figure written to {args.plot}")
    return 0 if result.success else 1


def _write(result: "JsonResult", args: argparse.Namespace) -> None:
    """Write `result` where --json and --csv ask."""
    if getattr(args, "json", None):
        result.write_json(args.json)
        print(f"result written to {args.json}")
    if getattr(args, "csv", None):
        result.write_csv(args.csv)  # type: ignore[attr-defined]
        print(f"table written to {args.csv}")


def _inverse(args: argparse.Namespace) -> int:
    from rodbot.description.problem_file import load_problem

    problem = load_problem(args.problem, args.set or [])
    if problem.robot.rod_count == 0 and problem.robot.tendon_count == 0:
        raise ProblemError("modules", "inverse kinematics needs actuation rods or tendons; this robot has none "
                           "(every modules[i].rods.count is 0)")
    if args.tension_limit is not None:
        _positive_option(args.tension_limit, "--tension-limit")
        if problem.robot.tendon_count == 0:
            raise ProblemError("--tension-limit", "applies to tendons; this robot has none")
    position = _target(args.target, problem)
    orientation = None if args.orientation is None else _vector(args.orientation, "--orientation")
    _positive_option(args.stroke, "--stroke")
    _non_negative_option(args.force_limit, "--force-limit")  # 0: every rod slack at its base
    from rodbot.description.files import check_output

    check_output(args.json, "--json")
    _check_size(problem, args.allow_large)

    from scipy.spatial.transform import Rotation

    from rodbot.tasks.inverse import ActuationBounds, IKTarget, InverseSolver
    from rodbot.tasks.optimise import OptimiserOptions

    from rodbot.progress import Activity

    rotation = None if orientation is None else Rotation.from_rotvec(orientation).as_matrix()
    target = IKTarget(position, rotation)
    if problem.robot.tendon_count and args.method in ("reduced_space", "square"):
        raise ProblemError("--method", f"the {args.method.replace('_', '-')} IK moves rod lengths only; tendon robots "
                           f"use 'nlp'")
    with Activity("ik", args.quiet) as activity:
        activity.phase("building the NLP")
        solver = InverseSolver(problem, method=args.method,
                               optimiser_options=OptimiserOptions(check_stability=not args.no_stability),
                               **({} if args.tension_limit is None else {"tension_limit": args.tension_limit}))
        if args.method == "square":
            try:
                solver.square(target)
            except ProblemError as error:
                raise ProblemError("--method", error.reason) from None
        bounds = None
        if args.stroke is not None or args.force_limit is not None:
            defaults = solver.default_bounds()
            stroke = args.stroke if args.stroke is not None else defaults.length_upper.max(initial=0.0)
            bounds = replace(ActuationBounds.stroke(problem, stroke, args.force_limit),
                             tendon_lower=defaults.tendon_lower, tendon_upper=defaults.tendon_upper,
                             tension_upper=defaults.tension_upper)
        activity.phase(f"solving to the target ({args.method})")
        result = solver.solve(target, bounds)
    print(f"problem: {problem.name} (IK method: {result.method})")
    print(f"{'reached' if result.reached else 'NOT reached'}: {result.message} ({result.iterations} iterations, "
          f"{result.solve_time:.2f} s)")
    if solver.names:
        print("rod lengths [mm]: " + "  ".join(f"{n}={1e3 * v:.4f}" for n, v in zip(solver.names, result.rod_lengths)))
    if problem.robot.tendon_count:
        unit, factor = ("N", 1.0) if problem.tendon_control == "tension" else ("mm", 1e3)
        print(f"tendon {'tensions' if unit == 'N' else 'retractions'} [{unit}]: " + "  ".join(
            f"{n}={factor * v:.6g}" for n, v in zip(problem.robot.tendon_names(), result.tendon_actuation)))
    if result.limits:
        print("active limits: " + ", ".join(
            f"{limit.name} ({limit.value:.6g} of {limit.limit:.6g}"
            + (f", at s={1e3 * limit.arc_length:.1f} mm" if math.isfinite(limit.arc_length) else "") + ")"
            for limit in result.limits))
    else:
        print("active bounds: " + (", ".join(result.active_bounds) or "none"))
    print(result.statics.summary())
    if result.stability is not None:
        print(result.stability.summary())
    _write(result, args)
    return 0 if result.success else 1


CAPACITY_CRITERIA = ("deflection", "stress", "force", "stability")


def _capacity_criteria(args: argparse.Namespace, problem: "Problem") -> tuple[str, ...]:
    """The --criteria asked for (default: every criterion that has a limit), checked against the limits given."""
    _positive_option(args.deflection_limit, "--deflection-limit")
    _positive_option(args.force_limit, "--force-limit")
    from rodbot.tasks.capacity import has_material_limits

    has_allowable = has_material_limits(problem)
    if args.criteria is None:
        chosen = [name for name, given in (("deflection", args.deflection_limit is not None),
                                           ("stress", has_allowable), ("force", args.force_limit is not None),
                                           ("stability", True)) if given]
        return tuple(chosen)
    chosen = [name.strip() for name in args.criteria.split(",") if name.strip()]
    for name in chosen:
        if name not in CAPACITY_CRITERIA:
            raise ProblemError("--criteria", f"unknown criterion {name!r}; choose from {', '.join(CAPACITY_CRITERIA)}")
    if "deflection" in chosen and args.deflection_limit is None:
        raise ProblemError("--deflection-limit", "the deflection criterion needs a limit in metres")
    if "force" in chosen and args.force_limit is None:
        raise ProblemError("--force-limit", "the force criterion needs a limit in newtons")
    if "stress" in chosen and not has_allowable:
        raise ProblemError("--criteria", "the stress criterion needs an allowable_stress or allowable_strain "
                           "in a material of the problem file")
    if not chosen:
        raise ProblemError("--criteria", "give at least one criterion")
    return tuple(chosen)


def _disk(text: str, problem: "Problem") -> int:
    """The --disk: ``tip`` or a disk index 1..disk_count - 1."""
    last = problem.robot.disk_count - 1
    if text == "tip":
        return last
    try:
        disk = int(text)
    except ValueError:
        raise ProblemError("--disk", f"must be 'tip' or a disk index, got {text!r}") from None
    if not 0 < disk <= last:
        raise ProblemError("--disk", f"must be 'tip' or a disk index in 1..{last}, got {disk}")
    return disk


def _capacity_search(args: argparse.Namespace, problem: "Problem") -> tuple[int, "np.ndarray | None", "CapacityCriteria",
                                                                      tuple[str, ...]]:
    """The loaded disk, the load direction, the criteria (and their names) of the capacity options."""
    disk = _disk(args.disk, problem)
    direction = None if args.direction is None else _vector(args.direction, "--direction")
    criteria = _capacity_criteria(args, problem)
    from rodbot.tasks.capacity import CapacityCriteria, load_direction

    load_direction(problem, direction)  # a bad direction is an input error, before the build
    chosen = CapacityCriteria(
        deflection=args.deflection_limit if "deflection" in criteria else None, stress="stress" in criteria,
        force_limit=args.force_limit if "force" in criteria else None, stability="stability" in criteria)
    return disk, direction, chosen, criteria


def _capacity(args: argparse.Namespace) -> int:
    from rodbot.description.files import check_output
    from rodbot.description.problem_file import load_problem

    problem = load_problem(args.problem, args.set or [])
    if args.best_at is not None:
        _vector(args.best_at, "--best-at")
        if len(problem.robot.modules) != 2:
            raise ProblemError("--best-at", "the best-configuration search is for robots of two modules, "
                               f"this one has {len(problem.robot.modules)}")
        if not 1 <= args.members <= 200:
            raise ProblemError("--members", f"must be an integer in [1, 200], got {args.members}")
        _positive_option(args.step, "--step")
        if args.within is not None:
            if not (math.isfinite(args.within) and args.within >= 0):
                raise ProblemError("--within", f"must be a finite number >= 0 [m], got {args.within!r}")
        if not 1 <= args.trials <= 10000:
            raise ProblemError("--trials", f"must be an integer in [1, 10000], got {args.trials}")
        if args.no_refine and args.objective != "capacity":
            raise ProblemError("--no-refine", "only the capacity's winner is refined (--objective capacity)")
    elif args.within is not None:
        raise ProblemError("--within", "needs --best-at")
    elif args.no_refine:
        raise ProblemError("--no-refine", "needs --best-at (the best configuration's winner is what it keeps)")
    disk, direction, criteria, names = _capacity_search(args, problem)
    check_output(args.json, "--json")
    _check_size(problem, args.allow_large)

    from rodbot.progress import Activity
    from rodbot.tasks.capacity import CapacitySolver

    if args.best_at is not None:
        return _best_configuration(args, problem, disk, direction, criteria, names)
    with Activity("capacity", args.quiet) as activity:
        activity.phase("building the optimisation NLP")
        solver = CapacitySolver(problem, disk, direction)
        activity.phase("searching the largest load")
        result = solver.solve(criteria)
    print(f"problem: {problem.name}; criteria: {', '.join(names)}")
    print(result.summary())
    print(result.statics.summary())
    _write(result, args)
    return 0 if result.success else 1


def _best_configuration(args: argparse.Namespace, problem: "Problem", disk: int, direction: "np.ndarray | None",
                        criteria: "CapacityCriteria", names: tuple[str, ...]) -> int:
    """``rodbot capacity --best-at``: the family of configurations reaching a tip position, and its best."""
    from rodbot.progress import Activity
    from rodbot.tasks.best_configuration import BestConfigurationSolver

    target = _vector(args.best_at, "--best-at")
    with Activity("capacity", args.quiet) as activity:
        activity.phase("building the optimisation NLP")
        solver = BestConfigurationSolver(problem, disk, direction)
        activity.phase("tracing the family of configurations")
        result = solver.solve(target, criteria, args.objective, args.step, args.members, within=args.within,
                              refine=not args.no_refine, trials=args.trials)
    print(f"problem: {problem.name}; criteria: {', '.join(names)}")
    print(result.summary())
    if result.capacity is not None:
        print(result.capacity.summary())
    _write(result, args)
    return 0 if result.success else 1


def _path(args: argparse.Namespace) -> int:
    from rodbot.description.files import check_output
    from rodbot.description.problem_file import load_problem
    from rodbot.description.ranges import RANGES
    from rodbot.description.waypoints import check_reachable, read_waypoints

    problem = load_problem(args.problem, args.set or [])
    names = problem.robot.rod_names()
    waypoints = read_waypoints(args.waypoints, names, problem.robot.tendon_names())
    check_reachable(waypoints, problem)
    substeps = RANGES["substeps"]
    if not substeps.low <= args.substeps <= substeps.high:
        raise ProblemError("--substeps", f"must be an integer in {substeps.describe()}, got {args.substeps}")
    check_output(args.csv, "--csv")
    check_output(args.json, "--json")
    check_output(args.plot, "--plot", figure=True)
    progress = _check_size(problem, args.allow_large)

    from rodbot.tasks.forward import ForwardSolver, SolverOptions
    from rodbot.tasks.path import solve_path, waypoint_problems

    from rodbot.progress import ProgressBar

    solver = ForwardSolver(problem, SolverOptions(verify=False, print_level=5 if args.verbose else 0), progress)
    steps = [problem] + waypoint_problems(problem, waypoints.length_changes, args.substeps, waypoints.tip_forces,
                                          waypoints.tendon_changes)
    with ProgressBar(len(steps), "path", unit="step", quiet=args.quiet) as bar:
        result = solve_path(solver, steps, progress=lambda done, total: bar.advance(done, 0))
    friction = "off" if problem.friction is None else f"coefficient {problem.friction.coefficient:g}"
    print(f"problem: {problem.name}, path of {len(steps)} steps (friction {friction})")
    print(result.table())
    print(f"{'converged' if result.success else 'FAILED'}: {result.message} ({result.solve_time:.2f} s)")
    _write(result, args)
    if args.plot and result.steps:
        from rodbot.plotting import plot_path

        import numpy as np

        # against the rod that moves most (the actuation); against the step if only loads change
        lengths = np.array([step.rod_lengths for step in result.steps]).reshape(len(result.steps), -1)
        ranges = np.ptp(lengths, axis=0) if lengths.size else np.zeros(1)
        moved = int(np.argmax(ranges))
        actuated = bool(ranges[moved] > 0)
        label = "frictionless" if problem.friction is None else f"friction coefficient {problem.friction.coefficient:g}"
        plot_path({label: result}, args.plot,
                  abscissa=1e3 * (lengths[:, moved] - lengths[0, moved]) if actuated else None,
                  xlabel=f"{names[moved]} length change from the start [mm]" if actuated else "step",
                  title=f"{problem.name}: tip along the path of {len(result.steps)} steps")
        print(f"figure written to {args.plot}")
    return 0 if result.success else 1


def _sweep_options(args: argparse.Namespace) -> "SweepOptions":
    """The sweep options of --workers, --scheduler, --chunk-size and --json-dir."""
    from rodbot.tasks.sweep import CHUNK_SIZE, SweepOptions

    if args.workers is not None and args.workers < 1:
        raise ProblemError("--workers", f"must be at least 1, got {args.workers}")
    chunk_size = getattr(args, "chunk_size", None) or CHUNK_SIZE
    if chunk_size < 1:
        raise ProblemError("--chunk-size", f"must be at least 1, got {chunk_size}")
    cluster = None
    if args.scheduler:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ProblemError("--scheduler", "needs Dask: pip install 'rodbot[cluster]'") from None
        cluster = args.scheduler
    json_dir = getattr(args, "json_dir", None)
    return SweepOptions(workers=args.workers, cluster=cluster, chunk_size=chunk_size, json_dir=json_dir)


def _run_sweep(sweep: "Sweep", out: str, options: "SweepOptions", args: argparse.Namespace,
               label: str) -> "SweepResult":
    """Run `sweep` into `out` with a progress bar; on Ctrl-C say how to resume."""
    from rodbot.progress import ProgressBar
    from rodbot.tasks.sweep import default_workers, group_by_model, run_sweep

    problems = sweep.problems()
    models = group_by_model(problems)
    for cases in models:
        _check_size(problems[cases[0]][0], args.allow_large)
    where = f"Dask at {args.scheduler}" if options.cluster else \
        f"{options.workers or default_workers()} local process(es)"
    print(f"{label}: {len(sweep.cases)} cases x {len(sweep.stages)} stage(s) over {', '.join(sweep.keys)}; "
          f"{len(models)} model(s); {where}; table {out}", flush=True)
    try:
        with ProgressBar(len(sweep.cases), label, quiet=args.quiet, verbose=args.verbose) as bar:
            return run_sweep(sweep, out, options, progress=bar.sweep)
    except KeyboardInterrupt:
        print(f"rodbot: interrupted; the finished cases are kept in {out}.parts: run the same command again "
              f"to resume", file=sys.stderr)
        raise


def _sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rodbot.description.files import check_output
    from rodbot.tasks.sweep import Sweep

    if bool(args.grid) == bool(args.cases):
        raise ProblemError("--grid", "give --grid KEY=VALUES (one or more, multiplied) or --cases CASES.csv")
    sweep = (Sweep.grid(args.problem, args.grid, args.set or []) if args.grid
             else Sweep.from_csv(args.problem, args.cases, args.set or []))
    if args.capacity:
        from dataclasses import replace

        from rodbot.tasks.capacity import CapacityTask

        first = sweep.problems()[0][0]
        disk, direction, criteria, _ = _capacity_search(args, first)
        sweep = replace(sweep, task=CapacityTask(criteria, disk, None if direction is None else
                                                 (float(direction[0]), float(direction[1]), float(direction[2]))))
    out = args.out or f"{Path(args.problem).stem}_sweep.parquet"
    check_output(out, "--out")
    check_output(args.json, "--json")
    check_output(args.csv, "--csv")
    check_output(args.plot, "--plot", figure=True)
    options = _sweep_options(args)
    result = _run_sweep(sweep, out, options, args, "sweep")
    print(result.summary())
    if args.capacity:
        import numpy as np

        for row, capacity, mass, criterion in list(zip(result.rows, result.column("capacity"),
                                                       result.column("capacity_mass"),
                                                       result.labels("criterion")))[:20]:
            grams = f" ({1e3 * mass:.2f} g)" if np.isfinite(mass) else ""
            print(f"case {row.case} [{', '.join(row.inputs)}]: capacity {capacity:.6g} N{grams}, "
                  f"limited by {criterion or 'nothing found'}")
    for row in result.failures[:20]:
        print(f"failed: case {row.case} stage {row.stage} [{', '.join(row.inputs)}]: {row.status.value}: "
              f"{row.message[:200]}")
    print(f"table written to {out}")
    _write(result, args)
    if args.plot:
        from rodbot.plotting import plot_sweep

        plot_sweep(result, args.plot)
        print(f"figure written to {args.plot}")
    return 0 if not result.failures else 1


def _study(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from rodbot import plotting
    from rodbot.results.result import StaticsResult
    from rodbot.studies import (CAPACITY_DEFLECTION, PAPER_CONFIGURATIONS, PAPER_PROBLEM, in_plane_deflection, in_plane_maps, loaded_rows,
                                report, study)

    chosen = study(args.name, args.problem or PAPER_PROBLEM, args.grid, args.friction, tuple(args.set or ()))
    folder = Path(args.out)
    if not folder.is_dir():
        from rodbot.description.files import check_output

        check_output(folder, "--out")  # a folder that can be made
        folder.mkdir()
    suffix = "_friction" if chosen.friction else "_frictionless"
    stem = folder / f"{chosen.name}{suffix}"
    options = _sweep_options(args)
    if chosen.name == "configurations":  # the figure draws every backbone: keep the full results
        from dataclasses import replace

        options = replace(options, json_dir=str(folder / f"{chosen.name}{suffix}_json"))
    result = _run_sweep(chosen.sweep, f"{stem}.parquet", options, args, f"study {chosen.name}")
    print(report(chosen, result))
    result.write_csv(f"{stem}.csv")
    friction = "the file's friction" if chosen.friction else "frictionless"
    figure = f"{stem}.png"
    if chosen.name == "workspace":
        tips = np.column_stack([r.tip_position for r in result.rows if r.success] or [np.zeros((3, 0))])
        plotting.plot_workspace(tips, figure, f"Workspace: {tips.shape[1]} tip positions, no gravity or load "
                                f"({friction})")
    elif chosen.name == "shapes":
        plotting.plot_in_plane_maps(in_plane_deflection(result, chosen.grid), np.pi / 4, figure,
                                    f"Tip deflection under 100 g, in-plane shapes ({friction})")
    elif chosen.name == "capacity":
        plotting.plot_in_plane_maps(in_plane_maps(result, chosen.grid, "capacity_mass"), np.pi / 4, figure,
                                    f"Load capacity of the in-plane shapes: hanging tip mass before the tip moves "
                                    f"{1e3 * CAPACITY_DEFLECTION:g} mm, a material limit or loss of stability "
                                    f"({friction})",
                                    quantity="hanging tip mass capacity", unit="g")
    else:
        series: dict[str, list[tuple[str, StaticsResult]]] = {name: [] for name in PAPER_CONFIGURATIONS}
        for label, row in zip(chosen.labels, loaded_rows(chosen, result)):
            if row.json_path and Path(row.json_path).is_file():
                name, mass = label.split(" ", 1)
                series[name].append((mass, StaticsResult.read_json(row.json_path)))
        plotting.plot_backbones(series, figure, f"Conf1-Conf6 under the paper's loads ({friction})")
    print(f"table written to {stem}.parquet and {stem}.csv; figure written to {figure}")
    return 0 if not result.failures else 1


def _check(args: argparse.Namespace) -> int:
    import numpy as np

    from rodbot.description.problem_file import load_problem
    from rodbot.formulation.size import LARGE_NLP, checked_variable_count

    problem = load_problem(args.problem, args.set or [])
    robot = problem.robot
    print(f"problem: {problem.name} ({args.problem}): valid")
    tendons = sum(m.tendons.count for m in robot.modules)
    print(f"robot: {len(robot.modules)} module(s), {robot.disk_count - 1} disks, {robot.rod_count} actuation "
          f"rods" + (f", {tendons} tendons" if tendons else "") + f", length {1e3 * robot.length:.1f} mm, "
          f"backbone {'yes' if robot.backbone else 'no'}")
    for w, module in enumerate(robot.modules):
        rods = module.rods
        line = (f"  module {w + 1}: length {1e3 * module.length:.1f} mm, {module.disks} disks of radius "
                f"{1e3 * module.disk_radius:.1f} mm, " + (f"{module.tendons.count} tendons" if module.tendons.count
                                                           else f"{rods.count} rods"))
        if rods.count and args.verbose:
            radius = np.hypot(*rods.holes_base)
            line += f" at pitch radius {1e3 * radius.mean():.2f} mm, base twist {rods.base_twist}"
        print(line)
    friction = "off" if problem.friction is None else f"coefficient {problem.friction.coefficient:g}"
    loads = ", ".join(f"disk {load.disk}: {np.round(load.force, 4)} N" for load in problem.loads) or "none"
    print(f"gravity: {problem.gravity} m/s^2; loads: {loads}; friction: {friction}")
    d = problem.discretization
    count = checked_variable_count(problem, allow_large=True)
    print(f"model: {problem.strain_model}, degree {d.degree}, {d.elements_per_length} elements per length; "
          f"NLP: {count} variables and equations" + (f" (above the limit of {LARGE_NLP}: solving needs "
                                                      f"--allow-large)" if count > LARGE_NLP else ""))
    if args.verbose and robot.rod_count:
        print("rod lengths [mm]: " + "  ".join(f"{n}={1e3 * v:.4f}"
                                               for n, v in zip(robot.rod_names(), problem.rod_lengths)))
    return 0


def _problems(args: argparse.Namespace) -> int:
    from rodbot.description.problem_file import load_problem
    from rodbot.description.files import bundled_problems

    folder = bundled_problems()
    files = sorted(folder.glob("*.toml")) if folder.is_dir() else []
    if not files:
        print(f"no bundled problems found (looked in {folder})")
        return 1
    print(f"bundled problems in {folder}:")
    for path in files:
        problem = load_problem(path)
        description = ""
        for line in path.read_text().splitlines():
            if line.startswith("description"):
                description = line.partition("=")[2].strip().strip('"')
        tendons = sum(m.tendons.count for m in problem.robot.modules)
        drive = f"{tendons:2d} tendons" if tendons else f"{problem.robot.rod_count:2d} rods   "
        print(f"  {path.name:27} {problem.robot.disk_count - 1:3d} disks, {drive}  {description}")
        if args.verbose:
            print(f"  {'':22} rodbot solve {path}")
    return 0


def _capacity_options(command: argparse.ArgumentParser) -> None:
    """The options of a capacity search (rodbot capacity, rodbot sweep --capacity)."""
    command.add_argument("--disk", default="tip", help="loaded disk: 'tip' (default) or an index")
    command.add_argument("--direction", metavar="X,Y,Z",
                         help="load direction (default: along gravity, a hanging mass); "
                              "write --direction=-1,0,0 when it starts with a minus")
    command.add_argument("--criteria", metavar="C1,C2",
                         help="criteria among deflection, stress, force, stability (default: stability, stress "
                              "if a material has an allowable, and those whose limit is given)")
    command.add_argument("--deflection-limit", type=float, metavar="M",
                         help="largest tip deflection from the unloaded pose [m]")
    command.add_argument("--force-limit", type=float, metavar="N",
                         help="largest |rod base force| [N], and largest tension of displacement-controlled tendons")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``rodbot`` command."""
    from rodbot import __version__

    parser = argparse.ArgumentParser(prog="rodbot", description="Statics of rod-driven continuum robots")
    parser.add_argument("--version", action="version", version=f"rodbot {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    solve = commands.add_parser("solve", help="forward statics of a problem file")
    solve.add_argument("problem", help="TOML problem file (docs/problem-format.md)")
    solve.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a field, e.g. --set 'loads[0].mass=0.2' (value in TOML syntax)")
    solve.add_argument("--json", metavar="OUT.json", help="write the full result as JSON")
    solve.add_argument("--csv", metavar="OUT.csv", help="write the disk table: centre and z axis of every disk")
    solve.add_argument("--plot", metavar="OUT.png", help="write a figure of the solved robot")
    solve.add_argument("--method", choices=("collocation", "shooting"), default="collocation",
                       help="collocation NLP (default), or the paper's shooting method (slow; see docs/benchmarks.md)")
    solve.add_argument("--verbose", action="store_true", help="show Ipopt's iteration log")
    solve.add_argument("--no-stability", action="store_true",
                       help="skip the stability check of the solved equilibrium (collocation only)")
    solve.add_argument("--allow-large", action="store_true",
                       help="build NLPs above the size limit (docs/problem-format.md, Problem size)")
    solve.set_defaults(run=_solve)
    inverse = commands.add_parser("ik", help="inverse kinematics: rod lengths for a tip target")
    inverse.add_argument("problem", help="TOML problem file (loads, gravity; its actuation is the start)")
    inverse.add_argument("--target", required=True, metavar="X,Y,Z",
                         help="tip position [m]; write --target=-0.2,0,0.4 when it starts with a minus")
    inverse.add_argument("--orientation", metavar="RX,RY,RZ", help="tip orientation as a rotation vector [rad]")
    inverse.add_argument("--stroke", type=float, metavar="M", help="each rod within +-M of its straight length")
    inverse.add_argument("--force-limit", type=float, metavar="N", help="|rod base force| <= N")
    inverse.add_argument("--tension-limit", type=float, metavar="N",
                         help="tendon robots: every tension within [0, N] (default 20), also the tensions "
                              "of displacement-controlled tendons")
    inverse.add_argument("--method", choices=("nlp", "reduced_space", "square"), default="nlp",
                         help="IK inside the statics NLP with hard limits (default), reduced-space SQP on "
                              "forward solves (the same limits, iterated until they hold; docs/optimisation.md), "
                              "or Newton on the statics and the pose error together where they are square "
                              "(as many rods as target equations; limits checked after, the reduced space if "
                              "one is violated; docs/parallel_robot.md)")
    inverse.add_argument("--no-stability", action="store_true", help="skip the stability check of the result")
    inverse.add_argument("--json", metavar="OUT.json", help="write the result (and its equilibrium) as JSON")
    inverse.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem field")
    inverse.add_argument("--allow-large", action="store_true", help="build NLPs above the size limit")
    inverse.add_argument("--quiet", action="store_true", help="no status line while it builds and solves")
    inverse.set_defaults(run=_inverse)
    capacity = commands.add_parser("capacity", help="load capacity: the largest load before the first criterion fails")
    capacity.add_argument("problem", help="TOML problem file: the configured robot (its actuation is held)")
    _capacity_options(capacity)
    capacity.add_argument("--best-at", metavar="X,Y,Z",
                          help="instead: among the configurations (a one-parameter family, two modules) that put "
                               "the tip, under the file's loads, at X,Y,Z [m], the best one")
    capacity.add_argument("--objective", choices=("capacity", "compliance"), default="capacity",
                          help="with --best-at: largest capacity (default), or least tip compliance along the "
                               "direction")
    capacity.add_argument("--within", type=float, metavar="M",
                          help="with --best-at: the tip anywhere within M [m] of X,Y,Z along each axis (a region): "
                               "the largest capacity by a compass search in configuration space from the family's "
                               "winner, or (--objective compliance) the least compliant configuration in the NLP; "
                               "without it, the optimum at X,Y,Z")
    capacity.add_argument("--step", type=float, default=0.1, metavar="RAD",
                          help="with --best-at: step along the family in configuration space (default 0.1 rad)")
    capacity.add_argument("--members", type=int, default=15, metavar="N",
                          help="with --best-at: largest number of family members traced (default 15)")
    capacity.add_argument("--trials", type=int, default=100, metavar="N",
                          help="with --best-at, --within and --objective capacity: the region search's largest "
                               "number of trial configurations (default 100)")
    capacity.add_argument("--no-refine", action="store_true",
                          help="with --best-at and --objective capacity: keep the best traced member, do not "
                               "refine it between its neighbours (successive parabolas, to 1e-3 rad)")
    capacity.add_argument("--json", metavar="OUT.json", help="write the result (and the equilibrium) as JSON")
    capacity.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem field")
    capacity.add_argument("--allow-large", action="store_true", help="build NLPs above the size limit")
    capacity.add_argument("--quiet", action="store_true", help="no status line while it builds and searches")
    capacity.set_defaults(run=_capacity)
    path = commands.add_parser("path", help="quasi-static path through actuation/load waypoints (friction, hysteresis)")
    path.add_argument("problem", help="TOML problem file: the path's start")
    path.add_argument("--waypoints", required=True, metavar="W.csv",
                      help="CSV: a header of rod names (length changes from the file's actuation, m) and optional "
                           "tip_fx, tip_fy, tip_fz (N added on the tip); one row per waypoint")
    path.add_argument("--substeps", type=int, default=4,
                      help="steps between consecutive waypoints, 1 to 1000 (default 4)")
    path.add_argument("--csv", metavar="OUT.csv", help="write tip positions, rod lengths and forces per step")
    path.add_argument("--json", metavar="OUT.json", help="write every step's full result as JSON")
    path.add_argument("--plot", metavar="OUT.png", help="write a figure of the tip along the path")
    path.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem field")
    path.add_argument("--allow-large", action="store_true", help="build NLPs above the size limit")
    path.add_argument("--quiet", action="store_true", help="no progress bar")
    path.add_argument("--verbose", action="store_true", help="show Ipopt's iteration log")
    path.set_defaults(run=_path)
    _add_sweep_commands(commands)
    for name, command in commands.choices.items():  # every command can say more
        if not any("--verbose" in action.option_strings for action in command._actions):
            command.add_argument("--verbose", action="store_true", help="say more (at least the wall time, on stderr)")
        if name not in ("check", "problems"):  # every command that builds an NLP
            command.add_argument("--no-cache", action="store_true",
                                 help="build the NLP afresh and store nothing: bypass the on-disk build cache "
                                      "($RODBOT_CACHE_DIR, default ~/.cache/rodbot; docs/benchmarks.md)")
    return parser


def _add_sweep_commands(commands: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """The commands of many solves (sweep, study) and of the problem files (check, problems)."""
    from rodbot.studies import STUDIES

    def running(command: argparse.ArgumentParser) -> None:
        command.add_argument("--workers", type=int, metavar="N", help="local processes (default: every core)")
        command.add_argument("--scheduler", metavar="ADDRESS",
                             help="a Dask scheduler (tcp://host:8786) instead of local processes")
        command.add_argument("--quiet", action="store_true", help="no progress bar")
        command.add_argument("--verbose", action="store_true", help="one line per finished case")
        command.add_argument("--allow-large", action="store_true", help="build NLPs above the size limit")

    sweep = commands.add_parser("sweep", help="solve a grid or a list of cases over problem fields, on all cores")
    sweep.add_argument("problem", help="TOML problem file")
    sweep.add_argument("--grid", action="append", metavar="KEY=VALUES",
                       help="a swept field: KEY=START:STOP:COUNT or KEY=V1,V2,... (TOML values; pi allowed in "
                            "numbers); several --grid make every combination, the last varying fastest")
    sweep.add_argument("--cases", metavar="CASES.csv", help="a list of cases: a header of fields, a row per case")
    sweep.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field in every case")
    sweep.add_argument("--out", metavar="OUT.parquet",
                       help="the table (default PROBLEM_sweep.parquet); rows are kept as they finish, and the "
                            "same command resumes a killed sweep")
    sweep.add_argument("--json", metavar="OUT.json", help="write the table as JSON (a SweepResult)")
    sweep.add_argument("--csv", metavar="OUT.csv", help="write the table as CSV")
    sweep.add_argument("--json-dir", metavar="DIR", help="write every case's full result as JSON in DIR")
    sweep.add_argument("--plot", metavar="OUT.png",
                       help="write a figure of the tip against the last --grid key, a line per other value")
    sweep.add_argument("--chunk-size", type=int, metavar="N",
                       help="neighbouring cases solved in a row on one worker, warm-started (default 8)")
    sweep.add_argument("--capacity", action="store_true",
                       help="the load capacity of every case instead of its statics (with the options below)")
    _capacity_options(sweep)
    running(sweep)
    sweep.set_defaults(run=_sweep)
    study = commands.add_parser("study", help="the paper's studies through the sweep engine: tables and figures")
    study.add_argument("name", choices=STUDIES)
    study.add_argument("--problem", default=None, help="a two-module problem file (default: the paper's robot)")
    study.add_argument("--grid", type=int, metavar="N",
                       help="grid points per angle (workspace 4, shapes 5, capacity 5)")
    chosen = study.add_mutually_exclusive_group()
    chosen.add_argument("--frictionless", dest="friction", action="store_false", default=None,
                        help="turn the file's friction off (the default of the workspace and capacity)")
    chosen.add_argument("--friction", dest="friction", action="store_true", default=None,
                        help="keep the file's friction (the default of shapes and configurations)")
    study.add_argument("--out", default="studies", metavar="DIR", help="folder of the tables and figures")
    study.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a field of the problem file in every case (modules[0].disks=4)")
    running(study)
    study.set_defaults(run=_study)
    check = commands.add_parser("check", help="validate a problem file without solving; print a summary")
    check.add_argument("problem", help="TOML problem file")
    check.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem field")
    check.set_defaults(run=_check)
    problems = commands.add_parser("problems", help="list the bundled problem files")
    problems.set_defaults(run=_problems)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (1 if a solve did not converge, 2 for bad input)."""
    import time

    args = build_parser().parse_args(argv)
    start = time.perf_counter()
    no_cache = _no_cache(bool(getattr(args, "no_cache", False)))
    try:
        code = int(args.run(args))
        if args.verbose:
            print(f"rodbot {args.command}: exit code {code} after {time.perf_counter() - start:.1f} s", file=sys.stderr)
        return code
    except ProblemError as error:
        print(f"rodbot: invalid problem: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rodbot: interrupted", file=sys.stderr)
        return 130
    except OSError as error:  # an output file that became unwritable after the checks
        print(f"rodbot: cannot write {error.filename or 'output'}: {error.strerror or error}", file=sys.stderr)
        return 2
    finally:
        no_cache()


def _no_cache(bypass: bool) -> "Callable[[], None]":
    """With `bypass` (--no-cache), turn the build cache off for this command; returns the undo.

    The environment reaches every build of the command, the sweep's worker
    processes too; the undo restores it (main() may run again in one process).
    """
    if not bypass:
        return lambda: None
    from rodbot.formulation.build_cache import NO_CACHE_VARIABLE

    before = os.environ.get(NO_CACHE_VARIABLE)
    os.environ[NO_CACHE_VARIABLE] = "1"

    def undo() -> None:
        if before is None:
            os.environ.pop(NO_CACHE_VARIABLE, None)
        else:
            os.environ[NO_CACHE_VARIABLE] = before

    return undo


if __name__ == "__main__":
    sys.exit(main())
