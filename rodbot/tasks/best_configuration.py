"""The best configuration for a tip position: the family of configurations reaching it, and its best member.

A robot of W modules has 2 W configuration parameters ``c = [beta_1, phi_1,
beta_2, phi_2, ...]``; for W = 2 and a 3-D tip position the configurations
that put the tip (loaded by the problem's own loads) at the target form a
one-parameter family: a curve in configuration space. No single parameter
runs along the whole curve (at a planar configuration of a target in a plane
of symmetry, for example, both bending angles are stationary along it), so
the curve is traced by continuation with coordinate switching:

1. the first member is the IK in configuration space from the problem's own
   configuration (:class:`StaticsOptimiser` with ``configuration=True``: the
   configuration is the unknown of the statics NLP), with its bending planes
   turned off a plane of symmetry; if that fails, from the constant-curvature
   configuration closest to the target, and if that fails too, from the
   configuration of the rod lengths that the reduced-space IK
   (:class:`rodbot.tasks.reduced_space.ReducedSpaceIK`) finds from there;
2. the curve's tangent at a member is the null vector of the tip's Jacobian
   by the configuration (from the sensitivity of the equilibrium,
   :func:`rodbot.tasks.sensitivity.tip_sensitivity`, times ``dL/dc``);
3. the next member is predicted one step along the tangent, and corrected by
   the IK with the configuration coordinate that changes most along the
   tangent held at its predicted value (equal bounds), the other three free;
4. each way along the curve until a member does not reach the target, a
   bending angle leaves ``[0, pi/2]``, or the curve closes on itself.

Each member is rated by its load capacity (:class:`CapacitySolver`, the
largest added load before the first criterion fails) and by its tip
compliance along a direction, ``d . (d p_tip / d F) d`` for a tip force
``F d`` [m/N] (:func:`rodbot.tasks.sensitivity.compliance_along`). The best
member (largest capacity, or least compliance) is first the best sample of
the traced curve.

The largest capacity is then refined between the best sample's two
neighbours (:meth:`BestConfigurationSolver.refine_capacity`): the curve is
parameterised there by the held coordinate's offset along the best sample's
tangent, members at new parameter values are found by the same predictor and
IK, and successive parabolic interpolation through the three best points
(golden-section steps where a parabola points outside the bracket) moves the
winner to the maximum to a set tolerance. The capacity need not be smooth
along the curve (its criterion can switch), so only a bracketed search is
used, never a derivative. A best sample at an end of the traced part is not
refined: the maximum may lie beyond it, and the message says so.

With a region (the tip anywhere within a box of half-width ``M`` around the
target, with the problem's own loads) the largest capacity is searched from the
family's winner by a pattern search in configuration space
(:meth:`BestConfigurationSolver.region_capacity`): from the best configuration
so far it steps either way along four directions, the family's tangent (the
tip held) and the three least-norm configuration changes that move the tip
along one axis of the box each (from the tip's Jacobian there); the first
trial that holds sufficiently more load and keeps the tip in the box is taken
(and the step doubled), and the step is halved when none does, until it falls
below a tolerance or a budget of trials is spent. A trial whose tip leaves the
box, or whose bending angle leaves the workspace, counts as infeasible (an
extreme barrier); with the box's faces along the poll directions, a tip on a
face keeps polling along it. The capacity is not
smooth in the configuration (its criterion switches), which is why a direct
search is used, as along the family; it finds a local maximum, at the box's
boundary when the target's own family is not where the robot is strongest.

The least compliance is also found exactly, as one optimisation on the statics
NLP (:meth:`BestConfigurationSolver.least_compliant`): the configuration is
the unknown, the tip is held at the target by equality rows (or in a box
around it: the region variant), and the compliance is the objective, through
the equilibrium's tangent along the tip force carried in the NLP
(:class:`rodbot.formulation.optimisation.OptimisationNLP` with
``compliance=True``). It starts from the family's best member, so it refines
the sample to the optimum; with a region it may leave the family for a better
tip position inside the box.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Literal

import numpy as np

from rodbot.description.configuration import (closest_constant_curvature, configuration_to_rod_lengths,
                                             length_change_matrix, rod_lengths_to_configuration)
from rodbot.description.errors import ProblemError
from rodbot.description.problem import Problem
from rodbot.formulation.optimisation import POSE_SCALE
from rodbot.results.optimisation import BestConfigurationResult, CapacityResult, OptimisationResult
from rodbot.results.result import StaticsResult
from rodbot.tasks.capacity import CapacityCriteria, CapacitySolver
from rodbot.tasks.optimise import Limits, Objective, OptimiserOptions, StaticsOptimiser
from rodbot.tasks.reduced_space import ReducedSpaceIK
from rodbot.tasks.sensitivity import compliance_along, tip_sensitivity
from rodbot.tasks.targets import ActuationBounds, IKTarget

BestObjective = Literal["capacity", "compliance"]
# largest bending angle of a module [rad] (the paper's workspace)
BETA_UPPER = np.pi / 2
# bending-plane offsets [rad] of the first member's start (+ first module, - second)
SYMMETRY_BREAK = 0.1
# the actuation regulariser of the first member's IK (the configuration closest to the start)
REGULARISATION = 1e-6
# the capacity's refinement between traced members: tolerance on the curve's parameter [rad], and
# the largest number of new members it may compute (each an IK and a capacity solve)
REFINE_TOLERANCE = 1e-3
REFINE_EVALUATIONS = 8
# golden-section fraction of the larger side of the bracket
GOLDEN = 0.5 * (3.0 - np.sqrt(5.0))
# the best capacity within a region: the compass search's largest first step [rad] (else the box's
# half-width over the robot's length: a step that moves the tip about across the box), how often the
# step is halved before the search stops, and its largest number of trial configurations (a forward solve and, for a tip inside the box, a capacity solve each)
REGION_STEP = 0.05
REGION_HALVINGS = 4
REGION_EVALUATIONS = 100
# a trial is taken when it holds this fraction more than the best so far, times (step / first step)^2
# below the first step
SUFFICIENT_GAIN = 1e-3
# the step grows on success to at most this many first steps
REGION_EXPANSION = 8.0


@dataclass(frozen=True)
class FamilyMember:
    """One member of the family.

    Attributes
    ----------
    arc : float
        Arc length along the family from the first member, in configuration space [rad] (signed).
    configuration : numpy.ndarray
        ``[beta_1, phi_1, beta_2, phi_2]`` [rad], shape (4,).
    statics : StaticsResult
        Its equilibrium (the tip at the target).
    capacity : CapacityResult or None
        None when the family was traced without capacity criteria.
    compliance : float
        Tip compliance along the direction [m/N].
    tangent : numpy.ndarray
        Unit tangent of the family there, shape (4,).
    """

    arc: float
    configuration: np.ndarray
    statics: StaticsResult
    capacity: CapacityResult | None
    compliance: float
    tangent: np.ndarray


class BestConfigurationSolver:
    """The configurations of a two-module robot that reach a tip position, rated by capacity and compliance.

    Parameters
    ----------
    problem : Problem
        Robot (two modules), its own loads and gravity; its configuration starts the first IK.
    disk : int, optional
        Loaded disk of the capacity; default the tip.
    direction : numpy.ndarray, optional
        Direction of the added load and of the compliance, shape (3,); default gravity's.
    position_tolerance : float
        A member reaches the target within this distance [m].
    options : OptimiserOptions, optional
        Settings of both optimisations (stability is checked by the capacity's criteria).
    """

    def __init__(self, problem: Problem, disk: int | None = None, direction: np.ndarray | None = None,
                 position_tolerance: float = 1e-7, options: OptimiserOptions | None = None) -> None:
        if len(problem.robot.modules) != 2:
            raise ProblemError("modules", "the best-configuration search is for robots of two modules "
                               f"(a one-parameter family per tip position); this one has {len(problem.robot.modules)}")
        start = time.perf_counter()
        self.problem = problem
        self.position_tolerance = position_tolerance
        options = replace(options or OptimiserOptions(), check_stability=False)
        # one optimiser with the configuration and the load as unknowns serves both: the capacity
        # holds the configuration, the IK holds the load at 0
        self.capacity = CapacitySolver(problem, disk, direction, options, configuration=True)
        self.forward = self.capacity.forward
        self.direction = self.capacity.direction
        self.ik: StaticsOptimiser = self.capacity.optimiser
        self.options = options
        # why the last configuration IK found nothing, and each first-member attempt of the last family
        self.last_failure = ""
        self.first_failures: list[str] = []
        self.build_time = time.perf_counter() - start

    @cached_property
    def compliance_optimiser(self) -> StaticsOptimiser:
        """The optimisation of the least compliance (built on first use: its exact Hessian holds the
        second derivatives of the statics along the tangent, about three times the usual build)."""
        return StaticsOptimiser(self.problem, rod_lengths=False, configuration=True, compliance=True,
                                tip_box=True, forward=self.forward, options=self.options)

    # ------------------------------------------------------------------ pieces
    def _ik(self, problem: Problem, target: IKTarget, guess: np.ndarray, near: StaticsResult | None,
            held: int | None) -> StaticsResult | None:
        """The equilibrium of the configuration reaching `target` from `guess` (4,), entry `held` fixed
        (None if there is none; :attr:`last_failure` then says why)."""
        robot = problem.robot
        start = self.forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(robot, guess.reshape(2, 2))),
                                   warm_start=near)
        if not start.success:
            self.last_failure = f"the forward solve at the start failed ({start.message})"
            return None
        # no bounds on the free entries: bounds on the bending angles, far from active, made the IK
        # wander off (150 iterations from a start 45 mm away, against 8 without); a negative beta is
        # the same configuration as -beta in the opposite plane, and the workspace is checked after
        lower, upper = np.full(4, -np.inf), np.full(4, np.inf)
        if held is not None:
            lower[held] = upper[held] = guess[held]
        weight = 1.0 / max(1.0, 0.5 * float(np.sum((start.tip_position - target.position) ** 2)) / POSE_SCALE**2)
        objective = Objective(pose=weight, actuation=weight * REGULARISATION if held is None else 0.0)
        outcome = self.ik.solve(objective, Limits(material=False, load_upper=0.0,
                                                  unknowns={"configuration": (lower, upper)}),
                                problem, target, start=start, label="configuration")
        miss = float(np.linalg.norm(outcome.statics.tip_position - target.position))
        if not outcome.success or miss > self.position_tolerance:
            self.last_failure = (f"the IK ended {1e3 * miss:.3g} mm from the target after {outcome.iterations} "
                                 f"iterations ({outcome.message})")
            return None
        if np.any(rod_lengths_to_configuration(robot, outcome.statics.rod_lengths)[:, 0] > BETA_UPPER):
            self.last_failure = "the configuration reaching the target bends a module beyond pi/2"
            return None  # outside the workspace
        return outcome.statics

    def _workspace_bounds(self, problem: Problem) -> ActuationBounds:
        """Rod lengths of ``beta <= pi/2`` per module crossed, around the reference lengths [m]."""
        robot = problem.robot
        change = length_change_matrix(robot).reshape(robot.rod_count, -1, 2)
        stroke = BETA_UPPER * np.linalg.norm(change, axis=2).sum(axis=1)  # r pi/2 per module crossed
        reference = robot.reference_rod_lengths()
        return ActuationBounds(reference - stroke, reference + stroke)

    def _reduced_space_configuration(self, problem: Problem, target: IKTarget,
                                     closest: np.ndarray) -> np.ndarray | None:
        """``[[beta, phi], ...]`` of the rod lengths that the reduced-space IK reaches `target` with from
        the `closest` configuration (W, 2), within the workspace's strokes; None (and
        :attr:`last_failure`) if it does not reach it."""
        robot = problem.robot
        bounds = self._workspace_bounds(problem)
        lengths = np.clip(configuration_to_rod_lengths(robot, closest), bounds.length_lower, bounds.length_upper)
        start = self.forward.solve(problem.with_rod_lengths(lengths))
        if not start.success:
            self.last_failure = f"the forward solve at the start failed ({start.message})"
            return None
        outcome = ReducedSpaceIK(self.forward, material=False).solve(
            problem, target, bounds, lengths, start.solution, self.position_tolerance, np.inf)
        if not (outcome.converged and outcome.message == "target reached"):
            self.last_failure = f"{outcome.message} after {outcome.iterations} iterations"
            return None
        return rod_lengths_to_configuration(robot, outcome.lengths)

    def _closest_configuration(self, problem: Problem, target: np.ndarray) -> np.ndarray:
        """``[[beta, phi], ...]`` of the constant-curvature configuration closest to `target` [m] (kinematics,
        rod lengths within ``beta <= pi/2`` per module crossed), shape (W, 2)."""
        bounds = self._workspace_bounds(problem)
        planar, _ = closest_constant_curvature(problem.robot, target, bounds.length_lower, bounds.length_upper)
        planar = planar.reshape(-1, 2)
        return np.column_stack([np.hypot(planar[:, 0], planar[:, 1]), np.arctan2(planar[:, 1], planar[:, 0])])

    def tip_jacobian(self, problem: Problem, statics: StaticsResult, configuration: np.ndarray) -> np.ndarray:
        """d p_tip / d c at an equilibrium of configuration `c` (4,), shape (3, 4) [m/rad]."""
        robot = problem.robot
        jacobian = tip_sensitivity(self.forward, statics, problem.with_rod_lengths(statics.rod_lengths)).jacobian[:3]
        beta, phi = configuration[0::2], configuration[1::2]
        planar = np.zeros((4, 4))  # d [beta cos phi, beta sin phi]_w / d [beta, phi]_w
        for w in range(2):
            planar[2 * w:2 * w + 2, 2 * w:2 * w + 2] = [[np.cos(phi[w]), -beta[w] * np.sin(phi[w])],
                                                        [np.sin(phi[w]), beta[w] * np.cos(phi[w])]]
        return jacobian @ length_change_matrix(robot) @ planar

    def tangent(self, problem: Problem, statics: StaticsResult, configuration: np.ndarray) -> np.ndarray:
        """Unit tangent of the family at a member: the null vector of d p_tip / d c, shape (4,)."""
        _, _, vt = np.linalg.svd(self.tip_jacobian(problem, statics, configuration))
        return vt[-1] / np.linalg.norm(vt[-1])

    def _member(self, problem: Problem, arc: float, configuration: np.ndarray, statics: StaticsResult,
                criteria: CapacityCriteria | None) -> FamilyMember:
        configured = problem.with_rod_lengths(statics.rod_lengths)
        capacity = None if criteria is None else self.capacity.solve(criteria, configured)
        compliance = compliance_along(self.forward, statics, self.direction, configured)
        return FamilyMember(arc, configuration, statics, capacity, compliance,
                            self.tangent(problem, statics, configuration))

    # ------------------------------------------------------------------ the family
    def family(self, target: np.ndarray, criteria: CapacityCriteria | None, step: float = 0.1, members: int = 15,
               problem: Problem | None = None) -> list[FamilyMember]:
        """The traced family of configurations reaching `target` [m], ordered along it.

        Parameters
        ----------
        target : numpy.ndarray
            Tip position, shape (3,) [m], with the problem's own loads applied.
        criteria : CapacityCriteria or None
            Criteria of each member's capacity; None rates the members by compliance alone.
        step : float
            Step along the family in configuration space [rad].
        members : int
            Largest number of members (half of them each way from the first).
        problem : Problem, optional
            Other loads or gravity of the same robot.
        """
        if not (np.isfinite(step) and step > 0):
            raise ProblemError("step", f"must be a finite number > 0 [rad], got {step!r}")
        problem = problem or self.problem
        ik_target = IKTarget(np.asarray(target, dtype=float))
        first, failures = None, []
        closest = self._closest_configuration(problem, ik_target.position)
        # from the problem's own configuration, else (a start whose IK fails, e.g. the paper file's
        # far C shape for an off-plane target) from the constant-curvature configuration closest
        # to the target (kinematics, within the workspace's strokes), else from the configuration
        # the reduced space reaches from there (Ipopt in configuration space took 147 to more than
        # 150 iterations from the closest configuration of a C1 target on the coarse paper robot,
        # depending on rounding: its steps in the angles overshoot). Each start comes with whether it
        # is turned off the plane of symmetry: the reduced space's already reaches the target, so not
        starts = ((lambda: rod_lengths_to_configuration(problem.robot, problem.rod_lengths), True),
                  (lambda: closest.copy(), True),
                  (lambda: self._reduced_space_configuration(problem, ik_target, closest), False))
        for make_guess, turned in starts:
            clock = time.perf_counter()
            guess = make_guess()
            if guess is None:
                failures.append(f"the reduced-space IK from the closest configuration: {self.last_failure}")
                continue
            if turned:
                guess[:, 1] += SYMMETRY_BREAK * np.array([1.0, -1.0])
            first = self._ik(problem, ik_target, guess.ravel(), None, None)
            if first is not None:
                break
            failures.append(f"from [{', '.join(f'{v:.3f}' for v in guess.ravel())}] rad: {self.last_failure} "
                            f"({time.perf_counter() - clock:.1f} s)")
        self.first_failures = failures
        if first is None:
            return []
        origin = rod_lengths_to_configuration(problem.robot, first.rod_lengths).ravel()
        traced = [self._member(problem, 0.0, origin, first, criteria)]
        for sign in (1.0, -1.0):
            member = traced[0]
            heading = sign * member.tangent
            budget = 1 + (members - 1) // 2 if sign > 0 else members  # half of the members each way
            while len(traced) < budget:
                tangent = member.tangent if member.tangent @ heading > 0 else -member.tangent
                predicted = member.configuration + step * tangent
                if np.any(np.abs(predicted[0::2]) > BETA_UPPER):
                    break  # the family leaves the workspace
                held = int(np.argmax(np.abs(tangent)))
                statics = self._ik(problem, ik_target, predicted, member.statics, held)
                if statics is None:
                    break
                configuration = _continued(rod_lengths_to_configuration(problem.robot, statics.rod_lengths).ravel(),
                                           member.configuration)
                arc = member.arc + sign * float(np.linalg.norm(configuration - member.configuration))
                member = self._member(problem, arc, configuration, statics, criteria)
                heading = tangent
                if sign > 0 and len(traced) > 2 and np.linalg.norm(configuration - origin) < 0.5 * step:
                    traced.append(member)
                    return sorted(traced, key=lambda m: m.arc)  # the family closed on itself
                traced.append(member)
        return sorted(traced, key=lambda m: m.arc)

    def refine_capacity(self, traced: list[FamilyMember], best: int, target: np.ndarray,
                        criteria: CapacityCriteria, problem: Problem | None = None,
                        tolerance: float = REFINE_TOLERANCE,
                        evaluations: int = REFINE_EVALUATIONS) -> tuple[FamilyMember, int]:
        """The member of largest capacity between the two neighbours of the best traced member.

        Parameters
        ----------
        traced : list of FamilyMember
            The traced family (:meth:`family`, with capacities), ordered along it.
        best : int
            Index of its best member, with a neighbour on each side (``0 < best < len(traced) - 1``).
        target : numpy.ndarray
            Tip position of the family, shape (3,) [m].
        criteria : CapacityCriteria
        problem : Problem, optional
            The loads the family was traced with.
        tolerance : float
            Stop when the next point is closer than this to the best one, along the curve's
            parameter (the held coordinate's offset along the best member's tangent) [rad].
        evaluations : int
            Largest number of new members (an IK and a capacity solve each).

        Returns
        -------
        tuple of (FamilyMember, int)
            The best member found (the traced one if none between beat it) and the number of new
            members computed.
        """
        if not 0 < best < len(traced) - 1:
            raise ValueError(f"the best member ({best}) needs a traced neighbour on each side ({len(traced)} traced)")
        problem = problem or self.problem
        ik_target = IKTarget(np.asarray(target, dtype=float))
        base = traced[best]
        across = traced[best + 1].configuration - traced[best - 1].configuration
        tangent = base.tangent if base.tangent @ across > 0 else -base.tangent
        held = int(np.argmax(np.abs(tangent)))

        def parameter(member: FamilyMember) -> float:
            return float((member.configuration[held] - base.configuration[held]) / tangent[held])

        def capacity(member: FamilyMember | None) -> float:
            if member is None or member.capacity is None or not member.capacity.success:
                return -np.inf
            return float(member.capacity.capacity)

        # the bracket: (parameter, capacity, member) below, at and above the best point so far
        # (an end may be a failed point, None with capacity -inf; the centre never is)
        bracket: list[tuple[float, float, FamilyMember | None]] = [
            (parameter(m), capacity(m), m) for m in traced[best - 1:best + 2]]
        computed = 0
        while computed < evaluations:
            (a, fa, _), (b, fb, centre), (c, fc, _) = bracket
            assert centre is not None
            if c - a <= 2.0 * tolerance:
                break
            numerator = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
            denominator = (b - a) * (fb - fc) - (b - c) * (fb - fa)
            vertex = b - 0.5 * numerator / denominator if np.isfinite(fa + fc) and denominator != 0 else np.nan
            if np.isfinite(vertex) and abs(vertex - b) < tolerance:
                # the parabola peaks at the best point: probe one tolerance beside it (on the
                # parabola's side while that side is wider than the tolerance); stop when neither is
                side = np.sign(vertex - b) or 1.0
                if (c - b if side > 0 else b - a) <= 1.5 * tolerance:
                    side = -side
                if (c - b if side > 0 else b - a) <= 1.5 * tolerance:
                    break
                vertex = b + side * tolerance
            elif not (np.isfinite(vertex) and a + tolerance < vertex < c - tolerance):
                vertex = b + GOLDEN * (c - b) if c - b > b - a else b - GOLDEN * (b - a)
            computed += 1
            statics = self._ik(problem, ik_target, base.configuration + vertex * tangent, centre.statics, held)
            member = None
            if statics is not None:
                configuration = _continued(rod_lengths_to_configuration(problem.robot, statics.rod_lengths).ravel(),
                                           base.configuration)
                arc = base.arc + np.sign(vertex) * float(np.linalg.norm(configuration - base.configuration))
                member = self._member(problem, arc, configuration, statics, criteria)
            point = (parameter(member) if member is not None else vertex, capacity(member), member)
            if point[1] > fb:
                bracket = [bracket[0], point, bracket[1]] if point[0] < b else [bracket[1], point, bracket[2]]
            else:
                bracket = [point, bracket[1], bracket[2]] if point[0] < b else [bracket[0], bracket[1], point]
        winner = bracket[1][2]
        assert winner is not None
        return winner, computed

    def _rated_at(self, problem: Problem, configuration: np.ndarray, near: FamilyMember, target: np.ndarray,
                  within: float, criteria: CapacityCriteria) -> FamilyMember | None:
        """The member at `configuration` (4,) rated by capacity, or None if its loaded tip leaves the box of
        half-width `within` [m] around `target`, a bending angle leaves the workspace, or a solve fails."""
        if np.any(np.abs(configuration[0::2]) > BETA_UPPER):
            return None
        configuration = configuration.copy()  # a negative bending angle is the positive one in the opposite plane
        flipped = configuration[0::2] < 0
        configuration[0::2] = np.abs(configuration[0::2])
        configuration[1::2] = np.angle(np.exp(1j * (configuration[1::2] + np.pi * flipped)))
        configured = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, configuration.reshape(2, 2)))
        statics = self.forward.solve(configured, warm_start=near.statics)
        if not statics.success or np.max(np.abs(statics.tip_position - target)) > within:
            return None
        capacity = self.capacity.solve(criteria, configured, warm=None if near.capacity is None
                                       else near.capacity.optimisation)
        if not capacity.success:
            return None
        compliance = compliance_along(self.forward, statics, self.direction, configured)
        return FamilyMember(float("nan"), configuration, statics, capacity, compliance, np.full(4, np.nan))

    def region_capacity(self, start: FamilyMember, target: np.ndarray, within: float, criteria: CapacityCriteria,
                        problem: Problem | None = None, step: float | None = None,
                        tolerance: float | None = None,
                        evaluations: int = REGION_EVALUATIONS) -> tuple[FamilyMember, int, bool, float]:
        """The configuration of largest capacity with the loaded tip within a box around `target`.

        A compass search in configuration space from `start` (see the module docstring).

        Parameters
        ----------
        start : FamilyMember
            Where the search starts, with a successful capacity (the family's winner).
        target : numpy.ndarray
            Centre of the box, shape (3,) [m].
        within : float
            Half-width of the box along each axis [m], > 0.
        criteria : CapacityCriteria
        problem : Problem, optional
            The loads the tip position is taken with (default the solver's).
        step : float, optional
            The first step of a bending angle [rad]; default the box's half-width over the robot's
            length, at most ``REGION_STEP``.
        tolerance : float, optional
            Stop when the step falls below this [rad]; default the first step halved
            ``REGION_HALVINGS`` times.
        evaluations : int
            Largest number of trial configurations.

        Returns
        -------
        tuple of (FamilyMember, int, bool, float)
            The best configuration found (`start` if no trial beat it; ``arc`` and ``tangent`` are NaN
            for a configuration off the family), the number of trials, whether the step fell below
            the tolerance (a local maximum to that step; False: the budget ran out first), and the
            tolerance [rad].
        """
        if not (np.isfinite(within) and within > 0):
            raise ProblemError("--within", f"must be a finite number > 0 [m], got {within!r}")
        if start.capacity is None or not start.capacity.success:
            raise ValueError("the search starts from a member with a capacity")
        problem = problem or self.problem
        target = np.asarray(target, dtype=float)
        step = min(REGION_STEP, within / problem.robot.length) if step is None else float(step)
        tolerance = step / 2**REGION_HALVINGS if tolerance is None else float(tolerance)
        first_step = step

        def capacity(member: FamilyMember) -> float:
            assert member.capacity is not None
            return float(member.capacity.capacity)

        # the poll directions, at every poll from the tip's Jacobian at the best configuration: along the
        # family (the tip held) and the three that move the tip along one axis of the box each (its
        # least-norm inverse), either way. The box is a set of bounds on the tip, so a tip on a face
        # keeps polling along the face and back inside, where coordinate steps would stall
        length = problem.robot.length
        best, trials, last = start, 0, 0
        while step >= tolerance and trials < evaluations:
            jacobian = self.tip_jacobian(problem, best.statics, best.configuration)
            _, _, vt = np.linalg.svd(jacobian)
            along = vt[-1] / np.linalg.norm(vt[-1])
            across = np.linalg.pinv(jacobian) * length  # a unit column moves the tip by one robot length
            basis = np.column_stack([along, across])
            moves = step * np.vstack([basis.T, -basis.T])  # (8, 4)
            found = None
            for m in np.roll(np.arange(8), -last):  # the last successful direction first
                if trials >= evaluations:
                    break
                trials += 1
                member = self._rated_at(problem, best.configuration + moves[m], best, target, within, criteria)
                # a sufficient increase, shrinking with the step squared (else the search creeps
                # along by tiny gains and never refines its step)
                gain = SUFFICIENT_GAIN * min(1.0, step / first_step) ** 2
                if member is not None and capacity(member) > capacity(best) * (1 + gain):
                    found, last = member, int(m)
                    break
            if found is None:
                step *= 0.5
            else:  # a success: the next poll tries twice as far (a long way along the family is common)
                best, step = found, min(2.0 * step, REGION_EXPANSION * first_step)
        converged = step < tolerance
        return best, trials, converged, tolerance

    def least_compliant(self, target: np.ndarray, start: StaticsResult, within: float = 0.0,
                        problem: Problem | None = None) -> OptimisationResult:
        """The configuration of least tip compliance along the direction with the tip at `target`.

        One optimisation on the statics NLP (see the module's docstring): unknowns the
        equilibrium, the configuration and the equilibrium's tangent along the tip force; the tip
        held at `target` (or within `within` of it along each axis); objective the compliance.

        Parameters
        ----------
        target : numpy.ndarray
            Tip position, shape (3,) [m], with the problem's own loads applied.
        start : StaticsResult
            A solved equilibrium to start from (a family member: the tip already at the target).
        within : float
            Half-width of the box around `target` the tip may end in [m] (0: exactly at it).
        problem : Problem, optional
            Other loads or gravity of the same robot.

        Returns
        -------
        OptimisationResult
            Its ``configuration`` and ``compliance`` [m/N]; ``success`` only if Ipopt converged,
            the statics hold and the tip is in the box.
        """
        if not (np.isfinite(within) and within >= 0):
            raise ProblemError("within", f"must be a finite number >= 0 [m], got {within!r}")
        problem = problem or self.problem
        box = (np.full(3, -within), np.full(3, within))
        beta = np.array([0.0, -np.inf, 0.0, -np.inf]), np.array([BETA_UPPER, np.inf, BETA_UPPER, np.inf])
        direction = tuple(float(v) for v in self.direction)
        return self.compliance_optimiser.solve(
            Objective(compliance=1.0, compliance_direction=direction),  # type: ignore[arg-type]
            Limits(material=False, tip_box=box, unknowns={"configuration": beta}), problem,
            IKTarget(np.asarray(target, dtype=float)), start=start, label="least compliant configuration")

    def solve(self, target: np.ndarray, criteria: CapacityCriteria, objective: BestObjective = "capacity",
              step: float = 0.1, members: int = 15, problem: Problem | None = None,
              within: float | None = None, refine: bool = True,
              trials: int = REGION_EVALUATIONS) -> BestConfigurationResult:
        """The family of configurations reaching `target` [m] (:meth:`family`), and its best member.

        Parameters
        ----------
        target : numpy.ndarray
            Tip position, shape (3,) [m], with the problem's own loads applied.
        criteria : CapacityCriteria
        objective : {"capacity", "compliance"}
            Largest capacity, or least compliance along the direction.
        step : float
            Step along the family [rad].
        members : int
            Largest number of members.
        problem : Problem, optional
        within : float, optional
            The region variant: the tip anywhere within this half-width of the target along each
            axis [m]. With the compliance objective the least compliant configuration is then found
            exactly (:meth:`least_compliant`) from the best member, with the tip at the target (None
            or 0) or in the box; with the capacity objective the winner (refined, if `refine`) starts
            a search for the largest capacity with the tip in the box (:meth:`region_capacity`; None
            or 0: none).
        refine : bool
            With the capacity objective, refine the winner between its traced neighbours
            (:meth:`refine_capacity`); the result's ``refined_*`` fields, ``capacity`` and
            ``configuration`` are then the refined member's.
        trials : int
            With the capacity objective and a region: the search's largest number of trial
            configurations (:meth:`region_capacity`).
        """
        clock = time.perf_counter()
        if objective not in ("capacity", "compliance"):
            raise ProblemError("--objective", f"must be 'capacity' or 'compliance', got {objective!r}")
        if within is not None and not (np.isfinite(within) and within >= 0):
            raise ProblemError("--within", f"must be a finite number >= 0 [m], got {within!r}")
        position = IKTarget(np.asarray(target, dtype=float)).position
        traced = self.family(position, criteria, step, members, problem)
        capacities = [m.capacity for m in traced if m.capacity is not None]  # every member: criteria were given

        def score(member: FamilyMember, capacity: CapacityResult) -> float:
            if not capacity.success:
                return np.inf
            return -capacity.capacity if objective == "capacity" else member.compliance

        scores = np.array([score(m, c) for m, c in zip(traced, capacities)])
        success = bool(scores.size and np.isfinite(scores.min()))
        best = int(np.argmin(scores)) if scores.size else -1
        if success:
            winner = traced[best]
            value = (f"capacity {capacities[best].capacity:.6g} N" if objective == "capacity"
                     else f"compliance {winner.compliance:.6g} m/N")
            message = (f"best configuration at arc {winner.arc:+.3f} rad along the family: {value}; "
                       f"{len(traced)} members traced with steps of {step:g} rad")
        elif traced:
            message = f"NOT found: no capacity of the {len(traced)} traced members converged"
        else:
            message = ("NOT found: the IK in configuration space did not reach the target: "
                       + "; ".join(self.first_failures))
        refined = None
        if success and objective == "capacity" and refine:
            if 0 < best < len(traced) - 1:
                refined, computed = self.refine_capacity(traced, best, position, criteria, problem)
                assert refined.capacity is not None  # the refinement keeps only members with a capacity
                message += (f"; refined between its neighbours ({computed} more members): arc {refined.arc:+.4f} rad, "
                            f"capacity {refined.capacity.capacity:.6g} N")
            else:
                message += "; not refined: the best member ends the traced part (the maximum may lie beyond it)"
        region, converged = None, False
        if success and objective == "capacity" and within:
            start = refined if refined is not None else traced[best]
            region, trials, converged, tolerance = self.region_capacity(start, position, within, criteria, problem,
                                                                             evaluations=trials)
            assert region.capacity is not None
            offset = 1e3 * np.max(np.abs(region.statics.tip_position - position))
            message += (f"; within {1e3 * within:g} mm of the target ({trials} trial configurations): capacity "
                        f"{region.capacity.capacity:.6g} N with the tip {offset:.3g} mm off the target along an axis"
                        if region is not start else f"; within {1e3 * within:g} mm of the target no configuration "
                        f"holds more ({trials} trial configurations)")
            message += ("" if converged else f"; the search's budget ran out before its step fell below "
                        f"{tolerance:.2g} rad: a larger capacity may lie nearby")
        optimum = None
        if success and objective == "compliance":
            optimum = self.least_compliant(position, traced[best].statics, within or 0.0, problem)
            message += (f"; exact optimum in the NLP: compliance {optimum.compliance:.6g} m/N" if optimum.success
                        else f"; the exact optimum in the NLP was NOT found ({optimum.message})")
        return BestConfigurationResult(
            success, message, position.copy(), objective, self.direction.copy(),
            np.array([m.arc for m in traced]), np.array([m.configuration for m in traced]).reshape(-1, 4),
            np.array([c.capacity for c in capacities]), tuple(c.criterion for c in capacities),
            np.array([m.compliance for m in traced]), best, time.perf_counter() - clock,
            region.capacity if region is not None else refined.capacity if refined is not None
            else capacities[best] if success else None, optimum,
            float(within or 0.0), refined.arc if refined is not None else float("nan"),
            None if refined is None else refined.configuration.copy(),
            refined.compliance if refined is not None else float("nan"),
            refined.capacity.capacity if refined is not None and refined.capacity is not None else float("nan"),
            None if region is None else region.configuration.copy(),
            None if region is None else region.statics.tip_position.copy(),
            region.compliance if region is not None else float("nan"), region is not None and converged)


def _continued(configuration: np.ndarray, near: np.ndarray) -> np.ndarray:
    """`configuration` (4,) with its bending planes phi moved by whole turns to the nearest of `near`'s
    (phi from the rod lengths lies in (-pi, pi]: along the family it must stay continuous)."""
    configuration = configuration.copy()
    configuration[1::2] = near[1::2] + np.angle(np.exp(1j * (configuration[1::2] - near[1::2])))
    return configuration
