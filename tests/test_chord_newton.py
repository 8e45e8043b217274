"""Chord Newton's linear algebra: the kept column order gives SuperLU-COLAMD's solutions.

After its first factorisation the chord Newton hands SuperLU the Jacobian's columns already in the
order COLAMD chose (``permc_spec="NATURAL"``). Checked against SuperLU with COLAMD on the same
matrices, at a point other than the one the order was found at: the solutions of A x = b and of
A^T x = b, with one and with several right-hand sides, must agree to 1e-12, and so must the
warm solves of a solver whose factorisations are all made in the kept order.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rodbot import DiskLoad, ForwardSolver, SolverOptions
from tests.factories import paper_problem, paper_solver


def _jacobian(solver: ForwardSolver, x: np.ndarray, p: np.ndarray) -> sp.csc_matrix:
    return sp.csc_matrix(solver.constraint_jacobian()(x, p)[1].sparse())


def test_kept_column_order_solves_as_superlu_with_colamd() -> None:
    solver = paper_solver(4)
    problem = paper_problem(4)
    result = solver.solve(problem)
    p = solver.parameter_values(problem)
    guess = solver.solve(problem.with_loads(())).solution  # another point: the unloaded equilibrium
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


def test_warm_solves_in_the_kept_order_agree_with_a_colamd_factorisation() -> None:
    problem = paper_problem(4)
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    start = solver.solve(problem)
    tip = problem.robot.disk_count - 1
    heavier = problem.with_loads((DiskLoad(tip, problem.loads[0].force * 1.1),))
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
