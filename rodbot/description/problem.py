"""A statics problem: a robot, its actuation, gravity, loads and model options."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from rodbot.description.errors import ProblemError
from rodbot.description.ranges import RANGES, check_range, check_vector
from rodbot.description.robot import TENDON_DISK_FORCES, Robot, TendonControl, TendonDiskForce, TendonModel

StrainModel = Literal["cosserat", "kirchhoff"]
SlidingCrossingLaw = Literal["plain", "energy_consistent"]
SLIDING_CROSSING_LAWS: tuple[SlidingCrossingLaw, ...] = ("plain", "energy_consistent")
# the default law of a sliding crossing (docs/model.md, "The sliding crossing's axial balance")
DEFAULT_SLIDING_CROSSING: SlidingCrossingLaw = "energy_consistent"
RopeDisks = Literal["intermediate", "all"]
SpringAnchors = Literal["folded", "anchored"]
STANDARD_GRAVITY = 9.80665  # m/s^2


@dataclass(frozen=True)
class DiskLoad:
    """An external wrench on a disk, applied at the disk centre, world frame.

    Parameters
    ----------
    disk : int
        Global disk index (0 is the base, ``Robot.disk_count - 1`` the tip).
    force : numpy.ndarray
        Force [N], shape (3,).
    moment : numpy.ndarray
        Moment [N m], shape (3,).
    """

    disk: int
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("force", "moment"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ProblemError(name, f"must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, check_vector(name, value, name))


@dataclass(frozen=True)
class Friction:
    """Coulomb friction between the actuation rods and the disks they slide through.

    The model (docs/friction.md): at every crossing where a rod slides through
    a disk, the disk pulls on the rod along the rod's axis with a friction
    force of magnitude at most ``coefficient * normal force`` that opposes the
    rod's slip relative to the disk; the normal force is the disk's lateral
    contact reaction plus the clamping force of the winding rope. The law is
    a relaxed complementarity system (smoothed Fischer-Burmeister), so the
    NLP stays smooth and square.

    Parameters
    ----------
    coefficient : float
        Equivalent friction coefficient between rod and disk (the paper's 1.5) [-].
        Zero reproduces the frictionless model.
    spring_tension : float
        Tension of the spring that pulls each winding rope tight [N].
    rope_wrap_angle : float
        Angle by which the rope turns around a rod [rad]; the rope presses the
        rod with ``2 spring_tension sin(rope_wrap_angle / 2)`` (a belt over a pulley).
    rope_disks : {"intermediate", "all"}
        Where the ropes clamp the rods: at the intermediate disks of every
        module only (the paper's Fig. 3c), or at every disk a rod slides
        through (module end disks crossed by outer modules' rods included).
        Contact friction acts at every sliding crossing either way.
    regularisation : float
        Relaxation length of the complementarity law [m]: a sticking crossing
        creeps by at most a few times this. Smaller is closer to Coulomb's law
        and harder for Newton.
    contact_friction : bool
        Whether the disk's lateral contact reaction adds to the normal force
        (True, the default) or only the rope's clamping does (False: the
        paper's Table 1 reads the friction as "provided by winding ropes").
    tendon_coefficient : float or None
        Friction coefficient between tendons and the disk holes they pass
        (per-disk tendon model, docs/tendons.md); None: `coefficient`. The
        normal force of a tendon at a hole is its contact reaction (no ropes).
    spring_anchors : {"folded", "anchored"}
        How the springs' own pull enters the disk balances (docs/friction.md).
        ``"folded"``: only through the rope's clamping (the springs' pull on
        the disks is taken as internal to each disk). ``"anchored"``: the
        paper's Eqs. 11-14 as written: along every actuation rod a spring of
        tension ``spring_tension`` spans each pair of consecutive disks the
        rod passes, from anchor point B to anchor point B, and pulls both
        disks at B (F+ toward the previous disk, F- toward the next), with
        the moments of those forces about the disk centres.
    spring_anchor_radius : float or None
        Distance of the anchor points B from the disk axis [m]; None: at the
        rod's own pitch radius.
    spring_anchor_angle : float
        Angle of B about the disk axis relative to the rod's hole [rad], in
        [-pi, pi]; 0 puts B on the rod's radial line.
    """

    coefficient: float
    spring_tension: float = 0.0
    rope_wrap_angle: float = math.pi
    rope_disks: RopeDisks = "intermediate"
    regularisation: float = 1e-9
    contact_friction: bool = True
    tendon_coefficient: float | None = None
    spring_anchors: SpringAnchors = "folded"
    spring_anchor_radius: float | None = None
    spring_anchor_angle: float = 0.0

    def __post_init__(self) -> None:
        for name in ("coefficient", "spring_tension", "tendon_coefficient"):
            value = getattr(self, name)
            if name == "tendon_coefficient" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0:
                raise ProblemError(name, f"must be a number >= 0, got {value!r}")
            check_range("coefficient" if name == "tendon_coefficient" else name, float(value), name)
        if not (isinstance(self.rope_wrap_angle, (int, float)) and 0 <= self.rope_wrap_angle <= 2 * math.pi):
            raise ProblemError("rope_wrap_angle", f"must be an angle in [0, 2 pi] rad, got {self.rope_wrap_angle!r}")
        if self.rope_disks not in ("intermediate", "all"):
            raise ProblemError("rope_disks", f"must be 'intermediate' or 'all', got {self.rope_disks!r}")
        if not isinstance(self.contact_friction, bool):
            raise ProblemError("contact_friction", f"must be true or false, got {self.contact_friction!r}")
        if not (isinstance(self.regularisation, (int, float)) and 0 < self.regularisation <= 1e-4):
            raise ProblemError("regularisation", f"must be a length in (0, 1e-4] m, got {self.regularisation!r}")
        if self.spring_anchors not in ("folded", "anchored"):
            raise ProblemError("spring_anchors", f"must be 'folded' or 'anchored', got {self.spring_anchors!r}")
        radius = self.spring_anchor_radius
        if radius is not None and (isinstance(radius, bool) or not isinstance(radius, (int, float))
                                   or not math.isfinite(radius) or radius <= 0):
            raise ProblemError("spring_anchor_radius", f"must be a distance > 0 m from the disk axis, got {radius!r}")
        angle = self.spring_anchor_angle
        if isinstance(angle, bool) or not isinstance(angle, (int, float)) or not -math.pi <= angle <= math.pi:
            raise ProblemError("spring_anchor_angle", f"must be an angle in [-pi, pi] rad, got {angle!r}")

    @property
    def clamping_force(self) -> float:
        """Force with which a rope presses a rod into its hole [N]."""
        return 2.0 * self.spring_tension * math.sin(self.rope_wrap_angle / 2.0)

    @property
    def tendon_friction_coefficient(self) -> float:
        """Friction coefficient between tendons and disk holes [-]."""
        return self.coefficient if self.tendon_coefficient is None else float(self.tendon_coefficient)

    def scaled(self, fraction: float) -> "Friction":
        """These settings with every friction coefficient times `fraction` (continuation in the coefficient)."""
        tendon = None if self.tendon_coefficient is None else fraction * self.tendon_coefficient
        return replace(self, coefficient=fraction * self.coefficient, tendon_coefficient=tendon)


@dataclass(frozen=True)
class Discretization:
    """How every rod segment is discretised by Gauss-Legendre collocation.

    Parameters
    ----------
    degree : int
        Collocation points per element (the polynomial degree of the state).
        Gauss-Legendre collocation of degree d is of order 2 d at element ends.
    elements_per_length : int
        Elements per robot length: a segment of reference length l gets
        ``max(1, ceil(elements_per_length * l / robot_length))`` elements.
    samples_per_element : int
        Points per element in the dense centrelines of the result.
    """

    degree: int = 4
    elements_per_length: int = 16
    samples_per_element: int = 8

    def __post_init__(self) -> None:
        for name in ("degree", "elements_per_length", "samples_per_element"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ProblemError(name, f"must be an integer >= 1, got {value!r}")
            if value > RANGES[name].high:
                raise ProblemError(name, f"must be at most {RANGES[name].high:g}, got {value}")

    def elements_for(self, segment_length: float, robot_length: float) -> int:
        """Number of elements of a segment of reference length `segment_length` [m]."""
        return max(1, math.ceil(self.elements_per_length * segment_length / robot_length - 1e-9))


@dataclass(frozen=True)
class Problem:
    """A forward statics problem.

    Parameters
    ----------
    robot : Robot
        The robot.
    rod_lengths : numpy.ndarray
        Length of every actuation rod from its base hole to its end disk,
        shape (robot.rod_count,) [m].
    gravity : numpy.ndarray
        Gravitational acceleration, world frame, shape (3,) [m/s^2].
    loads : tuple of DiskLoad
        External wrenches on disks.
    strain_model : {"cosserat", "kirchhoff"}
        ``"cosserat"``: shear and extension by K_se (the paper's Eq. 3).
        ``"kirchhoff"``: unshearable, inextensible actuation rods; the
        backbone keeps its axial compliance, which removes the otherwise
        undetermined prestress of the straight robot (see docs/model.md).
    discretization : Discretization
        Collocation settings.
    name : str
        Label.
    friction : Friction or None
        Rod-disk friction; None is frictionless. A solver built for a
        problem with friction solves any coefficient (zero included) without
        a rebuild; one built without friction has no friction unknowns.
    tendon_model : {"per_disk", "continuous"}
        How tendon tensions load the backbone (docs/tendons.md).
    tendon_control : {"tension", "displacement"}
        Whether `tendon_actuation` gives tensions or retractions.
    tendon_actuation : numpy.ndarray
        Per tendon, in ``Robot.tendon_names()`` order, shape (robot.tendon_count,):
        the tension demand [N] (a negative demand leaves the tendon slack), or
        how far its proximal end is pulled in [m] (negative: paid out).
        Default: zeros.
    sliding_crossing : {"plain", "energy_consistent"}
        The axial balance of a rod sliding through an intermediate disk
        without friction. ``"energy_consistent"`` (default): the axial
        force jumps by minus the jump of the strain energy density, the
        configurational (Eshelby-like) force of a frictionless sleeve, which
        makes the frictionless model conservative (docs/model.md).
        ``"plain"``: the disk exerts no axial force, the rod's axial force is
        continuous (the paper's Table 2).
    tendon_disk_force : {"resultant", "disk_plane"}
        Per-disk tendon model: a disk a tendon passes takes the resultant of
        the tendon's two segments (``"resultant"``, a frictionless hole), or
        only its component in the disk's plane, the component along the disk
        normal dropped (``"disk_plane"``, the convention of the published TDCR
        benchmark suite); the end disk takes the last segment's pull either
        way. The continuous model has no disk forces and ignores it
        (docs/tendons.md).
    """

    robot: Robot
    rod_lengths: np.ndarray
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    loads: tuple[DiskLoad, ...] = ()
    strain_model: StrainModel = "cosserat"
    discretization: Discretization = field(default_factory=Discretization)
    name: str = "problem"
    friction: Friction | None = None
    tendon_model: TendonModel = "per_disk"
    tendon_control: TendonControl = "tension"
    tendon_actuation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sliding_crossing: SlidingCrossingLaw = DEFAULT_SLIDING_CROSSING
    tendon_disk_force: TendonDiskForce = "resultant"

    def __post_init__(self) -> None:
        self._check_tendon_actuation()
        lengths = np.asarray(self.rod_lengths, dtype=float).reshape(-1)
        if lengths.shape != (self.robot.rod_count,):
            raise ProblemError("actuation", f"needs {self.robot.rod_count} rod lengths, got {lengths.size}")
        check_rod_lengths(self.robot, lengths)
        object.__setattr__(self, "rod_lengths", lengths)
        gravity = np.asarray(self.gravity, dtype=float)
        if gravity.shape != (3,) or not np.all(np.isfinite(gravity)):
            raise ProblemError("gravity", f"must be 3 finite numbers, got {self.gravity!r}")
        object.__setattr__(self, "gravity", check_vector("gravity", gravity, "gravity.vector"))
        for k, load in enumerate(self.loads):
            if not 0 < load.disk < self.robot.disk_count:
                raise ProblemError(f"loads[{k}].disk", f"must be a disk index in 1..{self.robot.disk_count - 1}, "
                                   f"got {load.disk}")
        if self.strain_model not in ("cosserat", "kirchhoff"):
            raise ProblemError("model.strain", f"must be 'cosserat' or 'kirchhoff', got {self.strain_model!r}")
        if self.sliding_crossing not in SLIDING_CROSSING_LAWS:
            raise ProblemError("model.sliding_crossing", "must be one of "
                               + ", ".join(repr(law) for law in SLIDING_CROSSING_LAWS)
                               + f", got {self.sliding_crossing!r}")
        if self.tendon_disk_force not in TENDON_DISK_FORCES:
            raise ProblemError("model.tendon_disk_force", "must be one of "
                               + ", ".join(repr(law) for law in TENDON_DISK_FORCES)
                               + f", got {self.tendon_disk_force!r}")
        object.__setattr__(self, "loads", tuple(self.loads))
        if self.friction is not None and not isinstance(self.friction, Friction):
            raise ProblemError("friction", f"must be a Friction or None, got {type(self.friction).__name__}")
        if (self.friction is not None and self.robot.tendon_count and self.tendon_model == "continuous"
                and self.friction.tendon_friction_coefficient > 0):
            raise ProblemError("friction.tendon_coefficient", "friction along tendons is modelled in the per-disk "
                               "tendon model only: set [model] tendons = 'per_disk', or tendon_coefficient = 0")
        if (self.friction is not None and self.robot.tendon_count and self.tendon_model == "per_disk"
                and self.tendon_disk_force == "disk_plane" and self.friction.tendon_friction_coefficient > 0):
            raise ProblemError("model.tendon_disk_force", "'disk_plane' drops the axial pull that tendon friction "
                               "holds: use 'resultant' with friction along tendons, or tendon_coefficient = 0")
        radius = None if self.friction is None else self.friction.spring_anchor_radius
        if radius is not None:
            rim = min(module.disk_radius for module in self.robot.modules)
            if radius > rim:
                raise ProblemError("friction.spring_anchor_radius",
                                   f"must lie on the disks, within their radius {rim} m, got {radius} m")

    def _check_tendon_actuation(self) -> None:
        if self.tendon_model not in ("per_disk", "continuous"):
            raise ProblemError("model.tendons", f"must be 'per_disk' or 'continuous', got {self.tendon_model!r}")
        if self.tendon_control not in ("tension", "displacement"):
            raise ProblemError("actuation", f"tendon control must be 'tension' or 'displacement', "
                               f"got {self.tendon_control!r}")
        key = "tendon_tensions" if self.tendon_control == "tension" else "tendon_retractions"
        count = self.robot.tendon_count
        values = np.asarray(self.tendon_actuation, dtype=float).reshape(-1)
        if values.size == 0:
            values = np.zeros(count)
        if values.shape != (count,):
            raise ProblemError(f"actuation.{key}", f"needs {count} values (one per tendon), got {values.size}")
        if not np.all(np.isfinite(values)):
            raise ProblemError(f"actuation.{key}", "must contain finite numbers only")
        quantity = "tension" if self.tendon_control == "tension" else "retraction"
        for k, value in enumerate(values):
            check_range(quantity, float(value), f"actuation.{key}[{k}]")
        object.__setattr__(self, "tendon_actuation", values)

    def disk_wrenches(self) -> np.ndarray:
        """External force and moment on every disk, shape (6, disk_count) [N, N m]."""
        wrenches = np.zeros((6, self.robot.disk_count))
        for load in self.loads:
            wrenches[:3, load.disk] += load.force
            wrenches[3:, load.disk] += load.moment
        return wrenches

    def with_rod_lengths(self, rod_lengths: np.ndarray) -> "Problem":
        """The same problem with other rod lengths [m]."""
        return replace(self, rod_lengths=np.asarray(rod_lengths, dtype=float))

    def with_loads(self, loads: tuple[DiskLoad, ...]) -> "Problem":
        """The same problem with other disk loads."""
        return replace(self, loads=tuple(loads))

    @property
    def applied_tendon_actuation(self) -> np.ndarray:
        """The tendon actuation the statics see, shape (tendon_count,): tensions [N] at least zero
        (a tendon cannot push), or retractions [m]."""
        if self.tendon_control == "tension":
            return np.maximum(self.tendon_actuation, 0.0)
        return self.tendon_actuation.copy()

    def with_tendon_actuation(self, values: np.ndarray) -> "Problem":
        """The same problem with other tendon tensions [N] or retractions [m] (as its control says)."""
        return replace(self, tendon_actuation=np.asarray(values, dtype=float))

    def with_friction(self, friction: Friction | None) -> "Problem":
        """The same problem with other friction (None: frictionless)."""
        return replace(self, friction=friction)

    def ramped(self, fraction: float) -> "Problem":
        """The problem a `fraction` (0..1) of the way from the straight, unloaded robot.

        Rod lengths move linearly from the straight lengths, and gravity,
        every load and the tendon actuation are scaled by `fraction`: the path that continuation
        follows when a direct solve fails.
        """
        reference = self.robot.reference_rod_lengths()
        loads = tuple(replace(load, force=fraction * load.force, moment=fraction * load.moment) for load in self.loads)
        return replace(self, rod_lengths=reference + fraction * (self.rod_lengths - reference),
                       gravity=fraction * self.gravity, loads=loads,
                       tendon_actuation=fraction * self.tendon_actuation)

    def model_fields(self) -> dict[str, Any]:
        """What defines the equations a solver is built for, by name.

        The robot, the strain model, the discretisation, friction on or off,
        the tendon model and control and the sliding-crossing law: a solver built for this problem solves
        any problem with the same fields; actuation, loads, gravity and friction
        values are parameters of its equations. :meth:`same_model` compares
        these fields, and the build cache keys its entries by them: a new
        option that changes the equations belongs here.
        """
        return {"robot": self.robot, "strain_model": self.strain_model, "discretization": self.discretization,
                "friction": self.friction is not None, "tendon_model": self.tendon_model,
                "tendon_control": self.tendon_control, "sliding_crossing": self.sliding_crossing,
                "tendon_disk_force": self.tendon_disk_force}

    def same_model(self, other: "Problem", discretization: bool = True) -> bool:
        """Whether `other` has this problem's :meth:`model_fields`.

        A method that does not discretise (shooting) passes ``discretization=False``.
        """
        mine, theirs = self.model_fields(), other.model_fields()
        robot, other_robot = mine.pop("robot"), theirs.pop("robot")
        if not discretization:
            del mine["discretization"], theirs["discretization"]
        return (other_robot is robot or repr(other_robot) == repr(robot)) and mine == theirs

    def require_same_model(self, other: "Problem", discretization: bool = True) -> "Problem":
        """`other`, if a solver built for this problem can solve it; else a ProblemError saying why."""
        if (other.friction is None) != (self.friction is None):
            raise ProblemError("problem.friction", "this solver was built " + ("without" if self.friction is None
                               else "with") + " friction; build a new solver for it (a coefficient of 0 "
                               "turns friction off without a rebuild)")
        if not self.same_model(other, discretization):
            raise ProblemError("problem", "this solver was built for another model (" + ", ".join(
                self.model_fields()) + "); build a new solver for it")
        return other


def check_rod_lengths(robot: Robot, lengths: np.ndarray, only: int | None = None) -> None:
    """Reject rod lengths no deformed shape can reach.

    A rod crossing k modules at hole radius r changes length by at most
    ``pi * r * k`` when every module bends by half a turn (constant curvature);
    a length outside ``reference +- pi r k`` (or a non-positive one) cannot
    reach its end disk, or buckles every segment, and is rejected.

    Parameters
    ----------
    robot : Robot
        The robot.
    lengths : numpy.ndarray
        Rod lengths, shape (rod_count,) [m].
    only : int, optional
        Check only this rod (index in rod order).
    """
    reference = robot.reference_rod_lengths()
    index = -1
    for w, module in enumerate(robot.modules):
        for j in range(module.rods.count):
            index += 1
            if only is not None and index != only:
                continue
            value = float(lengths[index])
            radius = max(np.hypot(*module.rods.holes_base[:, j]), np.hypot(*module.rods.holes_end[:, j]))
            slack = math.pi * radius * (w + 1)
            where = f"actuation.rod_lengths[{index}] (module {w + 1}, rod {j + 1})"
            if not math.isfinite(value) or value <= 0.0:
                raise ProblemError(where, f"must be a positive length, got {value!r}")
            if value < reference[index] - slack:
                raise ProblemError(where, f"{value:.6g} m is too short to reach its end disk "
                                   f"(straight length {reference[index]:.6g} m, shortest reachable "
                                   f"{reference[index] - slack:.6g} m)")
            if value > reference[index] + slack:
                raise ProblemError(where, f"{value:.6g} m is longer than any shape can take up "
                                   f"(straight length {reference[index]:.6g} m, longest "
                                   f"{reference[index] + slack:.6g} m)")
