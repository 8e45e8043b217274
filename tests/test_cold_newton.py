"""Chord Newton from the cold guess (``SolverOptions.cold_newton``) gives Ipopt's solution, or falls back to it.

Two methods on the same equations: a cold solve through chord Newton first must converge to the
same equilibrium as Ipopt from the same guess (every bundled problem, disk centres to 1e-10 of the
robot length), and a chord Newton that cannot converge within its iteration limit must hand over
to Ipopt, never return its own iterate as a solution.
"""

from __future__ import annotations

import numpy as np
import pytest

from rodbot import ForwardSolver, SolverOptions, load_problem
from tests.factories import PROBLEMS

RELATIVE_TOLERANCE = 1e-10  # of the robot length


def _robot_length(result) -> float:
    return max(float(rod.arc_length[-1]) for rod in result.rods)


def _largest_difference(a, b) -> float:
    """Largest difference of the rods' centrelines [robot lengths]."""
    return max(float(np.abs(ra.position - rb.position).max()) for ra, rb in zip(a.rods, b.rods)) / _robot_length(a)


def _solve(problem, **options):
    return ForwardSolver(problem, SolverOptions(verify=False, **options)).solve()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(p.stem for p in PROBLEMS.glob("*.toml")))
def test_cold_newton_gives_the_ipopt_solution_on_every_bundled_problem(name: str) -> None:
    problem = load_problem(PROBLEMS / f"{name}.toml")
    ipopt, newton = _solve(problem, cold_newton=False), _solve(problem, cold_newton=True)
    assert ipopt.success, ipopt.message
    assert newton.success, newton.message
    assert _largest_difference(newton, ipopt) <= RELATIVE_TOLERANCE, newton.message


def test_cold_newton_converges_alone_and_agrees_with_ipopt() -> None:
    problem = load_problem(PROBLEMS / "cantilever.toml")
    ipopt, newton = _solve(problem, cold_newton=False), _solve(problem, cold_newton=None)  # on without friction
    assert newton.success and newton.message.startswith("cold start: chord Newton"), newton.message
    assert "Ipopt" not in newton.message and "Ipopt" in ipopt.message
    assert _largest_difference(newton, ipopt) <= RELATIVE_TOLERANCE


def test_cold_newton_that_runs_out_of_iterations_falls_back_to_ipopt() -> None:
    problem = load_problem(PROBLEMS / "cantilever.toml")
    ipopt = _solve(problem, cold_newton=False)
    # one iteration cannot reach 1e-10 from the constant-curvature guess of a loaded cantilever
    newton = _solve(problem, cold_newton=True, cold_newton_iterations=1)
    assert "did not converge" in newton.message and "then Ipopt: Solve_Succeeded" in newton.message, newton.message
    assert newton.success and newton.status == ipopt.status
    assert _largest_difference(newton, ipopt) <= RELATIVE_TOLERANCE


def test_cold_newton_bounded_in_factorisations_falls_back_to_ipopt() -> None:
    problem = load_problem(PROBLEMS / "cantilever.toml")
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    ipopt = _solve(problem, cold_newton=False)
    unbounded = solver.solve()
    assert unbounded.success and "Ipopt" not in unbounded.message, unbounded.message
    # a bound below what the attempt needs: chord Newton gives up and Ipopt finishes from the guess
    bounded = solver.solve(cold_factorisations=0)
    assert "did not converge" in bounded.message and "then Ipopt: Solve_Succeeded" in bounded.message, bounded.message
    assert bounded.success and _largest_difference(bounded, ipopt) <= RELATIVE_TOLERANCE
    # a bound above it changes nothing
    generous = solver.solve(cold_factorisations=50)
    assert generous.message == unbounded.message and _largest_difference(generous, unbounded) == 0.0
