"""Results of optimisations on the statics NLP: limits that bind, what they cost, the equilibrium."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

from rodbot.results.result import SolveStatus, StaticsResult
from rodbot.results.serialisation import JsonResult
from rodbot.results.stability import StabilityReport

LimitName = Literal["stroke", "force", "stress", "deflection", "target_distance", "tension", "retraction",
                    "tendon_tension"]
LimitSide = Literal["lower", "upper"]


@dataclass(frozen=True)
class ActiveLimit(JsonResult):
    """A limit the solution sits on.

    Attributes
    ----------
    kind : {"stroke", "force", "stress", "deflection", "target_distance", "tension", "retraction",
           "tendon_tension"}
        Rod length, actuator (axial base) force, largest normal stress of a
        section, tip deflection from the reference pose, tip distance to the
        target, a tendon's tension or retraction (with promoted tendon actuation).
    rod : str
        The rod or tendon (``""`` for the tip limits).
    side : {"lower", "upper"}
    value : float
        The limited quantity at the solution, SI (m, N, Pa, m, m).
    limit : float
        The limit, same unit.
    arc_length : float
        Where along the rod, from its start [m] (NaN where it does not apply).
    multiplier : float
        The solver's multiplier of the scaled row (positive on an upper bound).
    cost : float
        d(objective)/d(limit): how much the optimum gains per unit the limit
        is relaxed, in objective units per SI unit (for a load capacity,
        newtons of capacity per newton, pascal or metre of limit, with the sign
        of the objective -capacity).
    """

    kind: LimitName
    rod: str
    side: LimitSide
    value: float
    limit: float
    arc_length: float
    multiplier: float
    cost: float

    @property
    def name(self) -> str:
        """``"<rod>.<kind>.<side>"``, or ``"tip.<kind>.<side>"`` for the tip limits."""
        return f"{self.rod or 'tip'}.{self.kind}.{self.side}"


@dataclass(frozen=True, eq=False)
class OptimisationResult(JsonResult):
    """The outcome of an optimisation on the statics NLP.

    Attributes
    ----------
    success : bool
        Ipopt converged to its tolerance, the statics equations hold and every
        limit holds (within ``limit_tolerance`` of its scale).
    status : SolveStatus
    message : str
    objective : float
        Objective value at the solution (dimensionless, see
        :mod:`rodbot.formulation.optimisation`).
    iterations : int
        Ipopt iterations, summed over homotopy steps.
    solve_time : float
        [s]
    rod_lengths : numpy.ndarray
        Actuation at the solution, shape (rod_count,) [m].
    load : float
        The promoted load scale at the solution [N] (NaN if no load is promoted).
    active_limits : tuple of ActiveLimit
        Limits the solution sits on.
    limit_violation : float
        Largest violation of any limit, relative to its scale (0 when all hold).
    stationarity : float
        Largest entry of the gradient of the Lagrangian (scaled unknowns).
    complementarity : float
        Largest |multiplier x distance to its bound| over all limit rows and bounded unknowns.
    statics : StaticsResult
        The equilibrium at the solution.
    stability : StabilityReport or None
        Stability of that equilibrium (None if not checked).
    configuration : numpy.ndarray
        The module configurations ``[[beta_w, phi_w]]`` [rad] at the solution when they were
        unknowns, shape (W, 2); else shape (0, 2).
    solution : numpy.ndarray
        Unknowns of the optimisation (scaled), for warm starts.
    multipliers : numpy.ndarray
        Multipliers of its constraint rows and then of its unknowns' bounds, for warm starts.
    tendon_actuation : numpy.ndarray
        Tendon tensions [N] (or retractions [m]) at the solution, shape (tendon_count,).
    compliance : float
        Tip compliance along the objective's direction at the solution [m/N], when the
        optimisation carried the equilibrium's tangent (NaN otherwise).
    """

    json_exclude: ClassVar[tuple[str, ...]] = ("solution", "multipliers")

    success: bool
    status: SolveStatus
    message: str
    objective: float
    iterations: int
    solve_time: float
    rod_lengths: np.ndarray
    load: float
    active_limits: tuple[ActiveLimit, ...]
    limit_violation: float
    stationarity: float
    complementarity: float
    statics: StaticsResult
    stability: StabilityReport | None = None
    configuration: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    solution: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    tendon_actuation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    compliance: float = float("nan")

    def active(self, kind: LimitName) -> tuple[ActiveLimit, ...]:
        """The active limits of one kind."""
        return tuple(limit for limit in self.active_limits if limit.kind == kind)

    def summary(self) -> str:
        """A few lines for the terminal."""
        lines = [f"optimisation: {self.status.value if self.success else 'FAILED (' + self.status.value + ')'} after "
                 f"{self.iterations} iterations, {1e3 * self.solve_time:.0f} ms; {self.message}"]
        if self.active_limits:
            lines.append("active limits: " + ", ".join(
                f"{limit.name}" + (f" at s={1e3 * limit.arc_length:.1f} mm" if np.isfinite(limit.arc_length) else "")
                for limit in self.active_limits))
        else:
            lines.append("active limits: none")
        lines.append(f"KKT: stationarity {self.stationarity:.1e}, complementarity {self.complementarity:.1e}, "
                     f"largest limit violation {self.limit_violation:.1e} of its scale")
        if self.stability is not None:
            lines.append(self.stability.summary())
        return "\n".join(lines)


CapacityCriterion = Literal["deflection", "stress", "force", "stability", "none"]


@dataclass(frozen=True, eq=False)
class CapacityResult(JsonResult):
    """The largest load a configured robot holds before a criterion fails.

    Attributes
    ----------
    success : bool
        The optimisation converged and the limiting criterion was identified.
    message : str
    capacity : float
        Largest load [N] along `direction` on `disk`.
    capacity_mass : float
        The same as a hanging mass [kg] (capacity over |gravity|; NaN without gravity).
    disk : int
        The loaded disk.
    direction : numpy.ndarray
        Unit direction of the load, shape (3,).
    criterion : {"deflection", "stress", "force", "stability", "none"}
        The criterion that limits it (``"stability"``: the equilibrium loses
        stability, or the loaded branch ends at a fold).
    rod : str
        Where it is active: the rod (``""`` for the tip criteria).
    arc_length : float
        ... and along the rod [m] (NaN where it does not apply).
    deflection : float
        Tip deflection from the unloaded pose at the capacity [m].
    solve_time : float
        Wall time of the whole search, unloaded solve, load homotopy and stability checks included [s].
    optimisation : OptimisationResult
        The optimisation at the capacity, with the equilibrium and its stability.
    """

    success: bool
    message: str
    capacity: float
    capacity_mass: float
    disk: int
    direction: np.ndarray
    criterion: CapacityCriterion
    rod: str
    arc_length: float
    deflection: float
    solve_time: float
    optimisation: OptimisationResult

    @property
    def statics(self) -> StaticsResult:
        """The equilibrium at the capacity."""
        return self.optimisation.statics

    def summary(self) -> str:
        """A few lines for the terminal."""
        where = f" ({self.rod}" + (f", s = {1e3 * self.arc_length:.1f} mm" if np.isfinite(self.arc_length) else "") \
            + ")" if self.rod else ""
        mass = f" = {1e3 * self.capacity_mass:.1f} g hanging" if np.isfinite(self.capacity_mass) else ""
        lines = [f"capacity: {self.capacity:.6g} N along [{', '.join(f'{v:+.3f}' for v in self.direction)}] on disk "
                 f"{self.disk}{mass}; limited by {self.criterion}{where}",
                 f"tip deflection at the capacity: {1e3 * self.deflection:.3f} mm; search {self.solve_time:.2f} s",
                 self.optimisation.summary()]
        if not self.success:
            lines.append(f"NOT converged: {self.message}")
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class BestConfigurationResult(JsonResult):
    """The one-parameter family of a two-module robot's configurations that reach a tip position, rated.

    The family is traced by continuation (:mod:`rodbot.tasks.best_configuration`); its members
    are ordered by their arc length along it.

    Attributes
    ----------
    success : bool
        At least one member reached the target and has a capacity.
    message : str
    target : numpy.ndarray
        Tip position, shape (3,) [m].
    objective : str
        ``"capacity"`` (largest wins) or ``"compliance"`` (least wins).
    direction : numpy.ndarray
        Unit direction of the added load and of the compliance, shape (3,).
    arc : numpy.ndarray
        Arc length of every member along the family from the first one found, in configuration
        space [rad], shape (m,), increasing.
    configurations : numpy.ndarray
        ``[beta_1, phi_1, beta_2, phi_2]`` of every member, shape (m, 4) [rad].
    capacities : numpy.ndarray
        Load capacity of every member [N], shape (m,).
    criteria : tuple of str
        The criterion limiting each member's capacity.
    compliances : numpy.ndarray
        Tip compliance along `direction` of every member [m/N], shape (m,).
    best : int
        Index of the winner (-1 if none).
    solve_time : float
        [s]
    capacity : CapacityResult or None
        The winner's capacity, with its equilibrium at the limit: the refined member's when the
        winner was refined between its traced neighbours (``refined_configuration`` set), else the
        best traced member's.
    optimum : OptimisationResult or None
        With the compliance objective: the least compliant configuration found exactly by one
        optimisation on the statics NLP from the winner (its own ``success``, ``configuration``
        and ``compliance``), with the tip at the target or within `within` of it.
    within : float
        Half-width of the box around the target the optimum's tip may end in [m] (0: at it).
    refined_arc : float
        With the capacity objective: the arc along the family of the winner refined between the
        best traced member's neighbours [rad] (NaN when not refined).
    refined_configuration : numpy.ndarray or None
        Its ``[beta_1, phi_1, beta_2, phi_2]`` [rad], shape (4,).
    refined_compliance : float
        Its tip compliance along `direction` [m/N] (NaN when not refined).
    refined_load : float
        Its capacity [N] (NaN when not refined; `capacity` holds its equilibrium unless a region
        search found a better configuration).
    region_configuration : numpy.ndarray or None
        With the capacity objective and a region (`within` > 0): the configuration of largest
        capacity found with the tip in the box, shape (4,) [rad] (the winner's own when no trial beat
        it); `capacity` is then its capacity.
    region_tip : numpy.ndarray or None
        Its tip position under the problem's own loads, shape (3,) [m].
    region_compliance : float
        Its tip compliance along `direction` [m/N] (NaN without a region).
    region_converged : bool
        Whether the region search's step fell below its tolerance (a local maximum to that step);
        False when its budget of trials ran out first (or without a region).
    """

    success: bool
    message: str
    target: np.ndarray
    objective: str
    direction: np.ndarray
    arc: np.ndarray
    configurations: np.ndarray
    capacities: np.ndarray
    criteria: tuple[str, ...]
    compliances: np.ndarray
    best: int
    solve_time: float
    capacity: CapacityResult | None = None
    optimum: OptimisationResult | None = None
    within: float = 0.0
    refined_arc: float = float("nan")
    refined_configuration: np.ndarray | None = None
    refined_compliance: float = float("nan")
    refined_load: float = float("nan")
    region_configuration: np.ndarray | None = None
    region_tip: np.ndarray | None = None
    region_compliance: float = float("nan")
    region_converged: bool = False

    @property
    def configuration(self) -> np.ndarray:
        """The winner's configuration ``[[beta_1, phi_1], [beta_2, phi_2]]`` [rad], shape (2, 2): the
        region's best if there is one, else the refined member's if there is one, else the best traced
        member's."""
        if self.region_configuration is not None:
            return np.asarray(self.region_configuration).reshape(-1, 2)
        if self.refined_configuration is not None:
            return np.asarray(self.refined_configuration).reshape(-1, 2)
        return np.asarray(self.configurations[self.best]).reshape(-1, 2)

    def summary(self) -> str:
        """A table of the family and the winner."""
        lines = [f"family of configurations reaching [{', '.join(f'{1e3 * v:.1f}' for v in self.target)}] mm "
                 f"(objective: {self.objective}; load and compliance along "
                 f"[{', '.join(f'{v:+.3f}' for v in self.direction)}])",
                 "  arc [rad]  beta_1 [deg]  phi_1 [deg]  beta_2 [deg]  phi_2 [deg]  capacity [N]  criterion  "
                 "compliance [mm/N]"]
        for k, configuration in enumerate(self.configurations):
            mark = "  <- best" if k == self.best and self.success else ""
            b1, p1, b2, p2 = np.degrees(configuration)
            lines.append(f"  {self.arc[k]:+9.3f}  {b1:12.2f}  {p1:11.2f}  {b2:12.2f}  {p2:11.2f}  "
                         f"{self.capacities[k]:12.5g}  {self.criteria[k]:>9}  {1e3 * self.compliances[k]:17.5g}{mark}")
        if self.refined_configuration is not None and self.capacity is not None:
            b1, p1, b2, p2 = np.degrees(self.refined_configuration)
            criterion = self.capacity.criterion if self.region_configuration is None else ""
            lines.append(f"  {self.refined_arc:+9.3f}  {b1:12.2f}  {p1:11.2f}  {b2:12.2f}  {p2:11.2f}  "
                         f"{self.refined_load:12.5g}  {criterion:>9}  "
                         f"{1e3 * self.refined_compliance:17.5g}  <- refined between its neighbours")
        if self.region_configuration is not None and self.region_tip is not None and self.capacity is not None:
            b1, p1, b2, p2 = np.degrees(self.region_configuration)
            lines.append(f"  {'':>9}  {b1:12.2f}  {p1:11.2f}  {b2:12.2f}  {p2:11.2f}  "
                         f"{self.capacity.capacity:12.5g}  {self.capacity.criterion:>9}  "
                         f"{1e3 * self.region_compliance:17.5g}  <- best within {1e3 * self.within:g} mm, tip at "
                         f"[{', '.join(f'{1e3 * v:.1f}' for v in self.region_tip)}] mm")
        if self.optimum is not None and self.optimum.success:
            b1, p1, b2, p2 = np.degrees(self.optimum.configuration.ravel())
            where = "at the target" if self.within == 0 else f"within {1e3 * self.within:g} mm of the target"
            lines.append(f"  least compliant in the NLP ({where}): beta_1 {b1:.2f}, phi_1 {p1:.2f}, beta_2 {b2:.2f}, "
                         f"phi_2 {p2:.2f} deg; compliance {1e3 * self.optimum.compliance:.5g} mm/N")
        lines.append(self.message)
        return "\n".join(lines)
