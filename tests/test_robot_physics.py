"""Physics of the paper's robot: symmetry, global equilibrium, residuals, model agreement."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rodbot import DiskLoad, ForwardSolver
from tests.factories import PAPER_CONFIGURATIONS, configured, paper_problem, paper_solver


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_rotating_by_the_rod_spacing_rotates_the_solution() -> None:
    """Eq. 4 places each module's three rods 2 pi / 3 apart; turning the configuration,
    gravity and load by 2 pi / 3 must turn the whole solution and move every rod's
    force to the next rod of its module."""
    solver = paper_solver(4)
    base = configured(solver.problem, [0.5, 0.3, 0.4, 2.0], tip_mass=0.15, gravity=(9.81, 2.0, -3.0))
    turn = rotation_z(2 * np.pi / 3)
    quadruple = [0.5, 0.3 + 2 * np.pi / 3, 0.4, 2.0 + 2 * np.pi / 3]
    turned = configured(solver.problem, quadruple, tip_mass=0.15, gravity=tuple(turn @ [9.81, 2.0, -3.0]))
    first, second = solver.solve(base), solver.solve(turned)
    assert first.success and second.success
    length = solver.problem.robot.length
    assert np.max(np.abs(turn @ first.disk_positions - second.disk_positions)) < 1e-9 * length
    forces = np.array([rod.base_axial_force for rod in first.actuation_rods]).reshape(2, 3)
    turned_forces = np.array([rod.base_axial_force for rod in second.actuation_rods]).reshape(2, 3)
    # rod j at angle psi_j moves to where rod j + 1 was: forces shift by one place per module
    np.testing.assert_allclose(np.roll(forces, 1, axis=1), turned_forces, atol=1e-5 * np.abs(forces).max())


def test_global_equilibrium_of_the_whole_robot() -> None:
    """What the base holds balances every load: disk weights, rod weights and the tip weight.
    This sums the base reactions only, independent of how the disks were balanced."""
    solver = paper_solver(8)
    problem = configured(solver.problem, PAPER_CONFIGURATIONS["Conf2"], tip_mass=0.2, gravity=(9.81, 0.0, -2.0))
    result = solver.solve(problem)
    assert result.success
    robot = problem.robot
    weight = sum(m.disk_mass * m.disks for m in robot.modules) * problem.gravity
    weight = weight + sum(rod.segment_lengths.sum() * sec.mass_per_length for rod, sec in
                          zip(result.rods, _sections(robot))) * problem.gravity
    external = weight + sum(load.force for load in problem.loads)
    base_force = sum(rod.reaction_force[:, 0] for rod in result.rods)
    assert np.linalg.norm(base_force + external) < 1e-9 * np.linalg.norm(external)
    # moments about the base centre: reactions at the holes, weights at the disks and along rods
    moment = sum(rod.reaction_moment[:, 0] + np.cross(rod.position[:, 0], rod.reaction_force[:, 0])
                 for rod in result.rods)
    for d in range(1, robot.disk_count):
        mass = robot.modules[robot.module_of_disk(d)].disk_mass
        moment = moment + np.cross(result.disk_positions[:, d], mass * problem.gravity)
    for load in problem.loads:
        moment = moment + np.cross(result.disk_positions[:, load.disk], load.force) + load.moment
    for rod, section in zip(result.rods, _sections(robot)):
        # the rod's own weight: integrate p x (rho A g) along the dense centreline (trapezoid)
        density = section.mass_per_length * problem.gravity
        arms = np.cross(rod.position.T, density)
        moment = moment + np.trapezoid(arms, rod.arc_length, axis=0)
    assert np.linalg.norm(moment) < 1e-6 * np.linalg.norm(external) * robot.length


def _sections(robot):
    sections = [robot.backbone] if robot.backbone is not None else []
    for module in robot.modules:
        sections += [module.rods.section] * module.rods.count
    return sections


def test_equal_lengthening_of_a_module_bends_nothing() -> None:
    solver = paper_solver(4)
    problem = solver.problem
    lengths = problem.robot.reference_rod_lengths() + np.array([1e-5] * 3 + [-2e-5] * 3)
    result = solver.solve(replace(problem, rod_lengths=lengths, gravity=np.zeros(3), loads=()))
    assert result.success
    assert np.max(np.abs(result.disk_positions[:2])) < 1e-10
    assert np.max(np.abs(result.rod("backbone").position[:2])) < 1e-10


@pytest.mark.parametrize("name", sorted(PAPER_CONFIGURATIONS))
def test_paper_configurations_are_verified_and_balanced(name: str) -> None:
    solver = paper_solver(8)
    result = solver.solve(configured(solver.problem, PAPER_CONFIGURATIONS[name], tip_mass=0.1))
    assert result.success, result.message
    assert result.max_residual < 1e-9
    assert result.force_residual < 1e-9
    assert result.moment_residual < 1e-10
    # collocation vs scipy re-integration of every segment (interior points of an element are
    # accurate to order d + 1, not 2 d as at its ends, so this is looser than the tip accuracy)
    assert result.verification_deviation < 3e-6 * solver.problem.robot.length


def test_kirchhoff_and_cosserat_shapes_agree() -> None:
    cosserat = paper_solver(4)
    kirchhoff = ForwardSolver(replace(cosserat.problem, strain_model="kirchhoff"))
    for quadruple in (PAPER_CONFIGURATIONS["Conf1"], PAPER_CONFIGURATIONS["Conf3"]):
        a = cosserat.solve(configured(cosserat.problem, quadruple))
        b = kirchhoff.solve(configured(kirchhoff.problem, quadruple))
        assert a.success and b.success
        # thin NiTi rods: shear and extension move the tip by well under 1 % of the length
        assert np.linalg.norm(a.tip_position - b.tip_position) < 5e-3 * cosserat.problem.robot.length


def test_load_direction_moves_the_tip_that_way() -> None:
    solver = paper_solver(4)
    problem = configured(solver.problem, PAPER_CONFIGURATIONS["Conf4"], tip_mass=0.0)
    unloaded = solver.solve(problem)
    tip = problem.robot.disk_count - 1
    pushed = solver.solve(problem.with_loads((DiskLoad(tip, np.array([0.0, 0.5, 0.0])),)), warm_start=unloaded)
    assert pushed.success
    assert pushed.tip_position[1] - unloaded.tip_position[1] > 1e-3
