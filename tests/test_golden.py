"""Golden results: every bundled problem solves today as it did before the restructuring.

tests/golden/<problem>.json were written by tests/golden/generate.py from commit bb07985, the code
before rodbot/ was restructured (see that script for how and when to regenerate), except those in
REGENERATED, rewritten from a later commit when their problem file changed on purpose. Each test
re-solves one problem with the current code, the way the generator did, and asserts that every
disk centre agrees to 1e-10 of the robot length, the tip rotation to 1e-10, and every rod's base
force to 1e-10 of the largest base force of that problem. The golden solves themselves must have
converged, or the comparison would pin a failure.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from rodbot import ForwardSolver, load_problem
from tests.factories import PROBLEMS
from tests.golden.generate import PROBLEM_NAMES, solve_ik

GOLDEN = Path(__file__).resolve().parent / "golden"
RELATIVE_TOLERANCE = 1e-10  # of the robot length (positions), of the largest base force (forces)
GOLDEN_COMMIT = "bb07985"
# files regenerated deliberately since, for an intended change of the statics: problem -> commit
# (paper_robot: its friction became the rope-only reading with T = 0.1 N and springs at their anchors,
# decided by scripts/friction_readings.py, docs/friction.md, at f8932a6; then the energy-consistent
# sliding crossing became the default, docs/model.md section 8, at 6b0b7f1)
REGENERATED = {"paper_robot": "6b0b7f1"}


def _golden(name: str) -> dict:
    return json.loads((GOLDEN / f"{name}.json").read_text())


def _note(name: str, golden: dict) -> str:
    """Hint for a failure: the problem file may have changed since the golden file was written."""
    current = hashlib.sha256((PROBLEMS / f"{name}.toml").read_bytes()).hexdigest()
    if current != golden["problem_file_sha256"]:
        return (f" (problems/{name}.toml changed since {golden['source_commit'][:7]}: if the change of the "
                f"statics is intended, regenerate tests/golden deliberately, see tests/golden/generate.py)")
    return ""


# tendon-driven robots came after the golden commit, so it has no results for them to pin;
# tests/test_tendons.py checks them against closed forms and each other, tests/test_tendon_reference.py
# against an independent shooting oracle
TENDON_PROBLEMS = ("tdcr_two_segment", "tendon_single_gravity", "tendon_robot_till")


def test_every_bundled_problem_has_a_golden_file() -> None:
    assert sorted(p.stem for p in PROBLEMS.glob("*.toml")) == sorted(PROBLEM_NAMES + TENDON_PROBLEMS)
    # tendon_reference.json holds the tendon oracle's tips (tests/tendon_reference.py), not a problem's
    assert sorted(p.stem for p in GOLDEN.glob("*.json") if p.stem != "tendon_reference") == sorted(PROBLEM_NAMES)


@pytest.mark.parametrize("name", PROBLEM_NAMES)
def test_golden_values_are_converged_solves(name: str) -> None:
    golden = _golden(name)
    assert golden["source_commit"].startswith(REGENERATED.get(name, GOLDEN_COMMIT)), golden["source_commit"]
    # the status of a converged solve was Ipopt's name at bb07985, rodbot's own since
    assert golden["success"] and golden["status"] in ("Solve_Succeeded", "converged"), golden["message"]
    assert golden["max_residual"] < 1e-10
    positions = np.array(golden["disk_positions"])
    assert positions.shape[0] == 3 and positions.shape[1] >= 2 and np.all(np.isfinite(positions))
    # not a straight, unloaded robot: every problem bends or (parallel robot) tilts its platform
    assert np.linalg.norm(positions[:, -1] - [0.0, 0.0, golden["robot_length"]]) > 1e-3 or "ik" in golden
    rotation = np.array(golden["tip_rotation"])
    assert np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert len(golden["base_axial_forces"]) == len(golden["actuation_rods"])
    if "ik" in golden:
        assert golden["ik"]["reached"] and golden["ik"]["success"], golden["ik"]["message"]
        assert np.abs(positions[:, -1] - golden["ik"]["target_position"]).max() < 1e-8
        assert np.arccos(np.clip(rotation[0, 0], -1, 1)) == pytest.approx(np.radians(10.0), abs=1e-7)


def _solve_current(name: str, golden: dict):
    """The current code's result for `name`, solved as tests/golden/generate.py solves it."""
    problem = load_problem(PROBLEMS / f"{name}.toml")
    if "ik" not in golden:
        return ForwardSolver(problem).solve()
    ik = solve_ik(problem)
    assert ik.reached and ik.success, ik.message
    # IK converges to its tolerance only (1e-9 m): its rod lengths agree to about that
    assert np.abs(ik.rod_lengths - golden["ik"]["rod_lengths"]).max() < 10 * golden["ik"]["position_tolerance"]
    # the forward statics at the golden rod lengths are unique: compared to solver precision below
    at_golden_lengths = problem.with_rod_lengths(np.array(golden["rod_lengths"]))
    return ForwardSolver(at_golden_lengths).solve()


# the parallel robot's case (an IK of its own, 15-20 s) runs in the slow step
@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.slow) if name == "parallel_robot" else name
                                  for name in PROBLEM_NAMES])
def test_current_code_reproduces_golden_statics(name: str) -> None:
    golden = _golden(name)
    result = _solve_current(name, golden)
    note = _note(name, golden)
    assert result.success, result.message + note
    length = golden["robot_length"]
    assert np.array(golden["disk_positions"]).shape == result.disk_positions.shape, note
    position_error = np.abs(result.disk_positions - np.array(golden["disk_positions"])).max()
    assert position_error <= RELATIVE_TOLERANCE * length, f"disk positions {position_error:.2e} m off{note}"
    rotation_error = np.abs(result.tip_rotation - np.array(golden["tip_rotation"])).max()
    assert rotation_error <= RELATIVE_TOLERANCE, f"tip rotation {rotation_error:.2e} off{note}"
    assert [rod.name for rod in result.actuation_rods] == golden["actuation_rods"], note
    force_scale = max(np.abs(np.array(list(golden["base_forces"].values()))).max(), 1e-12)
    force_error = np.abs(np.array([rod.base_axial_force for rod in result.actuation_rods])
                         - np.array(golden["base_axial_forces"])).max(initial=0.0)
    assert force_error <= RELATIVE_TOLERANCE * force_scale, f"base axial forces {force_error:.2e} N off{note}"
    vectors = {rod.name: rod.base_force for rod in result.rods}
    assert sorted(vectors) == sorted(golden["base_forces"]), note
    vector_error = max(np.abs(vectors[k] - np.array(v)).max() for k, v in golden["base_forces"].items())
    assert vector_error <= RELATIVE_TOLERANCE * force_scale, f"base forces {vector_error:.2e} N off{note}"
