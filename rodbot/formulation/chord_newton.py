"""Chord Newton on the square statics system, for warm re-solves.

Ipopt re-analyses and re-factorises the KKT system at every call and every
iteration; on the paper's robot that fixed cost is about 30 ms per iteration
(docs/benchmarks.md), whatever its options. A warm re-solve (a small change of
load or actuation from a solved state) needs only a few Newton steps on
g(x; p) = 0, and the Jacobian barely changes between nearby solves. So this
keeps one sparse LU factorisation (SuperLU, COLAMD ordering) of the constraint
Jacobian and reuses it across iterations and across solves, refactorising only
when the residual stops contracting fast.

Since g(x_prev; p_prev) = 0, the first step from a previous solution with new
parameters is the first-order (implicit function theorem) predictor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


@dataclass(frozen=True)
class NewtonOutcome:
    """Result of :meth:`ChordNewton.solve`."""

    x: np.ndarray
    converged: bool
    iterations: int
    factorisations: int
    residual: float


@dataclass
class NewtonTimings:
    """Wall time [s] and number of calls of each part of the chord Newton iterations, summed.

    Parts: ``residual`` (evaluations of g), ``jacobian`` (evaluations of g and
    dg/dx), ``assembly`` (the sparse matrix built from the Jacobian's
    values), ``factorisation`` (SuperLU: COLAMD ordering, symbolic and numeric
    factorisation together) and ``back_substitution`` (solves with the stored
    LU). The rest of a solve's time is Python around them.
    """

    seconds: dict[str, float] = field(default_factory=dict)
    calls: dict[str, int] = field(default_factory=dict)

    def add(self, part: str, seconds: float) -> None:
        """Count one call of `part` that took `seconds`."""
        self.seconds[part] = self.seconds.get(part, 0.0) + seconds
        self.calls[part] = self.calls.get(part, 0) + 1

    def reset(self) -> None:
        """Start counting from zero."""
        self.seconds.clear()
        self.calls.clear()


class ChordNewton:
    """Newton iterations with a stored, reused LU factorisation.

    Parameters
    ----------
    residual : casadi.Function
        (x, p) -> g, the scaled equations.
    jacobian : casadi.Function
        (x, p) -> (g, dg/dx), e.g. ``nlpsol.get_function("nlp_jac_g")`` so that
        no derivative is built twice.
    tolerance : float
        Convergence when max |g| <= tolerance (the same scaled equations and
        threshold as Ipopt's ``constr_viol_tol``).
    contraction : float
        Refactorise when a step reduces max |g| by less than this factor.
    growth : float
        An exact Newton step may raise max |g| by up to this factor before the
        next step decides whether to keep it (see :meth:`solve`).
    """

    def __init__(self, residual: ca.Function, jacobian: ca.Function, tolerance: float,
                 contraction: float = 0.3, growth: float = 1e3) -> None:
        self.tolerance = tolerance
        self.jacobian = jacobian
        self.contraction = contraction
        self.growth = growth
        sparsity = jacobian.sparsity_out(1)
        self._size = sparsity.size1()
        self._pattern = (np.array(sparsity.row()), np.array(sparsity.colind()))
        # preallocated buffers: CasADi writes into these arrays without Python-side copies
        self._x = np.zeros(self._size)
        self._p = np.zeros(residual.sparsity_in(1).numel())
        self._g = np.zeros(self._size)
        self._jac_values = np.zeros(sparsity.nnz())
        self._residual_buffer, self._evaluate_residual = residual.buffer()
        self._jacobian_buffer, self._evaluate_jacobian = jacobian.buffer()
        # CasADi's stubs ask for a size argument that its runtime takes from the memoryview
        for buffer in (self._residual_buffer, self._jacobian_buffer):
            buffer.set_arg(0, memoryview(self._x))  # type: ignore[call-arg, arg-type]
            buffer.set_arg(1, memoryview(self._p))  # type: ignore[call-arg, arg-type]
        self._residual_buffer.set_res(0, memoryview(self._g))  # type: ignore[call-arg, arg-type]
        self._jacobian_buffer.set_res(0, memoryview(self._g))  # type: ignore[call-arg, arg-type]
        self._jacobian_buffer.set_res(1, memoryview(self._jac_values))  # type: ignore[call-arg, arg-type]
        self._lu: spla.SuperLU | None = None
        self._factorised_at: np.ndarray | None = None  # the x of the stored factorisation
        self.timings = NewtonTimings()

    def _back_substitute(self, rhs: np.ndarray) -> np.ndarray:
        assert self._lu is not None
        start = time.perf_counter()
        step = self._lu.solve(rhs)
        self.timings.add("back_substitution", time.perf_counter() - start)
        return step

    def reset(self) -> None:
        """Forget the stored factorisation; the next solve factorises afresh."""
        self._lu, self._factorised_at = None, None

    def factorise(self, x: np.ndarray, p: np.ndarray, reuse_within: float = 0.0) -> spla.SuperLU | None:
        """Factorise dg/dx at (`x`, `p`) and keep it for the next :meth:`solve`.

        Returns the LU factorisation (None if the Jacobian is exactly
        singular), for callers that need dg/dx at a solution (the implicit
        function theorem): the next warm solve from `x` then starts with an
        exact Newton step instead of a stale factorisation. With
        `reuse_within` > 0, the stored factorisation is returned as it is if it
        was made within that distance of `x` (max norm, scaled x).
        """
        x = np.asarray(x, dtype=float)
        if (reuse_within > 0 and self._lu is not None
                and np.abs(self._factorised_at - x).max(initial=0.0) <= reuse_within):
            return self._lu
        self._p[:] = p
        self._factorise(x)
        return self._lu

    def residual(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """g(`x`, `p`), shape (n,), through the preallocated buffers (not counted in :attr:`timings`)."""
        self._p[:] = p
        self._x[:] = x
        self._evaluate_residual()
        return self._g.copy()

    def _residual(self, x: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        self._x[:] = x
        self._evaluate_residual()
        g = self._g.copy()
        self.timings.add("residual", time.perf_counter() - start)
        return g

    def _factorise(self, x: np.ndarray) -> None:
        start = time.perf_counter()
        self._x[:] = x
        self._evaluate_jacobian()
        evaluated = time.perf_counter()
        matrix = sp.csc_matrix((self._jac_values.copy(), *self._pattern), shape=(self._size, self._size))
        assembled = time.perf_counter()
        try:
            self._lu, self._factorised_at = spla.splu(matrix, permc_spec="COLAMD"), self._x.copy()
        except RuntimeError:  # exactly singular Jacobian
            self._lu, self._factorised_at = None, None
        self.timings.add("jacobian", evaluated - start)
        self.timings.add("assembly", assembled - evaluated)
        self.timings.add("factorisation", time.perf_counter() - assembled)

    def _damped(self, x: np.ndarray, step: np.ndarray, error: float,
                halvings: int = 8) -> tuple[np.ndarray, np.ndarray, float]:
        """Backtrack along a Newton `step` until max |g| falls below `error` (or give the last try)."""
        fraction = 1.0
        for _ in range(halvings):
            fraction /= 2.0
            candidate = x - fraction * step
            g = self._residual(candidate)
            value = float(np.abs(g).max(initial=0.0))
            if value < error:
                break
        return candidate, g, value

    def _watchdog(self, candidate: np.ndarray, g_candidate: np.ndarray,
                  error: float) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Second Newton step from a full step that raised max |g|; kept only if it ends below `error`."""
        self._factorise(candidate)
        if self._lu is None:
            return None
        second = candidate - self._back_substitute(g_candidate)
        g_second = self._residual(second)
        error_second = float(np.abs(g_second).max(initial=0.0))
        return (second, g_second, error_second) if error_second < error else None

    def solve(self, x0: np.ndarray, p: np.ndarray, max_iterations: int = 30,
              tolerance: float | None = None, max_factorisations: int | None = None) -> NewtonOutcome:
        """Iterate from `x0` with parameters `p` until max |g| <= `tolerance` (default: the solver's).

        With `max_factorisations`, it gives up (not converged) once it has factorised more than
        that many times: a bound on the cost of an attempt that fails.

        The returned state is the one of the smallest max |g| reached, so a
        tighter `tolerance` than needed can be asked for and the outcome's
        ``residual`` judged afterwards.

        A first step, or a step from a factorisation at the current point (an
        exact Newton step), that raises max |g| by less than ``growth`` times is
        tried one step
        further (a watchdog): from a solved state with new parameters, the
        first-order predictor often overshoots in the max norm and the next
        Newton step converges quadratically (rod-length steps of a millimetre
        on the paper's robot). Only if that second step does not end below the
        starting residual does the step get damped.
        """
        tolerance = self.tolerance if tolerance is None else tolerance
        self._p[:] = p
        x = np.array(x0, dtype=float)
        g = self._residual(x)
        error = float(np.abs(g).max(initial=0.0))
        factorisations, iteration = 0, 0
        if self._lu is None:
            self._factorise(x)
            factorisations = 1
        for iteration in range(max_iterations):
            if error <= tolerance:
                return NewtonOutcome(x, True, iteration, factorisations, error)
            if self._lu is None or (max_factorisations is not None and factorisations > max_factorisations):
                break
            exact = self._factorised_at is not None and np.array_equal(self._factorised_at, x)
            step = self._back_substitute(g)
            candidate = x - step
            g_candidate = self._residual(candidate)
            error_candidate = float(np.abs(g_candidate).max(initial=0.0))
            if (exact or iteration == 0) and error < error_candidate < self.growth * error:
                second = self._watchdog(candidate, g_candidate, error)
                factorisations += 1
                if second is not None:
                    x, g, error = second
                    continue
                self._factorise(x)  # back to the exact Jacobian at x for a damped step
                factorisations += 1
            if exact and not error_candidate <= error:
                # an exact Newton step that overshoots (a friction sign flipping, say): damp it
                candidate, g_candidate, error_candidate = self._damped(x, step, error)
            if not np.isfinite(error_candidate) or (error_candidate > error and not exact):
                if exact:
                    break  # an exact Newton step that does not descend: leave it to Ipopt
                # a stale factorisation made it worse: refactorise here and redo the step
                self._factorise(x)
                factorisations += 1
                continue
            if error_candidate > error:
                break
            if error_candidate > self.contraction * error:
                self._factorise(candidate)
                factorisations += 1
            x, g, error = candidate, g_candidate, error_candidate
        return NewtonOutcome(x, error <= tolerance, iteration, factorisations, error)
