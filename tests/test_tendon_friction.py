"""Friction along tendons (per-disk model): the capstan ratio, the law at every hole, paths with stick and slip."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from rodbot import DiskLoad, Discretization, ForwardSolver, Problem, ProblemError, load_problem
from rodbot.description.problem import Friction
from rodbot.tasks.path import solve_path
from tests.factories import PROBLEMS
from tests.test_tendons import LENGTH, OFFSET, tendon_robot

MU = 0.2
TENSION = 10.0  # N


@lru_cache(maxsize=None)
def friction_solver(disks: int) -> ForwardSolver:
    """One tendon at +x, pulled at TENSION, friction MU at every hole it passes."""
    problem = Problem(tendon_robot(disks, np.array([[OFFSET], [0.0]])), np.zeros(0),
                      tendon_actuation=np.array([TENSION]), friction=Friction(MU),
                      discretization=Discretization(4, 16))
    return ForwardSolver(problem)


def tendon_path(result, robot) -> np.ndarray:
    """The tendon's holes in the world frame, from the solved disk poses, shape (3, disks)."""
    hole = np.append(robot.modules[0].tendons.holes_base[:, 0], 0.0)
    return np.einsum("ijd,j->id", result.disk_rotations, hole) + result.disk_positions


def turning_angles(points: np.ndarray) -> np.ndarray:
    """Angle between consecutive chords of a polyline at each inner point [rad]."""
    chords = np.diff(points, axis=1)
    units = chords / np.linalg.norm(chords, axis=0)
    return np.arccos(np.clip(np.sum(units[:, 1:] * units[:, :-1], axis=0), -1.0, 1.0))


def on_the_bound(friction: np.ndarray, bound: np.ndarray, slip: np.ndarray) -> None:
    """|friction| equals the bound mu N as the relaxed law allows: short of it by about delta / |slip|."""
    shortfall = 1.0 - np.abs(friction) / bound
    assert np.all(np.abs(shortfall) <= 2 * Friction(MU).regularisation / np.abs(slip) + 1e-9), shortfall


def test_pulled_tendon_shows_the_capstan_ratio_and_converges_as_disks_are_added() -> None:
    errors = []
    for disks in (5, 10, 20):
        solver = friction_solver(disks)
        # an out-of-plane tip force makes the tendon's path a space curve
        robot = solver.problem.robot
        problem = solver.problem.with_loads((DiskLoad(robot.disk_count - 1, np.array([0.0, 0.3, 0.0])),))
        result = solver.solve(problem)
        assert result.success, result.message
        tendon = result.tendons[0]
        # pulled from the straight state: the tendon slides toward the base through every hole
        assert tendon.contact[1:-1] == ("slip_proximal",) * (disks - 1)
        theta = float(np.sum(turning_angles(tendon_path(result, robot))))
        assert theta > 0.4
        errors.append(abs(tendon.tensions[-1] / tendon.tensions[0] / np.exp(-MU * theta) - 1.0))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # observed: 8.1e-5, 2.1e-5, 5.3e-6 relative without the side load, rate 2.0
    assert errors[-1] < 1e-4 and np.all(rates > 1.7), (errors, rates)


def test_every_hole_holds_the_tendon_on_the_coulomb_bound() -> None:
    solver = friction_solver(10)
    result = solver.solve()
    assert result.success, result.message
    tendon = result.tendons[0]
    half = 0.5 * turning_angles(tendon_path(result, solver.problem.robot))
    before, after = tendon.tensions[:-1], tendon.tensions[1:]
    # along the bisector of the two segments the hole takes (T_before - T_after) cos(half angle);
    # across it (T_before + T_after) sin(half angle); the tendon slips, so the first is mu times the second
    along, across = (before - after) * np.cos(half), (before + after) * np.sin(half)
    on_the_bound(along, MU * across, tendon.slip[1:-1])
    np.testing.assert_allclose(tendon.friction_force[1:-1], along, rtol=1e-9)
    np.testing.assert_allclose(tendon.normal_force[1:-1], across, rtol=1e-9)
    # a tendon of steel stretched by its tension: the slip at each hole is how much less tendon lies
    # beyond it than in the straight state (its path shortened and stretched)
    assert np.all(tendon.slip[1:-1] < 0)


def test_zero_coefficient_reproduces_the_frictionless_tendon() -> None:
    solver = friction_solver(8)
    frictionless = ForwardSolver(solver.problem.with_friction(None))
    free = frictionless.solve()
    rubbed = solver.solve(solver.problem.with_friction(Friction(0.0)))
    assert free.success and rubbed.success
    np.testing.assert_allclose(rubbed.disk_positions, free.disk_positions, rtol=0, atol=1e-10 * LENGTH)
    np.testing.assert_allclose(rubbed.tendons[0].tensions, TENSION, rtol=0, atol=1e-8)


def test_pull_and_release_path_slips_back_and_leaves_hysteresis() -> None:
    solver = friction_solver(8)
    problem = solver.problem
    tensions = [0.0, 5.0, 10.0, 7.5, 5.0]
    path = solve_path(solver, [problem.with_tendon_actuation([t]) for t in tensions])
    assert path.success, path.message
    up, top, down = path.steps[1], path.steps[2], path.steps[4]
    assert up.tendons[0].contact[1:-1] == ("slip_proximal",) * 7
    # released: the robot unbends, the tendon's path lengthens and the tendon slides back toward its
    # end through every hole, where it now pulls harder than at the base; friction points the other way
    released = down.tendons[0]
    assert released.contact[1:-1] == ("slip_distal",) * 7
    assert released.tensions[-1] > released.tensions[0] == pytest.approx(5.0)
    half = 0.5 * turning_angles(tendon_path(down, problem.robot))
    slipping = np.array([c == "slip_distal" for c in released.contact[1:-1]])
    before, after = released.tensions[:-1], released.tensions[1:]
    on_the_bound(((after - before) * np.cos(half))[slipping], (MU * (before + after) * np.sin(half))[slipping],
                 released.slip[1:-1][slipping])
    # hysteresis: at the same 5 N the tip on the way back is bent further than on the way out
    assert down.tip_position[0] > up.tip_position[0] + 1e-4
    assert top.tendons[0].tensions[-1] < TENSION
    # without friction the path retraces itself
    frictionless = ForwardSolver(problem.with_friction(None))
    free = solve_path(frictionless, [problem.with_friction(None).with_tendon_actuation([t]) for t in tensions])
    assert free.success
    np.testing.assert_allclose(free.steps[4].tip_position, free.steps[1].tip_position, atol=1e-10)


def test_friction_on_continuous_tendons_is_refused() -> None:
    with pytest.raises(ProblemError) as error:
        load_problem(PROBLEMS / "tdcr_two_segment.toml", ["model.tendons=continuous", "friction={coefficient=0.1}"])
    assert error.value.field == "friction.tendon_coefficient"
    # a coefficient of zero on the tendons leaves them frictionless in either model
    problem = load_problem(PROBLEMS / "tdcr_two_segment.toml",
                           ["model.tendons=continuous", "friction={coefficient=0.1, tendon_coefficient=0}"])
    assert problem.friction is not None and problem.friction.tendon_friction_coefficient == 0.0


def test_path_command_takes_tendon_columns(tmp_path) -> None:
    from rodbot import PathResult
    from rodbot.cli import main

    waypoints = tmp_path / "w.csv"
    waypoints.write_text("tendon_1_1,tip_fx\n2.0,0.0\n4.0,0.05\n")
    out = tmp_path / "path.json"
    code = main(["path", str(PROBLEMS / "tdcr_two_segment.toml"), "--set", "modules[0].disks=3", "--set",
                 "modules[1].disks=3", "--set", "friction={coefficient=0.1}", "--set",
                 "model.tendon_disk_force=resultant", "--waypoints", str(waypoints),
                 "--substeps", "2", "--quiet", "--json", str(out)])
    assert code == 0
    path = PathResult.read_json(out)
    # the file's 4 N on tendon 1, then +1, +2, +3, +4 N; tendon 5 stays at 2 N
    np.testing.assert_allclose([step.tendons[0].tensions[0] for step in path.steps], [4.0, 5.0, 6.0, 7.0, 8.0])
    np.testing.assert_allclose([step.tendons[4].tensions[0] for step in path.steps], 2.0)
    # pulled harder at every step: tendon 1 slides toward the base through every hole it passes
    assert all(step.tendons[0].contact[1:-1] == ("slip_proximal",) * 2 for step in path.steps[1:])
