"""LU of dg/dx that eliminates the collocation elements' interior unknowns first (static condensation).

The collocation equations of an element involve, among all collocation-point
states, only that element's own (and a few "boundary" unknowns: the element's
start state, the disk pose, the segment force, the crossing arcs). With I
the interior columns (every element's collocation-point states, and the
strains of a tendon-carrying segment's points), R_I their equations, and B,
R_B the rest, the Jacobian is

    J = [[A, E], [C, D]],  A = J[R_I, I] block diagonal (one square block A_s per element),

so with S = D - C A^-1 E (the Schur complement, each element adding a small
dense block C_s A_s^-1 E_s), J x = r is

    S x_B = r_B - C A^-1 r_I,   x_I = A^-1 (r_I - E x_B),

and J^T z = q alike with the transposes. The blocks A_s (40 x 40 on the
paper's robot, 88 of them) are inverted together (numpy's stacked
``inv``) and only S (about a fifth of the unknowns) goes to SuperLU, with
COLAMD's order kept after its first factorisation
(:class:`~rodbot.formulation.sparse_lu.KeptOrderLU`).

The structure is given as index arrays (:class:`BlockStructure`), so any
square system whose interior blocks are those of the statics NLP, augmented
with more rows and columns (they count as boundary), can use it.
:func:`condensing_factoriser` checks the structure on the sparsity once and
falls back to SuperLU of the whole matrix when it does not hold; a
factorisation falls back to it as well when a block is singular or
ill-conditioned (:data:`BLOCK_CONDITION_LIMIT`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from rodbot.formulation.sparse_lu import Factorisation, KeptOrderLU, OrderedLU

if TYPE_CHECKING:
    from rodbot.formulation.statics_nlp import StaticsNLP

# A block whose 1-norm condition number exceeds this is not eliminated on its own: the whole matrix
# goes to SuperLU (with pivoting across blocks) for that factorisation. The blocks of the statics
# NLP are close to the collocation derivative matrix times the identity (condition about 10^2).
BLOCK_CONDITION_LIMIT = 1e10


@dataclass(frozen=True)
class BlockStructure:
    """Interior blocks of a square system: per block the columns (unknowns) and rows (equations).

    Attributes
    ----------
    columns, rows : tuple of numpy.ndarray
        Per block, the indices of its columns and of its rows, of equal length
        (each block square); no index in two blocks.
    """

    columns: tuple[np.ndarray, ...]
    rows: tuple[np.ndarray, ...]

    @property
    def interior_count(self) -> int:
        """Number of interior unknowns (= interior equations)."""
        return int(sum(c.size for c in self.columns))


def collocation_blocks(nlp: StaticsNLP) -> BlockStructure:
    """The interior blocks of `nlp`'s Jacobian: per collocation element, its points' states and equations.

    An element's block has the unknowns ``("node", r, k, e, j)`` (and in the
    continuous tendon model ``("tendon_strain", r, k, e, j)``) for j = 1..d,
    and the equations ``("collocation", (r, k, e, j))`` (and
    ``("tendon_strain", (r, k, e, j))``) of those points.
    """
    equations: dict[tuple, slice] = {(block.kind, block.key): block.rows for block in nlp.equations}
    columns, rows = [], []
    for element in nlp.elements:
        r, k, e = element.rod, element.segment, element.element
        cols, eqs = [], []
        for j in range(1, nlp.scheme.degree + 1):
            key = (r, k, e, j)
            for kind in ("node", "tendon_strain"):
                index = nlp.variables.get((kind, *key))
                if index is not None:
                    cols.append(np.arange(index.start, index.stop))
            for kind in ("collocation", "tendon_strain"):
                if (kind, key) in equations:
                    block = equations[(kind, key)]
                    eqs.append(np.arange(block.start, block.stop))
        columns.append(np.concatenate(cols))
        rows.append(np.concatenate(eqs))
    return BlockStructure(tuple(columns), tuple(rows))


class _BlockGroup:
    """Index maps of the interior blocks of one size m (stacked, so that numpy handles them at once).

    Maps into the Jacobian's values point at ``nnz`` (a zero appended to the
    values) where the block has no entry; boundary row and column lists are
    padded with the index of a zero row appended to the boundary vectors.
    """

    def __init__(self, columns: np.ndarray, rows: np.ndarray, a_map: np.ndarray, e_map: np.ndarray,
                 e_columns: np.ndarray, c_map: np.ndarray, c_rows: np.ndarray, schur_positions: np.ndarray,
                 boundary: int) -> None:
        self.columns, self.rows = columns, rows  # (b, m) each
        self.a_map, self.e_map, self.c_map = a_map, e_map, c_map  # (b, m, m), (b, m, we), (b, wc, m)
        self.e_columns, self.c_rows = e_columns, c_rows  # boundary indices (b, we), (b, wc)
        self.schur_positions = schur_positions  # (b, wc, we): entry of S's values
        # sparse scatter of the stacked (b * wc) rows of C A^-1 r into the boundary rows, and of
        # the (b * we) rows of E^T A^-T q into the boundary columns (padding: the extra zero row)
        self.c_scatter = _scatter(c_rows, boundary)
        self.e_scatter = _scatter(e_columns, boundary)


def _scatter(targets: np.ndarray, boundary: int) -> sp.csr_matrix:
    """The 0/1 matrix (boundary, targets.size) that adds entry i of a stacked vector to row targets.flat[i]."""
    flat = targets.ravel()
    keep = flat < boundary
    return sp.csr_matrix((np.ones(int(keep.sum())), (flat[keep], np.flatnonzero(keep))),
                         shape=(boundary, flat.size))


class CondensingFactoriser:
    """Factorises matrices of one CSC sparsity by static condensation of the interior blocks.

    Build it with :func:`condensing_factoriser`, which checks the structure.

    Parameters
    ----------
    rows, colind : numpy.ndarray
        The CSC pattern of the (n, n) matrices: row of every stored entry and column starts.
    size : int
        n.
    structure : BlockStructure
        The interior blocks (checked by :func:`condensing_factoriser`).
    """

    def __init__(self, rows: np.ndarray, colind: np.ndarray, size: int, structure: BlockStructure) -> None:
        rows, colind = np.asarray(rows, dtype=np.int64), np.asarray(colind, dtype=np.int64)
        self.size, self.nnz = size, rows.size
        self._whole = KeptOrderLU(rows, colind, size, uniform=True)  # the fallback
        columns = np.repeat(np.arange(size), np.diff(colind))
        block_of_column, local_column = np.full(size, -1), np.zeros(size, dtype=np.int64)
        block_of_row, local_row = np.full(size, -1), np.zeros(size, dtype=np.int64)
        for b, (cols, eqs) in enumerate(zip(structure.columns, structure.rows)):
            block_of_column[cols], local_column[cols] = b, np.arange(cols.size)
            block_of_row[eqs], local_row[eqs] = b, np.arange(eqs.size)
        self.boundary_columns = np.flatnonzero(block_of_column < 0)
        self.boundary_rows = np.flatnonzero(block_of_row < 0)
        nb = int(self.boundary_columns.size)
        boundary_column = np.full(size, -1)
        boundary_column[self.boundary_columns] = np.arange(nb)
        boundary_row = np.full(size, -1)
        boundary_row[self.boundary_rows] = np.arange(nb)
        self.boundary = nb
        row_block, column_block = block_of_row[rows], block_of_column[columns]
        entries = np.arange(rows.size)
        in_a = (row_block >= 0) & (column_block >= 0)
        in_e = (row_block >= 0) & (column_block < 0)
        in_c = (row_block < 0) & (column_block >= 0)
        in_d = (row_block < 0) & (column_block < 0)
        # S's pattern: D's entries and every block's (C rows) x (E columns)
        e_lists = _per_block(row_block[in_e], boundary_column[columns[in_e]], len(structure.columns))
        c_lists = _per_block(column_block[in_c], boundary_row[rows[in_c]], len(structure.columns))
        keys = [boundary_column[columns[in_d]] * nb + boundary_row[rows[in_d]]]
        for e_list, c_list in zip(e_lists, c_lists):
            keys.append((e_list[None, :] * nb + c_list[:, None]).ravel())
        schur_keys = np.unique(np.concatenate(keys))
        self.schur_pattern = (schur_keys % nb, np.searchsorted(schur_keys // nb, np.arange(nb + 1)))
        self.schur_nnz = schur_keys.size
        self._d_source = entries[in_d]
        self._d_positions = np.searchsorted(schur_keys, keys[0])
        # uniform: a solver's results must not depend on what it factorised before (resumed sweeps)
        self._schur = KeptOrderLU(*self.schur_pattern, nb, uniform=True)
        # stacked groups of blocks of equal size
        sizes = np.array([c.size for c in structure.columns])
        self.groups: list[_BlockGroup] = []
        for m in np.unique(sizes):
            members = np.flatnonzero(sizes == m)
            local_block = np.full(len(structure.columns), -1)
            local_block[members] = np.arange(members.size)
            we = max(e_lists[b].size for b in members)
            wc = max(c_lists[b].size for b in members)
            e_columns = np.full((members.size, we), nb)
            c_rows = np.full((members.size, wc), nb)
            positions = np.full((members.size, wc, we), self.schur_nnz)
            for i, b in enumerate(members.tolist()):
                e_columns[i, :e_lists[b].size] = e_lists[b]
                c_rows[i, :c_lists[b].size] = c_lists[b]
                pairs = e_lists[b][None, :] * nb + c_lists[b][:, None]
                positions[i, :c_lists[b].size, :e_lists[b].size] = np.searchsorted(schur_keys, pairs)
            e_slot = _slots(e_columns, nb)
            c_slot = _slots(c_rows, nb)
            a_map = np.full((members.size, m, m), rows.size)
            e_map = np.full((members.size, m, we), rows.size)
            c_map = np.full((members.size, wc, m), rows.size)
            mine = in_a & (local_block[np.maximum(row_block, 0)] >= 0)
            a_map[local_block[row_block[mine]], local_row[rows[mine]], local_column[columns[mine]]] = entries[mine]
            mine = in_e & (local_block[np.maximum(row_block, 0)] >= 0)
            blocks_e = local_block[row_block[mine]]
            e_map[blocks_e, local_row[rows[mine]], e_slot[blocks_e, boundary_column[columns[mine]]]] = entries[mine]
            mine = in_c & (local_block[np.maximum(column_block, 0)] >= 0)
            blocks_c = local_block[column_block[mine]]
            c_map[blocks_c, c_slot[blocks_c, boundary_row[rows[mine]]], local_column[columns[mine]]] = entries[mine]
            self.groups.append(_BlockGroup(np.stack([structure.columns[b] for b in members]),
                                           np.stack([structure.rows[b] for b in members]), a_map, e_map,
                                           e_columns, c_map, c_rows, positions, nb))

    def factorise(self, values: np.ndarray) -> Factorisation:
        """Factorise the matrix with stored entries `values` (nnz,), in the pattern's order.

        Returns a :class:`CondensedLU`, or an :class:`~rodbot.formulation.sparse_lu.OrderedLU`
        of the whole matrix when an interior block is singular or ill-conditioned.

        Raises
        ------
        RuntimeError
            SuperLU's, if the matrix is exactly singular.
        """
        padded = np.append(np.asarray(values, dtype=float), 0.0)
        factors = []
        positions, contributions = [self._d_positions], [padded[self._d_source]]
        for group in self.groups:
            a = padded[group.a_map]
            try:
                inverse = np.linalg.inv(a)
            except np.linalg.LinAlgError:
                return self._whole.factorise(values)
            condition = np.abs(a).sum(axis=1).max(axis=1) * np.abs(inverse).sum(axis=1).max(axis=1)
            if not np.all(condition <= BLOCK_CONDITION_LIMIT):  # also catches non-finite entries
                return self._whole.factorise(values)
            c = padded[group.c_map]
            solved_e = inverse @ padded[group.e_map]  # A^-1 E, (b, m, we)
            positions.append(group.schur_positions.ravel())
            contributions.append(-(c @ solved_e).ravel())
            factors.append((inverse, solved_e, c, padded[group.e_map]))
        schur = np.bincount(np.concatenate(positions), np.concatenate(contributions),
                            minlength=self.schur_nnz + 1)[:self.schur_nnz]
        return CondensedLU(self, factors, self._schur.factorise(schur))


def _per_block(blocks: np.ndarray, targets: np.ndarray, count: int) -> list[np.ndarray]:
    """Per block (0 .. count - 1), the sorted distinct targets of the entries of that block."""
    width = int(targets.max(initial=0)) + 1
    pairs = np.unique(blocks * width + targets)
    owners, values = pairs // width, pairs % width
    starts = np.searchsorted(owners, np.arange(count + 1))
    return [values[starts[b]:starts[b + 1]] for b in range(count)]


def _slots(lists: np.ndarray, boundary: int) -> np.ndarray:
    """Per block, the slot of every boundary index in its padded list (b, boundary + 1); -1 where absent."""
    slots = np.full((lists.shape[0], boundary + 1), -1)
    block, slot = np.nonzero(lists < boundary)
    slots[block, lists[block, slot]] = slot
    return slots


class CondensedLU:
    """A factorisation of J by static condensation: the inverted blocks and SuperLU of the Schur complement.

    Made by :meth:`CondensingFactoriser.factorise`; solves as
    :class:`~rodbot.formulation.sparse_lu.OrderedLU` does.
    """

    def __init__(self, factoriser: CondensingFactoriser,
                 factors: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], schur: OrderedLU) -> None:
        self._factoriser = factoriser
        self._factors = factors  # per group: A^-1 (b, m, m), A^-1 E (b, m, we), C (b, wc, m), E (b, m, we)
        self._c_inverse: list[np.ndarray] | None = None  # per group C A^-1 (b, wc, m), for transposed solves
        self.schur = schur

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of J, (n, n)."""
        return (self._factoriser.size, self._factoriser.size)

    @property
    def nnz(self) -> int:
        """Stored entries: the blocks' inverses and A^-1 E, and SuperLU's factors of S."""
        return int(sum(inverse.size + solved.size for inverse, solved, _, _ in self._factors) + self.schur.nnz)

    def solve(self, rhs: np.ndarray, trans: str = "N") -> np.ndarray:
        """Solve J x = `rhs` (or J^T x = `rhs` with ``trans="T"``); `rhs` of shape (n,) or (n, k)."""
        rhs = np.asarray(rhs, dtype=float)
        matrix = rhs.reshape(rhs.shape[0], -1)
        out = self._solve(matrix) if trans == "N" else self._solve_transposed(matrix)
        return out.reshape(rhs.shape)

    def _solve(self, rhs: np.ndarray) -> np.ndarray:
        f = self._factoriser
        boundary = rhs[f.boundary_rows]
        interior = []
        for group, (inverse, _, c, _) in zip(f.groups, self._factors):
            y = inverse @ rhs[group.rows]  # A^-1 r_I, (b, m, k)
            boundary -= group.c_scatter @ (c @ y).reshape(-1, rhs.shape[1])
            interior.append(y)
        x_boundary = self.schur.solve(boundary).reshape(f.boundary, -1)
        padded = np.vstack([x_boundary, np.zeros((1, rhs.shape[1]))])
        out = np.empty_like(rhs)
        out[f.boundary_columns] = x_boundary
        for group, (_, solved_e, _, _), y in zip(f.groups, self._factors, interior):
            out[group.columns] = y - solved_e @ padded[group.e_columns]
        return out

    def solve_rows(self, rhs: sp.spmatrix | np.ndarray, rows: np.ndarray,
                   schur_solve: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """Rows `rows` of ``J^-1 rhs``, shape (rows.size, k), without the rest of the solution.

        For many right-hand sides that are sparse in the interior (probe loads
        that enter a few equations of one element each) of which few unknowns
        are wanted, as in the stability check: a column's interior part costs
        only the blocks it touches, the Schur complement is solved densely (the
        one cost that grows with n k), and each block hands back only its wanted
        rows. Equal to ``self.solve(rhs)[rows]`` to rounding.

        Parameters
        ----------
        rhs : scipy.sparse matrix or numpy.ndarray
            Right-hand sides, shape (n, k).
        rows : numpy.ndarray
            Indices of the unknowns wanted, shape (r,).
        schur_solve : callable, optional
            Solves S X = B for a dense B (boundary, k); default
            ``self.schur.solve`` (the stability check splits it between threads).

        Returns
        -------
        numpy.ndarray
            Shape (r, k).
        """
        f = self._factoriser
        rhs = sp.csr_matrix(rhs)
        k = rhs.shape[1]
        rows = np.asarray(rows, dtype=np.int64)
        boundary = np.zeros((f.boundary + 1, k))  # the padding row collects what falls off the boundary
        boundary[:-1] = rhs[f.boundary_rows].toarray()
        interior_parts = []
        for group, (inverse, _, c, _) in zip(f.groups, self._factors):
            # A^-1 r_I per (block, column) pair that has entries: each nonzero adds a column of A_s^-1
            part = rhs[group.rows.ravel()].tocoo()
            m = group.rows.shape[1]
            block, local = np.divmod(part.row.astype(np.int64), m)
            pairs, pair_of = np.unique(block * k + part.col, return_inverse=True)
            pair_block, pair_column = np.divmod(pairs, k)
            y = np.zeros((pairs.size, m))
            np.add.at(y, pair_of, inverse[block, :, local] * part.data[:, None])
            c_y = np.einsum("pij,pj->pi", c[pair_block], y)  # (pairs, wc)
            np.add.at(boundary, (group.c_rows[pair_block], pair_column[:, None]), -c_y)
            interior_parts.append((pair_block, pair_column, y))
        x_boundary = (schur_solve or self.schur.solve)(np.asfortranarray(boundary[:-1]))
        padded = np.vstack([np.asarray(x_boundary).reshape(f.boundary, k), np.zeros((1, k))])
        out = np.empty((rows.size, k))
        boundary_position = np.full(f.size, -1)
        boundary_position[f.boundary_columns] = np.arange(f.boundary)
        wanted = boundary_position[rows]
        on_boundary = wanted >= 0
        out[on_boundary] = padded[wanted[on_boundary]]
        for group, (_, solved_e, _, _), (pair_block, pair_column, y) in zip(f.groups, self._factors, interior_parts):
            position = np.full(f.size, -1)
            position[group.columns.ravel()] = np.arange(group.columns.size)
            flat = position[rows]
            out_index = np.flatnonzero(flat >= 0)
            if not out_index.size:
                continue
            block, local = np.divmod(flat[out_index], group.columns.shape[1])
            # the wanted rows per block in slots (b, r), padded with the block's row 0 (then dropped)
            blocks, count = np.unique(block, return_counts=True)
            order = np.argsort(block, kind="stable")
            slot = np.arange(block.size) - np.repeat(np.cumsum(count) - count, count)
            row_of = np.searchsorted(blocks, block[order])
            slots_local = np.zeros((blocks.size, int(count.max())), dtype=np.int64)
            slots_local[row_of, slot] = local[order]
            # x_I = A^-1 r_I - (A^-1 E) x_B at the wanted rows, the blocks batched
            values = -(solved_e[blocks[:, None], slots_local] @ padded[group.e_columns[blocks]])  # (b, r, k)
            # A^-1 r_I where the block has entries (each (block, column) pair once)
            row_of_pair = np.searchsorted(blocks, pair_block)
            present = (row_of_pair < blocks.size) & (blocks[np.minimum(row_of_pair, blocks.size - 1)] == pair_block)
            pairs = np.flatnonzero(present)
            values[row_of_pair[pairs, None], np.arange(slots_local.shape[1])[None, :], pair_column[pairs, None]] += \
                y[pairs[:, None], slots_local[row_of_pair[pairs]]]
            out[out_index[order]] = values[row_of, slot]
        return out

    def _solve_transposed(self, rhs: np.ndarray) -> np.ndarray:
        f = self._factoriser
        if self._c_inverse is None:
            self._c_inverse = [c @ inverse for inverse, _, c, _ in self._factors]
        boundary = rhs[f.boundary_columns]
        interior = []
        for group, (inverse, _, _, e) in zip(f.groups, self._factors):
            w = np.swapaxes(inverse, 1, 2) @ rhs[group.columns]  # A^-T q_I, (b, m, k)
            boundary -= group.e_scatter @ (np.swapaxes(e, 1, 2) @ w).reshape(-1, rhs.shape[1])
            interior.append(w)
        z_boundary = self.schur.solve(boundary, trans="T").reshape(f.boundary, -1)
        padded = np.vstack([z_boundary, np.zeros((1, rhs.shape[1]))])
        out = np.empty_like(rhs)
        out[f.boundary_rows] = z_boundary
        for group, c_inverse, w in zip(f.groups, self._c_inverse, interior):
            out[group.rows] = w - np.swapaxes(c_inverse, 1, 2) @ padded[group.c_rows]
        return out


def structure_problem(rows: np.ndarray, colind: np.ndarray, size: int, structure: BlockStructure) -> str | None:
    """Why `structure` does not fit the CSC pattern (rows, colind) of (size, size) matrices, or None if it does.

    It fits if every block is square and within range, no index is in two
    blocks, and no equation of a block has an entry in another block's columns.
    """
    if len(structure.columns) != len(structure.rows):
        return "as many column blocks as row blocks needed"
    if not structure.columns:
        return "no interior blocks"
    columns, block_rows = np.concatenate(structure.columns), np.concatenate(structure.rows)
    if any(c.size != r.size or c.size == 0 for c, r in zip(structure.columns, structure.rows)):
        return "every block must be square and not empty"
    for name, index in (("column", columns), ("row", block_rows)):
        if index.min() < 0 or index.max() >= size:
            return f"a block {name} index is out of range"
        if np.unique(index).size != index.size:
            return f"a {name} is in two blocks"
    block_of_column, block_of_row = np.full(size, -1), np.full(size, -1)
    for b, (cols, eqs) in enumerate(zip(structure.columns, structure.rows)):
        block_of_column[cols], block_of_row[eqs] = b, b
    entry_columns = np.repeat(np.arange(size), np.diff(np.asarray(colind)))
    row_block, column_block = block_of_row[np.asarray(rows)], block_of_column[entry_columns]
    crossing = (row_block >= 0) & (column_block >= 0) & (row_block != column_block)
    if crossing.any():
        return f"{int(crossing.sum())} entries couple one block's equations with another block's unknowns"
    return None


def condensing_factoriser(rows: np.ndarray, colind: np.ndarray, size: int,
                          structure: BlockStructure | None) -> CondensingFactoriser | KeptOrderLU:
    """The factoriser of matrices of the CSC pattern (rows, colind), (size, size): condensing if `structure`
    is given and fits the pattern (:func:`structure_problem`), else SuperLU of the whole matrix."""
    if structure is None or structure_problem(rows, colind, size, structure) is not None:
        return KeptOrderLU(rows, colind, size)
    return CondensingFactoriser(rows, colind, size, structure)
