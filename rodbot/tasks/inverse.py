"""Inverse kinematics: rod lengths that bring the tip to a target, within hard limits.

Two methods behind one interface (:class:`InverseSolver`, ``method``):

``"nlp"`` (default): inside the statics NLP. The rod lengths are unknowns
next to the equilibrium state (:mod:`rodbot.formulation.optimisation`), and
Ipopt with the exact Hessian minimises the tip pose error

    (|p_tip - p_target|^2 + (l_o theta)^2) / (2 mm^2) + mu |(L - L_start) / 1 mm|^2 / 2

subject to the statics, stroke limits, actuator force limits and the
materials' allowable stresses, all hard. The second term (``mu =
regularisation``, 1e-8 by default) resolves redundancy (more rods than
controlled tip coordinates, and each module's common pretension of its rods)
by the actuation closest to the start; it moves a reachable target's solution
by about ``mu`` mm. The objective is divided by its value at the start (when
that exceeds 1), which keeps Ipopt's line search from stalling on far targets.
A cold solve of a position target on a frictionless robot without tendons starts from
the forward equilibrium at the constant-curvature configuration closest to the target
(kinematics, within the strokes; at most ``CURVED_ITERATIONS`` Ipopt iterations), and,
if that does not converge near the target, from the forward equilibrium at the starting
rod lengths (clipped to the strokes); other solves start there, or from the previous
solution and its multipliers. Ipopt runs without its gradient-based scaling
(``IK_IPOPT``; the NLP is scaled to order one already).
An unreachable target ends at the closest pose that respects every limit,
with ``reached = False``.

``"reduced_space"``: SQP on the rod lengths alone (:mod:`rodbot.tasks.reduced_space`).
Each iteration solves the forward statics at the current rod lengths (warm,
chord Newton), takes the tip Jacobian and the sensitivities of the rods' base
forces and of the material rows from the same equations by the implicit
function theorem, and solves a small QP for the step (Gauss-Newton model of
the same objective, the linearised limits as constraints, a trust region).
The linearised limits are iterated until the true ones hold: strokes exactly,
force and material limits to 1e-7 of their scale at the end, checked at the
final equilibrium (a violation is reported as a failure). Per iteration it
costs about one warm forward solve, so along smooth trajectories it is the
faster method (docs/benchmarks.md).

``"square"``: when the rod lengths are as many as the target's equations (six rods
and a pose target, three and a position), the statics and the pose error together
are a square system in the state and the rod lengths, solved by one chord Newton
solve (:mod:`rodbot.tasks.square_ik`), its factorisation kept across the points of
a trajectory: about one warm forward solve per point. It knows no limits: the
strokes (exactly), the force limits and the material rows (at most zero) are
checked at its solution, and a point where one is violated, or where the square
solve does not converge (an unreachable target, a jump too far), is solved again
by the reduced space, which says so in its message. :meth:`InverseSolver.trajectory`
chooses it for the warm points when the problem is square (frictionless, no tendons).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from rodbot.description.errors import ProblemError
from rodbot.description.problem import Problem
from rodbot.formulation.optimisation import POSE_SCALE
from rodbot.results.inverse import INITIAL_TRUST_RADIUS, IKMethod, IKResult
from rodbot.results.optimisation import ActiveLimit, OptimisationResult
from rodbot.results.result import StaticsResult
from rodbot.tasks.closest_pose import ReducedCurvature, constant_curvature_start
from rodbot.tasks.forward import RELAXATION_LEVELS, ForwardSolver, SolverOptions
from rodbot.tasks.optimise import Limits, Objective, OptimiserOptions, StaticsOptimiser
from rodbot.tasks.reduced_space import ReducedOutcome, ReducedSpaceIK
from rodbot.tasks.square_ik import SquareIK, SquareOutcome, angle_between, target_equations
from rodbot.tasks.targets import ActuationBounds, IKTarget

LENGTH_SCALE = 1e-3  # m
# IK in the NLP: when the direct solve fails, the target is approached through intermediate
# targets about this many robot lengths apart, in at most TARGET_STEPS steps
TARGET_STEP = 0.2
TARGET_STEPS = 4
# a cold IK to a target farther than this many robot lengths from the constant-curvature workspace
# (kinematics) starts there, by the reduced space with Newton's model (InverseSolver._solve_far)
FAR_TARGET = 0.05
# iterations of that search for the methods other than "nlp" (at least their max_iterations): on
# two of bench_ik.py's unreachable targets (--reachable 0) it converged in 74 and 76, with material
# limits binding; the "nlp" method continues in the NLP after max_iterations instead
FAR_ITERATIONS = 100
# that search solves its trial points by full Newton steps (ReducedSpaceIK.solve's `full_steps`);
# False: by chord Newton, as near targets' searches do (scripts/ik_reach.py's trials=chord)
FAR_FULL_STEPS = True
# the cold forward solve at that start gives chord Newton up after this many factorisations (Ipopt
# finishes): where it converged it needed 2 or 3, where it failed it used up to 19 (0.5 s)
FAR_START_FACTORISATIONS = 4
# ... and after this many iterations: at 2 of bench_ik.py's 10 unreachable targets' starts chord
# Newton converged in 11 and 15 iterations with 3 or 4 factorisations (about 45 ms), where the
# default limit (9) handed them to Ipopt (320 to 360 ms); where it fails it runs out of
# factorisations first (in 4 to 6 iterations)
FAR_START_ITERATIONS = 30
# an in-NLP IK that converges within this many robot lengths of the target but outside the position
# tolerance (the regulariser's pull, or Ipopt's stopping test) is finished by the reduced space,
# whose damping does not pull the solution off the target
POLISH_DISTANCE = 1e-4
# a limit holds when violated by at most this fraction of its scale (the reduced space's own test
# of its rows is 1e-7)
LIMIT_HOLDS = 1e-6
# Ipopt settings of the in-NLP IK on top of the optimiser's (a user's OptimiserOptions.ipopt overrides
# them): the NLP's unknowns and rows are scaled to order one already, and Ipopt's gradient-based
# scaling of the objective slowed the cold IKs of bench_ik.py's reachable targets down (with casadi
# 3.8.2: 267 against 64 iterations, 154 against 9 s on one target; docs/optimisation.md)
IK_IPOPT: dict = {"nlp_scaling_method": "none"}
# where a cold in-NLP IK (no warm start; a position target, a frictionless robot without tendons)
# starts from the constant-curvature configuration closest to the target (kinematics, within the
# strokes): "first" (before the problem's actuation), "retry" (after the direct solve from the
# problem's actuation failed) or None (never). From the file's actuation, 2 of bench_ik.py's 50
# reachable targets ended at Ipopt's iteration limit with casadi 3.8.2 (docs/optimisation.md)
CONSTANT_CURVATURE_START: str | None = "first"
# a cold in-NLP IK with friction to a near target first runs the reduced-space search from the
# constant-curvature configuration closest to it, through looser relaxations of the friction law
# (InverseSolver._search_from), and the NLP only if that does not converge: from the problem's
# actuation the NLP took 64 to 208 Ipopt iterations (17 to 280 s) on 5 reachable targets of the paper's
# robot and ended NOT converged on others (`scripts/ik_friction.py 14 --no-search`); the search reached
# all 20 of `scripts/ik_friction.py`'s targets in 0.6 to 2.4 s (docs/optimisation.md)
FRICTION_SEARCH = True
# Ipopt iterations of the solve from the constant-curvature start (on bench_ik.py's 50 reachable
# targets those that converged took 10 to 28; the two that did not ran into the limit of 150)
CURVED_ITERATIONS = 50
# default largest tendon tension of IK on a tension-controlled tendon robot [N] (an assumed actuator rating)
DEFAULT_TENSION_LIMIT = 20.0


class InverseSolver:
    """Inverse kinematics of one robot, on its forward statics.

    Parameters
    ----------
    problem : Problem
        Robot, loads and gravity; its rod lengths are the cold-start actuation.
    position_tolerance : float
        A target counts as reached within this distance [m].
    orientation_tolerance : float
        ... and within this angle [rad], for a target with orientation.
    options : SolverOptions, optional
        Settings of the forward solves.
    reuse_within : float
        Linearise with the forward solver's stored factorisation of dg/dx when
        it was made within this distance (max norm of the scaled NLP state) of
        the current equilibrium, instead of factorising afresh (an approximate
        tip Jacobian; a step it spoils is redone with the exact one). 0 always
        factorises (reduced space only).
    method : {"nlp", "reduced_space", "square"}
        Default method of :meth:`solve` (see the module docstring).
    regularisation : float
        Weight ``mu`` of the distance from the starting actuation (``"nlp"``).
    optimiser_options : OptimiserOptions, optional
        Ipopt settings of the ``"nlp"`` method; by default the stability of the result is not
        checked (it costs more than the solve; ``OptimiserOptions(check_stability=True)`` does).
        Its ``ipopt`` entries apply on top of the IK's own (``IK_IPOPT``).
    target_step : float
        ``"nlp"``: if the direct solve fails, the target is approached by a target homotopy with
        steps of about this many robot lengths (at most 4).
    tension_limit : float
        Default largest tendon tension [N] of a tension-controlled tendon robot
        (:meth:`default_bounds`); the tendons' tensions are unknowns of the
        ``"nlp"`` method next to the rod lengths, each in [0, tension_limit]; under displacement
        control the retractions are the unknowns and the tensions, outputs, at most tension_limit.
    """

    def __init__(self, problem: Problem, position_tolerance: float = 1e-7, orientation_tolerance: float = 1e-6,
                 options: SolverOptions | None = None, reuse_within: float = 1.0, method: IKMethod = "nlp",
                 regularisation: float = 1e-8, optimiser_options: OptimiserOptions | None = None,
                 target_step: float = TARGET_STEP, tension_limit: float = DEFAULT_TENSION_LIMIT) -> None:
        start = time.perf_counter()
        self.target_step = target_step
        self.problem = problem
        self.reuse_within = reuse_within
        self.method: IKMethod = method
        self.regularisation = regularisation
        self.tension_limit = tension_limit
        if problem.robot.tendon_count and method in ("reduced_space", "square"):
            raise ProblemError("method", f"the {'reduced-space' if method == 'reduced_space' else 'square'} IK "
                               f"moves rod lengths only; tendon robots use 'nlp'")
        self._square: dict[bool, SquareIK] = {}  # by whether the target has an orientation
        self._square_kept: tuple[Problem, np.ndarray] | None = None  # the last problem's parameters
        self._optimiser_options = optimiser_options
        self._optimiser: StaticsOptimiser | None = None
        self.forward = ForwardSolver(problem, options or SolverOptions(verify=False))
        self.position_tolerance = position_tolerance
        self.orientation_tolerance = orientation_tolerance
        self.names = [rod.name for rod in self.forward.topology.rods if rod.kind == "actuation"]
        self._reduced: ReducedSpaceIK | None = None
        self._curvature: ReducedCurvature | None = None
        # the reduced space serves the nlp method too (far targets, friction, the finish of a near miss):
        # built here, not in the first solve that needs it (its material rows: 0.26 s from the build
        # cache, 1.4 s derived, on the paper's robot)
        if method in ("nlp", "reduced_space"):
            self.reduced
        # with friction a cold IK to a near target is answered by the reduced-space search, which does not
        # need the optimiser: built on first use there (loading it from the build cache took 3.5 s of
        # the CLI's 8.9 s on the paper's robot)
        if method == "nlp" and not (FRICTION_SEARCH and self.forward.nlp.friction_crossings):
            self.optimiser
        self.build_time = time.perf_counter() - start

    @property
    def reduced(self) -> ReducedSpaceIK:
        """The reduced-space SQP (built with the solver for the ``"nlp"`` and ``"reduced_space"`` methods, else on
        first use: the material rows, if any rod has an allowable stress)."""
        if self._reduced is None:
            self._reduced = ReducedSpaceIK(self.forward)
        return self._reduced

    def square(self, target: IKTarget) -> SquareIK:
        """The square IK for targets like `target` (built on first use, in milliseconds; raises
        :class:`ProblemError` where the IK is not square, see :meth:`square_applies`)."""
        orientation = target.rotation is not None
        if orientation not in self._square:
            self._square[orientation] = SquareIK(self.forward, orientation)
        return self._square[orientation]

    def square_applies(self, target: IKTarget) -> bool:
        """Whether the IK to `target` is square: as many rod lengths as target equations, no tendons, no friction."""
        return (not self.forward.topology.tendons and not self.forward.nlp.friction_crossings
                and len(self.names) == target_equations(target))

    @property
    def optimiser(self) -> StaticsOptimiser:
        """The optimisation solver of the ``"nlp"`` method (built on first use, sharing the forward NLP)."""
        if self._optimiser is None:
            base = self._optimiser_options or OptimiserOptions(check_stability=False)
            options = replace(base, ipopt={**IK_IPOPT, **(base.ipopt or {})})
            self._optimiser = StaticsOptimiser(self.problem, rod_lengths=True, options=options, forward=self.forward,
                                               tendons=True)
        return self._optimiser

    def default_bounds(self, problem: Problem | None = None) -> ActuationBounds:
        """The paper's workspace: each rod within r pi/2 per module crossed of its straight length.

        Tendons: tensions in [0, ``tension_limit``]; under displacement control, retractions within
        r pi/2 per module crossed and the tensions (then outputs) at most ``tension_limit``.
        """
        problem = problem or self.problem
        robot = problem.robot
        reference = robot.reference_rod_lengths()
        modules = np.array(robot.rod_modules(), dtype=float) + 1
        radii = np.concatenate([np.zeros(0)] + [np.hypot(*m.rods.holes_base) for m in robot.modules if m.rods.count])
        stroke = 0.5 * np.pi * radii * modules
        tendons = self.forward.topology.tendons
        if not tendons:
            return ActuationBounds(reference - stroke, reference + stroke)
        if problem.tendon_control == "tension":
            lower, upper = np.zeros(len(tendons)), np.full(len(tendons), self.tension_limit)
        else:
            upper = np.array([0.5 * np.pi * np.hypot(*t.holes[:2, 0]) * (robot.module_of_disk(t.end_disk) + 1)
                              for t in tendons])
            lower = -upper
            return ActuationBounds(reference - stroke, reference + stroke, tendon_lower=lower, tendon_upper=upper,
                                   tension_upper=np.full(len(tendons), self.tension_limit))
        return ActuationBounds(reference - stroke, reference + stroke, tendon_lower=lower, tendon_upper=upper)

    def solve(self, target: IKTarget, bounds: ActuationBounds | None = None, problem: Problem | None = None,
              warm_start: IKResult | None = None, max_iterations: int = 50,
              method: IKMethod | None = None) -> IKResult:
        """Rod lengths bringing the tip to `target`, or as close as the limits allow.

        Parameters
        ----------
        target : IKTarget
            Tip position, and optionally orientation.
        bounds : ActuationBounds, optional
            Rod length and force limits; default :meth:`default_bounds`.
        problem : Problem, optional
            New loads or gravity (same robot); default: the solver's problem.
        warm_start : IKResult, optional
            A previous result, e.g. the previous point of a trajectory.
        max_iterations : int
            Gauss-Newton iteration limit (reduced space).
        method : {"nlp", "reduced_space", "square"}, optional
            Default: the solver's.
        """
        start = time.perf_counter()
        problem = problem or self.problem
        bounds = bounds or self.default_bounds(problem)
        far: IKResult | None = None
        # (frictionless: with friction a far search with the force limit at zero stalled, and the NLP from
        # its end failed, where the NLP from the problem's actuation converges; tests/test_optimisation.py)
        if self._starts_curved(problem, target, warm_start) and not self.forward.nlp.friction_crossings:
            far = self._solve_far(target, bounds, problem, method or self.method, max_iterations, start)
            if far is not None and (far.success or (method or self.method) == "nlp"):
                return far
        # a cold near target in the reduced space starts where the NLP's does, at the closest
        # constant-curvature configuration (from the problem's actuation it reached 6 of
        # bench_ik.py's 50 reachable targets); a far one's search started there already
        curved = far is None and self._starts_curved(problem, target, warm_start)
        own = self._solve_own(target, bounds, problem, warm_start, max_iterations, method or self.method, start,
                              curved)
        if far is None or own.success or own.position_error <= far.position_error:
            return own
        # a far search that did not converge, and an own path that ended farther away without
        # converging either: the search's end, whose limits hold
        return replace(far, iterations=far.iterations + own.iterations, solve_time=time.perf_counter() - start,
                       message=far.message + f"; closer than the method's own path from the problem's actuation "
                       f"({own.message})")

    def _solve_own(self, target: IKTarget, bounds: ActuationBounds, problem: Problem, warm_start: IKResult | None,
                   max_iterations: int, method: IKMethod, start: float, curved: bool = False) -> IKResult:
        """`method`'s own path to `target`, from `warm_start` or the problem's actuation (no far-target start).

        `curved`: the reduced space starts at the constant-curvature configuration closest to the
        target first, and from the problem's actuation only if that does not reach it.
        """
        if method == "square":
            return self._solve_square(target, bounds, problem, warm_start, max_iterations, start)
        if method == "nlp":
            if FRICTION_SEARCH and curved and self.forward.nlp.friction_crossings:
                # with friction Ipopt crosses the friction law's stick/slip kinks from the problem's
                # actuation (minutes, or no convergence); the search: about a second (FRICTION_SEARCH)
                lengths, distance = constant_curvature_start(problem, target.position, bounds)
                searched = (self._search_from(target, bounds, problem, lengths, max_iterations, start)
                            if distance <= FAR_TARGET * problem.robot.length else None)
                if searched is not None and searched[1].success:
                    return replace(searched[1], message=searched[1].message + "; in the reduced space from the "
                                   "constant-curvature configuration closest to the target (with friction)")
            return self._polished(self._solve_nlp(target, bounds, problem, warm_start, start), target, bounds,
                                  problem, max_iterations, start)
        first: IKResult | None = None
        if curved:
            lengths, _ = constant_curvature_start(problem, target.position, bounds)
            searched = self._search_from(target, bounds, problem, lengths, max_iterations, start)
            if searched is not None:
                first = replace(searched[1], message=searched[1].message + "; from the constant-curvature "
                                "configuration closest to the target")
                if first.reached:
                    return first
        own = self._reduced_from(target, bounds, problem, warm_start, max_iterations, start)
        if first is None or (own.success and not first.success) or (
                own.success == first.success and own.position_error <= first.position_error):
            return own
        return replace(first, iterations=first.iterations + own.iterations, solve_time=time.perf_counter() - start,
                       message=first.message + f"; closer than from the problem's actuation ({own.message})")

    def _search_from(self, target: IKTarget, bounds: ActuationBounds, problem: Problem, lengths: np.ndarray,
                     max_iterations: int, start: float, newton: bool = False) -> tuple[ReducedOutcome, IKResult] | None:
        """The reduced-space search from the cold equilibrium at `lengths` [m] (a constant-curvature start),
        with Newton's model (the exact curvature of the reduced objective) and full Newton steps at its
        trial points if `newton`; None if that equilibrium is not found.

        With friction the search runs at looser relaxations of the friction law first
        (:func:`relaxed_problems`), each from where the last ended. At the law's own relaxation
        (1e-9 m) a crossing that changes between sticking and slipping turns its friction force
        around within nanometres of slip, so the tip moves with the rod lengths through kinks that a
        Gauss-Newton model does not see: from the constant-curvature start 4 of 20 reachable targets
        on the paper's robot stalled 0.09 to 1.8 mm away after 50 iterations with the trust region at
        1e-6 m; through 1e-4 and 1e-6 m they converged in 7 to 16 iterations, then 2 to 4 and 2 to 3
        (docs/optimisation.md).
        """
        levels = relaxed_problems(problem)
        state = self._far_start(levels[0].with_rod_lengths(lengths))
        if state is None:
            return None
        spent, notes = 0, []
        for k, level in enumerate(levels):
            if k:
                state, solved = self.forward.converge(level.with_rod_lengths(lengths), state)
                if not solved:
                    return None
            curvature = None
            if newton:
                model = self.curvature
                curvature = (lambda l, x, p, j, dx, level=level:
                             model(level, target, l, x, p, j, self.reuse_within, dx))
            outcome = self.reduced.solve(level, target, bounds, lengths, state, self.position_tolerance,
                                         self.orientation_tolerance, self.regularisation, max_iterations,
                                         self.reuse_within, INITIAL_TRUST_RADIUS, curvature,
                                         full_steps=newton and FAR_FULL_STEPS)
            spent += outcome.iterations
            lengths, state = outcome.lengths, outcome.state
            if len(levels) > 1:
                notes.append(f"{outcome.iterations} at {level.friction.regularisation:.0e} m"  # type: ignore[union-attr]
                             + ("" if outcome.converged else " (not converged)"))
        if notes:
            outcome = replace(outcome, iterations=spent, message=outcome.message + "; iterations at the friction "
                              "law's relaxations " + ", ".join(notes))
        return outcome, self._reduced_result(problem, target, bounds, outcome, start)

    def _reduced_from(self, target: IKTarget, bounds: ActuationBounds, problem: Problem, warm_start: IKResult | None,
                      max_iterations: int, start: float) -> IKResult:
        """The reduced-space search from `warm_start`, or from the problem's actuation clipped into `bounds`."""
        iterate = self._start(problem, bounds, warm_start)
        if isinstance(iterate, StaticsResult):
            return self._result(problem, target, bounds, iterate.rod_lengths, iterate, False, 0, start,
                                f"forward solve at the starting rod lengths failed: {iterate.message}")
        lengths, state = iterate
        radius = min(warm_start.trust_radius, INITIAL_TRUST_RADIUS) if warm_start is not None else INITIAL_TRUST_RADIUS
        outcome = self.reduced.solve(problem, target, bounds, lengths, state, self.position_tolerance,
                                     self.orientation_tolerance, self.regularisation, max_iterations,
                                     self.reuse_within, radius)
        return self._reduced_result(problem, target, bounds, outcome, start)

    def trajectory(self, targets: Sequence[IKTarget], bounds: ActuationBounds | None = None,
                   problem: Problem | None = None, start: IKResult | None = None,
                   method: IKMethod | None = None) -> list[IKResult]:
        """IK along a sequence of targets, each solve warm from the previous point.

        The first target is solved by the solver's default method (warm from `start` if given),
        the others by `method`. By default (None) that is ``"square"`` where the IK is square
        (:meth:`square_applies`: about one warm forward solve per point, a point outside the
        limits solved again by the reduced space), else ``"reduced_space"``, measured about 2
        to 3 times a warm forward solve per point on the paper's robot, with every limit exact
        (docs/benchmarks.md), where a warm in-NLP IK costs 10 to 20 Ipopt iterations. A point
        that does not converge that way is solved again in the NLP, from the previous point.

        Parameters
        ----------
        targets : sequence of IKTarget
        bounds : ActuationBounds, optional
            Default :meth:`default_bounds`.
        problem : Problem, optional
            Loads and gravity (same robot); default the solver's problem.
        start : IKResult, optional
            The point before the first target.
        method : {"nlp", "reduced_space", "square"}, optional
            Method of the warm solves; None chooses as above.

        Returns
        -------
        list of IKResult
            One per target.
        """
        results: list[IKResult] = []
        previous = start
        bounds = bounds or self.default_bounds(problem)  # once for every point
        for k, target in enumerate(targets):
            warm: IKMethod = method or ("square" if self.square_applies(target) else "reduced_space")
            result = self.solve(target, bounds, problem, previous, method=None if k == 0 else warm)
            if not result.success and result.method != "nlp":
                result = self.solve(target, bounds, problem, previous, method="nlp")
            results.append(result)
            previous = result
        return results

    # ------------------------------------------------------------------ square
    def _solve_square(self, target: IKTarget, bounds: ActuationBounds, problem: Problem, warm_start: IKResult | None,
                      max_iterations: int, start: float) -> IKResult:
        """Chord Newton on the square system; the reduced space where it fails or ends outside a limit."""
        square = self.square(target)
        if warm_start is not None and warm_start.method != "square" and warm_start.active_bounds:
            # the previous point sits on a limit: so will this one, most likely, and a square solve
            # would only be paid for before the fallback
            why = "was not tried: the previous point sits on a limit"
        else:
            # Newton on the square system may start anywhere: a warm start is used as it is (outside the
            # strokes, or for other loads, too); a cold one from the equilibrium at the clipped actuation
            iterate: tuple[np.ndarray, np.ndarray] | StaticsResult
            if warm_start is not None and warm_start.statics.success:
                iterate = warm_start.rod_lengths, warm_start.statics.solution
            else:
                iterate = self._start(problem, bounds, None)
            if isinstance(iterate, StaticsResult):
                why = f"could not start: forward solve at the starting rod lengths failed ({iterate.message})"
            else:
                lengths, state = iterate
                outcome = square.solve(self._square_parameters(problem), target, lengths, state,
                                       max(max_iterations, 30))
                done = self._square_result(problem, target, bounds, outcome, warm_start, start)
                if isinstance(done, IKResult):
                    return done
                why = done
        fallback = self.solve(target, bounds, problem, warm_start, max_iterations, method="reduced_space")
        return replace(fallback, solve_time=time.perf_counter() - start,
                       message=fallback.message + f"; by the reduced space: the square solve {why}")

    def _square_parameters(self, problem: Problem) -> np.ndarray:
        """The forward NLP's parameters of `problem` (its rod lengths, which the square IK replaces, as they are),
        kept for the last problem: along a trajectory they do not change."""
        kept = self._square_kept
        if kept is None or kept[0] is not problem:
            kept = (problem, self.forward.parameter_values(problem))
            self._square_kept = kept
        return kept[1]

    def _square_result(self, problem: Problem, target: IKTarget, bounds: ActuationBounds, outcome: SquareOutcome,
                       warm_start: IKResult | None, start: float) -> IKResult | str:
        """The result of a square solve that converged within every limit, else why it cannot be one."""
        if not outcome.converged:
            return (f"did not converge (max |G| {outcome.residual:.1e} after {outcome.iterations} iterations, "
                    f"{outcome.factorisations} factorisations)")
        lengths = outcome.lengths
        for j in np.flatnonzero((lengths < bounds.length_lower) | (lengths > bounds.length_upper)):
            side, bound = (("lower", bounds.length_lower[j]) if lengths[j] < bounds.length_lower[j]
                           else ("upper", bounds.length_upper[j]))
            return (f"ended outside the strokes ({self.names[j]} at {1e3 * lengths[j]:.6g} mm, {side} limit "
                    f"{1e3 * bound:.6g} mm)")
        solved = problem.with_rod_lengths(lengths)
        params = self.square(target).forward_parameters(self._square_parameters(problem), lengths)
        if bounds.force_lower is not None or bounds.force_upper is not None:
            forces = np.asarray(self.forward.nlp.actuation_force_values(outcome.state, params)[0]).ravel()
            low = -np.inf if bounds.force_lower is None else bounds.force_lower
            high = np.inf if bounds.force_upper is None else bounds.force_upper
            for j in np.flatnonzero((forces < low) | (forces > high)):
                return f"ended outside the force limits ({self.names[j]} at {forces[j]:.6g} N)"
        # the material rows (built with the reduced space) only where a rod has an allowable stress
        allowable = any(rod.section.material.allowable_normal_stress is not None for rod in self.forward.topology.rods)
        material = self.reduced.material if allowable else None
        if material is not None:
            rows = np.asarray(material.function(outcome.state, params)).ravel()
            if rows.max(initial=-np.inf) > 0:
                rod = self.forward.topology.rods[int(material.rods[int(np.argmax(rows))])].name
                return f"ended above the allowable stress ({rod})"
        note = f"square chord Newton, {outcome.iterations} iterations, {outcome.factorisations} factorisations"
        statics = self.forward.result_at(solved, outcome.state, outcome.statics_residual, note, outcome.iterations,
                                         time.perf_counter() - start, params)
        distance = float(np.linalg.norm(target.position - statics.tip_position))
        angle = 0.0 if target.rotation is None else angle_between(target.rotation, statics.tip_rotation)
        if not (statics.success and distance <= self.position_tolerance and angle <= self.orientation_tolerance):
            return f"converged off the target ({1e3 * distance:.4g} mm and {angle:.3g} rad from it)"
        return IKResult(True, True, f"target reached ({note}); tip {1e3 * distance:.4g} mm and {angle:.3g} rad from "
                        f"the target", distance, angle, lengths.copy(), (), statics, outcome.iterations,
                        time.perf_counter() - start, params,
                        warm_start.trust_radius if warm_start is not None else INITIAL_TRUST_RADIUS,
                        method="square", limit_violation=0.0)

    # ------------------------------------------------------------------ far targets
    def _starts_curved(self, problem: Problem, target: IKTarget, warm_start: IKResult | None) -> bool:
        """Whether a solve starts at the constant-curvature configuration closest to the target: a cold
        position IK of a robot without tendons (far targets by :meth:`_solve_far`, near ones by each
        method's own path)."""
        return warm_start is None and not problem.robot.tendon_count and target.rotation is None

    def _solve_far(self, target: IKTarget, bounds: ActuationBounds, problem: Problem, method: IKMethod,
                   max_iterations: int, start: float) -> IKResult | None:
        """A cold IK to a target outside the constant-curvature workspace (None for a target near it).

        Started from the constant-curvature configuration closest to the target (kinematics, within
        the strokes), by the reduced-space search with Newton's model (the exact curvature of the
        reduced objective, :class:`rodbot.tasks.closest_pose.ReducedCurvature`): the closest pose of
        an unreachable target lies where the tip Jacobian has rank 2, which Gauss-Newton's model does
        not see (docs/optimisation.md). If that does not converge, the ``"nlp"`` method continues in
        the NLP from where it ended; for the other methods :meth:`solve` runs their own path from the
        problem's actuation and keeps the converged or else the closer answer.
        """
        lengths, distance = constant_curvature_start(problem, target.position, bounds)
        if distance <= FAR_TARGET * problem.robot.length:
            return None
        budget = max_iterations if method == "nlp" else max(max_iterations, FAR_ITERATIONS)
        searched = self._search_from(target, bounds, problem, lengths, budget, start, newton=True)
        if searched is None:
            return None
        outcome, result = searched
        result = replace(result, message=result.message + f"; from the constant-curvature configuration closest "
                         f"to the target ({1e3 * distance:.4g} mm away in kinematics), with Newton's model")
        if result.success or method != "nlp":
            # a search that did not converge crawled, e.g. towards limits that bind at the closest
            # pose (one module at the paper's strokes: 166.5 mm after 50 iterations with a rod 10 um
            # from its stroke, where the method's own path from the file's actuation ends on the
            # strokes at 153.5 mm in 16): the caller runs the method's own path from the problem's
            # actuation and keeps the better answer (the NLP continues from here, below)
            return result
        nlp = self._solve_nlp(target, bounds, problem, result, start)
        nlp = replace(nlp, message=nlp.message + "; in the NLP after the reduced-space search from the "
                      f"constant-curvature start ended: {outcome.message}")
        if nlp.success or (nlp.limit_violation <= LIMIT_HOLDS and nlp.position_error <= result.position_error):
            return nlp
        # neither converged: the search's end, where every limit holds (its iterates are solved
        # equilibria within the limits), is the more useful answer than a diverged Ipopt iterate; the
        # problem's own actuation is not tried after both (on the benchmark's far target that needed
        # it before the search's first-order stopping test, that path took 150 s and ended 315 mm
        # away, outside the limits)
        return replace(result, iterations=result.iterations + nlp.iterations,
                       solve_time=time.perf_counter() - start,
                       message=result.message + f"; the NLP from there did not converge either ({nlp.message})")

    def _far_start(self, problem: Problem) -> np.ndarray | None:
        """The solved scaled state at `problem`'s rod lengths (a far IK's constant-curvature start), or None.

        The forward solver's cold solve, its chord Newton attempt from the constant-curvature guess
        given up after ``FAR_START_FACTORISATIONS`` factorisations or ``FAR_START_ITERATIONS`` iterations
        (Ipopt finishes). A ramp from
        the straight robot with chord Newton steps instead of Ipopt was tried: on one target of
        the benchmark it ended on another equilibrium, from which the search did not converge.
        """
        self.forward.discard_factorisation()
        statics = self.forward.solve(problem, cold_factorisations=FAR_START_FACTORISATIONS,
                                     cold_iterations=FAR_START_ITERATIONS)
        return statics.solution if statics.success else None

    @property
    def curvature(self) -> ReducedCurvature:
        """The exact second-order term of the reduced pose objective (needs the NLP method's optimiser)."""
        if self._curvature is None:
            self._curvature = ReducedCurvature(self.optimiser)
        return self._curvature

    # ------------------------------------------------------------------ in the NLP
    def _solve_nlp(self, target: IKTarget, bounds: ActuationBounds, problem: Problem, warm_start: IKResult | None,
                   start: float) -> IKResult:
        optimiser = self.optimiser
        if problem.robot.tendon_count:  # the start's tensions (the regulariser's T_0) within their bounds
            problem = problem.with_tendon_actuation(_clipped(problem, bounds).tendon_actuation)
        warm = warm_start.warm if warm_start is not None and warm_start.method == "nlp" else None
        if warm is not None and warm.size:
            lengths = np.clip(warm_start.rod_lengths, bounds.length_lower, bounds.length_upper)  # type: ignore[union-attr]
            position = warm_start.statics.tip_position  # type: ignore[union-attr]
            statics = None
        else:
            iterate = self._start(problem, bounds, warm_start)
            if isinstance(iterate, StaticsResult):
                return self._result(problem, target, bounds, iterate.rod_lengths, iterate, False, 0, start,
                                    f"forward solve at the starting rod lengths failed: {iterate.message}")
            lengths, state = iterate
            statics = self.forward.solve_from_state(problem.with_rod_lengths(lengths), state)
            position = statics.tip_position
            warm = None
        limits = Limits(bounds, material=True)
        # (frictionless: with friction Ipopt took 41-60 iterations from there, and once failed)
        curved = self._starts_curved(problem, target, warm_start) and not self.forward.nlp.friction_crossings
        outcome: OptimisationResult | None = None
        curved_outcome: OptimisationResult | None = None  # a converged closest pose from there, kept
        if curved and CONSTANT_CURVATURE_START == "first":
            outcome = self._from_constant_curvature(target, bounds, problem, limits)
            if outcome is not None and outcome.success:
                outcome = replace(outcome, message=outcome.message
                                  + "; from the constant-curvature configuration closest to the target")
                if _tip_distance(outcome, target) <= POLISH_DISTANCE * problem.robot.length:  # reached, or to be finished
                    return self._nlp_result(problem, target, bounds, outcome, start)
                curved_outcome = outcome  # a closest pose: the problem's actuation may lead closer
        before = "" if outcome is None else f"; after the solve from the constant-curvature start failed " \
            f"({outcome.message})"
        spent = 0 if outcome is None else outcome.iterations
        outcome = optimiser.solve(self._objective(position, target), limits, problem, target, statics,
                                  warm=warm, reference_rod_lengths=lengths, label="closest pose")
        outcome = replace(outcome, iterations=outcome.iterations + spent, message=outcome.message + before)
        if not outcome.success and statics is not None and curved and CONSTANT_CURVATURE_START == "retry":
            retry = self._from_constant_curvature(target, bounds, problem, limits)
            if retry is not None:
                note = (f"; from the constant-curvature configuration closest to the target after the direct "
                        f"solve failed ({outcome.message})")
                outcome = replace(retry, iterations=outcome.iterations + retry.iterations,
                                  message=retry.message + note)
        if not outcome.success and statics is not None:
            # the fallback of a failed direct solve, a target homotopy: intermediate targets on the
            # line from the start's tip, each solve warm from the last. Not the first choice for far
            # targets: on the paper's robot the direct solve took half the time (docs/optimisation.md)
            steps = min(TARGET_STEPS, max(2, int(np.ceil(np.linalg.norm(position - target.position)
                                                         / (self.target_step * problem.robot.length)))))
            previous, tip, iterations, taken = None, position, outcome.iterations, 0
            k = 0
            while k < steps:
                k += 1
                step = IKTarget(position + k / steps * (target.position - position), target.rotation,
                                target.orientation_weight)
                outcome = optimiser.solve(self._objective(tip, step), limits, problem, step,
                                          statics if previous is None else None, warm=previous,
                                          reference_rod_lengths=lengths, label="closest pose")
                iterations += outcome.iterations
                taken += 1
                if not outcome.success:
                    break
                previous = np.concatenate([outcome.solution, outcome.multipliers])
                tip = outcome.statics.tip_position
                if k < steps and not self._reached(step, tip, outcome.statics.tip_rotation):
                    # an intermediate target the limits keep out of reach: the ones beyond it lie
                    # farther out on the same line, so the final target comes next
                    k = steps - 1
            assert outcome is not None
            outcome = replace(outcome, iterations=iterations, message=outcome.message
                              + f"; after the direct solve failed, by a target homotopy in {taken} of {steps} steps"
                              + before)
        if curved_outcome is not None and (not outcome.success or _tip_distance(outcome, target)
                                           > _tip_distance(curved_outcome, target)):
            outcome = replace(curved_outcome, iterations=outcome.iterations,
                              message=curved_outcome.message + f"; closer than from the problem's actuation "
                              f"({outcome.message})")
        return self._nlp_result(problem, target, bounds, outcome, start)

    def _from_constant_curvature(self, target: IKTarget, bounds: ActuationBounds, problem: Problem,
                                 limits: Limits) -> OptimisationResult | None:
        """The in-NLP IK from the equilibrium at the constant-curvature configuration closest to `target`.

        The second attempt of a cold IK whose direct solve from the problem's actuation failed: the
        rod lengths of the closest constant-curvature configuration within the strokes
        (:func:`rodbot.tasks.closest_pose.constant_curvature_start`, kinematics), a cold forward solve
        there, and the same optimisation from it, the regulariser's reference being those rod lengths.
        None if that forward solve fails.
        """
        lengths, _ = constant_curvature_start(problem, target.position, bounds)
        solved = problem.with_rod_lengths(lengths)
        state = self._far_start(solved)
        if state is None:
            return None
        statics = self.forward.solve_from_state(solved, state)
        return self.optimiser.solve(self._objective(statics.tip_position, target), limits, problem, target, statics,
                                    reference_rod_lengths=lengths, label="closest pose",
                                    iteration_limit=CURVED_ITERATIONS)

    def _polished(self, result: IKResult, target: IKTarget, bounds: ActuationBounds, problem: Problem,
                  max_iterations: int, start: float) -> IKResult:
        """`result`, or its reduced-space continuation when that reaches a target `result` just misses.

        The in-NLP objective's regulariser (``regularisation |dL / 1 mm|^2 / 2``) moves its optimum by
        about that weight in millimetres, which can exceed the position tolerance; the reduced space,
        started at the NLP's equilibrium, takes one or two Gauss-Newton steps with every limit kept.
        """
        if (result.reached or not result.success or result.method != "nlp"
                or result.position_error > POLISH_DISTANCE * problem.robot.length):
            return result
        polished = self.solve(target, bounds, problem, warm_start=result, max_iterations=max_iterations,
                              method="reduced_space")
        if not polished.reached:
            return result
        return replace(polished, iterations=result.iterations + polished.iterations,
                       solve_time=time.perf_counter() - start,
                       message=polished.message + f"; finished in the reduced space after the NLP ended "
                       f"{1e9 * result.position_error:.3g} nm from the target")

    def _objective(self, position: np.ndarray, target: IKTarget) -> Objective:
        """The pose objective divided by its value at the tip `position` [m] (when above 1).

        A far target would otherwise make Ipopt's line search crawl (docs/optimisation.md).
        """
        weight = 1.0 / max(1.0, 0.5 * float(np.sum((position - target.position) ** 2)) / POSE_SCALE**2)
        return Objective(pose=weight, actuation=weight * self.regularisation)

    def _nlp_result(self, problem: Problem, target: IKTarget, bounds: ActuationBounds, outcome: OptimisationResult,
                    start: float) -> IKResult:
        statics = outcome.statics
        distance, angle = self._errors(target, statics.tip_position, statics.tip_rotation)
        reached = bool(outcome.success and self._reached(target, statics.tip_position, statics.tip_rotation))
        if not outcome.success:
            why = f"NOT converged: {outcome.message}"
        elif reached:
            why = "target reached"
        else:
            why = "target not reachable within the limits: closest pose found"
        message = f"{why}; tip {1e3 * distance:.4g} mm and {angle:.3g} rad from the target"
        names = tuple(limit.name.replace(".stroke.", ".length.") for limit in outcome.active_limits)
        return IKResult(reached, outcome.success, message, distance, angle, outcome.rod_lengths.copy(), names,
                        statics, outcome.iterations, time.perf_counter() - start,
                        self.forward.parameter_values(problem.with_rod_lengths(outcome.rod_lengths)
                                                      .with_tendon_actuation(outcome.tendon_actuation)),
                        method="nlp", limits=outcome.active_limits, limit_violation=outcome.limit_violation,
                        stability=outcome.stability,
                        warm=np.concatenate([outcome.solution, outcome.multipliers]) if outcome.success
                        else np.zeros(0), tendon_actuation=outcome.tendon_actuation.copy())

    # ------------------------------------------------------------------ internals
    def _start(self, problem: Problem, bounds: ActuationBounds,
               warm_start: IKResult | None) -> tuple[np.ndarray, np.ndarray] | StaticsResult:
        """Starting rod lengths and solved scaled state, or the failed forward result.

        A warm start whose rod lengths lie within `bounds` and whose problem is
        unchanged (the same NLP parameters) is used as it is, without a solve.
        """
        if warm_start is not None and warm_start.statics.success:
            lengths = np.clip(warm_start.rod_lengths, bounds.length_lower, bounds.length_upper)
            params = self.forward.parameter_values(problem.with_rod_lengths(lengths))
            if np.array_equal(params, warm_start.parameters):
                return lengths, warm_start.statics.solution
            statics = self.forward.solve(problem.with_rod_lengths(lengths), warm_start=warm_start.statics)
        else:
            clipped = _clipped(problem, bounds)
            lengths = clipped.rod_lengths
            statics = self.forward.solve(clipped)
        return (lengths, statics.solution) if statics.success else statics

    def _reached(self, target: IKTarget, position: np.ndarray, rotation: np.ndarray) -> bool:
        distance, angle = self._errors(target, position, rotation)
        return distance <= self.position_tolerance and angle <= self.orientation_tolerance

    def _errors(self, target: IKTarget, position: np.ndarray, rotation: np.ndarray) -> tuple[float, float]:
        distance = float(np.linalg.norm(target.position - position))
        if target.rotation is None:
            return distance, 0.0
        return distance, float(np.linalg.norm(Rotation.from_matrix(target.rotation @ rotation.T).as_rotvec()))

    def _result(self, problem: Problem, target: IKTarget, bounds: ActuationBounds, lengths: np.ndarray,
                statics: StaticsResult, converged: bool, iterations: int, start: float, why: str) -> IKResult:
        """The result of a reduced-space solve that could not start (a failed forward solve)."""
        position, rotation = (self._errors(target, statics.tip_position, statics.tip_rotation) if statics.success
                              else (float("nan"), float("nan")))
        reached = bool(statics.success and self._reached(target, statics.tip_position, statics.tip_rotation))
        message = f"{why}; tip {1e3 * position:.4g} mm and {rotation:.3g} rad from the target"
        return IKResult(reached, bool(converged and statics.success), message, position, rotation, lengths.copy(),
                        (), statics, iterations, time.perf_counter() - start,
                        self.forward.parameter_values(problem.with_rod_lengths(lengths)))

    def _reduced_result(self, problem: Problem, target: IKTarget, bounds: ActuationBounds, outcome: ReducedOutcome,
                        start: float) -> IKResult:
        """The result of a reduced-space search: its equilibrium unpacked once, its active limits named."""
        solved = problem.with_rod_lengths(outcome.lengths)
        statics = self.forward.solve_from_state(solved, outcome.state)
        distance, angle = self._errors(target, statics.tip_position, statics.tip_rotation)
        reached = bool(statics.success and outcome.converged
                       and self._reached(target, statics.tip_position, statics.tip_rotation))
        if not (outcome.converged and statics.success):
            why = f"NOT converged: {outcome.message}"
        elif reached:
            why = "target reached"
        else:
            why = f"target not reachable within the limits: {outcome.message}"
        message = f"{why}; tip {1e3 * distance:.4g} mm and {angle:.3g} rad from the target"
        rods = self.forward.topology.rods
        force_scale = self.forward.nlp.scales.force
        limits: list[ActiveLimit] = []
        names: list[str] = []
        arcs = (np.asarray(self.reduced.material.arcs(outcome.state, self.forward.parameter_values(solved))).ravel()
                if self.reduced.material is not None and outcome.active else np.zeros(0))
        material = self.reduced.material
        for kind, index, side, value, bound in outcome.active:
            if kind == "stress":  # index: the material row; at the limit (within 1e-6 of the allowable)
                assert material is not None
                rod = rods[int(material.rods[index])]
                allowable = float(rod.section.material.allowable_normal_stress or float("nan"))
                limits.append(ActiveLimit("stress", rod.name, "upper", allowable, allowable, float(arcs[index]),
                                          float("nan"), float("nan")))
            else:
                scale = 1.0 if kind == "stroke" else force_scale
                limits.append(ActiveLimit(kind, self.names[index], side, value * scale,  # type: ignore[arg-type]
                                          bound * scale, float("nan"), float("nan"), float("nan")))
            names.append(f"{limits[-1].rod}.{'length' if kind == 'stroke' else kind}.{side}")
        return IKResult(reached, bool(outcome.converged and statics.success), message, distance, angle,
                        outcome.lengths.copy(), tuple(dict.fromkeys(names)), statics, outcome.iterations,
                        time.perf_counter() - start, self.forward.parameter_values(solved),
                        outcome.radius, method="reduced_space", limits=tuple(limits),
                        limit_violation=outcome.violation)


def _tip_distance(outcome: OptimisationResult, target: IKTarget) -> float:
    """Distance [m] of an optimisation's equilibrium tip from `target`'s position."""
    return float(np.linalg.norm(outcome.statics.tip_position - target.position))


def _clipped(problem: Problem, bounds: ActuationBounds) -> Problem:
    """`problem` with its rod lengths and tendon actuation clipped into `bounds` (tensions at least zero)."""
    clipped = problem.with_rod_lengths(np.clip(problem.rod_lengths, bounds.length_lower, bounds.length_upper))
    if not problem.robot.tendon_count:
        return clipped
    tendons = problem.tendon_actuation
    if problem.tendon_control == "tension":
        tendons = np.maximum(tendons, 0.0)
    lower = -np.inf if bounds.tendon_lower is None else bounds.tendon_lower
    upper = np.inf if bounds.tendon_upper is None else bounds.tendon_upper
    return clipped.with_tendon_actuation(np.clip(tendons, lower, upper))


def relaxed_problems(problem: Problem) -> list[Problem]:
    """`problem` with its friction law relaxed: at each of the forward solver's looser relaxation lengths
    (:data:`rodbot.tasks.forward.RELAXATION_LEVELS`) more than ten times its own, loosest first, then
    `problem` itself (alone when it has no friction)."""
    friction = problem.friction
    if friction is None:
        return [problem]
    looser = [level for level in RELAXATION_LEVELS if level > 10 * friction.regularisation]
    return [problem.with_friction(replace(friction, regularisation=level)) for level in looser] + [problem]
