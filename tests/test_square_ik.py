"""The square IK (statics and pose error solved together) on the continuum Stewart-Gough robot.

Six rod lengths and a pose target: a square system. Checked against the reduced-space IK (an
independent method: Gauss-Newton over forward solves), against a cold forward solve at the rod
lengths it returns (the answer is an equilibrium at the target), and on requests it cannot answer
by itself: a stroke that binds and an unreachable pose go to the fallback, and neither is reported
reached. A coarse discretisation (4 elements per rod, 1189 unknowns) keeps the file fast; the
method does not depend on it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rodbot import load_problem
from rodbot.description.errors import ProblemError
from rodbot.results.inverse import IKResult
from rodbot.tasks.inverse import IKTarget, InverseSolver
from tests.factories import PROBLEMS

PUBLISHED = IKTarget(np.array([0.0, 0.0, 0.4]), Rotation.from_euler("y", 10.0, degrees=True).as_matrix())
# off every symmetry plane, each tens of mm and about 0.1 rad from the published target
POSES = [
    IKTarget(np.array([0.03, -0.02, 0.43]), Rotation.from_rotvec([0.08, -0.12, 0.15]).as_matrix()),
    IKTarget(np.array([-0.02, 0.01, 0.38]), Rotation.from_rotvec([-0.05, 0.1, -0.2]).as_matrix()),
    IKTarget(np.array([0.0, 0.04, 0.41]), Rotation.from_rotvec([0.1, 0.0, 0.05]).as_matrix()),
]


@pytest.fixture(scope="module")
def solver() -> InverseSolver:
    problem = load_problem(PROBLEMS / "parallel_robot.toml", ["discretization.elements_per_length=4"])
    return InverseSolver(problem, position_tolerance=1e-9, orientation_tolerance=1e-8, method="reduced_space")


@pytest.fixture(scope="module")
def published(solver: InverseSolver) -> IKResult:
    result = solver.solve(PUBLISHED)
    assert result.reached, result.message
    return result


@pytest.mark.parametrize("index", range(len(POSES)))
def test_square_ik_agrees_with_the_reduced_space(solver: InverseSolver, published: IKResult, index: int) -> None:
    target = POSES[index]
    reduced = solver.solve(target, warm_start=published, method="reduced_space")
    square = solver.solve(target, warm_start=published, method="square")
    assert reduced.reached and reduced.method == "reduced_space", reduced.message
    assert square.reached and square.success and square.method == "square", square.message
    # both are at the target to 1e-9 m and 1e-8 rad; measured: rod lengths within 2e-11 m
    assert np.abs(square.rod_lengths - reduced.rod_lengths).max() < 1e-7
    assert square.position_error <= 1e-9 and square.orientation_error <= 1e-8
    reduced_turn = Rotation.from_matrix(reduced.statics.tip_rotation.T @ square.statics.tip_rotation).magnitude()
    assert reduced_turn < 1e-6


def test_square_ik_answer_is_an_equilibrium(solver: InverseSolver, published: IKResult) -> None:
    target = POSES[0]
    square = solver.solve(target, warm_start=published, method="square")
    assert square.method == "square", square.message
    # a cold forward solve at those rod lengths, from the constant-curvature guess: nothing of the IK's state
    forward = solver.forward.solve(solver.problem.with_rod_lengths(square.rod_lengths))
    assert forward.success, forward.message
    assert np.linalg.norm(forward.tip_position - target.position) < 1e-9  # measured 1.5e-13 m
    assert Rotation.from_matrix(target.rotation @ forward.tip_rotation.T).magnitude() < 1e-8


def test_binding_stroke_falls_back_and_holds(solver: InverseSolver, published: IKResult) -> None:
    target = POSES[2]
    free = solver.solve(target, warm_start=published, method="square")
    assert free.method == "square", free.message
    bounds = solver.default_bounds()
    rod = int(np.argmax(free.rod_lengths - bounds.length_lower))
    upper = bounds.length_upper.copy()
    upper[rod] = free.rod_lengths[rod] - 1e-3  # 1 mm short of what the target needs
    tight = replace(bounds, length_upper=upper)
    result = solver.solve(target, tight, warm_start=published, method="square")
    assert result.method != "square"
    assert "the square solve ended outside the strokes" in result.message
    assert np.all(result.rod_lengths <= tight.length_upper) and np.all(result.rod_lengths >= tight.length_lower)
    assert not result.reached  # six equations, one rod held: the pose is out of reach
    assert result.position_error > 1e-5


def test_unreachable_pose_is_not_reached(solver: InverseSolver, published: IKResult) -> None:
    bounds = solver.default_bounds()
    # 0.56 m high: the rods would need about 0.556 m, beyond their strokes (0.537 m at most)
    target = IKTarget(np.array([0.0, 0.0, 0.56]), PUBLISHED.rotation)
    result = solver.solve(target, bounds, warm_start=published, method="square")
    assert not result.reached, result.message
    assert result.method != "square"
    assert np.all(result.rod_lengths <= bounds.length_upper) and np.all(result.rod_lengths >= bounds.length_lower)
    assert result.position_error > 1e-3


def test_trajectory_chooses_the_square_ik(solver: InverseSolver, published: IKResult) -> None:
    angles = np.linspace(0.05, 0.2, 4)
    targets = [IKTarget(PUBLISHED.position + 0.02 * np.array([np.cos(a) - 1, np.sin(a), 0]), PUBLISHED.rotation)
               for a in angles]
    results = solver.trajectory(targets, start=published)
    assert [r.method for r in results[1:]] == ["square"] * 3
    assert all(r.reached for r in results), [r.message for r in results]
    # the last point again by the reduced space, cold: the same rod lengths
    check = solver.solve(targets[-1], method="reduced_space")
    assert np.abs(check.rod_lengths - results[-1].rod_lengths).max() < 1e-7


def test_square_ik_needs_a_square_problem(solver: InverseSolver) -> None:
    position_only = IKTarget(np.array([0.0, 0.0, 0.4]))
    assert not solver.square_applies(position_only)
    with pytest.raises(ProblemError) as error:
        solver.solve(position_only, method="square")
    assert error.value.field == "method"
