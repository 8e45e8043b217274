"""The one place that creates the NLP's symbols: decision variables and parameters.

Every block of unknowns or of parameters is created by a registry that
records where it sits in the flat vector and hands back a named handle, as
CasADi's Opti does with ``variable()`` and ``parameter()``. Nobody lays the
flat vectors out by hand: results, initial guesses, sensitivities and the
optimisation layer look blocks up by key.

A task that optimises promotes inputs (rod lengths, a load) from parameters to
decision variables with :meth:`ParameterRegistry.substitute`: the equations,
built once, are rewritten in terms of new symbols, and the remaining
parameters keep their handles.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Block:
    """A named block of a flat symbol vector.

    Attributes
    ----------
    name : str
        Readable name, e.g. ``"disk3.p"`` or ``"rod_lengths"``.
    key : hashable
        Structured handle used for look-ups, e.g. ``("disk_position", 3)``.
    index : slice
        Where the block's entries sit in the flat vector.
    shape : tuple of int
        (rows, columns) of the block; a matrix is stored column-major.
    """

    name: str
    key: Hashable
    index: slice
    shape: tuple[int, int]

    @property
    def size(self) -> int:
        """Number of entries."""
        return self.shape[0] * self.shape[1]


@dataclass
class VariableRegistry:
    """Decision variables: scaled symbols, their scales, and a handle per block.

    The NLP works with scaled unknowns ``z`` of order one; :meth:`new` returns
    the physical quantity ``z * scale`` for use in the equations.
    """

    symbols: list[ca.SX] = field(default_factory=list)
    scales: list[np.ndarray] = field(default_factory=list)
    blocks: dict[Hashable, Block] = field(default_factory=dict)
    size: int = 0

    def new(self, key: Hashable, name: str, scale: np.ndarray | float, rows: int) -> ca.SX:
        """A block of `rows` unknowns in physical units (the scaled symbol times `scale`)."""
        if key in self.blocks:
            raise KeyError(f"variable block {key!r} exists already")
        symbol = ca.SX.sym(name, rows)
        scale_vector = np.broadcast_to(np.asarray(scale, dtype=float), (rows,)).copy()
        self.symbols.append(symbol)
        self.scales.append(scale_vector)
        self.blocks[key] = Block(name, key, slice(self.size, self.size + rows), (rows, 1))
        self.size += rows
        return symbol * ca.DM(scale_vector)

    def index(self, key: Hashable) -> slice:
        """Slice of block `key` in the scaled vector."""
        return self.blocks[key].index

    def get(self, key: Hashable) -> slice | None:
        """Slice of block `key`, or None if there is no such block."""
        block = self.blocks.get(key)
        return None if block is None else block.index

    @property
    def vector(self) -> ca.SX:
        """All scaled unknowns, shape (size, 1)."""
        return ca.vertcat(*self.symbols) if self.symbols else ca.SX(0, 1)

    @property
    def scale(self) -> np.ndarray:
        """Scale of every unknown, shape (size,)."""
        return np.concatenate(self.scales) if self.scales else np.zeros(0)


@dataclass
class ParameterRegistry:
    """Parameters in SI units: one symbol per named block.

    Matrices (disk wrenches, 6 x disks) are stored column-major in the flat
    vector, as :func:`casadi.vec` lays them out.
    """

    symbols: dict[str, ca.SX] = field(default_factory=dict)
    blocks: dict[str, Block] = field(default_factory=dict)
    size: int = 0

    def new(self, name: str, rows: int, columns: int = 1) -> ca.SX:
        """A parameter block of shape (rows, columns); may be empty (rows == 0)."""
        if name in self.blocks:
            raise KeyError(f"parameter block {name!r} exists already")
        symbol = ca.SX.sym(name, rows, columns)
        self.symbols[name] = symbol
        self.blocks[name] = Block(name, name, slice(self.size, self.size + rows * columns), (rows, columns))
        self.size += rows * columns
        return symbol

    def index(self, name: str) -> slice:
        """Slice of block `name` in the flat parameter vector."""
        return self.blocks[name].index

    @property
    def vector(self) -> ca.SX:
        """All parameters, shape (size, 1), in creation order."""
        return self.vector_of(self.blocks)

    def vector_of(self, names: Iterable[str]) -> ca.SX:
        """The flat vector of the blocks `names` (in registry order)."""
        wanted = set(names)
        parts = [ca.vec(self.symbols[name]) for name in self.blocks if name in wanted]
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    def pack(self, values: Mapping[str, np.ndarray | float], names: Iterable[str] | None = None) -> np.ndarray:
        """Flat parameter values of the blocks `names` (default: all), in registry order.

        Empty blocks may be left out of `values`; every other block must be
        given with its size (matrices column-major).
        """
        wanted = list(self.blocks) if names is None else [n for n in self.blocks if n in set(names)]
        unknown = set(values) - set(self.blocks)
        if unknown:
            raise KeyError(f"no parameter block {sorted(unknown)[0]!r}; blocks are {list(self.blocks)}")
        parts = []
        for name in wanted:
            block = self.blocks[name]
            if block.size == 0:
                continue
            if name not in values:
                raise KeyError(f"parameter block {name!r} needs a value")
            value = np.ravel(np.asarray(values[name], dtype=float), order="F")
            if value.size != block.size:
                raise ValueError(f"parameter block {name!r} has {block.size} entries, got {value.size}")
            parts.append(value)
        return np.concatenate(parts) if parts else np.zeros(0)

    def unpack(self, vector: np.ndarray) -> dict[str, np.ndarray]:
        """Block values of a flat parameter vector (matrices back in their shape)."""
        vector = np.asarray(vector, dtype=float)
        return {name: vector[block.index].reshape(block.shape, order="F") for name, block in self.blocks.items()}

    def substitute(self, expression: ca.SX, replacements: Mapping[str, ca.SX]) -> ca.SX:
        """`expression` with the parameter blocks in `replacements` replaced by expressions.

        This is how a task promotes an input to a decision variable: replace
        ``"rod_lengths"`` by ``L * z`` with new symbols ``z``, or
        ``"disk_wrenches"`` by ``s * W`` with a load scale ``s``. The
        remaining parameters are ``vector_of(set(blocks) - set(replacements))``.
        """
        old, new = [], []
        for name, value in replacements.items():
            symbol = self.symbols[name]
            value = ca.SX(value)
            if value.shape != symbol.shape:
                raise ValueError(f"replacement of parameter block {name!r} must have shape {symbol.shape}, "
                                 f"got {value.shape}")
            old.append(ca.vec(symbol))
            new.append(ca.vec(value))
        if not old:
            return expression
        return ca.substitute([expression], [ca.vertcat(*old)], [ca.vertcat(*new)])[0]
