"""Load capacity: the largest load a configured robot holds before the first criterion fails.

The load, a force along a direction on one disk (a hanging mass: along
gravity) added to the problem's own loads, is a promoted unknown ``s`` of the
statics NLP (:mod:`rodbot.formulation.optimisation`), and Ipopt maximises it
subject to the statics and the criteria as hard limits:

- ``deflection``: the tip within a distance of its unloaded position;
- ``stress``: every rod below its material's allowable normal stress;
- ``force``: every actuator's axial base force within +-a limit;
- ``stability``: the equilibrium stays stable. A maximum of ``s`` with no
  limit active is a fold of the loaded branch (the branch ends: nothing
  holds more); an optimum whose equilibrium is unstable is replaced by the
  largest stable load found by bisection on forward solves with stability
  checks (the branch went through a bifurcation before any limit).

The solve starts from the unloaded equilibrium with zero load. The criterion
reported is the active limit with the largest multiplier (the one that costs
most capacity).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from rodbot.description.configuration import rod_lengths_to_configuration
from rodbot.description.errors import ProblemError
from rodbot.description.problem import Problem
from rodbot.results.optimisation import CapacityCriterion, CapacityResult, OptimisationResult
from rodbot.results.result import SolveStatus, StaticsResult
from rodbot.tasks.methods import Collocation, Method
from rodbot.tasks.optimise import LoadDirection, Limits, Objective, OptimiserOptions, StaticsOptimiser
from rodbot.tasks.stability import stability
from rodbot.tasks.targets import ActuationBounds

# bisection steps on the load when the optimum is unstable
STABILITY_BISECTIONS = 8
# growth of the load's upper bound between the solves of the load homotopy
LOAD_GROWTH = 2.0


@dataclass(frozen=True)
class CapacityCriteria:
    """Which criteria end the load capacity.

    Parameters
    ----------
    deflection : float, optional
        Largest tip deflection from the unloaded pose [m]; None: no deflection criterion.
    stress : bool
        Material limits (the materials' ``allowable_stress`` / ``allowable_strain``).
    force_limit : float, optional
        Largest |axial base force| of every actuation rod [N], and largest tension of every
        displacement-controlled tendon (whose tension is an output of the statics; tension-controlled
        tendons hold theirs).
    stability : bool
        The equilibrium must stay stable (checked at the optimum, bisection if not).
    load_limit : float
        Largest load searched [N]; reaching it is reported as criterion ``"none"``.
    """

    deflection: float | None = None
    stress: bool = True
    force_limit: float | None = None
    stability: bool = True
    load_limit: float = 1e4

    def __post_init__(self) -> None:
        for name in ("deflection", "force_limit", "load_limit"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ProblemError(name, f"must be a finite number > 0, got {value!r}")


def has_material_limits(problem: Problem) -> bool:
    """Whether a material of the backbone or the rods gives an allowable stress or strain (the stress criterion)."""
    sections = [problem.robot.backbone, *(module.rods.section for module in problem.robot.modules)]
    return any(section is not None and section.material.allowable_normal_stress is not None for section in sections)


def load_direction(problem: Problem, direction: np.ndarray | None) -> np.ndarray:
    """The unit load direction: `direction` normalised, or gravity's for a hanging mass (shape (3,))."""
    if direction is None:
        if not np.any(problem.gravity):
            raise ProblemError("--direction", "without gravity a hanging mass has no direction; give one")
        return problem.gravity / np.linalg.norm(problem.gravity)
    vector = np.asarray(direction, dtype=float)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)) or not np.any(vector):
        raise ProblemError("--direction", f"must be a non-zero, finite 3-vector, got {direction!r}")
    return vector / np.linalg.norm(vector)


class CapacitySolver:
    """Load capacity of one robot along one load direction.

    Parameters
    ----------
    problem : Problem
        The configured robot (its rod lengths are fixed), with its own loads and gravity.
    disk : int, optional
        Loaded disk; default the tip.
    direction : numpy.ndarray, optional
        Load direction, shape (3,) (normalised); default gravity's (a hanging mass).
    options : OptimiserOptions, optional
    configuration : bool
        Build the optimiser with the module configurations as unknowns too, held at each
        problem's (constant-curvature) configuration here, so that the same optimiser also serves
        IK in configuration space with the load held at 0 (one exact-Hessian build instead of two,
        :mod:`rodbot.tasks.best_configuration`).
    """

    def __init__(self, problem: Problem, disk: int | None = None, direction: np.ndarray | None = None,
                 options: OptimiserOptions | None = None, configuration: bool = False) -> None:
        self.problem = problem
        self.disk = problem.robot.disk_count - 1 if disk is None else int(disk)
        if not 0 < self.disk < problem.robot.disk_count:
            raise ProblemError("--disk", f"must be a disk index in 1..{problem.robot.disk_count - 1}, got {disk}")
        self.direction = load_direction(problem, direction)
        self.load = LoadDirection(self.disk, self.direction)
        # stability is checked here, once, at the optimum
        options = replace(options or OptimiserOptions(), check_stability=False)
        self.optimiser = StaticsOptimiser(problem, rod_lengths=False, load=self.load, options=options,
                                          configuration=configuration)
        self.forward = self.optimiser.forward

    def solve(self, criteria: CapacityCriteria, problem: Problem | None = None,
              warm: OptimisationResult | None = None) -> CapacityResult:
        """The capacity of `problem` (default: the solver's) under `criteria`.

        Parameters
        ----------
        criteria : CapacityCriteria
        problem : Problem, optional
            Other rod lengths, loads or gravity of the same robot.
        warm : OptimisationResult, optional
            The optimisation of a nearby configuration (``CapacityResult.optimisation``) to start from.
        """
        clock = time.perf_counter()
        problem = self.problem.require_same_model(problem or self.problem)
        unloaded = self.forward.solve(problem)
        if not unloaded.success:
            return self._result(problem, None, unloaded, "none", "", float("nan"), clock,
                                f"the unloaded equilibrium failed: {unloaded.message}")
        bounds = None
        held = {}
        lengths = (problem.rod_lengths, problem.rod_lengths)
        if self.optimiser.opt.promotes_configuration:  # held by its bounds; the strokes are then free rows
            configuration = rod_lengths_to_configuration(problem.robot, problem.rod_lengths).ravel()
            held = {"configuration": (configuration, configuration)}
            lengths = (np.full(problem.robot.rod_count, -np.inf), np.full(problem.robot.rod_count, np.inf))
        if criteria.force_limit is not None:
            limit = np.full(problem.robot.rod_count, criteria.force_limit)
            tensions = (np.full(problem.robot.tendon_count, criteria.force_limit)
                        if problem.tendon_control == "displacement" else None)
            bounds = ActuationBounds(*lengths, -limit, limit, tension_upper=tensions)
        limits = Limits(bounds, material=criteria.stress, tip_deflection=criteria.deflection,
                        reference_tip=unloaded.tip_position, load_upper=criteria.load_limit, unknowns=held)
        broken = self.optimiser.violated(problem, limits, unloaded)
        if broken:
            first = broken[0]
            kind: CapacityCriterion = "stress" if first.kind == "stress" else (
                "force" if first.kind in ("force", "tendon_tension") else "deflection")
            message = (f"the problem's own loads already break the {kind} criterion ({first.rod or 'tip'}): "
                       "no load can be added")
            outcome = replace(self.optimiser.failed_result(problem, unloaded, clock, message), success=True,
                              load=0.0, status=unloaded.status)
            return self._result(problem, outcome, unloaded, kind, first.rod, float("nan"), clock, message)
        vector = None if warm is None else np.concatenate([warm.solution, warm.multipliers])
        # a load homotopy: the load's upper bound grows by LOAD_GROWTH while it is what binds.
        # Without it Ipopt's first step takes the load (a linear objective) far beyond the
        # capacity, where the equilibrium iteration is lost
        bound = min(criteria.load_limit, self.optimiser.nlp.scales.force if warm is None else 2 * warm.load)
        iterations = 0
        while True:
            outcome = self.optimiser.solve(Objective(load=1.0), replace(limits, load_upper=bound), problem,
                                           start=unloaded, warm=vector, label="capacity")
            iterations += outcome.iterations
            if not outcome.success or outcome.load < bound * (1 - 1e-6) or bound >= criteria.load_limit:
                break
            vector = np.concatenate([outcome.solution, outcome.multipliers])
            bound = min(criteria.load_limit, LOAD_GROWTH * bound)
        outcome = replace(outcome, iterations=iterations)
        if not outcome.success:
            return self._result(problem, outcome, unloaded, "none", "", float("nan"), clock,
                                f"capacity NOT found: {outcome.message}")
        criterion: CapacityCriterion = "none"
        rod, arc = "", float("nan")
        if outcome.active_limits:
            binding = max(outcome.active_limits, key=lambda limit: abs(limit.multiplier))
            criterion = "stress" if binding.kind == "stress" else (
                "force" if binding.kind in ("force", "tendon_tension") else "deflection")
            rod, arc = binding.rod, binding.arc_length
        elif outcome.load < criteria.load_limit * (1 - 1e-6):
            criterion = "stability"  # a maximum of the load on the branch: a fold
        if criteria.stability:
            report = stability(self.forward, outcome.statics, self.load.applied(problem, outcome.load))
            outcome = replace(outcome, stability=report)
            if not report.stable and criterion != "stability":
                return self._bisect(problem, outcome, unloaded, clock)
        return self._result(problem, outcome, unloaded, criterion, rod, arc, clock, outcome.message)

    def _bisect(self, problem: Problem, outcome: OptimisationResult, unloaded: StaticsResult,
                clock: float) -> CapacityResult:
        """The largest stable load below an unstable optimum, by bisection on forward solves."""
        stable, unstable = 0.0, outcome.load
        best = unloaded
        for _ in range(STABILITY_BISECTIONS):
            middle = 0.5 * (stable + unstable)
            solved = self.forward.solve(self.load.applied(problem, middle), warm_start=best)
            if solved.success and stability(self.forward, solved, self.load.applied(problem, middle)).stable:
                stable, best = middle, solved
            else:
                unstable = middle
        report = stability(self.forward, best, self.load.applied(problem, stable))
        message = (f"the optimum at {outcome.load:.6g} N is unstable; the largest stable load found by "
                   f"{STABILITY_BISECTIONS} bisections lies in [{stable:.6g}, {unstable:.6g}] N")
        bounded = replace(outcome, load=stable, statics=best, stability=report, active_limits=(), message=message)
        return self._result(problem, bounded, unloaded, "stability", "", float("nan"), clock, message)

    def _result(self, problem: Problem, outcome: OptimisationResult | None, unloaded: StaticsResult,
                criterion: CapacityCriterion, rod: str, arc: float, clock: float, message: str) -> CapacityResult:
        if outcome is None:
            outcome = self.optimiser.failed_result(problem, unloaded, clock, message)
        gravity = float(np.linalg.norm(problem.gravity))
        capacity = outcome.load
        deflection = (float(np.linalg.norm(outcome.statics.tip_position - unloaded.tip_position))
                      if outcome.statics.success else float("nan"))
        return CapacityResult(bool(outcome.success), message, float(capacity),
                              capacity / gravity if gravity > 0 else float("nan"), self.disk, self.direction.copy(),
                              criterion, rod, float(arc), deflection, time.perf_counter() - clock, outcome)


@dataclass(frozen=True)
class CapacityTask:
    """A sweep task (:class:`rodbot.tasks.sweep.SweepTask`): the load capacity of every case.

    Each worker builds one :class:`CapacitySolver` per model; each case's row
    holds the equilibrium at its capacity (tip pose, base forces) and the
    columns below. A case whose search fails is a failed row with the
    reason, never a capacity.

    Parameters
    ----------
    criteria : CapacityCriteria
    disk : int, optional
        Loaded disk; default the tip.
    direction : tuple of float, optional
        Load direction (normalised); default gravity's (a hanging mass).
    options : OptimiserOptions
    """

    criteria: CapacityCriteria
    disk: int | None = None
    direction: tuple[float, float, float] | None = None
    options: OptimiserOptions = field(default_factory=OptimiserOptions)

    columns: ClassVar[tuple[str, ...]] = ("capacity", "capacity_mass", "criterion", "limit_rod", "limit_arc_length",
                                          "deflection_at_capacity")
    """capacity [N], as a hanging mass [kg], the limiting criterion, where (rod, arc length [m]), and
    the tip deflection from the unloaded pose at the capacity [m]."""
    missing: ClassVar[tuple[str, ...]] = ("nan", "nan", "", "", "nan", "nan")

    def build(self, problem: Problem, method: Method) -> CapacitySolver:
        """A capacity solver of `problem`'s robot (the collocation NLP: other methods cannot optimise)."""
        if not isinstance(method, Collocation):
            raise ProblemError("method", f"load capacity needs the collocation NLP, not the {method.name} method")
        direction = None if self.direction is None else np.asarray(self.direction, dtype=float)
        return CapacitySolver(problem, self.disk, direction, self.options)

    def forget(self, solver: Any) -> None:
        """Discard the forward solver's kept factorisation."""
        solver.forward.discard_factorisation()

    def solve(self, solver: Any, problem: Problem, start: StaticsResult | None,
              history: StaticsResult | None) -> tuple[StaticsResult, tuple[str, ...]]:
        """The capacity of `problem` (each search starts from its own unloaded equilibrium)."""
        found: CapacityResult = solver.solve(self.criteria, problem)
        statics = replace(found.statics, solve_time=found.solve_time)  # the row's time: the whole search
        if not found.success:
            status = statics.status if not statics.success else SolveStatus.FAILED
            statics = replace(statics, success=False, status=status, message=found.message)
        values = (found.capacity, found.capacity_mass)
        return statics, (*(repr(float(v)) for v in values), found.criterion if found.success else "", found.rod,
                         repr(float(found.arc_length)), repr(float(found.deflection)))
