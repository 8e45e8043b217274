"""Friction's default cold start (``SolverOptions.cold_newton = None``) gives Ipopt's solution, or says it failed.

Two methods on the same equations: the default cold start with friction (chord Newton bounded
in iterations and factorisations, then Ipopt on the relaxed friction law and on to the requested
relaxation; docs/friction.md) must reach the equilibrium Ipopt reaches from the same guess at
the requested relaxation, disk centres and rods to 1e-10 of the robot length, by each of its
routes; and where no route converges the result must say so.
"""

from __future__ import annotations

import numpy as np
import pytest

import rodbot.tasks.forward as forward
from rodbot import DiskLoad, ForwardSolver, Friction, SolverOptions, load_problem
from tests.factories import PROBLEMS

RELATIVE_TOLERANCE = 1e-10  # of the robot length


def _largest_difference(a, b) -> float:
    """Largest difference of the rods' centrelines [robot lengths]."""
    length = max(float(rod.arc_length[-1]) for rod in a.rods)
    return max(float(np.abs(ra.position - rb.position).max()) for ra, rb in zip(a.rods, b.rods)) / length


def _bent_module_with_friction():
    """The bundled single module (beta = pi/4) with the paper robot's friction reading and a tip load across its bend."""
    problem = load_problem(PROBLEMS / "single_module.toml").with_friction(Friction(1.5, 0.1, contact_friction=False))
    tip = problem.robot.disk_count - 1
    return problem.with_loads((DiskLoad(tip, np.array([0.0, 0.3, -0.3])),))


def _solve(problem, **options):
    return ForwardSolver(problem, SolverOptions(verify=False, **options)).solve()


def test_bounded_chord_newton_converges_alone_and_agrees_with_ipopt() -> None:
    problem = _bent_module_with_friction()
    ipopt, default = _solve(problem, cold_newton=False), _solve(problem)
    assert ipopt.success and "Ipopt" in ipopt.message, ipopt.message
    assert default.success and default.message.startswith("cold start: chord Newton"), default.message
    assert "Ipopt" not in default.message
    assert _largest_difference(default, ipopt) <= RELATIVE_TOLERANCE


def test_failed_chord_newton_goes_through_the_relaxed_law_to_the_ipopt_solution(monkeypatch) -> None:
    problem = _bent_module_with_friction()
    ipopt = _solve(problem, cold_newton=False)
    monkeypatch.setattr(forward, "FRICTION_COLD_NEWTON_LIMITS", (1, 1))  # one iteration cannot converge
    default = _solve(problem)
    assert "did not converge" in default.message, default.message
    assert "relaxed to 0.0001 m, to 1e-06: Solve_Succeeded" in default.message, default.message
    assert default.success and default.status == ipopt.status
    assert _largest_difference(default, ipopt) <= RELATIVE_TOLERANCE


def test_cold_start_that_converges_nowhere_is_reported_as_failed(monkeypatch) -> None:
    problem = _bent_module_with_friction()
    monkeypatch.setattr(forward, "FRICTION_COLD_NEWTON_LIMITS", (1, 1))
    result = _solve(problem, max_iterations=1, continuation=False)
    assert not result.success and not result.status.converged
    assert "did not converge" in result.message and "Maximum_Iterations_Exceeded" in result.message, result.message


@pytest.mark.slow  # a build of the paper's robot with friction and two cold solves
def test_default_cold_start_gives_the_ipopt_solution_on_the_paper_robot() -> None:
    problem = load_problem(PROBLEMS / "paper_robot.toml")  # the bundled problem with friction
    assert problem.friction is not None and problem.friction.coefficient > 0
    ipopt, default = _solve(problem, cold_newton=False), _solve(problem)
    assert ipopt.success, ipopt.message
    assert default.success, default.message
    assert _largest_difference(default, ipopt) <= RELATIVE_TOLERANCE, default.message
