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
from rodbot.formulation.optimisation import LENGTH_SCALE
from rodbot.tasks.square_ik import path_extrapolation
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
    # its parameters are the forward solver's own packing of the problem at those rod lengths
    np.testing.assert_array_equal(square.parameters,
                                  solver.forward.parameter_values(solver.problem.with_rod_lengths(square.rod_lengths)))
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


def test_path_extrapolation_is_exact_for_polynomials_of_the_arc_length() -> None:
    # uneven steps along a straight line in 3 target coordinates: the weights are Lagrange's in the arc length
    direction = np.array([0.6, 0.0, -0.8])
    arc = np.array([0.0, 1.0, 2.1, 2.9, 4.0, 5.2, 6.1]) * 1e-3
    targets = arc[:, None] * direction[None, :]
    weights = path_extrapolation(targets[:-1], targets[-1])
    assert weights is not None and weights.size == 6
    for degree in range(6):
        values = (arc / 1e-3) ** degree  # a polynomial of degree <= 5 of the arc length, extrapolated exactly
        assert abs(weights @ values[:-1] - values[-1]) < 1e-9 * max(1.0, abs(values[-1]))
    assert abs(weights.sum() - 1.0) < 1e-12


def test_path_extrapolation_refuses_a_corner_and_a_long_step() -> None:
    steps = np.arange(6)[:, None] * np.array([[1e-3, 0.0, 0.0]])
    # a quarter turn at the last target: no degree extrapolates the targets within the tolerance
    assert path_extrapolation(steps, steps[-1] + np.array([0.0, 1e-3, 0.0])) is None
    # a step 20 times the earlier ones: every degree's weights are too large (a line: the targets fit)
    weights = path_extrapolation(steps, steps[-1] + np.array([20e-3, 0.0, 0.0]))
    assert weights is None
    # straight on, the same step: degree five
    weights = path_extrapolation(steps, steps[-1] + np.array([1e-3, 0.0, 0.0]))
    assert weights is not None and weights.size == 6


def test_trajectory_predictor_converges_to_the_cold_answers(solver: InverseSolver, published: IKResult) -> None:
    # eight poses 1 mm apart on a circle of 20 mm: from the fifth on, the start is extrapolated along the path
    # by a polynomial of degree 3 and more (at degree 2 it is the secant predictor: three targets span the plane)
    angles = np.arange(1, 9) * 0.05
    targets = [IKTarget(PUBLISHED.position + 0.02 * np.array([np.cos(a) - 1, np.sin(a), 0]), PUBLISHED.rotation)
               for a in angles]
    square = solver.square(PUBLISHED)
    square.reset()
    params = solver._square_parameters(solver.problem)
    weights = np.concatenate([np.full(3, 1 / solver.forward.nlp.scales.length), np.full(4, 2.0)])
    results, starts, secants, previous = [], [], [], published
    for target in targets:
        parameters = np.concatenate([params, square.target_values(target)])
        history = list(square._solved)
        if len(history) >= 4:
            w0 = np.concatenate([previous.statics.solution, (previous.rod_lengths - square.reference) / LENGTH_SCALE])
            starts.append(square._predicted(w0, parameters))
            # the first-order secant predictor (the last two moves), written out here
            (p2, w2), (p1, w1), (p0, w_last) = history[-3:]
            moves = np.column_stack([(p0[-7:] - p1[-7:]) * weights, (p0[-7:] - p2[-7:]) * weights])
            c = np.linalg.lstsq(moves, (parameters[-7:] - p0[-7:]) * weights, rcond=None)[0]
            secants.append(w_last + np.column_stack([w_last - w1, w_last - w2]) @ c)
        previous = solver.solve(target, warm_start=previous, method="square")
        assert previous.method == "square" and previous.reached, previous.message
        results.append(previous)
    assert len(starts) == 4
    # degrees 3, 4, 5, 6: each about ten times closer to the solution than the one before (measured 0.10,
    # 0.013, 0.0014, 0.0002 times the secant predictor's distance, in the max norm of the scaled unknowns)
    for start, secant, result, bound in zip(starts, secants, results[4:], (0.3, 0.04, 0.005, 0.001)):
        solution = np.concatenate([result.statics.solution, (result.rod_lengths - square.reference) / LENGTH_SCALE])
        assert np.abs(start - solution).max() < bound * np.abs(secant - solution).max()
    # the next target at the same loads is predicted; under other gravity the history does not apply
    w_last = np.concatenate([results[-1].statics.solution, (results[-1].rod_lengths - square.reference) / LENGTH_SCALE])
    following = square.target_values(IKTarget(PUBLISHED.position + 0.02 * np.array([np.cos(0.45) - 1, np.sin(0.45), 0]),
                                              PUBLISHED.rotation))
    assert square._predicted(w_last, np.concatenate([params, following])) is not w_last
    heavier = solver.forward.parameter_values(replace(solver.problem, gravity=1.5 * solver.problem.gravity))
    assert not np.array_equal(heavier, params)
    assert square._predicted(w_last, np.concatenate([heavier, following])) is w_last
    # each point again by the reduced space, cold (no history, no predictor): the same rod lengths
    for target, result in zip(targets[3:], results[3:]):
        cold = solver.solve(target, method="reduced_space")
        assert cold.reached, cold.message
        assert np.abs(cold.rod_lengths - result.rod_lengths).max() < 1e-8  # measured 4e-11 to 2e-10 m
