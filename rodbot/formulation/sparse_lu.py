"""SuperLU of a matrix of fixed sparsity, refactorised with the column order of its first factorisation.

The sparsity of dg/dx never changes, so the column order that COLAMD finds at
the first factorisation is kept: later factorisations hand SuperLU the
columns already in that order (``permc_spec="NATURAL"``), which gives the
same factors without the ordering and its symbolic set-up (a quarter of a
factorisation on the paper's robot, docs/benchmarks.md).

:class:`Factorisation` is what every user of a factorised Jacobian relies on
(chord Newton, sensitivities, stability, IK): ``solve``, ``shape``, ``nnz``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class Factorisation(Protocol):
    """A factorised square matrix A that solves with A and with its transpose."""

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of A, (n, n)."""

    @property
    def nnz(self) -> int:
        """Stored entries of the factors."""

    def solve(self, rhs: np.ndarray, trans: str = "N") -> np.ndarray:
        """Solve A x = `rhs` (``trans="T"``: A^T x = `rhs`); `rhs` of shape (n,) or (n, k), x alike."""


class OrderedLU:
    """LU factors of a matrix A whose columns were put in a kept order before SuperLU factorised them.

    SuperLU factorised ``A[:, order]`` (or A itself when `order` is None);
    :meth:`solve` solves with A.

    Parameters
    ----------
    lu : scipy.sparse.linalg.SuperLU
        The factors of ``A[:, order]``.
    order : numpy.ndarray or None
        Column order, shape (n,), or None for none.
    """

    def __init__(self, lu: spla.SuperLU, order: np.ndarray | None) -> None:
        self.lu = lu
        self.order = order
        self._inverse = None if order is None else np.argsort(order)

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of A, (n, n)."""
        return self.lu.shape

    @property
    def nnz(self) -> int:
        """Non-zeros of L and U together."""
        return int(self.lu.nnz)

    def solve(self, rhs: np.ndarray, trans: str = "N") -> np.ndarray:
        """Solve A x = `rhs` (or A^T x = `rhs` with ``trans="T"``); `rhs` of shape (n,) or (n, k)."""
        if self.order is None or self._inverse is None:
            return self.lu.solve(rhs, trans=trans)
        if trans == "N":  # x[order] = y, as a gather in the layout SuperLU returns
            return np.take(self.lu.solve(rhs), self._inverse, axis=0)
        return self.lu.solve(np.take(np.asarray(rhs, dtype=float), self.order, axis=0), trans=trans)


def colamd_order(matrix: sp.csc_matrix) -> tuple[OrderedLU, np.ndarray]:
    """SuperLU with COLAMD of `matrix`, and the column order it chose (COLAMD and its elimination-tree
    postorder), shape (n,): ``splu(matrix[:, order], permc_spec="NATURAL")`` gives the same factors."""
    lu = spla.splu(matrix, permc_spec="COLAMD")
    return OrderedLU(lu, None), np.argsort(lu.perm_c)


class KeptOrderLU:
    """SuperLU of matrices of one CSC sparsity, with COLAMD's column order of the first kept for the next.

    Parameters
    ----------
    rows, colind : numpy.ndarray
        The CSC pattern: row of every stored entry (nnz,) and column starts (n + 1,).
    size : int
        n, the matrix is (n, n).
    uniform : bool
        If True, the first factorisation, once COLAMD found the order, is
        made again in that order as all later ones are, so that equal values
        give bitwise equal factors whatever was factorised before (SuperLU
        with COLAMD and with its order kept may round differently); it costs
        one more numeric factorisation, once. False (default) returns
        COLAMD's factors the first time.
    """

    def __init__(self, rows: np.ndarray, colind: np.ndarray, size: int, uniform: bool = False) -> None:
        self.rows, self.colind, self.size = np.asarray(rows), np.asarray(colind), size
        self.uniform = uniform
        self._order: np.ndarray | None = None
        self._ordered: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (gather, rows, colind)

    def factorise(self, values: np.ndarray) -> OrderedLU:
        """LU of the matrix with stored entries `values` (nnz,), in the pattern's order.

        Raises
        ------
        RuntimeError
            SuperLU's, if the matrix is exactly singular.
        """
        shape = (self.size, self.size)
        if self._ordered is None:
            lu, order = colamd_order(sp.csc_matrix((np.array(values, dtype=float), self.rows, self.colind),
                                                   shape=shape))
            self._keep_order(order)
            if not self.uniform:
                return lu
        assert self._ordered is not None
        gather, rows, colind = self._ordered
        return OrderedLU(spla.splu(sp.csc_matrix((values[gather], rows, colind), shape=shape),
                                   permc_spec="NATURAL"), self._order)

    def _keep_order(self, order: np.ndarray) -> None:
        """Keep the column `order` and the CSC pattern with its columns in that order."""
        counts = np.diff(self.colind)[order]
        starts = self.colind[order]
        gather = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts) + np.arange(counts.sum())
        self._order = order
        self._ordered = (gather, self.rows[gather], np.concatenate([[0], np.cumsum(counts)]))
