"""Inverse kinematics: round trips, unreachable targets, bounds that hold exactly."""

from __future__ import annotations

import numpy as np
import pytest

from rodbot import configuration_to_rod_lengths, load_problem
from rodbot.tasks.inverse import ActuationBounds, IKTarget, InverseSolver
from tests.factories import PAPER_CONFIGURATIONS, PROBLEMS, configured, paper_problem


@pytest.fixture(scope="module")
def module_ik() -> InverseSolver:
    return InverseSolver(load_problem(PROBLEMS / "single_module.toml"))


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
# (40 mm, 5 iterations, about 1 s) checks the same round trip on the redundant robot by default.
@pytest.mark.parametrize("scale", [0.25, pytest.param(1.0, marks=pytest.mark.slow)])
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
@pytest.mark.slow  # the 8-disk paper robot's optimisation NLP (about 15-20 s to build) and two cold IKs
def test_cold_ik_reaches_bench_targets_that_crawled_from_the_files_actuation() -> None:
    problem = paper_problem(8)
    ik = InverseSolver(problem)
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
