"""Chord Newton's linear algebra and its Broyden steps.

After its first factorisation the chord Newton hands SuperLU the Jacobian's columns already in the
order COLAMD chose (``permc_spec="NATURAL"``). Checked against SuperLU with COLAMD on the same
matrices, at a point other than the one the order was found at: the solutions of A x = b and of
A^T x = b, with one and with several right-hand sides, must agree to 1e-12, and so must the
warm solves of a solver whose factorisations are all made in the kept order.

Broyden's steps on a stored factorisation: on a linear system Broyden's good method ends in at
most 2n steps whatever the starting matrix (Gay's theorem), where the chord iteration only
contracts; on the paper's robot a warm solve with them must give Ipopt's equilibrium (centrelines
to 1e-10 of the robot length) in no more iterations than plain chord steps, and a solve cut short
must say it did not converge.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rodbot import DiskLoad, ForwardSolver, SolverOptions
from rodbot.formulation.chord_newton import BroydenSteps
from tests.factories import cantilever, paper_problem, paper_solver, with_tip_wrench

RELATIVE_TOLERANCE = 1e-10  # of the robot length


def _jacobian(solver: ForwardSolver, x: np.ndarray, p: np.ndarray) -> sp.csc_matrix:
    return sp.csc_matrix(solver.constraint_jacobian()(x, p)[1].sparse())


def test_kept_column_order_solves_as_superlu_with_colamd() -> None:
    problem = with_tip_wrench(cantilever(), force=(2.0, 0.5, -1.0), moment=(0.0, 0.1, 0.05))
    solver = ForwardSolver(problem, SolverOptions(verify=False, condensed_lu=False))  # SuperLU of the whole
    result = solver.solve(problem)
    p = solver.parameter_values(problem)
    guess = solver.solve(with_tip_wrench(problem, force=(0.5, 0.0, 0.0))).solution  # another point
    solver.factorise(result.solution, p)  # the order is kept from the first factorisation at latest
    lu = solver.factorise(guess, p)
    assert lu is not None and lu.order is not None
    reference = spla.splu(_jacobian(solver, guess, p), permc_spec="COLAMD")
    rhs = np.random.default_rng(1).normal(size=(solver.nlp.variable_count, 3))
    for trans in ("N", "T"):
        for b in (rhs[:, 0], rhs):
            expected = reference.solve(b, trans=trans)
            got = lu.solve(b, trans=trans)
            assert got.shape == expected.shape
            assert np.abs(got - expected).max() <= 1e-12 * np.abs(expected).max()
    # the same factors: as many non-zeros as COLAMD's
    assert lu.nnz == reference.nnz


def _heavier(problem):
    tip = problem.robot.disk_count - 1
    return problem.with_loads((DiskLoad(tip, problem.loads[0].force * 1.1),))


def _largest_difference(a, b) -> float:
    """Largest difference of the rods' centrelines [robot lengths]."""
    length = max(float(rod.arc_length[-1]) for rod in a.rods)
    return max(float(np.abs(ra.position - rb.position).max()) for ra, rb in zip(a.rods, b.rods)) / length


@pytest.mark.slow  # warm solves in two orderings on the paper's robot (about 7 s)
def test_warm_solves_in_the_kept_order_agree_with_a_colamd_factorisation() -> None:
    problem = paper_problem(4)
    # plain chord steps (Broyden steps are the default), SuperLU of the whole Jacobian
    # (tests/test_condensed_lu.py: condensed)
    solver = ForwardSolver(problem, SolverOptions(condensed_lu=False, broyden=False))
    start = solver.solve(problem)
    heavier = _heavier(problem)
    solver.discard_factorisation()
    warm = solver.solve(heavier, warm_start=start)
    # the same chord iterations by hand, with SuperLU-COLAMD factorising at the start
    p = solver.parameter_values(heavier)
    lu = spla.splu(_jacobian(solver, start.solution, solver.parameter_values(problem)), permc_spec="COLAMD")
    x = start.solution.copy()
    for _ in range(warm.iterations):
        x = x - lu.solve(solver.residual_function()(x, p).full().ravel())
    assert warm.success and "chord Newton" in warm.message and "1 factorisations" in warm.message, warm.message
    assert np.abs(x - warm.solution).max() <= 1e-12 * np.abs(x).max()
    # the reported residual (chord Newton's last evaluation) is the equations at the returned state
    at_solution = solver.residual_function()(warm.solution, p).full().ravel()
    assert warm.max_residual == np.abs(at_solution).max()


def test_broyden_steps_end_a_linear_system_within_2n_steps() -> None:
    generator = np.random.default_rng(7)
    n = 6
    a = np.eye(n) + 0.3 * generator.normal(size=(n, n))
    approximate = np.linalg.inv(a + 0.1 * generator.normal(size=(n, n)))  # H0: a stale Jacobian's inverse
    b = generator.normal(size=n)
    solution = np.linalg.solve(a, b)

    def iterate(broyden: bool, steps: int) -> float:
        x, secant = np.zeros(n), BroydenSteps(memory=2 * n + 1)
        for _ in range(steps):
            step = secant.step(-approximate @ (a @ x - b)) if broyden else -approximate @ (a @ x - b)
            secant.taken(step)
            x = x + step
        return float(np.abs(x - solution).max())

    chord = [iterate(False, k) for k in (1, 2 * n)]
    assert iterate(True, 2 * n + 1) <= 1e-10 * np.abs(solution).max()
    assert chord[1] > 1e-6 * np.abs(solution).max(), "the stale inverse should leave the chord iteration unfinished"
    assert chord[1] < chord[0]  # but contracting


def test_broyden_warm_solve_gives_the_ipopt_equilibrium_in_fewer_iterations() -> None:
    problem = paper_problem(4)
    heavier = _heavier(problem)
    results = {}
    for broyden in (True, False):  # the second loads the first's build from the cache
        solver = paper_solver(4) if broyden else ForwardSolver(problem, SolverOptions(verify=False, broyden=False))
        assert solver.options.broyden is broyden
        start = solver.solve(problem)
        solver.discard_factorisation()
        results[broyden] = solver.solve(heavier, warm_start=start)
        assert results[broyden].success and "chord Newton" in results[broyden].message
    ipopt = ForwardSolver(problem, SolverOptions(verify=False, warm_newton=False, cold_newton=False)).solve(heavier)
    assert ipopt.success and "Ipopt" in ipopt.message
    for result in results.values():
        assert _largest_difference(result, ipopt) <= RELATIVE_TOLERANCE
    assert results[True].iterations <= results[False].iterations


def test_a_chord_newton_cut_short_says_it_did_not_converge() -> None:
    solver = paper_solver(4)
    problem = paper_problem(4)
    start = solver.solve(problem)
    p = solver.parameter_values(problem.with_loads((DiskLoad(problem.robot.disk_count - 1,
                                                             problem.loads[0].force * 3.0),)))
    solver.factorise(start.solution, solver.parameter_values(problem))
    outcome = solver._newton.solve(start.solution, p, max_iterations=2)
    assert not outcome.converged and outcome.residual > solver.options.tolerance
