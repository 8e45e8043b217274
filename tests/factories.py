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
