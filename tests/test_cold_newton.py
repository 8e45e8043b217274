"""Chord Newton from the cold guess (``SolverOptions.cold_newton``) gives Ipopt's solution, or falls back to it.

Two methods on the same equations: a cold solve through chord Newton first must converge to the
same equilibrium as Ipopt from the same guess (every bundled problem, disk centres to 1e-10 of the
robot length), and a chord Newton that cannot converge within its iteration limit must hand over
to Ipopt, never return its own iterate as a solution.
"""

from __future__ import annotations

import numpy as np
import pytest

from rodbot import ForwardSolver, SolverOptions, configuration_to_rod_lengths, load_problem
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
    newton = _solve(problem, cold_newton=True, cold_newton_iterations=1, cold_line_search=False)
    assert "did not converge" in newton.message and "then Ipopt: Solve_Succeeded" in newton.message, newton.message
    assert newton.success and newton.status == ipopt.status
    assert _largest_difference(newton, ipopt) <= RELATIVE_TOLERANCE


def test_cold_newton_bounded_in_factorisations_falls_back_to_ipopt() -> None:
    problem = load_problem(PROBLEMS / "cantilever.toml")
    solver = ForwardSolver(problem, SolverOptions(verify=False, cold_line_search=False))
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


def test_line_search_newton_solves_a_strongly_bent_start_where_chord_newton_stops() -> None:
    # both modules of the coarse paper robot bent by pi/2, in opposite directions: the chord
    # iteration from the constant-curvature guess does not converge within its limit
    problem = load_problem(PROBLEMS / "paper_robot.toml", ["modules[0].disks=4", "modules[1].disks=4",
                                                           "friction.enabled=false"])
    bent = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot,
                                                                 np.array([[np.pi / 2, 0.0], [np.pi / 2, np.pi]])))
    ipopt = ForwardSolver(bent, SolverOptions(verify=False, cold_newton=False)).solve()
    chord_only = ForwardSolver(bent, SolverOptions(verify=False, cold_line_search=False)).solve()
    searched = ForwardSolver(bent, SolverOptions(verify=False)).solve()
    assert ipopt.success and chord_only.success and searched.success, searched.message
    assert "did not converge" in chord_only.message and "Ipopt" in chord_only.message, chord_only.message
    # the line search finishes without Ipopt, at Ipopt's equilibrium
    assert "Newton with a line search" in searched.message and "Ipopt" not in searched.message, searched.message
    assert _largest_difference(searched, ipopt) <= RELATIVE_TOLERANCE
    assert searched.max_residual <= SolverOptions().tolerance


def test_line_search_newton_never_returns_a_failed_iterate() -> None:
    # one iteration cannot solve a loaded cantilever from its guess: not converged, and says so
    problem = load_problem(PROBLEMS / "cantilever.toml")
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    params = solver.parameter_values(problem)
    guess = solver.solve().solution + 1e-3  # a start off the solution
    outcome = solver._newton.line_search_newton(guess, params, max_iterations=1, tolerance=1e-14)
    assert not outcome.converged and outcome.iterations == 1
    assert outcome.residual == pytest.approx(float(np.abs(outcome.g).max()))
    # enough iterations: Newton's quadratic convergence from there
    outcome = solver._newton.line_search_newton(guess, params, max_iterations=15, tolerance=1e-12)
    assert outcome.converged and outcome.residual <= 1e-12


def test_full_newton_steps_converge_quadratically_to_the_equilibrium_of_the_new_rod_lengths() -> None:
    # the trial point of an IK search: from a solved state, rod lengths moved by half a millimetre
    problem = load_problem(PROBLEMS / "paper_robot.toml", ["modules[0].disks=4", "modules[1].disks=4",
                                                           "friction.enabled=false"])
    bent = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot,
                                                                 np.array([[np.pi / 4, 0.0], [np.pi / 4, np.pi]])))
    solver = ForwardSolver(bent, SolverOptions(verify=False))
    start = solver.solve()
    moved = bent.with_rod_lengths(bent.rod_lengths + 5e-4 * np.array([1.0, -1.0, 0.0, -1.0, 1.0, 0.0]))
    ipopt = ForwardSolver(moved, SolverOptions(verify=False, cold_newton=False)).solve()
    assert start.success and ipopt.success
    params = solver.parameter_values(moved)
    residuals = [solver._newton.line_search_newton(start.solution, params, max_iterations=k, tolerance=1e-14,
                                                   line_search=False).residual for k in (1, 2, 3)]
    # Newton's quadratic convergence (the residual is dimensionless, of order one at a unit error)
    assert residuals[1] <= 10.0 * residuals[0] ** 2 and residuals[2] <= 10.0 * residuals[1] ** 2, residuals
    state, solved = solver.converge(moved, start.solution, newton_only=True, max_factorisations=6, full_steps=True)
    assert solved
    assert np.abs(state - ipopt.solution).max() <= 1e-8  # scaled state: Ipopt's equilibrium
    # one full step cannot reach the tolerance from there: not converged, and says so
    _, solved = solver.converge(moved, start.solution, newton_only=True, max_factorisations=1, full_steps=True)
    assert not solved
