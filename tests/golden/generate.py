"""Generate the golden results of tests/test_golden.py: one JSON file per bundled problem.

The files in this folder were generated from commit bb07985 ("Friction start points from index
arrays ..."), the code *before* the restructuring of rodbot/ into formulation/tasks/results
modules began, with

    cd /path/to/a/clean/checkout/of/bb07985
    /path/to/rodbot/.venv/bin/python /path/to/rodbot/tests/golden/generate.py --source .

paper_robot.json was regenerated from commit f8932a6, whose problems/paper_robot.toml takes the
friction reading that scripts/friction_readings.py decides (rope-only normal force, T = 0.1 N,
springs at their anchors; docs/friction.md), with ``generate.py paper_robot`` from a clean checkout,
and again from commit 6b0b7f1, which makes the energy-consistent sliding crossing the default
(docs/model.md, section 8): the paper robot's disks moved by 0.0029 mm at most.

They pin the statics the restructuring must not change: per problem the disk centres (3, n) [m],
the tip rotation, the actuation rods' base axial forces [N] and the robot length [m], plus the
solver's success flag, status and residual at generation time (tests/test_golden.py checks that
every golden solve had converged, so the golden values are not those of a failed solve).

How each problem is solved is how the project solves it:

- ``paper_robot``, ``single_module``, ``cantilever``: ``rodbot solve <file>``, i.e. a cold
  ``ForwardSolver(problem).solve()`` with the default SolverOptions;
- ``parallel_robot``: inverse kinematics to the published target of tests/test_parallel_robot.py
  and docs/parallel_robot.md (platform at (0, 0, 0.4) m, tilted 10 degrees about y), with the
  test's tolerances (1e-9 m, 1e-8 rad); the golden statics are a cold forward solve at the rod
  lengths that IK found (a forward solve is unique and to solver precision, the IK result only
  to its tolerance), and the IK rod lengths are stored too.

Regenerate only deliberately, when a change of the statics is intended (a model change, new
defaults, a changed problem file), and say so in the commit: the point of these files is that a
refactoring reproduces them. Run the command above from a checkout of the commit whose results
should become the reference (``--source`` is the checkout whose ``rodbot`` package and
``problems/`` are used; by default the repository this script is in), then review the diff of the
JSON files. Each file records the commit it came from (``source_commit``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROBLEM_NAMES = ("cantilever", "paper_robot", "parallel_robot", "single_module")

# tests/test_parallel_robot.py's "published" target and IK tolerances
PARALLEL_TARGET_POSITION = (0.0, 0.0, 0.4)  # m
PARALLEL_TARGET_TILT_Y = 10.0  # degrees about y
PARALLEL_POSITION_TOLERANCE = 1e-9  # m
PARALLEL_ORIENTATION_TOLERANCE = 1e-8  # rad


def parallel_target():
    """The IK target of the parallel robot's golden solve."""
    from scipy.spatial.transform import Rotation

    from rodbot.tasks.inverse import IKTarget

    rotation = Rotation.from_euler("y", PARALLEL_TARGET_TILT_Y, degrees=True).as_matrix()
    return IKTarget(np.array(PARALLEL_TARGET_POSITION), rotation)


def solve_ik(problem):
    """IK of the parallel robot to its golden target; returns the IKResult."""
    from rodbot.tasks.inverse import InverseSolver

    solver = InverseSolver(problem, position_tolerance=PARALLEL_POSITION_TOLERANCE,
                           orientation_tolerance=PARALLEL_ORIENTATION_TOLERANCE)
    # the method of the golden commit (the reduced space; it meets the 1e-9 m tolerance)
    return solver.solve(parallel_target(), method="reduced_space")


def solve(name: str, problems: Path) -> tuple[dict, object]:
    """Solve problem `name` as the project does; returns (extra golden fields, StaticsResult)."""
    from rodbot import ForwardSolver, load_problem

    problem = load_problem(problems / f"{name}.toml")
    extra: dict = {}
    if name == "parallel_robot":
        ik = solve_ik(problem)
        extra["ik"] = {"target_position": list(PARALLEL_TARGET_POSITION), "target_tilt_y_degrees":
                       PARALLEL_TARGET_TILT_Y, "position_tolerance": PARALLEL_POSITION_TOLERANCE,
                       "orientation_tolerance": PARALLEL_ORIENTATION_TOLERANCE, "reached": bool(ik.reached),
                       "success": bool(ik.success), "message": ik.message,
                       "rod_lengths": ik.rod_lengths.tolist(),
                       "disk_positions": ik.statics.disk_positions.tolist()}
        problem = problem.with_rod_lengths(ik.rod_lengths)
        extra["solved_as"] = "cold ForwardSolver solve at the rod lengths of InverseSolver to the target in 'ik'"
    else:
        extra["solved_as"] = "rodbot solve: cold ForwardSolver(problem).solve()"
    return extra, ForwardSolver(problem).solve()


def golden_record(name: str, problems: Path, commit: str, module_file: str) -> dict:
    from rodbot import load_problem

    extra, result = solve(name, problems)
    problem = load_problem(problems / f"{name}.toml")
    text = (problems / f"{name}.toml").read_bytes()
    record = {
        "problem": name,
        "source_commit": commit,
        "rodbot_module": module_file,
        "problem_file_sha256": hashlib.sha256(text).hexdigest(),
        **extra,
        "success": bool(result.success),
        "status": result.status,
        "message": result.message,
        "max_residual": result.max_residual,
        "robot_length": float(problem.robot.length),
        "rod_lengths": result.rod_lengths.tolist(),
        "disk_positions": result.disk_positions.tolist(),
        "tip_rotation": result.tip_rotation.tolist(),
        "actuation_rods": [rod.name for rod in result.actuation_rods],
        "base_axial_forces": [rod.base_axial_force for rod in result.actuation_rods],
        # every rod's base force vector (the cantilever has no actuation rods: its backbone's)
        "base_forces": {rod.name: rod.base_force.tolist() for rod in result.rods},
    }
    return record


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, default=HERE.parent.parent,
                        help="checkout whose rodbot package and problems/ are used (default: this repository)")
    parser.add_argument("--out", type=Path, default=HERE, help="folder of the JSON files (default: this one)")
    parser.add_argument("problems", nargs="*", default=list(PROBLEM_NAMES), help="problem names (default: all)")
    args = parser.parse_args(argv)
    source = args.source.resolve()
    sys.path.insert(0, str(source))
    import rodbot

    module_file = str(Path(rodbot.__file__).resolve())
    if not module_file.startswith(str(source) + "/"):
        raise SystemExit(f"rodbot was imported from {module_file}, not from {source}")
    commit = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(source), "status", "--porcelain", "--", "rodbot", "problems"],
                           capture_output=True, text=True, check=True).stdout.strip()
    if dirty:
        commit += " (with uncommitted changes)"
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.problems:
        # relative to the checkout: the record names which source it came from, not whose machine
        record = golden_record(name, source / "problems", commit, str(Path(module_file).relative_to(source)))
        path = args.out / f"{name}.json"
        path.write_text(json.dumps(record, indent=1) + "\n")
        print(f"{name}: success={record['success']} ({record['status']}), tip "
              f"{np.array(record['disk_positions'])[:, -1]} m -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
