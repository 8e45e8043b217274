"""Small problems shared by the tests (one factory, many tests)."""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from rodbot import studies
from rodbot import (ActuationRods, DiskLoad, Discretization, ForwardSolver, Material, Module, Problem, Robot,
                    RodSection, load_problem)

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
STEEL = Material.from_poisson_ratio("steel", 200e9, 0.3, 0.0)

# the paper's configurations [beta_1, phi_1, beta_2, phi_2], shared with the studies
PAPER_CONFIGURATIONS = {name: list(quadruple) for name, quadruple in studies.PAPER_CONFIGURATIONS.items()}


def cantilever(length: float = 0.5, diameter: float = 2e-3, degree: int = 4, elements: int = 16,
               strain_model: str = "cosserat") -> Problem:
    """A weightless steel rod clamped at the base; the tip disk is a massless plate."""
    empty = ActuationRods(None, np.zeros((2, 0)), np.zeros((2, 0)))
    robot = Robot((Module(length, 1, 0.0, 0.01, empty),), RodSection(diameter, STEEL), "cantilever")
    return Problem(robot, np.zeros(0), strain_model=strain_model,
                   discretization=Discretization(degree, elements))


def with_tip_wrench(problem: Problem, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)) -> Problem:
    return problem.with_loads((DiskLoad(problem.robot.disk_count - 1, np.array(force, float),
                                        np.array(moment, float)),))


# allowable stress of the bundled single module's NiTi [Pa] in the IK tests: above the stresses of
# their start and of most targets, below those of the material-limit test's target. One value for
# tests/test_inverse.py and tests/test_optimisation.py, so that one optimiser build (the session's
# build cache) serves both
MODULE_ALLOWABLE = 560e6


def limited_module() -> Problem:
    """The bundled single module with the allowable stress :data:`MODULE_ALLOWABLE`."""
    return load_problem(PROBLEMS / "single_module.toml", [f"materials.niti.allowable_stress={MODULE_ALLOWABLE!r}"])


@lru_cache(maxsize=None)
def paper_problem(disks: int = 8, friction: bool = False) -> Problem:
    """The paper's robot file, with `disks` per module; frictionless unless asked.

    Most checks compare against frictionless physics (closed forms, symmetry
    of the frictionless law, the frictionless shooting solver); the friction
    tests ask for the file's friction.
    """
    overrides = [f"modules[0].disks={disks}", f"modules[1].disks={disks}"]
    if not friction:
        overrides.append("friction={enabled=false}")
    return load_problem(PROBLEMS / "paper_robot.toml", overrides)


@lru_cache(maxsize=None)
def paper_solver(disks: int = 8, friction: bool = False) -> ForwardSolver:
    """One solver per disk count (and friction), reused across tests (the NLP is built once)."""
    return ForwardSolver(paper_problem(disks, friction))


def configured(problem: Problem, quadruple, tip_mass: float = 0.1, gravity=(9.80665, 0.0, 0.0)) -> Problem:
    """`problem` at configuration [beta_1, phi_1, beta_2, phi_2] with `gravity` and a tip weight along it."""
    gravity = np.asarray(gravity, dtype=float)
    direction = gravity if np.linalg.norm(gravity) > 0 else np.array([1.0, 0.0, 0.0])
    return replace(studies.configured(problem, quadruple, tip_mass, tuple(direction)), gravity=gravity)


def sleeve_jumps(problem: Problem, result, rod) -> np.ndarray:
    """[[W]] [N] at every crossing of actuation rod `rod` of `result`, shape (len(rod.disks),).

    The jump of the strain energy density across each intermediate disk, from the solved
    samples (n, m and the frame on the base side) and reactions (n(s+) = n(s-) - reaction), with
    the section stiffnesses of the problem's description: W = 1/2 m_b . K_bt^-1 m_b +
    1/2 n_b . K_se^-1 n_b (no shear or extension energy in Kirchhoff rods). Under the
    energy-consistent crossing a frictionless hole pushes the rod along its axis by exactly this
    much (docs/model.md, section 8); with friction, the friction force is the rest. Zero at the
    rod's start and end.
    """
    module = problem.robot.modules[int(rod.name.split("_")[1]) - 1]
    section = module.rods.section
    bending = 1.0 / section.bending_stiffness
    stretching = np.zeros(3) if problem.strain_model == "kirchhoff" else 1.0 / section.shear_stiffness

    def energy(rotation: np.ndarray, force: np.ndarray, moment: np.ndarray) -> float:
        n_body, m_body = rotation.T @ force, rotation.T @ moment
        return 0.5 * float(m_body @ (bending * m_body) + n_body @ (stretching * n_body))

    jumps = np.zeros(len(rod.disks))
    for k in range(1, len(rod.disks) - 1):
        sample = int(np.argmin(np.abs(rod.arc_length - rod.crossing_arc_lengths[k])))
        rotation, force, moment = rod.rotation[:, :, sample], rod.force[:, sample], rod.moment[:, sample]
        jumps[k] = (energy(rotation, force - rod.reaction_force[:, k], moment - rod.reaction_moment[:, k])
                    - energy(rotation, force, moment))
    return jumps
