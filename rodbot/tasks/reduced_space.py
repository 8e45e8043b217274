"""Inverse kinematics in the reduced space: SQP on the rod lengths over forward solves, limits exact.

The unknowns are the rod lengths L alone; every iterate is a solved forward
equilibrium x(L). The objective is the in-NLP IK's pose term:

    phi(L) = |e(L) / 1 mm|^2 / (2 phi_s)

with e the weighted tip error (position, and orientation times its weight) and
``phi_s`` its value at the start (when above 1). Redundancy (more rods than
tip coordinates, a module's common pretension) is resolved by minimum-norm
steps: the regulariser ``mu`` damps each step (``mu |y|^2 / 2`` in the QP)
instead of pulling towards the start, so a reachable target is met to the
tolerance (the NLP's ``mu |L - L_0|^2 / 2`` term moves the optimum by about
``mu`` mm, 2e-9 m on the parallel robot, above its 1e-9 m tolerance).
The limits are rows r(L) within bounds:
the strokes (bounds on L), each actuation rod's base force (in units of the
NLP's force scale, as the in-NLP IK measures them) and the material rows of
every node of every rod with an allowable stress (the in-NLP IK's own rows,
:func:`rodbot.formulation.optimisation.material_rows`).

Each iteration linearises the tip and every row by the implicit function
theorem at the current equilibrium (one factorisation of dg/dx, shared with
the next forward solve; :mod:`rodbot.tasks.sensitivity`) and solves a small
QP for the step y = dL / 1 mm (Gauss-Newton model of phi, the linearised
rows as constraints, an L1 slack on them so that it is always feasible,
a box trust region):

    min (|E - A y|^2 + mu |y|^2) / (2 phi_s) + rho t
    s.t. lower - t <= r + G y <= upper, t >= 0,
         max(L_lower - L, -Delta) <= y <= min(L_upper - L, Delta).

The trial point is solved by chord Newton alone (a failure shrinks the trust
region instead of waiting for Ipopt). It is accepted if it lowers the exact
penalty merit ``phi + rho v`` (v the largest limit violation, relative to the
rows' scales) by a fraction of what the QP predicts; a rejected step is tried
once more with a second-order correction of the rows (their values at the
trial point, so that the curvature of the limits along the step does not
block the last steps). So the linearised limits are iterated until the true
ones hold: the search ends only with v below ``FEASIBLE`` (1e-7), and a
violation at the end is reported as a failure, never as an answer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import linprog, lsq_linear, nnls
from scipy.spatial.transform import Rotation

from rodbot.description.problem import Problem
from rodbot.formulation.build_cache import cached_build
from rodbot.formulation.optimisation import MaterialRows, material_rows
from rodbot.results.inverse import INITIAL_TRUST_RADIUS
from rodbot.model.quaternion import rotations
from rodbot.tasks.forward import ForwardSolver, model_key
from rodbot.tasks.sensitivity import state_derivative_at, tip_twist
from rodbot.tasks.targets import ActuationBounds, IKTarget

LENGTH_SCALE = 1e-3  # m: unit of the step and of the tip error in the objective
FEASIBLE = 1e-7  # largest violation (of the rows' scales) an accepted step may keep or create
PENALTY = 1e4  # of the QP's slack, per unit of scaled violation (phi is of order one)
LARGEST_RADIUS = 5e-2  # m
SMALLEST_RADIUS = 1e-10  # m: below it the search has stalled
# material rows are linearised only when one of them is above this (a row is about
# (stress^2 - allowable^2) / allowable^2: -0.3 is a stress above 84 % of the allowable)
NEAR_MATERIAL = -0.3
TRIAL_NEWTON = 8  # chord Newton steps of a trial point: a step that needs more is too long
# ... and its factorisations: near a far target's start failing trials refactorised 6 to 18 times
# (0.4 to 0.6 s each on the paper's robot) before giving up, where converging ones needed at most 3
TRIAL_FACTORISATIONS = 3
# full Newton steps of a trial point of a far search (`full_steps`), at most this many: on bench_ik.py's
# ten far targets 4 left twice as many trials failing as 6, and 8 hardly fewer than 6
FULL_STEP_FACTORISATIONS = 6
STATIONARY_STEP = 1e-10  # m: a QP step shorter than this, inside the trust region, is a stationary point
# first-order optimality: the objective's gradient, less the best non-negative combination of the
# active limits' gradients, below this fraction of |A| |e| (the size the gradient has away from a
# stationary point). At a far target's closest pose (the paper's robot, two strokes active) it
# fell to 3e-7 and stayed there, the forward solves' resolution, while Newton's model still
# predicted decreases above its 1e-10 of the merit along the flattest direction (a module's
# pretension) and the search shrank its trust region for 25 iterations until it stalled. 1e-5
# ends two of bench_ik.py's ten far targets 6 iterations earlier than 1e-6, at the same closest
# poses to 1 nm (`scripts/ik_reach.py --unreachable --setting "" --setting stationary=1e-6`)
STATIONARY_GRADIENT = 1e-5


@dataclass(frozen=True)
class _Rows:
    """Limit rows at an equilibrium: values, bounds and what they are, in their scaled units.

    ``values`` (m,), ``lower``/``upper`` (m,), ``scale`` (m,) physical value of one unit,
    ``kind`` and ``rod`` per row, ``partial_x`` (blocks of (m_k, n_x), dense or sparse) and
    ``partial_lengths`` (blocks of (m_k, rods)) [1/m] of the scaled values.
    """

    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    kind: list[str]
    rod: list[int]
    partial_x: list
    partial_lengths: list

    def violation(self) -> float:
        return float(max(np.max(self.lower - self.values, initial=0.0), np.max(self.values - self.upper, initial=0.0)))


@dataclass(frozen=True)
class ReducedOutcome:
    """End of a reduced-space search.

    Attributes
    ----------
    lengths : numpy.ndarray
        Rod lengths [m], shape (rod_count,).
    state : numpy.ndarray
        Solved scaled NLP state at `lengths`.
    converged : bool
        The search ended at the target or at a stationary point (closest pose), with every limit holding.
    iterations : int
    violation : float
        Largest limit violation at the end, relative to the rows' scales (strokes hold exactly).
    message : str
        Why it stopped.
    active : tuple of (str, int, str, float, float)
        Active rows: kind ("stroke", "force", "stress"), index (the actuation index for strokes
        and forces, the row of :class:`MaterialRows` for stresses), side, value and bound (m for
        strokes, scaled units for the rows).
    radius : float
        Trust region at the end [m] (a warm start continues from it).
    """

    lengths: np.ndarray
    state: np.ndarray
    converged: bool
    iterations: int
    violation: float
    message: str
    active: tuple[tuple[str, int, str, float, float], ...]
    radius: float


def cached_material_rows(forward: ForwardSolver) -> MaterialRows | None:
    """The material rows of `forward`'s NLP (:func:`~rodbot.formulation.optimisation.material_rows`),
    from the build cache where the forward solver uses it.

    Deriving them (their Jacobian by the state) took 1.4 to 1.9 s on the paper's robot with 8 disks
    per module, paid by every process that builds a reduced-space IK; loading them 0.26 s
    (docs/benchmarks.md). The entry's key is the statics NLP's (the robot, with its allowable
    stresses, which are constants of the rows).

    Parameters
    ----------
    forward : ForwardSolver
        Its NLP, problem (the key) and options (``tuned`` and ``cache``: whether the cache is used).

    Returns
    -------
    MaterialRows or None
        None if no rod's material has an allowable stress.
    """
    def build() -> dict:
        rows = material_rows(forward.nlp)
        return {} if rows is None else {"function": rows.function, "jacobian": rows.jacobian, "rods": rows.rods,
                                        "arcs": rows.arcs}

    entry, _ = cached_build({**model_key(forward.problem), "kind": "material_rows"}, build,
                            use_cache=forward.options.tuned and forward.options.cache)
    return MaterialRows(**entry) if entry else None


class ReducedSpaceIK:
    """SQP in the space of rod lengths over the forward statics of one robot (see the module docstring).

    Parameters
    ----------
    forward : ForwardSolver
        The forward solver whose NLP and factorisations are used.
    material : bool
        Impose the materials' allowable stresses (builds the material rows once, if any rod has one).
    """

    def __init__(self, forward: ForwardSolver, material: bool = True) -> None:
        self.forward = forward
        nlp = forward.nlp
        nlp.actuation_force_jacobians  # built now, not in the first solve
        self.material = cached_material_rows(forward) if material else None
        slices = nlp.parameter_slices()
        self.columns = np.arange(slices["rod_lengths"].start, slices["rod_lengths"].stop)

    # ------------------------------------------------------------------ tip
    def tip_pose(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (3,) [m] and rotation (3, 3) of a scaled NLP state."""
        nlp = self.forward.nlp
        p_slice, q_slice = nlp.disk_pose_slices(nlp.topology.disk_count - 1)
        return state[p_slice] * nlp.x_scale[p_slice], rotations(state[q_slice] * nlp.x_scale[q_slice])[:, :, 0]

    def error(self, target: IKTarget, state: np.ndarray) -> np.ndarray:
        """Weighted tip error [m] of a scaled state: position, then orientation times its weight (rotation vector)."""
        position, rotation = self.tip_pose(state)
        offset = target.position - position
        if target.rotation is None:
            return offset
        turn = Rotation.from_matrix(target.rotation @ rotation.T).as_rotvec()
        return np.concatenate([offset, target.orientation_weight * turn])

    # ------------------------------------------------------------------ rows
    def rows(self, state: np.ndarray, params: np.ndarray, bounds: ActuationBounds) -> _Rows:
        """Force and material rows at a solved state, with their partial derivatives."""
        nlp = self.forward.nlp
        force_scale = nlp.scales.force
        count = self.columns.size
        forces, d_forces_dx, d_forces_dp = nlp.actuation_force_values(state, params)
        values = [np.asarray(forces).ravel() / force_scale]
        lower = [np.full(count, -np.inf) if bounds.force_lower is None else bounds.force_lower / force_scale]
        upper = [np.full(count, np.inf) if bounds.force_upper is None else bounds.force_upper / force_scale]
        scale = [np.full(count, force_scale)]
        partial_x = [np.asarray(d_forces_dx) / force_scale]
        partial_lengths = [np.asarray(d_forces_dp)[:, self.columns] / force_scale]
        kind, rod = ["force"] * count, list(range(count))
        if self.material is not None:
            m = self.material.count
            material = np.asarray(self.material.function(state, params)).ravel()
            values.append(material)
            lower.append(np.full(m, -np.inf))
            upper.append(np.zeros(m))
            scale.append(np.ones(m))
            if material.max() > NEAR_MATERIAL:
                d_dx, d_dl = self.material.jacobian(state, params)
                partial_x.append(d_dx.sparse())
                partial_lengths.append(np.asarray(ca_dense(d_dl)))
            else:  # every node far below its allowable: left out of the step (the merit still sees them)
                partial_x.append(sp.csr_matrix((m, nlp.variable_count)))
                partial_lengths.append(np.zeros((m, count)))
            kind += ["stress"] * m
            rod += list(map(int, self.material.rods))
        return _Rows(np.concatenate(values), np.concatenate(lower), np.concatenate(upper), np.concatenate(scale),
                     kind, rod, partial_x, partial_lengths)

    # ------------------------------------------------------------------ search
    def solve(self, problem: Problem, target: IKTarget, bounds: ActuationBounds, lengths: np.ndarray,
              state: np.ndarray, position_tolerance: float, orientation_tolerance: float,
              regularisation: float = 1e-8, max_iterations: int = 50, reuse_within: float = 1.0,
              radius: float = INITIAL_TRUST_RADIUS,
              curvature: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
              | None = None, full_steps: bool = False) -> ReducedOutcome:
        """Rod lengths minimising the tip error within every limit, from a solved `state` at `lengths`.

        Parameters
        ----------
        problem : Problem
            Loads and gravity (its rod lengths are replaced).
        target : IKTarget
        bounds : ActuationBounds
        lengths : numpy.ndarray
            Starting rod lengths [m], within the strokes.
        state : numpy.ndarray
            Solved scaled state at `lengths`.
        position_tolerance, orientation_tolerance : float
            The target counts as reached within these [m], [rad].
        regularisation : float
            ``mu``, the damping of each step (minimum-norm steps).
        max_iterations : int
        reuse_within : float
            Linearise with the stored factorisation when it was made within this distance (max
            norm, scaled state) of the current one (the next linearisation is exact after a
            rejected step).
        radius : float
            Initial trust region [m].
        curvature : callable, optional
            ``curvature(lengths, state, params, jacobian, dx)`` (rod lengths [m], the solved scaled
            state, its NLP parameters, the tip position Jacobian (3, rods) [m/m] and the state's
            derivative by the rod lengths (n_x, rods) [1/m] it came from): the second-order term of
            the Hessian of ``|e / 1 mm|^2 / 2`` by the rod lengths in mm (the Hessian minus
            ``J^T J``), shape (rods, rods); e.g. :class:`rodbot.tasks.closest_pose.ReducedCurvature`.
            Gauss-Newton alone leaves it out, which is fine for small
            errors but makes the search crawl towards the closest pose of an unreachable target
            (an error of 100 mm, a tip Jacobian of rank 2 along the workspace's boundary); with it
            the model is Newton's, its Hessian made positive definite by raising its eigenvalues.
        full_steps : bool
            Solve each trial point by full Newton steps, a fresh factorisation each (at most
            ``FULL_STEP_FACTORISATIONS``), instead of chord Newton from the stored factorisation.
            Far from the workspace a trial's first step there raises the residual a hundredfold and
            chord Newton gives up on steps of a tenth of a millimetre that Newton solves in four or
            five steps: on bench_ik.py's ten far targets 39 of 277 trials failed instead of 110 of
            450, in a median 14 iterations instead of 20 (docs/optimisation.md).
        """
        reference = np.array(lengths, dtype=float)
        lengths = reference.copy()
        scale = max(1.0, 0.5 * float(np.sum((self.error(target, state) / LENGTH_SCALE) ** 2)))
        params = self.forward.parameter_values(problem.with_rod_lengths(lengths))
        rows = self.rows(state, params, bounds)
        phi = self._objective(target, state, lengths, reference, regularisation, scale)
        linear: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        held: tuple[np.ndarray, np.ndarray] | None = None  # the iterate's state and its curvature
        exact_next, exact, iteration, why, converged = False, False, 0, "iteration limit reached", False
        for iteration in range(1, max_iterations + 1):
            violation = rows.violation()
            if violation <= FEASIBLE and self._reached(target, state, position_tolerance, orientation_tolerance):
                why, converged = "target reached", True
                break
            if linear is None:
                reuse = 0.0 if exact_next else reuse_within
                linear = self._linearise(state, params, rows, reuse, target)
                exact = reuse == 0.0
            error, jacobian, row_jacobian, state_derivative = linear
            if violation <= FEASIBLE and _stationarity(error, jacobian, rows, row_jacobian, lengths,
                                                       bounds) <= STATIONARY_GRADIENT:
                if not exact:  # a stored factorisation's Jacobian: stationary only if the exact one agrees
                    linear, exact_next = None, True
                    continue
                why, converged = "closest pose found: first-order optimal within the limits", True
                break
            extra = None
            if curvature is not None:
                # evaluated once per iterate: after a rejected step the iterate is the same, and so is
                # the second-order term (only the linearisation may be made exact)
                if held is None or held[0] is not state:
                    held = (state, curvature(lengths, state, params, jacobian[:3], state_derivative))
                extra = _convexified(jacobian, held[1], regularisation)
            step, inside, linear_violation = self._step(error, jacobian, rows, row_jacobian, lengths, reference,
                                                        bounds, regularisation, scale, radius, extra)
            size = float(np.abs(step).max(initial=0.0))
            merit = phi + _penalty(violation)
            predicted = (self._predicted(error, jacobian, lengths, reference, step, regularisation, scale, extra)
                         + _penalty(violation) - _penalty(linear_violation))
            # with the exact curvature (Newton's model) the forward solves' own tolerance bounds how far
            # the decrease can be resolved: 1e-10 of the merit; Gauss-Newton's linear model resolves 1e-15
            resolved = (1e-10 if extra is not None else 1e-15) * merit
            if extra is not None and predicted < 0:
                # Newton's QP gave no descent (its model, made convex, is poor here): a Gauss-Newton step
                extra, resolved = None, 1e-15 * merit
                step, inside, linear_violation = self._step(error, jacobian, rows, row_jacobian, lengths, reference,
                                                            bounds, regularisation, scale, radius)
                size = float(np.abs(step).max(initial=0.0))
                predicted = (self._predicted(error, jacobian, lengths, reference, step, regularisation, scale)
                             + _penalty(violation) - _penalty(linear_violation))
            if violation <= FEASIBLE and ((inside and size < STATIONARY_STEP) or predicted <= resolved):
                if not exact:  # a stored factorisation's Jacobian: stationary only if the exact one agrees
                    linear, exact_next = None, True
                    continue
                why, converged = "closest pose found: no step within the limits reduces the error", True
                break
            trial = self._trial(problem, target, bounds, lengths, state, step, reference, regularisation, scale,
                                full_steps)
            if trial is not None and trial[4] + _penalty(trial[3].violation()) > merit - 1e-4 * predicted:
                # rejected: a second-order correction of the rows (their curvature along the step) first
                shifted = replace(rows, values=trial[3].values - row_jacobian @ step)
                corrected, _, _ = self._step(error, jacobian, shifted, row_jacobian, lengths, reference, bounds,
                                             regularisation, scale, radius, extra)
                second = self._trial(problem, target, bounds, lengths, state, corrected, reference, regularisation,
                                     scale, full_steps)
                accepted = second is not None and second[4] + _penalty(second[3].violation()) <= (
                    merit - 1e-4 * predicted)
                trial = second if accepted else None
            if trial is not None:
                trial_lengths, trial_state, trial_params, trial_rows, trial_phi = trial
                trial_merit = trial_phi + _penalty(trial_rows.violation())
                ratio = (merit - trial_merit) / predicted if predicted > 0 else 1.0
                lengths, state, params, rows, phi = trial_lengths, trial_state, trial_params, trial_rows, trial_phi
                linear, exact_next = None, False
                if ratio > 0.75 and size >= 0.9 * radius:
                    radius = min(2.0 * radius, LARGEST_RADIUS)
                elif ratio < 0.25:
                    radius = max(0.5 * size, SMALLEST_RADIUS)
                if merit - trial_merit <= 1e-14 * merit and rows.violation() <= FEASIBLE:
                    why, converged = "closest pose found: the error no longer decreases", True
                    break
            else:
                radius = 0.25 * size
                if exact_next is False and reuse_within > 0:  # an approximate linearisation may be to blame
                    linear, exact_next = None, True
                if radius < SMALLEST_RADIUS:
                    why = "stalled: the trust region collapsed"
                    break
        violation = rows.violation()
        if converged and violation > FEASIBLE:
            converged, why = False, f"a limit is violated by {violation:.3g} of its scale"
        return ReducedOutcome(lengths, state, converged, iteration, violation, why,
                              self._active(lengths, rows, bounds), radius)

    # ------------------------------------------------------------------ pieces
    def _trial(self, problem: Problem, target: IKTarget, bounds: ActuationBounds, lengths: np.ndarray,
               state: np.ndarray, step: np.ndarray, reference: np.ndarray, regularisation: float,
               scale: float, full_steps: bool = False
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Rows, float] | None:
        """Rod lengths, state, parameters, rows and phi after `step` [m] (None if its Newton solve fails;
        `full_steps`: see :meth:`solve`)."""
        lengths = np.clip(lengths + step, bounds.length_lower, bounds.length_upper)
        trial = problem.with_rod_lengths(lengths)
        # from the linearised state: Newton's first step is the IFT predictor
        if full_steps:
            solved_state, solved = self.forward.converge(trial, state, newton_only=True,
                                                         max_factorisations=FULL_STEP_FACTORISATIONS, full_steps=True)
        else:
            solved_state, solved = self.forward.converge(trial, state, newton_only=True, max_iterations=TRIAL_NEWTON,
                                                         max_factorisations=TRIAL_FACTORISATIONS)
        if not solved:
            return None
        params = self.forward.parameter_values(trial)
        return (lengths, solved_state, params, self.rows(solved_state, params, bounds),
                self._objective(target, solved_state, lengths, reference, regularisation, scale))

    def _reached(self, target: IKTarget, state: np.ndarray, position_tolerance: float,
                 orientation_tolerance: float) -> bool:
        position, rotation = self.tip_pose(state)
        if np.linalg.norm(target.position - position) > position_tolerance:
            return False
        if target.rotation is None:
            return True
        return float(np.linalg.norm(Rotation.from_matrix(target.rotation @ rotation.T).as_rotvec())
                     ) <= orientation_tolerance

    def _objective(self, target: IKTarget, state: np.ndarray, lengths: np.ndarray, reference: np.ndarray,
                   regularisation: float, scale: float) -> float:
        error = self.error(target, state) / LENGTH_SCALE
        return 0.5 * float(error @ error) / scale

    def _predicted(self, error: np.ndarray, jacobian: np.ndarray, lengths: np.ndarray, reference: np.ndarray,
                   step: np.ndarray, regularisation: float, scale: float, extra: np.ndarray | None = None) -> float:
        """Decrease of phi that the Gauss-Newton model (plus the `extra` Hessian term) predicts for `step` [m]."""
        e, y = error / LENGTH_SCALE, step / LENGTH_SCALE
        after = e - jacobian @ y
        second = 0.0 if extra is None else 0.5 * float(y @ extra @ y)
        return (0.5 * (float(e @ e) - float(after @ after)) - second) / scale

    def _linearise(self, state: np.ndarray, params: np.ndarray, rows: _Rows, reuse_within: float,
                   target: IKTarget) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Weighted tip error [m], its Jacobian by the rod lengths [m/m], the rows' Jacobian [1/m] and
        the scaled state's derivative by the rod lengths [1/m] (n_x, rods)."""
        nlp = self.forward.nlp
        dx = state_derivative_at(self.forward, state, params, self.columns, reuse_within)
        twist = tip_twist(nlp, state, dx)
        count = 3 if target.rotation is None else 6
        jacobian = twist[:count].copy()
        if count == 6:
            jacobian[3:] *= target.orientation_weight
        row_jacobian = np.vstack([np.asarray(px @ dx) + pl for px, pl in zip(rows.partial_x, rows.partial_lengths)])
        return self.error(target, state), jacobian, row_jacobian, dx

    def _step(self, error: np.ndarray, jacobian: np.ndarray, rows: _Rows, row_jacobian: np.ndarray,
              lengths: np.ndarray, reference: np.ndarray, bounds: ActuationBounds, regularisation: float,
              scale: float, radius: float, extra: np.ndarray | None = None) -> tuple[np.ndarray, bool, float]:
        """The QP step [m], whether it lies strictly inside the trust region, and the rows' linearised violation.

        `extra`: a further (positive semi-definite) Hessian term of the model, per mm^2 of step.
        """
        count = lengths.size
        a = jacobian  # (mm of error) per (mm of rod length)
        e = error / LENGTH_SCALE
        hessian = (a.T @ a + regularisation * np.eye(count)) / scale  # mu: minimum-norm steps
        if extra is not None:
            hessian = hessian + extra / scale
        gradient = -a.T @ e / scale
        low = np.maximum(bounds.length_lower - lengths, -radius) / LENGTH_SCALE
        high = np.minimum(bounds.length_upper - lengths, radius) / LENGTH_SCALE
        slope = row_jacobian * LENGTH_SCALE  # per mm
        # the rows that the trust region lets reach a bound (and those already beyond one)
        reach = np.abs(slope) @ np.maximum(np.abs(low), np.abs(high))
        near = (rows.values + reach >= rows.upper) | (rows.values - reach <= rows.lower)
        values, lower, upper, slope = rows.values[near], rows.lower[near], rows.upper[near], slope[near]
        full = row_jacobian * LENGTH_SCALE

        def out(y: np.ndarray) -> tuple[np.ndarray, bool, float]:
            linear = rows.values + full @ y
            violation = float(max(np.max(rows.lower - linear, initial=0.0), np.max(linear - rows.upper, initial=0.0)))
            # a step onto a bound lands there up to rounding, which the merit must not count
            violation = violation if violation > 1e-2 * FEASIBLE else 0.0
            return y * LENGTH_SCALE, bool(np.all(np.abs(y) < 0.99 * radius / LENGTH_SCALE)), violation

        unconstrained = np.linalg.solve(hessian, -gradient)
        if (np.all(unconstrained >= low) and np.all(unconstrained <= high)
                and np.all(values + slope @ unconstrained <= upper) and np.all(values + slope @ unconstrained >= lower)):
            return out(unconstrained)
        has_upper, has_lower = np.isfinite(upper), np.isfinite(lower)
        if not has_upper.any() and not has_lower.any() and extra is None:
            # the box alone: bounded least squares on the stacked residuals [A; sqrt(mu) I] y = [e; -sqrt(mu) l],
            # without the QP's Hessian floor (which would slow the stiffest tip direction down)
            root = np.sqrt(regularisation)
            solution = lsq_linear(np.vstack([a, root * np.eye(count)]), np.concatenate([e, np.zeros(count)]),
                                  bounds=(low, high), method="bvls", tol=1e-14)
            return out(np.clip(solution.x, low, high))
        # C y <= d: the rows' upper and lower bounds, then the box
        matrix = np.vstack([slope[has_upper], -slope[has_lower], np.eye(count), -np.eye(count)])
        bound = np.concatenate([upper[has_upper] - values[has_upper], values[has_lower] - lower[has_lower], high, -low])
        rows_count = int(has_upper.sum() + has_lower.sum())
        # the QP's Hessian gets a floor of 1e-6 of its mean eigenvalue: the regulariser alone leaves
        # the redundant directions (a module's common pretension) with a condition number of 1e10
        floor = 1e-6 * max(float(np.trace(hessian)) / count, 1e-12)
        convex = hessian + floor * np.eye(count)
        y = convex_qp(convex, gradient, matrix, bound)
        if y is None or np.any(matrix @ y > bound + 1e-9 * (1 + np.abs(bound))):
            # the linearised rows cannot all hold within the box: the least violation first
            relax = least_violation(matrix, bound, rows_count)
            bound[:rows_count] += relax * (1 + 1e-9) + 1e-12
            y = convex_qp(convex, gradient, matrix, bound)
        if y is None:
            return out(np.zeros(count))
        return out(np.clip(y, low, high))

    def _active(self, lengths: np.ndarray, rows: _Rows, bounds: ActuationBounds
                ) -> tuple[tuple[str, int, str, float, float], ...]:
        out: list[tuple[str, int, str, float, float]] = []
        for j in range(lengths.size):
            if lengths[j] <= bounds.length_lower[j] + 1e-12:
                out.append(("stroke", j, "lower", float(lengths[j]), float(bounds.length_lower[j])))
            if lengths[j] >= bounds.length_upper[j] - 1e-12:
                out.append(("stroke", j, "upper", float(lengths[j]), float(bounds.length_upper[j])))
        count = lengths.size
        for side, bound in (("lower", rows.lower), ("upper", rows.upper)):
            finite = np.isfinite(bound)
            for i in np.flatnonzero(finite & (np.abs(np.where(finite, rows.values - bound, np.inf)) <= 1e-6)):
                # forces by actuation index; material rows by their row in MaterialRows
                index = rows.rod[i] if rows.kind[i] == "force" else int(i) - count
                out.append((rows.kind[i], index, side, float(rows.values[i]), float(bound[i])))
        return tuple(out)


def _stationarity(error: np.ndarray, jacobian: np.ndarray, rows: _Rows, row_jacobian: np.ndarray,
                  lengths: np.ndarray, bounds: ActuationBounds) -> float:
    """First-order optimality of phi at a feasible iterate, relative to ``|A| |e|`` (0 at a KKT point).

    The norm of ``grad phi + N^T lambda`` with ``lambda >= 0`` least squares (NNLS), ``N`` the
    outward gradients of the active limits: the strokes at their bounds and the rows within 1e-6
    of theirs, as :meth:`ReducedSpaceIK._active` names them. `error` [m] and `jacobian` [m/m] as
    :meth:`ReducedSpaceIK._linearise` returns them, `row_jacobian` [1/m].
    """
    e = error / LENGTH_SCALE
    size = float(np.linalg.norm(jacobian) * np.linalg.norm(e))
    if size == 0.0:
        return 0.0
    gradient = -jacobian.T @ e  # of |e|^2 / 2 by y = dL / 1 mm
    count = lengths.size
    unit = np.eye(count)
    normals = [unit[j] for j in range(count) if lengths[j] >= bounds.length_upper[j] - 1e-12]
    normals += [-unit[j] for j in range(count) if lengths[j] <= bounds.length_lower[j] + 1e-12]
    slope = row_jacobian * LENGTH_SCALE
    with np.errstate(invalid="ignore"):  # infinite bounds are never active
        at_upper = np.abs(rows.values - rows.upper) <= 1e-6
        at_lower = np.abs(rows.values - rows.lower) <= 1e-6
    normals += list(slope[at_upper]) + list(-slope[at_lower])
    if not normals:
        return float(np.linalg.norm(gradient)) / size
    _, residual = nnls(np.array(normals).T, -gradient)
    return float(residual) / size


def _convexified(jacobian: np.ndarray, curvature: np.ndarray, regularisation: float) -> np.ndarray:
    """The Hessian term to add to Gauss-Newton's ``A^T A + mu I`` (per mm^2 of step) so that the model's
    Hessian is ``A^T A + mu I + curvature`` with its eigenvalues raised to at least 1e-6 of their largest."""
    count = jacobian.shape[1]
    base = jacobian.T @ jacobian + regularisation * np.eye(count)
    values, vectors = np.linalg.eigh(base + 0.5 * (curvature + curvature.T))
    values = np.maximum(values, 1e-6 * max(float(np.abs(values).max()), 1e-12))
    return np.asarray((vectors * values) @ vectors.T - base)


def ca_dense(matrix: object) -> np.ndarray:
    """A CasADi DM as a dense numpy array."""
    return np.asarray(matrix.full() if hasattr(matrix, "full") else matrix)


def _penalty(violation: float) -> float:
    """The merit's penalty of a largest violation: violations within FEASIBLE (rounding of steps onto a
    bound, the QP's own tolerance) cost nothing, so they cannot make a descent step look like an ascent."""
    return PENALTY * max(violation, FEASIBLE)


def convex_qp(hessian: np.ndarray, gradient: np.ndarray, matrix: np.ndarray, bound: np.ndarray) -> np.ndarray | None:
    """min y^T H y / 2 + g^T y subject to C y <= d, for a positive definite H (None if infeasible).

    As a least-distance problem solved by non-negative least squares (Lawson and Hanson,
    "Solving least squares problems", ch. 23): with H = R^T R and z = R y + R^-T g, minimise |z|
    subject to -C R^-1 z >= -(d + C H^-1 g). Exact up to rounding for the few unknowns here.
    """
    factor = np.linalg.cholesky(hessian).T  # upper: H = R^T R
    shift = solve_triangular(factor, gradient, trans="T")  # R^-T g
    g_matrix = -solve_triangular(factor, matrix.T, trans="T").T  # -C R^-1
    h = -(bound + matrix @ cho_solve(cho_factor(hessian), gradient))
    n = gradient.size
    e = np.vstack([g_matrix.T, h[None, :]])
    f = np.zeros(n + 1)
    f[n] = 1.0
    u, _ = nnls(e, f, maxiter=50 * max(1, e.shape[1]))
    r = e @ u - f
    if abs(r[n]) < 1e-14:
        return None
    z = -r[:n] / r[n]
    return np.asarray(solve_triangular(factor, z - shift))


def least_violation(matrix: np.ndarray, bound: np.ndarray, rows: int) -> float:
    """Least t >= 0 such that C y <= d + t on the first `rows` rows (the rest, the box, held): an LP."""
    n = matrix.shape[1]
    relax = np.concatenate([np.ones(rows), np.zeros(matrix.shape[0] - rows)])
    solution = linprog(np.append(np.zeros(n), 1.0), A_ub=np.column_stack([matrix, -relax]), b_ub=bound,
                       bounds=[(None, None)] * n + [(0.0, None)], method="highs")
    return float(solution.x[n]) if solution.success else 0.0
