"""The linear algebra of a warm solve on the paper's robot: sparse LU options, and accelerated chord iterations.

Two parts, both on the frictionless paper's robot (Conf1, 100 g at the tip, 8 disks per module)
at its solution, with the residual of a 10 g heavier load (the benchmark's warm solve):

``--solvers`` (default): the Jacobian dg/dx factorised by every sparse LU tried, with its fill
(non-zeros of L + U where the library tells), the factorisation and the back-substitution time
(medians), and the largest difference of the solution from SuperLU-COLAMD's (relative). The
baseline, SuperLU with COLAMD, is run in the same process. Orderings: COLAMD (chord Newton's
first factorisation), COLAMD's order kept (chord Newton's later factorisations), MMD on A^T A, a
robot-following order (each rod segment's collocation nodes, then the crossings and disks),
reverse Cuthill-McKee and minimum degree on A + A^T after a row matching with static (diagonal)
pivoting. Other libraries, when installed (``pip install '.[linear-solvers]'``): UMFPACK and KLU
through kvxopt (symbolic analysis once, then numeric factorisations), KLU through PyKLU.

``--acceleration``: the residual history of the chord iteration with the factorisation at the
start point, against Broyden's (good) method on the same LU (Kelley's limited-memory form, one
back-substitution per iteration) and Anderson acceleration (depth 5) of the chord map, to 1e-10
(the solver's tolerance) and 1e-13.

    python scripts/bench_linear_algebra.py [--repeats 15]
    python scripts/bench_linear_algebra.py --acceleration
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import maximum_bipartite_matching, reverse_cuthill_mckee

from rodbot import DiskLoad, ForwardSolver, SolverOptions, load_problem

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def _setup(disks: int) -> tuple[ForwardSolver, np.ndarray, np.ndarray, np.ndarray]:
    """The solver, the solution (scaled), and the parameters of the solved and of the heavier load."""
    problem = load_problem(PROBLEM, [f"modules[0].disks={disks}", f"modules[1].disks={disks}",
                                     "friction.enabled=false"])
    solver = ForwardSolver(problem, SolverOptions(verify=False, continuation=False))
    result = solver.solve(problem)
    if not result.success:
        raise RuntimeError(result.message)
    tip = problem.robot.disk_count - 1
    heavier = problem.with_loads((DiskLoad(tip, problem.loads[0].force * 1.1),))
    return solver, result.solution, solver.parameter_values(problem), solver.parameter_values(heavier)


def _median(call: Callable[[], object], repeats: int) -> tuple[float, object]:
    times, value = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        value = call()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), value


def _robot_order(solver: ForwardSolver) -> np.ndarray:
    """Columns of every rod segment's collocation nodes (in element order) first, then all other unknowns."""
    nodes, rest = [], []
    for key, block in solver.nlp.variables.blocks.items():
        columns = range(block.index.start, block.index.stop)
        (nodes if key[0] == "node" else rest).append((key, columns))
    nodes.sort(key=lambda item: item[0][1:])
    return np.array([c for _, columns in nodes + rest for c in columns])


def solvers(disks: int, repeats: int) -> None:
    """Print the table of sparse LU options."""
    solver, x, p, heavier = _setup(disks)
    matrix = sp.csc_matrix(solver.constraint_jacobian()(x, p)[1].sparse())
    rhs = np.asarray(solver.residual_function()(x, heavier)).ravel()
    n = matrix.shape[0]
    reference = spla.splu(matrix, permc_spec="COLAMD").solve(rhs)
    print(f"{disks} disks per module: dg/dx {n} x {n}, {matrix.nnz} non-zeros; load average "
          f"{os.getloadavg()[0]:.1f}; medians of {repeats}\n")
    header = f"{'method':>58} {'L+U nnz':>9} {'factorise ms':>13} {'solve ms':>9} {'difference':>10}"
    print(header)
    print("-" * len(header))

    def row(name: str, factorise: Callable[[], object], solve: Callable[[object], np.ndarray],
            fill: Callable[[object], int] | None = None) -> None:
        seconds, factors = _median(factorise, repeats)
        solve_seconds, solution = _median(lambda: solve(factors), 3 * repeats)
        difference = float(np.abs(np.asarray(solution) - reference).max() / np.abs(reference).max())
        nonzeros = "-" if fill is None else str(fill(factors))
        print(f"{name:>58} {nonzeros:>9} {1e3 * seconds:>13.2f} {1e3 * solve_seconds:>9.3f} {difference:>10.1e}")

    def permuted(rows: np.ndarray, columns: np.ndarray, **options) -> None:
        """SuperLU of matrix[rows][:, columns], solving the original system."""
        reordered = matrix[rows][:, columns].tocsc()

        def solve(lu) -> np.ndarray:
            solution = np.empty(n)
            solution[columns] = lu.solve(rhs[rows])
            return solution
        return reordered, solve

    def superlu_fill(lu) -> int:
        return int(lu.L.nnz + lu.U.nnz)

    identity = np.arange(n)
    row("SuperLU, COLAMD (the baseline; chord Newton's first)", lambda: spla.splu(matrix, permc_spec="COLAMD"),
        lambda lu: lu.solve(rhs), superlu_fill)
    kept = np.argsort(spla.splu(matrix, permc_spec="COLAMD").perm_c)
    reordered, solve = permuted(identity, kept)
    row("SuperLU, COLAMD's order kept, NATURAL (chord Newton's)", lambda: spla.splu(reordered, permc_spec="NATURAL"),
        solve, superlu_fill)
    row("SuperLU, MMD on A^T A", lambda: spla.splu(matrix, permc_spec="MMD_ATA"), lambda lu: lu.solve(rhs),
        superlu_fill)
    robot = _robot_order(solver)
    reordered, solve = permuted(identity, robot)
    row("SuperLU, robot order (segments' nodes first), NATURAL", lambda: spla.splu(reordered, permc_spec="NATURAL"),
        solve, superlu_fill)
    row("SuperLU, robot order, then COLAMD", lambda: spla.splu(reordered, permc_spec="COLAMD"),
        lambda lu: _unpermute(lu.solve(rhs), robot), superlu_fill)
    matching = maximum_bipartite_matching(matrix, perm_type="row")  # a row with a non-zero for every column
    matched = matrix[matching]
    symmetric = (abs(matched) + abs(matched).T).tocsr()
    bandwidth = reverse_cuthill_mckee(symmetric, symmetric_mode=True)
    reordered, solve = permuted(matching[bandwidth], bandwidth)
    row("SuperLU, row matching, reverse Cuthill-McKee, NATURAL", lambda: spla.splu(reordered, permc_spec="NATURAL"),
        solve, superlu_fill)
    reordered, solve = permuted(matching, identity)
    for threshold in (0.0, 0.01, 1.0):
        row(f"SuperLU, row matching, MMD on A + A^T, pivot threshold {threshold:g}",
            lambda: spla.splu(reordered, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=threshold,
                              options={"SymmetricMode": True}), solve, superlu_fill)
    _other_libraries(matrix, rhs, row)
    print("\nfill: non-zeros of L and U (SuperLU only); difference: largest |x - x_COLAMD| / max |x_COLAMD|.")


def _unpermute(solution: np.ndarray, columns: np.ndarray) -> np.ndarray:
    out = np.empty_like(solution)
    out[columns] = solution
    return out


def _other_libraries(matrix: sp.csc_matrix, rhs: np.ndarray, row: Callable) -> None:
    """UMFPACK and KLU through kvxopt, KLU through PyKLU, if installed (the 'linear-solvers' extra)."""
    n = matrix.shape[0]
    try:
        import kvxopt
        from kvxopt import klu, umfpack
    except ImportError:
        print(f"{'kvxopt (UMFPACK, KLU): not installed':>58}")
    else:
        coordinates = matrix.tocoo()
        a = kvxopt.spmatrix(coordinates.data.tolist(), coordinates.row.tolist(), coordinates.col.tolist(), (n, n))

        for name, library in (("UMFPACK", umfpack), ("KLU", klu)):
            symbolic = library.symbolic(a)

            def solve(factors, library=library, symbolic=symbolic) -> np.ndarray:
                b = kvxopt.matrix(rhs)
                if library is klu:  # KLU's solve takes the symbolic analysis as well
                    library.solve(a, symbolic, factors, b)
                else:
                    library.solve(a, factors, b)
                return np.array(b).ravel()
            # KLU's numeric factors belong to the symbolic analysis they were made with: analyse once
            if library is umfpack:
                row(f"{name} (kvxopt), symbolic and numeric", lambda library=library: library.numeric(
                    a, library.symbolic(a)), solve)
            else:
                seconds, _ = _median(lambda: library.symbolic(a), 5)
                print(f"{'KLU (kvxopt), symbolic analysis alone':>58} {'-':>9} {1e3 * seconds:>13.2f}")
            row(f"{name} (kvxopt), numeric, symbolic analysis kept",
                lambda library=library, symbolic=symbolic: library.numeric(a, symbolic), solve)
    try:
        from PyKLU import Klu
    except ImportError:
        print(f"{'PyKLU: not installed':>58}")
    else:
        matrix32 = sp.csc_matrix((matrix.data, matrix.indices.astype(np.int32), matrix.indptr.astype(np.int32)),
                                 shape=matrix.shape)
        row("KLU (PyKLU), analysis and factorisation", lambda: Klu(matrix32), lambda lu: lu.solve(rhs))


def acceleration(disks: int) -> None:
    """Print the residual histories of chord, Broyden and Anderson iterations from the solved state."""
    solver, x0, p, heavier = _setup(disks)
    lu = solver.factorise(x0, p)
    assert lu is not None
    residual = solver.residual_function()

    def g(x: np.ndarray) -> np.ndarray:
        return np.asarray(residual(x, heavier)).ravel()

    def chord(tolerance: float) -> list[float]:
        x, r = x0.copy(), g(x0)
        history = [np.abs(r).max()]
        while history[-1] > tolerance and len(history) < 30:
            x = x - lu.solve(r)
            r = g(x)
            history.append(np.abs(r).max())
        return history

    def broyden(tolerance: float) -> list[float]:
        """Broyden's good method, H0 = the stored LU, full steps, the steps kept (Kelley, brsol)."""
        x, r = x0.copy(), g(x0)
        history, steps = [np.abs(r).max()], [-lu.solve(r)]
        x = x + steps[0]
        r = g(x)
        history.append(np.abs(r).max())
        while history[-1] > tolerance and len(history) < 30:
            z = -lu.solve(r)
            for j in range(len(steps) - 1):
                z = z + steps[j + 1] * (steps[j] @ z) / (steps[j] @ steps[j])
            last = steps[-1]
            steps.append(z / (1.0 - (last @ z) / (last @ last)))
            x = x + steps[-1]
            r = g(x)
            history.append(np.abs(r).max())
        return history

    def anderson(tolerance: float, depth: int = 5) -> list[float]:
        """Anderson acceleration (type II) of the chord map x -> x - LU \\ g(x)."""
        x, r = x0.copy(), g(x0)
        history, iterates, maps = [np.abs(r).max()], [], []
        f = -lu.solve(r)
        while history[-1] > tolerance and len(history) < 30:
            iterates.append(x.copy())
            maps.append(f.copy())
            if len(iterates) > 1:
                first = max(0, len(iterates) - depth - 1)
                d_f = np.array([maps[i + 1] - maps[i] for i in range(first, len(maps) - 1)]).T
                d_x = np.array([iterates[i + 1] - iterates[i] for i in range(first, len(iterates) - 1)]).T
                gamma = np.linalg.lstsq(d_f, f, rcond=None)[0]
                x = x + f - (d_x + d_f) @ gamma
            else:
                x = x + f
            r = g(x)
            history.append(np.abs(r).max())
            f = -lu.solve(r)
        return history

    print(f"{disks} disks per module: max |g| (scaled) of each iteration from the solved state after a 10 g "
          "load change,\nwith the LU of dg/dx at the start\n")
    for tolerance in (1e-10, 1e-13):
        for name, method in (("chord", chord), ("Broyden", broyden), ("Anderson", anderson)):
            history = method(tolerance)
            print(f"to {tolerance:.0e} {name:>9}: {len(history) - 1:>2} iterations: "
                  + " ".join(f"{value:.1e}" for value in history))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--acceleration", action="store_true", help="chord, Broyden and Anderson iterations")
    args = parser.parse_args()
    if args.acceleration:
        acceleration(args.disks)
    else:
        solvers(args.disks, args.repeats)


if __name__ == "__main__":
    main()
