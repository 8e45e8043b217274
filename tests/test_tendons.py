"""Tendon-driven robots: closed-form arcs, convergence of the two tendon models, slack, inputs, NLP size."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from rodbot import (ActuationRods, DiskLoad, Discretization, ForwardSolver, Material, Module, Problem, ProblemError,
                    Robot, RodSection, load_problem)
from rodbot.description.robot import Tendons
from tests.factories import PROBLEMS

STEEL = Material.from_poisson_ratio("steel", 200e9, 0.3, 0.0)
NO_RODS = ActuationRods(None, np.zeros((2, 0)), np.zeros((2, 0)))
LENGTH = 0.2  # m
OFFSET = 0.01  # m, the tendon's distance from the backbone


def tendon_robot(disks: int, holes: np.ndarray, modules: int = 1, disk_mass: float = 0.0) -> Robot:
    """`modules` modules of `disks` disks on a 1.4 mm steel backbone, tendons at `holes` (2, n) in every module."""
    tendons = Tendons(RodSection(3e-4, STEEL), holes, holes)
    module = Module(LENGTH / modules, disks, disk_mass, 0.015, NO_RODS, True, tendons)
    return Robot((module,) * modules, RodSection(1.4e-3, STEEL), "tendon_robot")


@lru_cache(maxsize=None)
def solver(disks: int, model: str, control: str = "tension", tendons: int = 1) -> ForwardSolver:
    holes = np.array([[OFFSET, -OFFSET], [0.0, 0.0]])[:, :tendons]
    problem = Problem(tendon_robot(disks, holes), np.zeros(0), tendon_model=model, tendon_control=control,
                      discretization=Discretization(4, 16))
    return ForwardSolver(problem)


def arc_tip(robot: Robot, tension: float) -> tuple[np.ndarray, float]:
    """Tip of the straight-routed tendon's arc, and its bending angle.

    With no gravity the composite section (backbone and tendon) carries no
    force or moment, so the backbone carries the tendon's reaction: the
    moment T r bends it at curvature kappa = T r / EI per unit reference
    length, and the force T compresses it to the stretch v3 = 1 - T / EA.
    """
    stiffness, axial = robot.backbone.bending_stiffness[0], robot.backbone.shear_stiffness[2]
    kappa, stretch = tension * OFFSET / stiffness, 1.0 - tension / axial
    bend = kappa * LENGTH
    return stretch / kappa * np.array([1.0 - np.cos(bend), 0.0, np.sin(bend)]), bend


@pytest.mark.parametrize("tension", [2.0, 10.0])
def test_continuous_tendon_bends_the_backbone_into_the_closed_form_arc(tension: float) -> None:
    ours = solver(10, "continuous")
    result = ours.solve(ours.problem.with_tendon_actuation([tension]))
    assert result.success, result.message
    tip, bend = arc_tip(ours.problem.robot, tension)
    assert np.linalg.norm(result.tip_position - tip) < 1e-6 * LENGTH
    # every backbone point lies on the circle through the base with centre (R, 0, 0)
    radius = tip[0] / (1.0 - np.cos(bend))
    backbone = result.rod("backbone")
    distance = np.hypot(backbone.position[0] - radius, backbone.position[2])
    assert np.max(np.abs(distance - radius)) < 1e-6 * LENGTH
    # the tip disk turned by the bending angle about y
    assert np.arccos(np.clip(result.tip_rotation[2, 2], -1, 1)) == pytest.approx(bend, abs=1e-9)
    assert result.tendon_tensions == pytest.approx([tension])


def test_per_disk_tendon_approaches_the_arc_at_second_order() -> None:
    tension = 10.0
    errors = []
    for disks in (5, 10, 20):
        ours = solver(disks, "per_disk")
        result = ours.solve(ours.problem.with_tendon_actuation([tension]))
        assert result.success, result.message
        errors.append(np.linalg.norm(result.tip_position - arc_tip(ours.problem.robot, tension)[0]))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # observed: errors 1.9e-3, 4.7e-4, 1.2e-4 of the length, rate 2.0
    assert np.all(rates > 1.8) and np.all(rates < 2.2), (errors, rates)
    assert errors[-1] < 1e-3 * LENGTH


@lru_cache(maxsize=None)
def two_module_problem(disks: int, model: str) -> Problem:
    """Two modules of `disks` disks, a tendon ending at each module's end, disk weights and a sideways tip load."""
    holes = np.array([[OFFSET, 0.0], [0.0, OFFSET]])
    tendons = (Tendons(RodSection(3e-4, STEEL), holes[:, :1], holes[:, :1]),
               Tendons(RodSection(3e-4, STEEL), holes[:, 1:], holes[:, 1:]))
    modules = tuple(Module(LENGTH / 2, disks, 2e-4 * 10 / disks, 0.015, NO_RODS, True, t) for t in tendons)
    robot = Robot(modules, RodSection(1.4e-3, STEEL), "two_modules")
    return Problem(robot, np.zeros(0), gravity=np.array([0.0, 0.0, -9.80665]),
                   loads=(DiskLoad(robot.disk_count - 1, np.array([0.05, 0.0, 0.0])),), tendon_model=model,
                   tendon_actuation=np.array([4.0, 2.0]), discretization=Discretization(4, 16))


@pytest.mark.slow  # a refinement sequence of both tendon models (about 7 s)
def test_per_disk_and_continuous_models_converge_to_each_other() -> None:
    gaps = []
    for disks in (4, 8, 16):
        tips = []
        for model in ("per_disk", "continuous"):
            result = ForwardSolver(two_module_problem(disks, model)).solve()
            assert result.success, result.message
            tips.append(result.tip_position)
        gaps.append(np.linalg.norm(tips[0] - tips[1]))
    rates = np.log2(np.array(gaps[:-1]) / np.array(gaps[1:]))
    # observed: the gap falls by 4 per halving of the disk spacing (second order)
    assert np.all(rates > 1.7), (gaps, rates)
    assert gaps[-1] < 2e-3 * LENGTH


@pytest.mark.parametrize("model", ["per_disk", "continuous"])
def test_negative_tension_demand_leaves_the_tendon_slack(model: str) -> None:
    two, one = solver(8, model, tendons=2), solver(8, model, tendons=1)
    slack = two.solve(two.problem.with_tendon_actuation([3.0, -5.0]))
    alone = one.solve(one.problem.with_tendon_actuation([3.0]))
    assert slack.success and alone.success
    assert slack.tendon_tensions == pytest.approx([3.0, 0.0], abs=0.0)
    # the robot does as if the slack tendon were not there
    np.testing.assert_allclose(slack.disk_positions, alone.disk_positions, rtol=0, atol=1e-12 * LENGTH)


def _chord_length(result, robot: Robot, tendon: int) -> float:
    """Per-disk path of `tendon` from the result's disk poses: straight from hole to hole."""
    hole = np.append(robot.modules[0].tendons.holes_base[:, tendon], 0.0)
    points = np.einsum("ijd,j->id", result.disk_rotations, hole) + result.disk_positions
    return float(np.sum(np.linalg.norm(np.diff(points, axis=1), axis=0)))


def test_displacement_control_stretches_the_tendon_by_its_compliance() -> None:
    ours = solver(8, "per_disk", "displacement", tendons=2)
    retraction = 2e-3
    result = ours.solve(ours.problem.with_tendon_actuation([retraction, -5e-3]))
    assert result.success, result.message
    robot = ours.problem.robot
    tension = result.tendon_tensions[0]
    assert tension > 0.1
    # E A (path length - free length) / free length, the path measured here from the disk poses
    free = LENGTH - retraction
    path = _chord_length(result, robot, 0)
    assert result.tendon_path_lengths[0] == pytest.approx(path, abs=1e-12)
    assert tension == pytest.approx(robot.modules[0].tendons.section.shear_stiffness[2] * (path - free) / free,
                                    rel=1e-6)
    # the other tendon, paid out by more than the bend lengthens its path, is slack at zero tension
    assert LENGTH < _chord_length(result, robot, 1) < LENGTH + 5e-3 and abs(result.tendon_tensions[1]) < 1e-6
    # the same tension given directly gives the same robot
    given = solver(8, "per_disk", tendons=2)
    direct = given.solve(given.problem.with_tendon_actuation([tension, 0.0]))
    np.testing.assert_allclose(direct.disk_positions, result.disk_positions, rtol=0, atol=1e-9 * LENGTH)


def test_paid_out_tendon_goes_slack_and_leaves_the_rest_unaffected() -> None:
    two, one = solver(8, "continuous", "displacement", tendons=2), solver(8, "continuous", "displacement")
    slack = two.solve(two.problem.with_tendon_actuation([2e-3, -5e-3]))  # tendon 2 paid out by 5 mm
    alone = one.solve(one.problem.with_tendon_actuation([2e-3]))
    assert slack.success and alone.success, (slack.message, alone.message)
    assert abs(slack.tendon_tensions[1]) < 1e-6 and slack.tendon_tensions[0] > 0.1
    assert slack.tendon_tensions[0] == pytest.approx(alone.tendon_tensions[0], rel=1e-6)
    np.testing.assert_allclose(slack.disk_positions, alone.disk_positions, rtol=0, atol=1e-8 * LENGTH)


@pytest.mark.parametrize("overrides", [[], ["model.tendons=continuous"], ["model.tendons=continuous",
                                       "actuation={tendon_retractions=[1e-3, 0, 0, 0, 5e-4, 0]}"],
                                       ["actuation={tendon_retractions=[1e-3, 0, 0, 0, 5e-4, 0]}",
                                        "discretization.degree=2"]])
def test_nlp_size_of_tendon_robots_is_known_before_building(overrides) -> None:
    from rodbot.formulation.size import variable_count
    from rodbot.formulation.statics_nlp import StaticsNLP
    from rodbot.model.topology import build_topology

    problem = load_problem(PROBLEMS / "tdcr_two_segment.toml", overrides)
    topology = build_topology(problem.robot, problem.discretization, problem.strain_model, problem.tendon_model,
                              problem.tendon_control)
    degree = problem.discretization.degree
    assert StaticsNLP(topology, degree).variable_count == variable_count(topology, degree, False)


def test_two_segment_tdcr_file() -> None:
    problem = load_problem(PROBLEMS / "tdcr_two_segment.toml")
    robot = problem.robot
    assert robot.tendon_count == 6 and robot.rod_count == 0 and robot.disk_count == 21
    assert [robot.tendon_end_disk(w, j) for w in range(2) for j in range(3)] == [10, 10, 10, 20, 20, 20]
    results = {model: ForwardSolver(load_problem(PROBLEMS / "tdcr_two_segment.toml",
                                                 [f"model.tendons={model}"])).solve()
               for model in ("per_disk", "continuous")}
    for result in results.values():
        assert result.success, result.message
        # tendon 1 at +y pulls the robot toward +y
        assert result.tip_position[1] > 0.05
    # ten disks per segment: the models agree to a few millimetres
    assert np.linalg.norm(results["per_disk"].tip_position - results["continuous"].tip_position) < 5e-3


def test_single_segment_tendon_robot_with_gravity_file() -> None:
    problem = load_problem(PROBLEMS / "tendon_single_gravity.toml")
    assert problem.tendon_model == "continuous" and np.linalg.norm(problem.gravity) > 9
    result = ForwardSolver(problem).solve()
    assert result.success, result.message
    weightless = ForwardSolver(load_problem(PROBLEMS / "tendon_single_gravity.toml",
                                            ["gravity.vector=[0, 0, 0]"])).solve()
    # upright: its weight adds to the tendon's bending toward +x
    assert result.tip_position[0] > weightless.tip_position[0] > 0


@pytest.mark.parametrize("override, field", [
    ("modules[0].rods={count=3, diameter=1e-3, material='steel', pitch_radius=0.005}", "modules[0].tendons"),
    ("modules[0].tendons.end_disk=11", "modules[0].tendons.end_disk"),
    ("modules[1].tendons.end_disk=[15, 25, 20]", "modules[1].tendons.end_disk[1]"),
    ("modules[0].tendons.pitch_radius=0.0119", "modules[0].tendons.holes_base[0]"),
    ("modules[0].tendons.pitch_radius=0.0008", "modules[0].tendons.holes[0]"),
    ("actuation.tendon_tensions=[1, 2]", "actuation.tendon_tensions"),
    ("actuation.tendon_retractions=[0, 0, 0, 0, 0, 0]", "actuation.tendon_retractions"),
    ("model.tendons=rigid", "model.tendons"),
    ("modules[0].tendons.end_disk='tip'", "modules[0].tendons.end_disk"),
    ("model.tendon_disk_force=projected", "model.tendon_disk_force"),
    # the file's disk-plane tendon force drops what friction along the tendon would hold
    ("friction={coefficient=0.1}", "model.tendon_disk_force"),
])
def test_bad_tendon_inputs_name_their_field(override: str, field: str) -> None:
    with pytest.raises(ProblemError) as error:
        load_problem(PROBLEMS / "tdcr_two_segment.toml", [override])
    assert error.value.field == field, error.value


def test_shooting_refuses_tendon_robots() -> None:
    from rodbot.tasks.shooting import ShootingSolver

    with pytest.raises(ProblemError) as error:
        ShootingSolver(load_problem(PROBLEMS / "tdcr_two_segment.toml"))
    assert error.value.field == "modules.tendons"
