"""Inverse kinematics: round trips, unreachable targets, bounds that hold exactly."""

from __future__ import annotations

import numpy as np
import pytest

from rodbot import configuration_to_rod_lengths, load_problem
from rodbot.tasks.forward import ForwardSolver
from rodbot.tasks.inverse import ActuationBounds, IKTarget, InverseSolver
from tests.factories import PAPER_CONFIGURATIONS, PROBLEMS, configured, limited_module, paper_problem


@pytest.fixture(scope="module")
def module_ik() -> InverseSolver:
    return InverseSolver(limited_module())  # tests/test_optimisation.py's robot: one optimiser build for both


@pytest.fixture(scope="module")
def robot_ik() -> InverseSolver:
    return InverseSolver(configured(paper_problem(4), PAPER_CONFIGURATIONS["Conf1"], tip_mass=0.1))


def _pose_at(ik: InverseSolver, change: np.ndarray):
    known = ik.problem.with_rod_lengths(ik.problem.rod_lengths + change)
    result = ik.forward.solve(known)
    assert result.success
    return result


# The full rod-length change moves the tip by 72 mm and takes 16 Gauss-Newton iterations, 10 of whose
# trial steps fail their forward solve after 100 Ipopt iterations each (about 50 s); a quarter of it
# (40 mm, 5 iterations, about 1 s) checks the same round trip quicker. Both are slow: the 4-disk paper
# robot's optimisation NLP takes about 30 s to build; the single module's full-pose round trip stays default.
@pytest.mark.slow
@pytest.mark.parametrize("scale", [0.25, 1.0])
def test_round_trip_to_a_tip_position(robot_ik: InverseSolver, scale: float) -> None:
    pose = _pose_at(robot_ik, scale * np.array([1.5, -0.7, 0.4, -1.0, 0.8, 0.3]) * 1e-3)
    result = robot_ik.solve(IKTarget(pose.tip_position))
    assert result.reached and result.success, result.message
    assert np.linalg.norm(result.statics.tip_position - pose.tip_position) < 1e-6
    bounds = robot_ik.default_bounds()
    assert np.all(result.rod_lengths >= bounds.length_lower) and np.all(result.rod_lengths <= bounds.length_upper)


def test_round_trip_to_a_full_pose(module_ik: InverseSolver) -> None:
    pose = _pose_at(module_ik, np.array([2.0, -1.5, 0.5]) * 1e-3)
    result = module_ik.solve(IKTarget(pose.tip_position, pose.tip_rotation))
    assert result.reached, result.message
    assert np.linalg.norm(result.statics.tip_position - pose.tip_position) < 1e-6
    assert result.orientation_error < 1e-5


# "far": outside what 240 mm bent by at most pi/2 can reach, 47 iterations, most trial steps failing
# their forward solve after 100 Ipopt iterations (about 50 s); "stroke": a pose 3 mm of rod length
# away, outside a 0.5 mm stroke, 14 iterations (about 1 s), the same claims by default.
@pytest.mark.parametrize("case", ["stroke", pytest.param("far", marks=pytest.mark.slow)])
def test_unreachable_target_gives_the_closest_pose_without_exception(module_ik: InverseSolver, case: str) -> None:
    if case == "far":
        target, bounds, distance = np.array([0.3, 0.0, 0.05]), None, 0.1
    else:
        target = _pose_at(module_ik, np.array([2.0, -1.5, 0.5]) * 1e-3).tip_position
        bounds, distance = ActuationBounds.stroke(module_ik.problem, 5e-4), 0.05
    # the reduced space's closest pose (the NLP's, which may prestress the module closer, is
    # checked in test_optimisation.py)
    result = module_ik.solve(IKTarget(target), bounds=bounds, method="reduced_space")
    assert not result.reached
    assert result.success, result.message
    assert result.position_error == pytest.approx(np.linalg.norm(result.statics.tip_position - target))
    assert result.position_error > distance
    assert result.active_bounds  # pushed against its stroke limits


def test_tight_stroke_limits_hold_exactly_and_are_reported(module_ik: InverseSolver) -> None:
    pose = _pose_at(module_ik, np.array([2.0, -1.5, 0.5]) * 1e-3)
    bounds = ActuationBounds.stroke(module_ik.problem, 5e-4)
    result = module_ik.solve(IKTarget(pose.tip_position), bounds=bounds)
    assert not result.reached
    assert np.all(result.rod_lengths >= bounds.length_lower - 1e-12)
    assert np.all(result.rod_lengths <= bounds.length_upper + 1e-12)
    on_bound = np.isclose(result.rod_lengths, bounds.length_lower, atol=1e-9, rtol=0) | np.isclose(
        result.rod_lengths, bounds.length_upper, atol=1e-9, rtol=0)
    assert on_bound.any()
    reported = {name.split(".")[0] for name in result.active_bounds if ".length." in name}
    assert reported == {module_ik.names[j] for j in np.flatnonzero(on_bound)}


def test_force_limits_hold(module_ik: InverseSolver) -> None:
    pose = _pose_at(module_ik, np.array([4.0, -3.0, -1.0]) * 1e-3)
    unlimited = module_ik.solve(IKTarget(pose.tip_position))
    peak = max(abs(rod.base_axial_force) for rod in unlimited.statics.actuation_rods)
    bounds = ActuationBounds.stroke(module_ik.problem, 0.01, force_limit=0.5 * peak)
    limited = module_ik.solve(IKTarget(pose.tip_position), bounds=bounds)
    forces = np.array([rod.base_axial_force for rod in limited.statics.actuation_rods])
    assert np.all(np.abs(forces) <= 0.5 * peak + 1e-4)
    assert any(".force." in name for name in limited.active_bounds)


def _bench_configurations(count: int = 50) -> list[np.ndarray]:
    """scripts/bench_ik.py's reachable configurations (seed 1, its order of draws), shape (2, 2) each [rad]."""
    rng = np.random.default_rng(1)
    return [np.column_stack([rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)]) for _ in range(count)]


# two of bench_ik.py's reachable targets where the cold in-NLP IK from the file's actuation crawled
# with casadi 3.8.2 (Ipopt 3.14.19, MUMPS 5.8.2): target 25 in 246 Ipopt iterations (240 s), target
# 31 not ended after 7 minutes; from the constant-curvature start 16 and 21 iterations (about 2 s each)
# The reduced space from the file's actuation reached 6 of the 50 (target 25 NOT converged 20.95 mm
# away after 50 iterations); from the constant-curvature start all 50
@pytest.mark.slow  # the 8-disk paper robot's optimisation NLP (about 15-20 s to build) and two cold IKs
@pytest.mark.parametrize("method", ["nlp", "reduced_space"])
def test_cold_ik_reaches_bench_targets_that_crawled_from_the_files_actuation(method: str) -> None:
    problem = paper_problem(8)
    ik = InverseSolver(problem, method=method)  # type: ignore[arg-type]
    bounds = ik.default_bounds()
    configurations = _bench_configurations()
    for index in (25, 31):
        lengths = configuration_to_rod_lengths(problem.robot, configurations[index])
        ik.forward.discard_factorisation()
        pose = ik.forward.solve(problem.with_rod_lengths(lengths))
        assert pose.success
        result = ik.solve(IKTarget(pose.tip_position), bounds)
        assert result.reached and result.success, result.message
        assert result.iterations <= 60, result.message
        assert np.all(result.rod_lengths >= bounds.length_lower) and np.all(result.rod_lengths <= bounds.length_upper)
        assert result.limit_violation <= 1e-6  # the material rows (the file's allowable strain)
        # an independent cold forward solve at the rod lengths found puts the tip on the target
        ik.forward.discard_factorisation()
        check = ik.forward.solve(problem.with_rod_lengths(result.rod_lengths))
        assert check.success
        assert np.linalg.norm(check.tip_position - pose.tip_position) < 1e-6


def test_first_order_optimality_counts_only_the_limits_that_block_the_descent() -> None:
    # phi = |e - J y|^2 / 2 by y = dL / 1 mm: its gradient at y = 0 is -J^T e (e in mm)
    from rodbot.tasks.reduced_space import _Rows, _stationarity

    jacobian = np.array([[2.0, 0.0], [0.0, 1.0]])
    error = np.array([3.0, 0.0]) * 1e-3  # m: only rod 0 reduces it, by lengthening
    size = np.linalg.norm(jacobian) * 3.0
    no_rows = _Rows(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), [], [], [], [])
    free = ActuationBounds(np.full(2, -1.0), np.full(2, 1.0))
    lengths = np.zeros(2)
    assert _stationarity(error, jacobian, no_rows, np.zeros((0, 2)), lengths, free) == pytest.approx(6.0 / size)
    # rod 0 on its upper stroke: lengthening is blocked, a KKT point with multiplier 6
    upper = ActuationBounds(np.full(2, -1.0), np.array([0.0, 1.0]))
    assert _stationarity(error, jacobian, no_rows, np.zeros((0, 2)), lengths, upper) == pytest.approx(0.0, abs=1e-15)
    # ... on its lower stroke instead: lengthening is free, the gradient counts in full
    lower = ActuationBounds(np.array([0.0, -1.0]), np.full(2, 1.0))
    assert _stationarity(error, jacobian, no_rows, np.zeros((0, 2)), lengths, lower) == pytest.approx(6.0 / size)
    # a row at its upper bound whose value grows with rod 0 (1 per mm) blocks it as the stroke did
    row = _Rows(np.array([1.0]), np.array([-np.inf]), np.array([1.0]), np.ones(1), ["force"], [0], [], [])
    slope = np.array([[1e3, 0.0]])  # per m
    assert _stationarity(error, jacobian, row, slope, lengths, free) == pytest.approx(0.0, abs=1e-15)
    # ... and one that grows with rod 1 does not: the gradient's rod-0 part is left
    assert _stationarity(error, jacobian, row, np.array([[0.0, 1e3]]), lengths, free) == pytest.approx(6.0 / size)


def _bench_unreachable_targets(problem) -> list[np.ndarray]:
    """scripts/bench_ik.py's unreachable targets [m] (seed 1, drawn after its 50 reachable configurations)."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)
    directions = rng.normal(size=(10, 3))
    directions[:, 2] = np.abs(directions[:, 2])
    return [1.2 * problem.robot.length * d / np.linalg.norm(d) for d in directions]


# bench_ik.py's unreachable target 7 (82 degrees from the axis): the closest pose bends module 1 to
# its strokes. The reduced-space search reached it in about 30 iterations but its stopping test (the
# predicted decrease) did not see it; after 50 it was set aside and both methods' own paths from the
# file's actuation ended NOT converged, 303 and 315 mm away (the NLP's after 150 s, outside the limits)
@pytest.mark.slow  # the 8-disk paper robot's optimisation NLP (about 15-20 s to build), a far IK
def test_far_target_whose_closest_pose_sits_on_the_strokes_is_found_and_first_order_optimal() -> None:
    problem = paper_problem(8)
    ik = InverseSolver(problem)
    bounds = ik.default_bounds()
    target = _bench_unreachable_targets(problem)[7]
    result = ik.solve(IKTarget(target), bounds)
    assert result.success and not result.reached, result.message
    assert result.limit_violation <= 1e-6
    assert result.iterations <= 50, result.message
    lengths = result.rod_lengths
    upper = np.isclose(lengths, bounds.length_upper, rtol=0, atol=1e-12)
    lower = np.isclose(lengths, bounds.length_lower, rtol=0, atol=1e-12)
    assert upper.any() and lower.any()
    # independently: no move of one rod length by 0.05 mm that the strokes allow brings the tip
    # closer, by forward solves (a first-order descent of the rod at the smallest slope of the
    # start, 2.5 mm per mm, would gain about 0.1 mm)
    step = 5e-5
    for j in range(lengths.size):
        for sign in (1.0, -1.0):
            if (sign > 0 and upper[j]) or (sign < 0 and lower[j]):
                continue
            moved = lengths.copy()
            moved[j] += sign * step
            pose = ik.forward.solve(problem.with_rod_lengths(moved), warm_start=result.statics)
            assert pose.success
            assert np.linalg.norm(pose.tip_position - target) >= result.position_error - 1e-6
    # and the in-NLP IK from there, a different method, ends at the same distance
    nlp = ik.solve(IKTarget(target), bounds, warm_start=result, method="nlp")
    assert nlp.success, nlp.message
    assert nlp.position_error == pytest.approx(result.position_error, abs=1e-6)


# Tips of forward solves with the file's friction at random configurations (seed 11, drawn as
# scripts/bench_ik.py draws its reachable ones): on 9 and 14 the in-NLP IK from the file's actuation
# ended NOT converged after 430 and 442 Ipopt iterations (445 s and 58 s), and the reduced-space
# search at the friction law's own relaxation stalled 0.09 and 1.8 mm away after 50 iterations
@pytest.mark.slow  # the 8-disk paper robot with friction: the optimisation NLP (15-20 s to build), two IKs
def test_friction_ik_reaches_tips_of_friction_solves_through_the_looser_relaxations() -> None:
    problem = paper_problem(8, friction=True)
    ik = InverseSolver(problem)
    rng = np.random.default_rng(11)
    configurations = [np.column_stack([rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)])
                      for _ in range(15)]
    bounds = ik.default_bounds()
    for index in (9, 14):
        lengths = configuration_to_rod_lengths(problem.robot, configurations[index])
        pose = ik.forward.solve(problem.with_rod_lengths(lengths))
        assert pose.success, pose.message
        result = ik.solve(IKTarget(pose.tip_position), bounds)
        assert result.reached and result.success, result.message
        assert result.iterations <= 60, result.message
        assert np.all(result.rod_lengths >= bounds.length_lower) and np.all(result.rod_lengths <= bounds.length_upper)
        # independently: a cold forward solve with friction (from the straight state, as the target's
        # own) at the rod lengths found puts the tip on the target
        check = ForwardSolver(problem).solve(problem.with_rod_lengths(result.rod_lengths))
        assert check.success, check.message
        assert np.linalg.norm(check.tip_position - pose.tip_position) < 1e-6
