"""Frozen result objects of a statics solve, and their JSON form (docs/result-format.md)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, ClassVar, Literal, get_args

import numpy as np

from rodbot.description.robot import RodKind
from rodbot.results.serialisation import JsonResult, write_csv

RESULT_FORMAT_VERSION = 4


class SolveStatus(str, Enum):
    """How a solve ended (``StaticsResult.status``); the solver's own words are in ``message``.

    A ``str`` enum: it compares equal to its value and is written to JSON as it.
    """

    CONVERGED = "converged"
    """Converged from the given start (cold guess or warm start)."""
    CONVERGED_BY_CONTINUATION = "converged_by_continuation"
    """The direct solve failed; a continuation from the straight state (or in the friction coefficient) converged."""
    ITERATION_LIMIT = "iteration_limit"
    """Stopped at the iteration (or time) limit without meeting the tolerance."""
    INFEASIBLE = "infeasible"
    """The solver found the equations locally infeasible (no equilibrium near its iterates)."""
    DIVERGED = "diverged"
    """The iterates diverged or became non-finite (or a segment could not be integrated)."""
    RESIDUAL_TOO_LARGE = "residual_too_large"
    """The solver reported success but the unscaled residuals are not small: not an answer."""
    FAILED = "failed"
    """Any other failure; ``message`` says which."""

    @property
    def converged(self) -> bool:
        """Whether this status is a converged solve."""
        return self in (SolveStatus.CONVERGED, SolveStatus.CONVERGED_BY_CONTINUATION)

    @classmethod
    def of_ipopt(cls, return_status: str) -> "SolveStatus":
        """The status of an Ipopt return status (CasADi's ``stats()["return_status"]``)."""
        if return_status == "Solve_Succeeded":
            return cls.CONVERGED
        if return_status in ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded"):
            return cls.ITERATION_LIMIT
        if return_status in ("Infeasible_Problem_Detected", "Restoration_Failed", "Not_Enough_Degrees_Of_Freedom"):
            return cls.INFEASIBLE
        if return_status in ("Diverging_Iterates", "Invalid_Number_Detected", "NaN_Detected"):
            return cls.DIVERGED
        return cls.FAILED

# How a rod is held where it crosses a disk (RodResult.contact)
ContactState = Literal["start", "fixed", "clamped", "free", "stick", "slip_distal", "slip_proximal"]
CONTACT_STATES: tuple[ContactState, ...] = get_args(ContactState)
MethodName = Literal["collocation", "shooting"]


@dataclass(frozen=True)
class SolveOutcome:
    """How a solve went, before its solution is unpacked (any method).

    Attributes
    ----------
    status : SolveStatus
    message : str
    iterations : int
        Solver iterations, summed over attempts.
    solve_time : float
        Wall time of the solve [s].
    continuation_steps : int
        Steps of a continuation, 0 for a direct solve.
    """

    status: SolveStatus
    message: str
    iterations: int
    solve_time: float
    continuation_steps: int = 0


@dataclass(frozen=True)
class Residuals:
    """Residuals of a solution: the largest scaled one, and the disk balances in physical units."""

    scaled: float
    force: float  # [N]
    moment: float  # [N m]


def _fill_friction(result: "RodResult | TendonResult", ends: tuple[ContactState, ContactState],
                   inner: ContactState) -> None:
    """What a solver without friction leaves out of a rod's or tendon's result: zero friction, and contacts.

    The contacts are `ends` at its first and last disk and `inner` between them.
    """
    count = len(result.disks)
    for name in ("friction_force", "normal_force", "slip"):
        if np.size(getattr(result, name)) == 0:
            object.__setattr__(result, name, np.zeros(count))
    if not result.contact:
        object.__setattr__(result, "contact", (ends[0],) + (inner,) * (count - 2) + (ends[1],))
    object.__setattr__(result, "contact", tuple(result.contact))


# a rod's dense samples along its arc length: the RodResult fields that a solve can leave to their first access
DENSE_FIELDS = ("arc_length", "position", "rotation", "force", "moment")


class Deferred:
    """Values of some fields of a result, computed together on the first access of any of them.

    A result field set to a :class:`Deferred` (only those the class makes deferrable:
    RodResult's :data:`DENSE_FIELDS`, StaticsResult's ``rods``) holds it until the
    field is first read; that read calls `compute` once and every field of the
    instance that holds this object gets its value.

    Parameters
    ----------
    compute : callable
        () -> dict from each deferred field's name to its value; called once, then dropped.
    """

    __slots__ = ("_compute", "_values")

    def __init__(self, compute: Callable[[], dict[str, Any]]) -> None:
        self._compute: Callable[[], dict[str, Any]] | None = compute
        self._values: dict[str, Any] | None = None

    def value(self, name: str) -> Any:
        """The value of field `name` (computing all of them on the first call)."""
        values = self._values
        if values is None:
            compute = self._compute
            if compute is None:  # another thread has just computed them (the values are set first)
                values = self._values
            else:
                values = compute()
                self._values = values
                self._compute = None
        assert values is not None
        return values[name]


class _DeferrableField:
    """Data descriptor of a result field that may hold a :class:`Deferred` until its first read.

    Set on the class after the dataclass is made (:func:`_deferrable`: the field
    stays an ordinary one, without default); the dataclass's ``__init__`` stores
    the value through ``__set__``. The instance's ``__dict__`` holds the value,
    or the :class:`Deferred` that the first read replaces by it.
    """

    def __init__(self, name: str, group: tuple[str, ...]) -> None:
        self.name, self.group = name, group

    def __get__(self, instance: Any, owner: type | None = None) -> Any:
        if instance is None:
            raise AttributeError(self.name)
        value = instance.__dict__[self.name]
        if isinstance(value, Deferred):
            for name in self.group:
                if instance.__dict__[name] is value:
                    instance.__dict__[name] = value.value(name)
            value = instance.__dict__[self.name]
        return value

    def __set__(self, instance: Any, value: Any) -> None:
        instance.__dict__[self.name] = value


def _deferrable(cls: type, names: tuple[str, ...]) -> None:
    """Make the fields `names` of the dataclass `cls` accept a :class:`Deferred` (computed on first read)."""
    for name in names:
        setattr(cls, name, _DeferrableField(name, names))
    cls._deferrable = names  # type: ignore[attr-defined]


def pending_fields(result: Any) -> tuple[str, ...]:
    """The fields of `result` whose values wait for their first access (empty once every one was read)."""
    names: tuple[str, ...] = getattr(type(result), "_deferrable", ())
    return tuple(name for name in names if isinstance(result.__dict__[name], Deferred))


def _resolved_state(result: Any) -> dict[str, Any]:
    """``__getstate__`` of a result with deferrable fields: every one computed (not the function that computes
    them), so that pickles and copies carry values only."""
    for name in getattr(type(result), "_deferrable", ()):
        getattr(result, name)
    return dict(result.__dict__)


@dataclass(frozen=True, eq=False)
class RodResult(JsonResult):
    """One rod of a solved robot. World frame, SI units.

    Attributes
    ----------
    name : str
        ``"backbone"`` or ``"rod_<module>_<j>"`` (counted from 1).
    kind : str
        ``"backbone"`` or ``"actuation"``.
    disks : tuple of int
        Global indices of the disks it crosses, first to last.
    arc_length : numpy.ndarray
        Arc length from the rod's start of every sample, shape (n,) [m].
    position : numpy.ndarray
        Centreline, shape (3, n) [m].
    rotation : numpy.ndarray
        Material frames, shape (3, 3, n).
    force : numpy.ndarray
        Internal force n(s), shape (3, n) [N].
    moment : numpy.ndarray
        Internal moment m(s), shape (3, n) [N m].
    segment_lengths : numpy.ndarray
        Arc length between consecutive crossed disks, shape (len(disks) - 1,) [m].
    crossing_arc_lengths : numpy.ndarray
        Arc length at every crossed disk, shape (len(disks),) [m].
    reaction_force : numpy.ndarray
        Force each crossed disk applies to the rod, shape (3, len(disks)) [N].
    reaction_moment : numpy.ndarray
        Moment each crossed disk applies to the rod, about the crossing point,
        shape (3, len(disks)) [N m].
    base_force : numpy.ndarray
        Internal force at the rod's start, shape (3,) [N].
    base_axial_force : float
        Its component along the rod, tension positive [N]: for an actuation
        rod, the force its actuator holds.
    friction_force : numpy.ndarray
        Axial friction force of each crossed disk on the rod, positive toward
        the rod's end, shape (len(disks),) [N]; zero where there is no friction.
    normal_force : numpy.ndarray
        Normal force of each crossing that bounds the friction (lateral
        contact reaction plus rope clamping), shape (len(disks),) [N]; zero
        where there is no friction law.
    slip : numpy.ndarray
        At each crossing, the rod length between the disk and the rod's end
        minus the same length in the reference state (the previous step of a
        path, or the straight robot), shape (len(disks),) [m]: positive if the
        rod slid toward its end. Zero where the rod does not slide.
    contact : tuple of str
        At each crossing: ``"start"`` (the rod's base hole), ``"fixed"`` (a
        backbone fixed to the disk), ``"clamped"`` (an actuation rod's end),
        ``"free"`` (sliding without friction), ``"stick"``, ``"slip_distal"``
        or ``"slip_proximal"`` (slipping toward the rod's end or its start).
    """

    name: str
    kind: RodKind
    disks: tuple[int, ...]
    arc_length: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    segment_lengths: np.ndarray
    crossing_arc_lengths: np.ndarray
    reaction_force: np.ndarray
    reaction_moment: np.ndarray
    base_force: np.ndarray
    base_axial_force: float
    friction_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normal_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    slip: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact: tuple[ContactState, ...] = ()

    def __post_init__(self) -> None:
        backbone = self.kind == "backbone"
        _fill_friction(self, ("fixed", "fixed") if backbone else ("start", "clamped"), "fixed" if backbone else "free")

    @classmethod
    def deferred(cls, samples: Callable[[], dict[str, np.ndarray]], **fields: Any) -> "RodResult":
        """A rod whose dense samples (:data:`DENSE_FIELDS`) are computed on the first access of any of them.

        Reading ``arc_length``, ``position``, ``rotation``, ``force`` or ``moment``
        gives the arrays `samples` returns (called once); until then the
        result holds only `samples` (:func:`pending_fields`). Pickling, copying
        and :meth:`to_dict` read them like any field.

        Parameters
        ----------
        samples : callable
            () -> dict from each name of :data:`DENSE_FIELDS` to its array, shapes as the fields'.
        **fields
            Every other field of :class:`RodResult`.
        """
        holder: Any = Deferred(samples)  # stored as it is by the fields' descriptors
        return cls(**fields, **{name: holder for name in DENSE_FIELDS})

    def __getstate__(self) -> dict[str, Any]:
        """The fields for pickling and copying, the dense samples computed."""
        return _resolved_state(self)

    @property
    def sticking(self) -> np.ndarray:
        """Whether each crossing sticks, shape (len(disks),) of bool."""
        return np.array([state == "stick" for state in self.contact])


_deferrable(RodResult, DENSE_FIELDS)


@dataclass(frozen=True, eq=False)
class TendonResult(JsonResult):
    """One tendon of a solved robot, segment by segment. SI units.

    Attributes
    ----------
    name : str
        ``"tendon_<module>_<j>"`` (counted from 1).
    disks : tuple of int
        Global indices of the disks it passes, the base (0) first, its end disk last.
    tensions : numpy.ndarray
        Tension of each segment between consecutive disks, shape (len(disks) - 1,) [N];
        the same all along without friction.
    segment_lengths : numpy.ndarray
        Path length of each segment, shape (len(disks) - 1,) [m] (per-disk model: the chord
        from hole to hole).
    friction_force : numpy.ndarray
        Friction force of each disk's hole on the tendon along the bisector of its two
        segments, positive toward the tendon's end, shape (len(disks),) [N]; zero
        where there is no friction (the base and the end disk always).
    normal_force : numpy.ndarray
        Normal force of each hole on the tendon, shape (len(disks),) [N]; zero where
        there is no friction law.
    slip : numpy.ndarray
        At each hole, the unstretched tendon length between the hole and the tendon's
        end minus the same length in the reference state, shape (len(disks),) [m]:
        negative if the tendon was pulled toward the base.
    contact : tuple of str
        ``"start"`` (the base hole), ``"clamped"`` (the end disk), and at each hole
        between: ``"free"``, ``"stick"``, ``"slip_distal"`` or ``"slip_proximal"``.
    """

    name: str
    disks: tuple[int, ...]
    tensions: np.ndarray
    segment_lengths: np.ndarray
    friction_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normal_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    slip: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact: tuple[ContactState, ...] = ()

    def __post_init__(self) -> None:
        _fill_friction(self, ("start", "clamped"), "free")

    @property
    def path_length(self) -> float:
        """Length of its path from the base hole to its end disk [m]."""
        return float(np.sum(self.segment_lengths))


@dataclass(frozen=True, eq=False)
class StaticsResult(JsonResult):
    """The outcome of a statics solve. Check `success` before using the shape.

    Attributes
    ----------
    success : bool
        True only if the solver converged to the requested tolerance.
    status : SolveStatus
        How the solve ended (a documented enumeration; compares equal to its string value).
    message : str
        Human-readable account, including any continuation that was needed.
    iterations : int
        Solver iterations (summed over continuation steps).
    build_time, solve_time : float
        Wall time to build the NLP (once per solver) and of this solve [s].
    method : str
        ``"collocation"`` or ``"shooting"``.
    continuation_steps : int
        Zero for a direct solve; otherwise the number of load/actuation steps
        taken from the straight state after a failed cold start.
    tip_position : numpy.ndarray
        Centre of the last disk, shape (3,) [m].
    tip_rotation : numpy.ndarray
        Orientation of the last disk, shape (3, 3).
    disk_positions : numpy.ndarray
        Centre of every disk, base first, shape (3, disk_count) [m].
    disk_rotations : numpy.ndarray
        Orientation of every disk, shape (3, 3, disk_count).
    rods : tuple of RodResult
        Backbone(s) first, then the actuation rods in rod-length order.
    rod_lengths : numpy.ndarray
        The actuation rod lengths solved for, shape (rod_count,) [m].
    max_residual : float
        Largest scaled equation residual (dimensionless).
    force_residual : float
        Largest disk force imbalance [N].
    moment_residual : float
        Largest disk moment imbalance [N m].
    verification_deviation : float
        Largest distance between the collocated centrelines and every segment
        re-integrated (Runge-Kutta) from its solved start state [m]; NaN if the
        check was not run. In the continuous tendon model the segments that carry
        tendons are not re-integrated (their strains follow from an implicit law).
    tendon_tensions : numpy.ndarray
        Tension of every tendon, in ``Robot.tendon_names()`` order, shape (tendon_count,) [N]
        (zero: slack).
    tendon_path_lengths : numpy.ndarray
        Length of every tendon's path from its base hole to its end disk, shape (tendon_count,) [m].
    tendons : tuple of TendonResult
        Every tendon segment by segment (tensions, lengths, friction), in tendon order.
    solution : numpy.ndarray
        Scaled NLP solution, used to warm-start the next solve.
    multipliers : numpy.ndarray
        Constraint multipliers of the NLP solution.
    """

    json_exclude: ClassVar[tuple[str, ...]] = ("solution", "multipliers")  # warm-start vectors
    format_version: ClassVar[int | None] = RESULT_FORMAT_VERSION

    success: bool
    status: SolveStatus
    message: str
    iterations: int
    build_time: float
    solve_time: float
    method: MethodName
    continuation_steps: int
    tip_position: np.ndarray
    tip_rotation: np.ndarray
    disk_positions: np.ndarray
    disk_rotations: np.ndarray
    rods: tuple[RodResult, ...]
    rod_lengths: np.ndarray
    max_residual: float
    force_residual: float
    moment_residual: float
    verification_deviation: float = float("nan")
    tendon_tensions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tendon_path_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tendons: tuple[TendonResult, ...] = ()
    solution: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @classmethod
    def of_shape(cls, outcome: SolveOutcome, method: MethodName, build_time: float, disk_positions: np.ndarray,
                 disk_rotations: np.ndarray, rods: tuple[RodResult, ...] | Callable[[], tuple[RodResult, ...]],
                 rod_lengths: np.ndarray,
                 residuals: Residuals, solution: np.ndarray, multipliers: np.ndarray | None = None,
                 verification_deviation: float = float("nan")) -> "StaticsResult":
        """The result of a solve from its outcome and its shape; the tip is the last disk.

        Parameters
        ----------
        outcome : SolveOutcome
            ``success`` is whether its status is a converged one.
        method : {"collocation", "shooting"}
        build_time : float
            [s]
        disk_positions, disk_rotations : numpy.ndarray
            Shapes (3, disk_count) [m] and (3, 3, disk_count).
        rods : tuple of RodResult, or callable
            The rods, or a function () -> the rods, called on the first access of ``rods``
            (:func:`pending_fields`; pickling and copying call it too).
        rod_lengths : numpy.ndarray
            Shape (rod_count,) [m].
        residuals : Residuals
        solution, multipliers : numpy.ndarray
            The method's unknowns (for warm starts) and constraint multipliers (none: empty).
        verification_deviation : float
            [m], NaN if not checked.
        """
        rod_values: Any = (Deferred(lambda: {"rods": tuple(rods())}) if callable(rods)
                           else tuple(rods))
        return cls(success=outcome.status.converged, status=outcome.status, message=outcome.message,
                   iterations=int(outcome.iterations), build_time=build_time, solve_time=outcome.solve_time,
                   method=method, continuation_steps=outcome.continuation_steps,
                   tip_position=disk_positions[:, -1].copy(), tip_rotation=disk_rotations[:, :, -1].copy(),
                   disk_positions=disk_positions, disk_rotations=disk_rotations, rods=rod_values,
                   rod_lengths=np.array(rod_lengths, dtype=float), max_residual=residuals.scaled,
                   force_residual=residuals.force, moment_residual=residuals.moment,
                   verification_deviation=verification_deviation, solution=np.array(solution, dtype=float),
                   multipliers=np.zeros(0) if multipliers is None else multipliers)

    @classmethod
    def without_shape(cls, outcome: SolveOutcome, method: MethodName, build_time: float, disk_count: int,
                      rod_lengths: np.ndarray, solution: np.ndarray) -> "StaticsResult":
        """A failed result with no shape to show: NaN poses, no rods, infinite residuals."""
        if outcome.status.converged:
            raise ValueError("outcome: a result without a shape cannot be a converged one")
        nan = float("nan")
        return cls.of_shape(outcome, method, build_time, np.full((3, disk_count), nan),
                            np.full((3, 3, disk_count), nan), (), rod_lengths,
                            Residuals(float("inf"), float("inf"), float("inf")), solution)

    def __getstate__(self) -> dict[str, Any]:
        """The fields for pickling and copying, the rods computed."""
        return _resolved_state(self)

    @property
    def actuation_rods(self) -> tuple[RodResult, ...]:
        """The actuation rods only."""
        return tuple(rod for rod in self.rods if rod.kind == "actuation")

    def rod(self, name: str) -> RodResult:
        """The rod called `name`."""
        for rod in self.rods:
            if rod.name == name:
                return rod
        raise KeyError(f"no rod called {name!r}; rods are {[r.name for r in self.rods]}")

    def summary(self) -> str:
        """A few lines for the terminal: status, tip position [mm], rod base forces [N], time."""
        tip = 1e3 * self.tip_position
        lines = [f"status: {self.status.value if self.success else 'FAILED (' + self.status.value + ')'} after {self.iterations} "
                 f"iterations" + (f", {self.continuation_steps} continuation steps" if self.continuation_steps else ""),
                 f"tip position [mm]: x={tip[0]:.3f}  y={tip[1]:.3f}  z={tip[2]:.3f}",
                 "tip orientation: z axis [" + ", ".join(f"{v:+.5f}" for v in self.tip_rotation[:, 2])
                 + "], x axis [" + ", ".join(f"{v:+.5f}" for v in self.tip_rotation[:, 0]) + "]"]
        forces = "  ".join(f"{rod.name}={rod.base_axial_force:+.3f}" for rod in self.actuation_rods)
        if self.actuation_rods or not self.tendon_tensions.size:
            lines.append(f"rod base forces [N, tension +]: {forces}")
        if self.tendon_tensions.size:
            lines.append("tendon tensions [N]: " + "  ".join(f"{t:.4g}" for t in self.tendon_tensions)
                         + "; path lengths [mm]: " + "  ".join(f"{1e3 * l:.3f}" for l in self.tendon_path_lengths))
        contacts = [c for rod in self.actuation_rods for c in rod.contact] + [c for t in self.tendons for c in t.contact]
        if any(c in ("stick", "slip_distal", "slip_proximal") for c in contacts):
            largest = max(float(np.abs(part.friction_force).max()) for part in self.actuation_rods + self.tendons)
            lines.append(f"friction: {contacts.count('stick')} crossings stick, "
                         f"{contacts.count('slip_distal')} slip toward the rod or tendon ends, "
                         f"{contacts.count('slip_proximal')} toward the base; largest {largest:.3f} N")
        lines.append(f"residuals: scaled {self.max_residual:.2e}, force {self.force_residual:.2e} N, "
                     f"moment {self.moment_residual:.2e} N m; re-integration deviation "
                     f"{self.verification_deviation:.2e} m")
        lines.append(f"time: solve {1e3 * self.solve_time:.1f} ms, build {1e3 * self.build_time:.1f} ms")
        if not self.success:
            lines.append(f"message: {self.message}")
        return "\n".join(lines)

    def write_csv(self, path: str | Path) -> None:
        """Write the disk table: index, centre [m] and z axis of every disk, base first."""
        rows = [[d, *self.disk_positions[:, d], *self.disk_rotations[:, 2, d]]
                for d in range(self.disk_positions.shape[1])]
        write_csv(path, ["disk", "x", "y", "z", "axis_x", "axis_y", "axis_z"], rows)


# the rods (their reactions, base forces and, deferred in turn, dense samples) may wait for their first access
_deferrable(StaticsResult, ("rods",))
