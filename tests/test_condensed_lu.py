"""Static condensation of the collocation elements' interior blocks (rodbot.formulation.condensed_lu).

The condensed factorisation must solve J x = b and J^T x = b as a dense LAPACK solve (SciPy's
lu_factor) and SuperLU of the whole matrix do: on the real Jacobian of the paper's robot (8 disks
per module, 88 blocks of 40 x 40; 4 disks with friction, slow), of a two-segment tendon robot and
of a small cantilever, and on synthetic block-structured matrices with blocks of several sizes.
Forward solves with and without condensation must give the same centrelines to 1e-10 of the
robot length. When a block is singular or ill-conditioned, or the structure does not fit the
sparsity, the factorisation must fall back to SuperLU of the whole matrix and still solve.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rodbot import DiskLoad, ForwardSolver, SolverOptions, load_problem
from rodbot.formulation import condensed_lu
from rodbot.formulation.condensed_lu import (BlockStructure, CondensedLU, CondensingFactoriser, collocation_blocks,
                                             condensing_factoriser, structure_problem)
from rodbot.formulation.sparse_lu import KeptOrderLU, OrderedLU
from tests.factories import PROBLEMS, cantilever, paper_problem, paper_solver, with_tip_wrench

RELATIVE_TOLERANCE = 1e-10  # of the robot length
# forward error allowed against the reference solves, relative to the largest entry of the solution:
# the Jacobians' condition numbers are about 1e10 on the paper's robot, where a dense solve and
# SuperLU differ from each other by some 1e-11
SOLVE_TOLERANCE = 1e-9
# backward error: |J x - b| / (|J| |x| + |b|) (infinity norms), a few hundred roundings at most
BACKWARD_TOLERANCE = 1e-13


def _pattern(matrix: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    assert matrix.has_sorted_indices
    return matrix.indices.astype(np.int64), matrix.indptr.astype(np.int64)


def _heavier(problem):
    """`problem` with 10 % more tip load."""
    return problem.with_loads((DiskLoad(problem.robot.disk_count - 1, problem.loads[0].force * 1.1),))


def _backward_error(matrix: sp.spmatrix, x: np.ndarray, b: np.ndarray) -> float:
    norm = float(abs(matrix).sum(axis=1).max())
    return float(np.abs(matrix @ x - b).max() / (norm * np.abs(x).max() + np.abs(b).max()))


def _check_solves(lu, matrix: sp.csc_matrix, seed: int = 3) -> None:
    """`lu` solves with `matrix` and its transpose as a dense LAPACK solve and SuperLU do, one and three rhs."""
    n = matrix.shape[0]
    assert lu.shape == (n, n)
    dense = scipy.linalg.lu_factor(matrix.toarray())  # LAPACK's dense LU with partial pivoting
    superlu = spla.splu(matrix, permc_spec="COLAMD")
    rhs = np.random.default_rng(seed).normal(size=(n, 3))
    for trans, operator in (("N", matrix), ("T", matrix.T.tocsc())):
        for b in (rhs[:, 0], rhs):
            got = lu.solve(b, trans=trans)
            assert got.shape == b.shape
            for reference in (scipy.linalg.lu_solve(dense, b, trans=0 if trans == "N" else 1),
                              superlu.solve(b, trans=trans)):
                assert np.abs(got - reference).max() <= SOLVE_TOLERANCE * np.abs(reference).max()
            assert _backward_error(operator, got, b) <= BACKWARD_TOLERANCE
    if isinstance(lu, CondensedLU):
        _check_solve_rows(lu, dense, n, seed)


def _check_solve_rows(lu: CondensedLU, dense: tuple, n: int, seed: int) -> None:
    """Chosen rows of J^-1 B for a sparse B (single entries, as probe loads; a dense column; a column
    on the boundary equations only) are those of the dense LAPACK solve."""
    generator = np.random.default_rng(seed + 1)
    boundary_row = int(np.setdiff1d(np.arange(n), np.concatenate([g.rows.ravel() for g in lu._factoriser.groups]))[0])
    singles = generator.choice(n, size=12, replace=False)
    columns = [sp.csc_matrix((generator.normal(size=12), (singles, np.arange(12))), shape=(n, 12)),
               sp.csc_matrix(generator.normal(size=(n, 1))),
               sp.csc_matrix(([1.5], ([boundary_row], [0])), shape=(n, 1))]
    rhs = sp.hstack(columns, format="csc")
    rows = generator.permutation(n)[: n // 3]  # interior and boundary unknowns, in no order
    reference = scipy.linalg.lu_solve(dense, rhs.toarray())[rows]
    got = lu.solve_rows(rhs, rows)
    assert got.shape == (rows.size, rhs.shape[1])
    assert np.abs(got - reference).max() <= SOLVE_TOLERANCE * np.abs(reference).max()


def _jacobian_at_solution(solver: ForwardSolver, problem) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    result = solver.solve(problem)
    assert result.success
    p = solver.parameter_values(problem)
    jacobian = solver.constraint_jacobian()
    values = np.array(jacobian(result.solution, p)[1].nonzeros(), dtype=float)
    sparsity = jacobian.sparsity_out(1)
    rows, colind = np.array(sparsity.row()), np.array(sparsity.colind())
    n = sparsity.size1()
    return sp.csc_matrix((values, rows, colind), shape=(n, n)), rows, colind


# the paper's robot at 8 disks (13 s) goes with the slow tests: its condensed forward solves are
# checked against SuperLU's in the default run (test_forward_solves_with_and_without_condensation_agree)
@pytest.mark.parametrize("which", [pytest.param("paper robot, 8 disks", marks=pytest.mark.slow), "tendon robot",
                                   "cantilever",
                                   pytest.param("paper robot with friction, 4 disks", marks=pytest.mark.slow)])
def test_condensed_solves_agree_with_dense_and_superlu_on_the_real_jacobian(which: str) -> None:
    if which == "paper robot, 8 disks":
        problem, solver = paper_problem(8), paper_solver(8)
    else:
        if which == "cantilever":
            problem = with_tip_wrench(cantilever(), force=(2.0, 0.5, -1.0), moment=(0.0, 0.1, 0.05))
        elif which == "tendon robot":  # the continuous tendon model: tendon strains in the blocks too
            problem = load_problem(PROBLEMS / "tdcr_two_segment.toml")
        else:
            problem = paper_problem(4, friction=True)
        solver = ForwardSolver(problem, SolverOptions(verify=False, condensed_lu=True))
    matrix, rows, colind = _jacobian_at_solution(solver, problem)
    structure = collocation_blocks(solver.nlp)
    assert structure_problem(rows, colind, matrix.shape[0], structure) is None
    # every block is one element's d points: square, and most of the unknowns are interior
    assert len(structure.columns) == len(solver.nlp.elements)
    assert structure.interior_count > matrix.shape[0] / 2
    factoriser = condensing_factoriser(rows, colind, matrix.shape[0], structure)
    assert isinstance(factoriser, CondensingFactoriser)
    for _ in range(2):  # the first factorisation of the Schur complement finds its order, the second keeps it
        lu = factoriser.factorise(matrix.data)
        assert isinstance(lu, CondensedLU)
        _check_solves(lu, matrix)
    # the solver's own factorisation is the condensed one (the default), and solves alike
    assert solver._newton.condensed
    lu = solver.factorise(solver.solve(problem).solution, solver.parameter_values(problem))
    assert isinstance(lu, CondensedLU)


def _block_matrix(sizes: list[int], boundary: int, seed: int, singular_block: int | None = None,
                  ) -> tuple[sp.csc_matrix, BlockStructure]:
    """A random sparse J = [[A, E], [C, D]] (shuffled rows and columns) with square blocks A_s of `sizes`.

    Each block's equations see their own unknowns and a few boundary unknowns; the boundary equations see
    a few unknowns of some blocks. With `singular_block`, that block's A_s is of rank one (J stays regular).
    """
    generator = np.random.default_rng(seed)
    interior = sum(sizes)
    n = interior + boundary
    dense = np.zeros((n, n))
    start = 0
    for b, m in enumerate(sizes):
        block = generator.normal(size=(m, m)) + 3 * m * np.eye(m)
        if b == singular_block:
            block = np.outer(generator.normal(size=m), generator.normal(size=m))
        dense[start:start + m, start:start + m] = block
        for i in range(start, start + m):  # E: two boundary unknowns per equation
            dense[i, interior + generator.choice(boundary, 2, replace=False)] = generator.normal(size=2)
        for j in range(start, start + m):  # C: two boundary equations per unknown
            dense[interior + generator.choice(boundary, 2, replace=False), j] = generator.normal(size=2)
        start += m
    coupled = generator.random((boundary, boundary)) < 0.3
    dense[interior:, interior:] += generator.normal(size=(boundary, boundary)) * coupled
    dense[interior:, interior:] += 5 * np.eye(boundary)
    rows, columns = generator.permutation(n), generator.permutation(n)
    shuffled = np.empty_like(dense)
    shuffled[np.ix_(rows, columns)] = dense  # original (i, j) at (rows[i], columns[j])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    structure = BlockStructure(tuple(columns[starts[b]:starts[b + 1]] for b in range(len(sizes))),
                               tuple(rows[starts[b]:starts[b + 1]] for b in range(len(sizes))))
    return sp.csc_matrix(shuffled), structure


def test_blocks_of_several_sizes_solve_as_dense() -> None:
    matrix, structure = _block_matrix([4, 6, 4, 3, 6, 4], boundary=9, seed=11)
    rows, colind = _pattern(matrix)
    factoriser = condensing_factoriser(rows, colind, matrix.shape[0], structure)
    assert isinstance(factoriser, CondensingFactoriser) and len(factoriser.groups) == 3
    for scale in (1.0, 2.0):  # a second factorisation with other values, in the kept order
        lu = factoriser.factorise(scale * matrix.data)
        assert isinstance(lu, CondensedLU)
        _check_solves(lu, sp.csc_matrix((scale * matrix.data, rows, colind), shape=matrix.shape))


def test_a_singular_block_falls_back_to_superlu_of_the_whole_matrix() -> None:
    matrix, structure = _block_matrix([5, 5, 5], boundary=12, seed=5, singular_block=1)
    assert np.linalg.matrix_rank(matrix.toarray()) == matrix.shape[0]
    rows, colind = _pattern(matrix)
    lu = condensing_factoriser(rows, colind, matrix.shape[0], structure).factorise(matrix.data)
    assert isinstance(lu, OrderedLU)
    _check_solves(lu, matrix)


def test_an_ill_conditioned_block_falls_back_on_the_real_jacobian(monkeypatch: pytest.MonkeyPatch) -> None:
    problem = paper_problem(4)
    solver = ForwardSolver(problem, SolverOptions(verify=False, condensed_lu=True))
    matrix, rows, colind = _jacobian_at_solution(solver, problem)
    factoriser = condensing_factoriser(rows, colind, matrix.shape[0], collocation_blocks(solver.nlp))
    assert isinstance(factoriser.factorise(matrix.data), CondensedLU)
    monkeypatch.setattr(condensed_lu, "BLOCK_CONDITION_LIMIT", 1.0)  # every block is "ill-conditioned"
    lu = factoriser.factorise(matrix.data)
    assert isinstance(lu, OrderedLU)
    _check_solves(lu, matrix)
    # a warm solve through the fallback gives the condensed solve's equilibrium
    heavier = _heavier(problem)
    start = solver.solve(problem)
    solver.discard_factorisation()
    fallback = solver.solve(heavier, warm_start=start)
    monkeypatch.undo()
    solver.discard_factorisation()
    condensed = solver.solve(heavier, warm_start=start)
    assert fallback.success and condensed.success
    assert _largest_difference(fallback, condensed) <= RELATIVE_TOLERANCE


def test_a_structure_that_does_not_fit_gives_superlu_of_the_whole_matrix() -> None:
    matrix, structure = _block_matrix([4, 4, 4], boundary=6, seed=2)
    rows, colind = _pattern(matrix)
    n = matrix.shape[0]
    # two blocks merged in their columns but not their rows: equations see another block's unknowns
    swapped = BlockStructure((structure.columns[1], structure.columns[0], structure.columns[2]), structure.rows)
    assert structure_problem(rows, colind, n, swapped) is not None
    assert isinstance(condensing_factoriser(rows, colind, n, swapped), KeptOrderLU)
    shared = BlockStructure((structure.columns[0], structure.columns[0]), structure.rows[:2])
    assert "two blocks" in str(structure_problem(rows, colind, n, shared))
    assert isinstance(condensing_factoriser(rows, colind, n, None), KeptOrderLU)


def _largest_difference(a, b) -> float:
    """Largest difference of the rods' centrelines [robot lengths]."""
    length = max(float(rod.arc_length[-1]) for rod in a.rods)
    return max(float(np.abs(ra.position - rb.position).max()) for ra, rb in zip(a.rods, b.rods)) / length


@pytest.mark.slow  # two paper-robot builds (8 s); the default run solves the paper's robot condensed against
# its golden statics (test_golden.py) and checks the condensed solves on two smaller robots
def test_forward_solves_with_and_without_condensation_agree() -> None:
    problem = paper_problem(8)
    heavier = _heavier(problem)
    results = {}
    for condensed in (True, False):
        solver = ForwardSolver(problem, SolverOptions(verify=False, condensed_lu=condensed))
        assert solver._newton.condensed is condensed
        cold = solver.solve(problem)
        solver.discard_factorisation()
        fresh = solver.solve(heavier, warm_start=cold)
        kept = solver.solve(heavier, warm_start=cold)
        assert all(r.success for r in (cold, fresh, kept))
        assert "chord Newton" in fresh.message and "chord Newton" in kept.message
        results[condensed] = (cold, fresh, kept)
    for with_condensation, plain in zip(results[True], results[False]):
        assert _largest_difference(with_condensation, plain) <= RELATIVE_TOLERANCE
