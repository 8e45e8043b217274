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

The factorisation is SuperLU of the whole Jacobian with COLAMD's column order
kept after the first (:class:`~rodbot.formulation.sparse_lu.KeptOrderLU`), or,
given the interior blocks of the collocation elements, static condensation of
those blocks and SuperLU of what remains
(:mod:`rodbot.formulation.condensed_lu`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rodbot.formulation.condensed_lu import BlockStructure, condensing_factoriser
from rodbot.formulation.sparse_lu import Factorisation, KeptOrderLU, OrderedLU, colamd_order

__all__ = ["BroydenSteps", "ChordNewton", "Factorisation", "NewtonOutcome", "NewtonTimings", "OrderedLU",
           "colamd_order"]


class BroydenSteps:
    """Broyden's (good) method on a stored LU: the steps taken since the factorisation, and the next step.

    With H0 the inverse of the factorised Jacobian and s_0 .. s_n the full
    steps taken from it, Broyden's rank-one updates of H0 give the next step
    from z = -H0 g(x) alone (Kelley, *Iterative Methods for Linear and
    Nonlinear Equations*, SIAM 1995, section 7.3, algorithm brsol):
    z += s_{j+1} (s_j . z) / |s_j|^2 for j < n, then s_{n+1} = z / (1 - s_n . z / |s_n|^2).
    One back-substitution per step, as the chord step, and a few dot
    products. A chord iteration contracts linearly; this one superlinearly
    where the Jacobian's change acts on few directions.

    Parameters
    ----------
    memory : int
        Steps kept; past that the history starts again from the chord step.
    """

    def __init__(self, memory: int = 10) -> None:
        self.memory = memory
        self._steps: list[np.ndarray] = []

    def clear(self) -> None:
        """Forget the steps (a new factorisation, or a step that was not taken in full)."""
        self._steps.clear()

    def step(self, chord_step: np.ndarray) -> np.ndarray:
        """The next step x_new - x from the chord step -H0 g(x), shape (n,)."""
        steps = self._steps
        if not steps or len(steps) >= self.memory:
            steps.clear()
            return chord_step
        z = chord_step.copy()
        for before, after in zip(steps[:-1], steps[1:]):
            z += after * (before @ z) / (before @ before)
        last = steps[-1]
        denominator = 1.0 - (last @ z) / (last @ last)
        if abs(denominator) < 0.1:  # a near-singular update: start again from the chord step
            steps.clear()
            return chord_step
        return z / denominator

    def taken(self, step: np.ndarray) -> None:
        """Record that the full `step` was taken."""
        self._steps.append(step)


@dataclass(frozen=True)
class NewtonOutcome:
    """Result of :meth:`ChordNewton.solve`."""

    x: np.ndarray
    converged: bool
    iterations: int
    factorisations: int
    residual: float
    g: np.ndarray  # the equations at x, shape (n,) (max |g| is `residual`)


@dataclass
class NewtonTimings:
    """Wall time [s] and number of calls of each part of the chord Newton iterations, summed.

    Parts: ``residual`` (evaluations of g), ``jacobian`` (evaluations of g and
    dg/dx), ``factorisation`` (from the Jacobian's values to the factors:
    the sparse matrix's assembly, the condensation of the interior blocks if
    any, SuperLU's ordering, symbolic and numeric factorisation together) and
    ``back_substitution`` (solves with the stored factorisation). The rest of
    a solve's time is Python around them.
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
    broyden : bool
        Correct each step after the first on a factorisation by Broyden's
        (good) rank-one updates of the factorisation's inverse, from the steps
        taken on it (:class:`BroydenSteps`); False (default) gives plain chord
        steps.
    structure : BlockStructure, optional
        Interior blocks of dg/dx to eliminate first
        (:func:`~rodbot.formulation.condensed_lu.collocation_blocks`); None, or
        a structure that does not fit the Jacobian's sparsity, factorises the
        whole Jacobian with SuperLU.
    """

    def __init__(self, residual: ca.Function, jacobian: ca.Function, tolerance: float,
                 contraction: float = 0.3, growth: float = 1e3, broyden: bool = False,
                 structure: BlockStructure | None = None) -> None:
        self.tolerance = tolerance
        self.broyden = broyden
        self.jacobian = jacobian
        self.contraction = contraction
        self.growth = growth
        sparsity = jacobian.sparsity_out(1)
        self._size = sparsity.size1()
        self._factoriser = condensing_factoriser(np.array(sparsity.row()), np.array(sparsity.colind()),
                                                 self._size, structure)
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
        self._lu: Factorisation | None = None
        self._factorised_at: np.ndarray | None = None  # the x of the stored factorisation
        self._factorised_from: np.ndarray | None = None  # the array it was made from (an iterate of solve)
        self.timings = NewtonTimings()

    def _back_substitute(self, rhs: np.ndarray) -> np.ndarray:
        assert self._lu is not None
        start = time.perf_counter()
        step = self._lu.solve(rhs)
        self.timings.add("back_substitution", time.perf_counter() - start)
        return step

    @property
    def condensed(self) -> bool:
        """Whether factorisations condense interior blocks (a structure was given and fits the Jacobian)."""
        return not isinstance(self._factoriser, KeptOrderLU)

    def reset(self) -> None:
        """Forget the stored factorisation; the next solve factorises afresh."""
        self._lu, self._factorised_at, self._factorised_from = None, None, None

    def factorise(self, x: np.ndarray, p: np.ndarray, reuse_within: float = 0.0) -> Factorisation | None:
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
        try:
            self._lu = self._factoriser.factorise(self._jac_values)
            self._factorised_at, self._factorised_from = self._x.copy(), x
        except RuntimeError:  # exactly singular Jacobian
            self._lu, self._factorised_at, self._factorised_from = None, None, None
        self.timings.add("jacobian", evaluated - start)
        self.timings.add("factorisation", time.perf_counter() - evaluated)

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

    def line_search_newton(self, x0: np.ndarray, p: np.ndarray, max_iterations: int = 20,
                           tolerance: float | None = None, line_search: bool = True) -> NewtonOutcome:
        """Newton's method with a fresh factorisation at every iterate and a backtracking line search
        on ``|g|^2 / 2`` (Armijo, sufficient decrease 1e-4), from `x0` towards `tolerance` (max |g|).

        The fallback of a chord attempt that fails far from the solution: a Newton step is always a
        descent direction of the sum of squares, not of max |g| (the chord iteration's measure),
        so where the chord attempt stops at a step that raises max |g| this one goes on. On the
        paper's robot at the strongly bent starts of far IKs it converged in 6 to 9 iterations
        (75 to 130 ms) where chord Newton gave up and Ipopt took 0.5 to 1.6 s, to the same
        equilibrium (1e-13 m). It gives up (not converged) when a step is halved below 1e-4 or the
        Jacobian is singular; the returned state is its last iterate.

        With `line_search` False every step is a full Newton step (it gives up on a non-finite
        residual or after `max_iterations` factorisations): the trial points of an IK search, whose
        own trust region bounds the step. Far from the workspace of the paper's robot, from a solved
        state with rod lengths changed by a tenth of a millimetre, the first full step raises max |g|
        a hundredfold or more in one row (a moment equation of the backbone next to the first
        module's end disk) and the next steps converge quadratically, where a chord iteration gives
        up on one in four such trials and a backtracking search on |g|^2 rescues almost none
        (docs/optimisation.md).
        """
        tolerance = self.tolerance if tolerance is None else tolerance
        self._p[:] = p
        x = np.array(x0, dtype=float)
        g = self._residual(x)
        merit = 0.5 * float(g @ g)
        factorisations, steps = 0, 0
        for steps in range(max_iterations + 1):
            if np.abs(g).max(initial=0.0) <= tolerance or steps == max_iterations:
                break
            self._factorise(x)
            factorisations += 1
            if self._lu is None:
                break
            step = self._back_substitute(g)
            if not line_search:
                x = x - step
                g = self._residual(x)
                if not np.isfinite(np.abs(g).max(initial=0.0)):
                    break
                continue
            fraction = 1.0
            while fraction >= 1e-4:
                candidate = x - fraction * step
                g_candidate = self._residual(candidate)
                merit_candidate = 0.5 * float(g_candidate @ g_candidate)
                # the directional derivative of |g|^2 / 2 along -step is -|g|^2 = -2 merit
                if np.isfinite(merit_candidate) and merit_candidate <= (1.0 - 2e-4 * fraction) * merit:
                    break
                fraction *= 0.5
            else:
                break
            x, g, merit = candidate, g_candidate, merit_candidate
        error = float(np.abs(g).max(initial=0.0))
        return NewtonOutcome(x, error <= tolerance, steps, factorisations, error, g)

    def solve(self, x0: np.ndarray, p: np.ndarray, max_iterations: int = 30,
              tolerance: float | None = None, max_factorisations: int | None = None,
              broyden: bool | None = None) -> NewtonOutcome:
        """Iterate from `x0` with parameters `p` until max |g| <= `tolerance` (default: the solver's).

        With `max_factorisations`, it gives up (not converged) once it has factorised more than
        that many times: a bound on the cost of an attempt that fails. `broyden` overrides
        :attr:`broyden` for this solve (None: keep it).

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
        secant = BroydenSteps()
        if self._lu is None:
            self._factorise(x)
            factorisations = 1
        secant_base = factorisations
        use_broyden = self.broyden if broyden is None else broyden
        for iteration in range(max_iterations):
            if error <= tolerance:
                return NewtonOutcome(x, True, iteration, factorisations, error, g)
            if self._lu is None or (max_factorisations is not None and factorisations > max_factorisations):
                break
            # at the point of the stored factorisation: the iterates of this solve are new arrays, so
            # after the first the array itself tells (comparing 4298 values twice a step cost 5 % of a
            # warm solve on the paper's robot)
            exact = self._factorised_at is not None and (
                x is self._factorised_from or (iteration == 0 and np.array_equal(self._factorised_at, x)))
            if exact or not use_broyden or factorisations != secant_base:
                secant.clear()  # Broyden's steps belong to one factorisation
                secant_base = factorisations
            step = -secant.step(-self._back_substitute(g))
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
            full_step = True
            if exact and not error_candidate <= error:
                # an exact Newton step that overshoots (a friction sign flipping, say): damp it
                candidate, g_candidate, error_candidate = self._damped(x, step, error)
                full_step = False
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
            elif full_step:  # a full step on this factorisation
                secant.taken(-step)
            x, g, error = candidate, g_candidate, error_candidate
        return NewtonOutcome(x, error <= tolerance, iteration, factorisations, error, g)
