"""Evaluate a CasADi function of (x, p) straight into numpy arrays.

Calling a CasADi function from Python with numpy arguments and converting its
DM outputs back (``np.asarray(dm)``) goes through Python lists of every entry:
about a millisecond for a Jacobian block of the paper's robot, more than the
evaluation itself. A :class:`DenseEvaluator` binds preallocated numpy buffers
to the function once (``Function.buffer``) and scatters the nonzeros of each
output into a dense array with precomputed indices.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class DenseEvaluator:
    """`function`(x, p) with numpy inputs and dense numpy outputs, without DM conversions.

    Parameters
    ----------
    function : casadi.Function
        Two dense column inputs (x, p); any number of outputs.
    """

    def __init__(self, function: ca.Function) -> None:
        self._x = np.zeros(function.sparsity_in(0).numel())
        self._p = np.zeros(function.sparsity_in(1).numel())
        self._buffer, self._evaluate = function.buffer()
        # CasADi's stubs ask for a size argument that its runtime takes from the memoryview
        self._buffer.set_arg(0, memoryview(self._x))  # type: ignore[call-arg, arg-type]
        self._buffer.set_arg(1, memoryview(self._p))  # type: ignore[call-arg, arg-type]
        self._values: list[np.ndarray] = []
        self._shapes: list[tuple[int, int]] = []
        self._indices: list[tuple[np.ndarray, np.ndarray]] = []
        for i in range(function.n_out()):
            sparsity = function.sparsity_out(i)
            values = np.zeros(sparsity.nnz())
            self._buffer.set_res(i, memoryview(values))  # type: ignore[call-arg, arg-type]
            rows, columns = sparsity.get_triplet()
            self._values.append(values)
            self._shapes.append((sparsity.size1(), sparsity.size2()))
            self._indices.append((np.array(rows, dtype=int), np.array(columns, dtype=int)))

    def __call__(self, x: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
        """Every output at (`x`, `p`) as a dense array of its shape (rows, columns)."""
        self._x[:] = x
        self._p[:] = p
        self._evaluate()
        outputs = []
        for values, shape, (rows, columns) in zip(self._values, self._shapes, self._indices):
            dense = np.zeros(shape)
            dense[rows, columns] = values
            outputs.append(dense)
        return outputs
