"""The shooting solver (the paper's method) against the collocation NLP.

Two independent discretisations of the same model must give the same disks: shooting
integrates every segment with solve_ivp at rtol 1e-10, collocation solves one NLP.

On the paper's robot (4 disks per module) shooting (the default ``variant="reset"``, reset at
every disk) converges by continuation from the straight state in 30-60 s per case; all eight
cases of the issue (Conf1-Conf4, unloaded and with 100 g and gravity) run, about 6-10 minutes
in all, well inside CI's budget. ``RODBOT_QUICK=1`` runs only two of them (Conf1 loaded, Conf2
unloaded) for a fast local check. The paper's single-shooting equations (``variant="single"``) are checked
on the 4- and 8-disk robots: their residual at the collocation solution is small, so both
solvers describe the same model with the same signs.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest

from rodbot import Discretization, ForwardSolver, load_problem
from rodbot.tasks.shooting import ShootingOptions, ShootingSolver
from tests.factories import PAPER_CONFIGURATIONS, PROBLEMS, configured, paper_problem

AGREEMENT = 1e-6  # of the robot length


def _fine(problem):
    """Collocation fine enough that its own error is far below the agreement tolerance."""
    return replace(problem, discretization=Discretization(degree=6, elements_per_length=32))


def _agree(problem):
    problem = _fine(problem)
    shooting = ShootingSolver(problem).solve()
    collocation = ForwardSolver(problem).solve()
    assert collocation.success, collocation.message
    assert shooting.success, shooting.message
    assert shooting.method == "shooting"
    deviation = np.max(np.abs(shooting.disk_positions - collocation.disk_positions))
    assert deviation < AGREEMENT * problem.robot.length, deviation
    return shooting, collocation


@pytest.mark.parametrize("strain", ["cosserat", "kirchhoff"])
def test_cantilever(strain: str) -> None:
    problem = replace(load_problem(PROBLEMS / "cantilever.toml"), strain_model=strain)
    shooting, collocation = _agree(problem)
    np.testing.assert_allclose(shooting.rods[0].base_force, collocation.rods[0].base_force, atol=1e-8)
    assert shooting.max_residual <= 1e-9


def test_single_module() -> None:
    shooting, collocation = _agree(load_problem(PROBLEMS / "single_module.toml"))
    forces = [rod.base_axial_force for rod in shooting.rods]
    np.testing.assert_allclose(forces, [rod.base_axial_force for rod in collocation.rods], atol=1e-3)


SLOW = pytest.mark.skipif(bool(os.environ.get("RODBOT_QUICK")), reason="30-60 s each; skipped with RODBOT_QUICK=1")
PAPER_CASES = [pytest.param(name, mass, marks=() if (name, mass) in {("Conf1", 0.1), ("Conf2", 0.0)} else SLOW,
                            id=f"{name}-{int(1000 * mass)}g")
               for name in ("Conf1", "Conf2", "Conf3", "Conf4") for mass in (0.0, 0.1)]


@pytest.mark.parametrize("name, mass", PAPER_CASES)
def test_paper_robot(name: str, mass: float) -> None:
    """Conf1-Conf4 of the paper's robot (4 disks per module), unloaded in zero gravity or with
    gravity along +x and a 100 g tip weight."""
    gravity = (9.80665, 0.0, 0.0) if mass else (0.0, 0.0, 0.0)
    problem = configured(paper_problem(4), PAPER_CONFIGURATIONS[name], tip_mass=mass, gravity=gravity)
    shooting, collocation = _agree(problem)
    assert shooting.max_residual <= 1e-9


@pytest.mark.parametrize("disks", [4, 8])
def test_shooting_equations_hold_at_the_collocation_solution(disks: int) -> None:
    """The shooting residual of the collocation solution is its discretisation error: small."""
    problem = _fine(configured(paper_problem(disks), PAPER_CONFIGURATIONS["Conf2"]))
    collocation = ForwardSolver(problem).solve()
    assert collocation.success
    solver = ShootingSolver(problem, ShootingOptions(variant="single"))
    assert np.max(np.abs(solver.residual(unknowns_of(solver, collocation)))) < 1e-5


def test_failure_is_returned() -> None:
    problem = load_problem(PROBLEMS / "single_module.toml")
    result = ShootingSolver(problem, ShootingOptions(max_evaluations=2, continuation=False)).solve()
    assert not result.success and result.method == "shooting"


def unknowns_of(solver: ShootingSolver, result) -> np.ndarray:
    """Scaled single-shooting unknowns (Table 2) read off a solved result."""
    z = np.zeros(solver.unknown_count)
    backbone = result.rods[0]
    z[0:3], z[3:6] = backbone.base_force, backbone.moment[:, 0]
    for lay in solver._layout:
        rod = result.rods[lay.rod]
        z[lay.force] = rod.base_force
        if lay.twist is not None:
            rotation = rod.rotation[:, :, 0]
            z[lay.moment] = rod.moment[:2, 0]
            z[lay.twist] = np.arctan2(rotation[1, 0], rotation[0, 0])
        else:
            z[lay.moment] = rod.moment[:, 0]
        for k, (jump, arc) in enumerate(zip(lay.jumps, lay.arcs), start=1):
            disk = result.disk_rotations[:, :, rod.disks[k]]
            z[jump] = np.concatenate([(disk.T @ -rod.reaction_force[:, k])[:2],
                                      (disk.T @ -rod.reaction_moment[:, k])[:2]])
            z[arc] = rod.crossing_arc_lengths[k]
    return z / solver._scale
