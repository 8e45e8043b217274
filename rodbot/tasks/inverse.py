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
The solve starts from the forward equilibrium at the starting rod lengths
(clipped to the strokes), or from the previous solution and its multipliers.
An unreachable target ends at the closest pose that respects every limit,
with ``reached = False``.

``"reduced_space"``: damped Gauss-Newton on the rod lengths. Each iteration
solves the forward statics at the current rod lengths (warm, so usually a
few chord-Newton steps), takes the tip Jacobian and the rods' force
sensitivities from the same equations by the implicit function theorem
(:mod:`rodbot.tasks.sensitivity`), and solves a small bounded least-squares
problem for the step:

    min |W (e - J dL)|^2 + mu |dL / s_L|^2
    s.t. length_lower <= L + dL <= length_upper,
         force_lower <= F + dF/dL dL <= force_upper

with e the tip error (position, and orientation weighted by
``orientation_weight`` metres per radian), s_L = 1 mm and mu a
Levenberg-Marquardt damping that grows when a step does not reduce the error.
Redundancy is resolved by minimum-norm steps from the starting rod lengths.
Strokes hold exactly; force limits are linearised per step, so they hold only
approximately, and material limits are not imposed: use it on smooth
trajectories without active force limits.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from rodbot.description.errors import ProblemError
from rodbot.description.problem import Problem
from rodbot.model.quaternion import rotations
from rodbot.formulation.optimisation import POSE_SCALE
from rodbot.results.inverse import INITIAL_DAMPING, IKMethod, IKResult
from rodbot.results.optimisation import OptimisationResult
from rodbot.results.result import StaticsResult
from rodbot.tasks.forward import ForwardSolver, SolverOptions
from rodbot.tasks.optimise import Limits, Objective, OptimiserOptions, StaticsOptimiser
from rodbot.tasks.sensitivity import state_derivative_at, tip_twist
from rodbot.tasks.targets import ActuationBounds, IKTarget

LENGTH_SCALE = 1e-3  # m
# IK in the NLP: when the direct solve fails, the target is approached through intermediate
# targets about this many robot lengths apart, in at most TARGET_STEPS steps
TARGET_STEP = 0.2
TARGET_STEPS = 4
# default largest tendon tension of IK on a tension-controlled tendon robot [N] (an assumed actuator rating)
DEFAULT_TENSION_LIMIT = 20.0
# Levenberg-Marquardt damping of the scaled step: cold start, and the least it falls to
SMALLEST_DAMPING = 1e-9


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
    method : {"nlp", "reduced_space"}
        Default method of :meth:`solve` (see the module docstring).
    regularisation : float
        Weight ``mu`` of the distance from the starting actuation (``"nlp"``).
    optimiser_options : OptimiserOptions, optional
        Ipopt settings of the ``"nlp"`` method; by default the stability of the result is not
        checked (it costs more than the solve; ``OptimiserOptions(check_stability=True)`` does).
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
        if problem.robot.tendon_count and method == "reduced_space":
            raise ProblemError("method", "the reduced-space IK moves rod lengths only; tendon robots use 'nlp'")
        self._optimiser_options = optimiser_options
        self._optimiser: StaticsOptimiser | None = None
        self.forward = ForwardSolver(problem, options or SolverOptions(verify=False))
        self.position_tolerance = position_tolerance
        self.orientation_tolerance = orientation_tolerance
        self.names = [rod.name for rod in self.forward.topology.rods if rod.kind == "actuation"]
        self.forward.nlp.actuation_force_jacobians  # built now, not in the first solve
        if method == "nlp":
            self.optimiser
        self.build_time = time.perf_counter() - start

    @property
    def optimiser(self) -> StaticsOptimiser:
        """The optimisation solver of the ``"nlp"`` method (built on first use, sharing the forward NLP)."""
        if self._optimiser is None:
            options = self._optimiser_options or OptimiserOptions(check_stability=False)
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
        method : {"nlp", "reduced_space"}, optional
            Default: the solver's.
        """
        start = time.perf_counter()
        problem = problem or self.problem
        bounds = bounds or self.default_bounds(problem)
        if (method or self.method) == "nlp":
            return self._solve_nlp(target, bounds, problem, warm_start, start)
        iterate = self._start(problem, bounds, warm_start)
        if isinstance(iterate, StaticsResult):
            return self._result(problem, target, bounds, iterate.rod_lengths, iterate, False, 0, start,
                                f"forward solve at the starting rod lengths failed: {iterate.message}")
        lengths, state = iterate
        error = self._error(target, *self._tip_pose(state))
        # Levenberg-Marquardt damping: a trajectory continues from the previous point's
        damping = warm_start.damping if warm_start is not None else INITIAL_DAMPING
        iteration, stalled, fresh_failures = 0, False, 0
        for iteration in range(1, max_iterations + 1):
            if self._reached(target, *self._tip_pose(state)):
                break
            # the stored LU of the last forward solve if it is close (exact again after a failed step)
            reuse = self.reuse_within if fresh_failures == 0 else 0.0
            jacobian, forces, force_jacobian = self._linearisation(problem, target, lengths, state, reuse)
            step = self._step(error, jacobian, lengths, forces, force_jacobian, bounds, damping)
            trial_lengths = np.clip(lengths + step, bounds.length_lower, bounds.length_upper)
            # from the linearised state: chord Newton's first step is the IFT predictor
            trial_state, converged = self.forward.converge(problem.with_rod_lengths(trial_lengths), state)
            trial_error = self._error(target, *self._tip_pose(trial_state)) if converged else np.full_like(
                error, np.inf)
            if converged and np.linalg.norm(trial_error) < np.linalg.norm(error):
                gain = float(np.linalg.norm(error)) - float(np.linalg.norm(trial_error))
                lengths, state, error = trial_lengths, trial_state, trial_error
                damping, fresh_failures = max(damping / 10.0, SMALLEST_DAMPING), 0
                if gain <= 1e-12 * max(1.0, float(np.linalg.norm(error))) or np.abs(step).max() < 1e-12:
                    stalled = True
                    break
            else:
                # an approximate Jacobian may have caused it: the next one is exact, then damp
                fresh_failures += 1
                damping *= 10.0 if reuse == 0.0 else 1.0
                if damping > 1e6:
                    stalled = True
                    break
        # the one full result of this solve: the state is converged, so this only unpacks it
        statics = self.forward.solve_from_state(problem.with_rod_lengths(lengths), state)
        reached = statics.success and self._reached(target, statics.tip_position, statics.tip_rotation)
        converged = reached or stalled
        why = "target reached" if reached else ("closest pose found: no step within the bounds reduces the error"
                                                if stalled else "iteration limit reached")
        return self._result(problem, target, bounds, lengths, statics, converged, iteration, start, why, damping)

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
        outcome = optimiser.solve(self._objective(position, target), limits, problem, target, statics,
                                  warm=warm, reference_rod_lengths=lengths, label="closest pose")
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
                              + f"; after the direct solve failed, by a target homotopy in {taken} of {steps} steps")
        return self._nlp_result(problem, target, bounds, outcome, start)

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

    def _tip_pose(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (3,) [m] and rotation (3, 3) of a scaled NLP state."""
        nlp = self.forward.nlp
        p_slice, q_slice = nlp.disk_pose_slices(nlp.topology.disk_count - 1)
        return state[p_slice] * nlp.x_scale[p_slice], rotations(state[q_slice] * nlp.x_scale[q_slice])[:, :, 0]

    def _error(self, target: IKTarget, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Weighted tip error [m]: position, then orientation times its weight (rotation vector)."""
        offset = target.position - position
        if target.rotation is None:
            return offset
        turn = Rotation.from_matrix(target.rotation @ rotation.T).as_rotvec()
        return np.concatenate([offset, target.orientation_weight * turn])

    def _reached(self, target: IKTarget, position: np.ndarray, rotation: np.ndarray) -> bool:
        distance, angle = self._errors(target, position, rotation)
        return distance <= self.position_tolerance and angle <= self.orientation_tolerance

    def _errors(self, target: IKTarget, position: np.ndarray, rotation: np.ndarray) -> tuple[float, float]:
        distance = float(np.linalg.norm(target.position - position))
        if target.rotation is None:
            return distance, 0.0
        return distance, float(np.linalg.norm(Rotation.from_matrix(target.rotation @ rotation.T).as_rotvec()))

    def _linearisation(self, problem: Problem, target: IKTarget, lengths: np.ndarray, state: np.ndarray,
                       reuse_within: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weighted tip Jacobian (rows, rods), rod base forces (rods,) [N] and their Jacobian (rods, rods).

        dg/dx comes from the forward solver's stored factorisation if that was
        made within `reuse_within` (scaled max norm) of `state`, else it is
        factorised at `state`.
        """
        nlp = self.forward.nlp
        slices = nlp.parameter_slices()
        columns = np.arange(slices["rod_lengths"].start, slices["rod_lengths"].stop)
        params = self.forward.parameter_values(problem.with_rod_lengths(lengths))
        dx = state_derivative_at(self.forward, state, params, columns, reuse_within)
        twist = tip_twist(nlp, state, dx)
        rows = 3 if target.rotation is None else 6
        jacobian = twist[:rows].copy()
        if rows == 6:
            jacobian[3:] *= target.orientation_weight
        forces, d_forces_dx, d_forces_dp = nlp.actuation_force_values(state, params)
        force_jacobian = np.asarray(d_forces_dx) @ dx + np.asarray(d_forces_dp)[:, columns]
        return jacobian, np.asarray(forces).ravel(), force_jacobian

    def _step(self, error: np.ndarray, jacobian: np.ndarray, lengths: np.ndarray, forces: np.ndarray,
              force_jacobian: np.ndarray, bounds: ActuationBounds, damping: float) -> np.ndarray:
        """Damped Gauss-Newton step in units of LENGTH_SCALE, within linearised limits."""
        a = jacobian * LENGTH_SCALE
        hessian = a.T @ a + damping * np.eye(a.shape[1])
        gradient = -a.T @ error

        def objective(y: np.ndarray) -> tuple[float, np.ndarray]:
            return 0.5 * y @ hessian @ y + gradient @ y, hessian @ y + gradient

        box = list(zip((bounds.length_lower - lengths) / LENGTH_SCALE, (bounds.length_upper - lengths) / LENGTH_SCALE))
        constraints: list[dict[str, Any]] = []
        scaled = force_jacobian * LENGTH_SCALE
        if bounds.force_upper is not None:
            constraints.append({"type": "ineq", "fun": lambda y: bounds.force_upper - forces - scaled @ y,
                                "jac": lambda y: -scaled})
        if bounds.force_lower is not None:
            constraints.append({"type": "ineq", "fun": lambda y: forces + scaled @ y - bounds.force_lower,
                                "jac": lambda y: scaled})
        unconstrained = np.linalg.solve(hessian, -gradient)
        feasible = all(lo - 1e-12 <= v <= hi + 1e-12 for v, (lo, hi) in zip(unconstrained, box)) and all(
            np.all(c["fun"](unconstrained) >= -1e-9) for c in constraints)
        if feasible:
            return unconstrained * LENGTH_SCALE
        solution = minimize(objective, np.zeros(a.shape[1]), jac=True, method="SLSQP", bounds=box,
                            constraints=constraints, options={"ftol": 1e-14, "maxiter": 200})
        return solution.x * LENGTH_SCALE

    def _active(self, lengths: np.ndarray, statics: StaticsResult, bounds: ActuationBounds) -> tuple[str, ...]:
        forces = np.array([rod.base_axial_force for rod in statics.actuation_rods])
        active = []
        for j, name in enumerate(self.names):
            if lengths[j] <= bounds.length_lower[j] + 1e-9:
                active.append(f"{name}.length.lower")
            if lengths[j] >= bounds.length_upper[j] - 1e-9:
                active.append(f"{name}.length.upper")
            if bounds.force_lower is not None and forces[j] <= bounds.force_lower[j] + 1e-6:
                active.append(f"{name}.force.lower")
            if bounds.force_upper is not None and forces[j] >= bounds.force_upper[j] - 1e-6:
                active.append(f"{name}.force.upper")
        return tuple(active)

    def _result(self, problem: Problem, target: IKTarget, bounds: ActuationBounds, lengths: np.ndarray,
                statics: StaticsResult, converged: bool, iterations: int, start: float, why: str,
                damping: float = INITIAL_DAMPING) -> IKResult:
        position, rotation = (self._errors(target, statics.tip_position, statics.tip_rotation) if statics.success
                              else (float("nan"), float("nan")))
        reached = bool(statics.success and self._reached(target, statics.tip_position, statics.tip_rotation))
        message = f"{why}; tip {1e3 * position:.4g} mm and {rotation:.3g} rad from the target"
        return IKResult(reached, bool(converged and statics.success), message, position, rotation, lengths.copy(),
                        self._active(lengths, statics, bounds) if statics.success else (), statics, iterations,
                        time.perf_counter() - start, self.forward.parameter_values(problem.with_rod_lengths(lengths)),
                        min(damping, INITIAL_DAMPING))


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
