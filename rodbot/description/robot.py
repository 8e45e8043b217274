"""Numeric description of a rod-driven continuum robot (no CasADi here).

Everything is SI: metres, kilograms, newtons, pascals, radians. The objects are
frozen and validated when constructed, so a :class:`Robot` that exists is a
robot that can be built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rodbot.description.errors import ProblemError
from rodbot.description.ranges import RANGES, check_range

TwistCondition = Literal["free", "clamped"]
# a rod is the backbone, or an actuation rod that slides through the disks it crosses
RodKind = Literal["backbone", "actuation"]
# how a tendon's tension reaches the backbone: point forces on the disks it passes through
# (straight tendon segments from hole to hole), or distributed along a path at its offset
TendonModel = Literal["per_disk", "continuous"]
# tendons actuated by given tensions, or by given retractions of their proximal ends
TendonControl = Literal["tension", "displacement"]
# per-disk model: what a disk takes of a passing tendon's pull, the resultant of its two segments or
# only its component in the disk's plane (the published benchmark suite's convention)
TendonDiskForce = Literal["resultant", "disk_plane"]
TENDON_DISK_FORCES: tuple[str, ...] = ("resultant", "disk_plane")


def _number(value: float, field_name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ProblemError(field_name, f"must be a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(number):
        raise ProblemError(field_name, f"must be a finite number, got {value!r}")
    return number


def _positive(value: float, field_name: str, quantity: str | None = None) -> float:
    """`value` as a float if it is > 0 (and within ``RANGES[quantity]``)."""
    number = _number(value, field_name)
    if number <= 0.0:
        raise ProblemError(field_name, f"must be a positive number, got {value!r}")
    return check_range(quantity, number, field_name) if quantity else number


def _non_negative(value: float, field_name: str, quantity: str | None = None) -> float:
    """`value` as a float if it is >= 0 (and within ``RANGES[quantity]``)."""
    number = _number(value, field_name)
    if number < 0.0:
        raise ProblemError(field_name, f"must be zero or positive, got {value!r}")
    return check_range(quantity, number, field_name) if quantity else number


def _count(value: int, field_name: str, quantity: str) -> int:
    """`value` if it is an integer within ``RANGES[quantity]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ProblemError(field_name, f"must be an integer, got {value!r}")
    bounds = RANGES[quantity]
    if not bounds.low <= value <= bounds.high:
        raise ProblemError(field_name, f"must be an integer in {bounds.describe()}, got {value!r}")
    return int(value)


def _check_fit(radius: float, diameter: float, disk_radius: float, field_name: str, where: str) -> None:
    """Reject a rod whose hole at `radius` [m] does not let it fit inside a disk of `disk_radius` [m]."""
    if radius + diameter / 2.0 > disk_radius * (1.0 + 1e-12):
        raise ProblemError(field_name, f"rod at radius {radius:.6g} m with diameter {diameter:.6g} m does not "
                           f"fit inside the disk of radius {disk_radius:.6g} m{where}")


@dataclass(frozen=True)
class Material:
    """A linear elastic, isotropic rod material.

    Parameters
    ----------
    name : str
        Label used in problem files.
    youngs_modulus : float
        Young's modulus E [Pa].
    shear_modulus : float
        Shear modulus G [Pa].
    density : float
        Mass density rho [kg/m^3].
    allowable_stress : float or None
        Largest normal stress (bending plus axial) the rods may carry [Pa]; None: no stress limit.
    allowable_strain : float or None
        Largest normal strain [-] (superelastic NiTi: a few percent); None: no strain limit.
        With both given, the smaller of ``allowable_stress`` and ``E * allowable_strain`` holds.
    """

    name: str
    youngs_modulus: float
    shear_modulus: float
    density: float
    allowable_stress: float | None = None
    allowable_strain: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "youngs_modulus", _positive(self.youngs_modulus, "youngs_modulus", "youngs_modulus"))
        object.__setattr__(self, "shear_modulus", _positive(self.shear_modulus, "shear_modulus", "shear_modulus"))
        object.__setattr__(self, "density", _non_negative(self.density, "density", "density"))
        for name in ("allowable_stress", "allowable_strain"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _positive(getattr(self, name), name, name))

    @property
    def allowable_normal_stress(self) -> float | None:
        """The normal stress limit [Pa] of ``allowable_stress`` and ``allowable_strain``; None if neither."""
        limits = [value for value in (self.allowable_stress,
                                      None if self.allowable_strain is None
                                      else self.youngs_modulus * self.allowable_strain) if value is not None]
        return min(limits) if limits else None

    @classmethod
    def from_poisson_ratio(cls, name: str, youngs_modulus: float, poisson_ratio: float,
                           density: float, allowable_stress: float | None = None,
                           allowable_strain: float | None = None) -> "Material":
        """Material from E and the Poisson ratio nu, with G = E / (2 (1 + nu)).

        Raises
        ------
        ProblemError
            If nu is outside (-1, 0.5].
        """
        nu = _number(poisson_ratio, "poisson_ratio")
        if not (-1.0 < nu <= 0.5):
            raise ProblemError("poisson_ratio",
                               f"must lie in (-1, 0.5] for an isotropic solid, got {nu!r}")
        youngs_modulus = _positive(youngs_modulus, "youngs_modulus", "youngs_modulus")
        shear_modulus = youngs_modulus / (2.0 * (1.0 + nu))
        bounds = RANGES["shear_modulus"]
        if shear_modulus > bounds.high:
            raise ProblemError("poisson_ratio", f"{nu!r} gives a shear modulus of {shear_modulus:g} Pa, above "
                               f"the accepted {bounds.describe()}")
        return cls(name, youngs_modulus, shear_modulus, density, allowable_stress, allowable_strain)


@dataclass(frozen=True)
class RodSection:
    """A solid circular rod cross-section of one material.

    Parameters
    ----------
    diameter : float
        Rod diameter [m].
    material : Material
        Rod material.
    """

    diameter: float
    material: Material

    def __post_init__(self) -> None:
        object.__setattr__(self, "diameter", _positive(self.diameter, "diameter", "diameter"))

    @property
    def area(self) -> float:
        """Cross-section area A [m^2]."""
        return math.pi * self.diameter**2 / 4.0

    @property
    def second_moment(self) -> float:
        """Second moment of area I [m^4]."""
        return math.pi * self.diameter**4 / 64.0

    @property
    def polar_moment(self) -> float:
        """Polar moment of area J = 2 I [m^4]."""
        return 2.0 * self.second_moment

    @property
    def bending_stiffness(self) -> np.ndarray:
        """Diagonal of K_bt = diag(EI, EI, GJ) [N m^2], shape (3,)."""
        e, g = self.material.youngs_modulus, self.material.shear_modulus
        return np.array([e * self.second_moment, e * self.second_moment, g * self.polar_moment])

    @property
    def shear_stiffness(self) -> np.ndarray:
        """Diagonal of K_se = diag(GA, GA, EA) [N], shape (3,)."""
        e, g = self.material.youngs_modulus, self.material.shear_modulus
        return np.array([g * self.area, g * self.area, e * self.area])

    @property
    def mass_per_length(self) -> float:
        """rho A [kg/m]."""
        return self.material.density * self.area


@dataclass(frozen=True)
class ActuationRods:
    """The actuation rods of one module.

    Each rod starts at its hole in the robot base (disk 0), slides through the
    holes of every disk up to the end disk of its module, and is clamped there.

    Parameters
    ----------
    section : RodSection or None
        Cross-section of every rod of the module (None only if there are no rods).
    holes_base : numpy.ndarray
        Hole positions in the base disk frame, shape (2, count) [m].
    holes_end : numpy.ndarray
        Hole positions in the module's end disk frame, shape (2, count) [m].
        Holes of the disks in between are interpolated linearly in the disk
        index, so equal base and end holes give straight, parallel rods.
    base_twist : {"free", "clamped"}
        ``"free"``: the rod may rotate about its axis at the base (the paper's
        torsion-free condition m_z = 0 with unknown twist angle gamma).
        ``"clamped"``: the rod is held in orientation at the base.
    """

    section: RodSection | None
    holes_base: np.ndarray
    holes_end: np.ndarray
    base_twist: TwistCondition = "free"

    def __post_init__(self) -> None:
        base, end = _hole_arrays(self.holes_base, self.holes_end, "")
        if self.base_twist not in ("free", "clamped"):
            raise ProblemError("base_twist", f"must be 'free' or 'clamped', got {self.base_twist!r}")
        if self.section is None and base.shape[1] > 0:
            raise ProblemError("section", "rods need a cross-section")
        object.__setattr__(self, "holes_base", base)
        object.__setattr__(self, "holes_end", end)

    @property
    def count(self) -> int:
        """Number of rods of the module."""
        return self.holes_base.shape[1]

    def hole(self, rod: int, fraction: float) -> np.ndarray:
        """Hole of `rod` at `fraction` in [0, 1] from base to end disk, shape (3,) [m]."""
        return _interpolated_hole(self.holes_base[:, rod], self.holes_end[:, rod], fraction, 0.0)


def _hole_arrays(holes_base: np.ndarray, holes_end: np.ndarray, prefix: str) -> tuple[np.ndarray, np.ndarray]:
    """Base and end holes as float arrays of one shape (2, count), finite, count in range; fields under `prefix`."""
    base = np.asarray(holes_base, dtype=float)
    end = np.asarray(holes_end, dtype=float)
    if base.ndim != 2 or base.shape[0] != 2 or base.shape != end.shape:
        raise ProblemError(f"{prefix}holes", f"base and end holes must both have shape (2, count), "
                           f"got {base.shape} and {end.shape}")
    if not (np.all(np.isfinite(base)) and np.all(np.isfinite(end))):
        raise ProblemError(f"{prefix}holes", "must contain finite numbers only")
    _count(base.shape[1], f"{prefix}count", "count")
    return base, end


def _interpolated_hole(base: np.ndarray, end: np.ndarray, fraction: float, turn: float) -> np.ndarray:
    """The hole `fraction` of the way from `base` to `end` (2,), turned by ``fraction * turn`` [rad]; shape (3,)."""
    xy = (1.0 - fraction) * base + fraction * end
    c, s = math.cos(fraction * turn), math.sin(fraction * turn)
    return np.array([c * xy[0] - s * xy[1], s * xy[0] + c * xy[1], 0.0])


@dataclass(frozen=True)
class Tendons:
    """The tendons of one module.

    Each tendon starts at its hole in the robot base (disk 0), runs through
    the holes of every disk up to its end disk and is fixed there. A tendon
    only pulls: its tension is zero or positive.

    Parameters
    ----------
    section : RodSection or None
        Cross-section and material of every tendon of the module (its axial
        stiffness E A enters displacement control; None only without tendons).
    holes_base : numpy.ndarray
        Hole positions in the base disk frame, shape (2, count) [m].
    holes_end : numpy.ndarray
        Hole positions in the tendon's end disk frame, shape (2, count) [m].
        Holes of the disks in between are interpolated linearly in the disk
        index and then turned about the disk normal by ``fraction * helix_turn``
        (fraction 0 at the base, 1 at the tendon's end disk).
    end_disks : tuple of int
        Global index of the disk each tendon ends at, shape (count,); the
        module fills in its end disk for None.
    helix_turn : float
        Angle by which the holes turn about the disk normal from the base to
        the end disk [rad]; nonzero gives helical routing.
    """

    section: RodSection | None
    holes_base: np.ndarray
    holes_end: np.ndarray
    end_disks: tuple[int | None, ...] = ()
    helix_turn: float = 0.0

    def __post_init__(self) -> None:
        base, end = _hole_arrays(self.holes_base, self.holes_end, "tendons.")
        if self.section is None and base.shape[1] > 0:
            raise ProblemError("tendons.section", "tendons need a cross-section (material and diameter)")
        ends = tuple(self.end_disks) if self.end_disks else (None,) * base.shape[1]
        if len(ends) != base.shape[1]:
            raise ProblemError("tendons.end_disk", f"needs one end disk per tendon ({base.shape[1]}), got {len(ends)}")
        object.__setattr__(self, "end_disks", ends)
        object.__setattr__(self, "helix_turn", check_range("angle", _number(self.helix_turn, "tendons.helix_turn"),
                                                           "tendons.helix_turn"))
        object.__setattr__(self, "holes_base", base)
        object.__setattr__(self, "holes_end", end)

    @property
    def count(self) -> int:
        """Number of tendons of the module."""
        return self.holes_base.shape[1]

    def hole(self, tendon: int, fraction: float) -> np.ndarray:
        """Hole of `tendon` at `fraction` in [0, 1] from the base to its end disk, shape (3,) [m]."""
        return _interpolated_hole(self.holes_base[:, tendon], self.holes_end[:, tendon], fraction, self.helix_turn)


def no_tendons() -> Tendons:
    """The tendons of a module without any."""
    return Tendons(None, np.zeros((2, 0)), np.zeros((2, 0)))


@dataclass(frozen=True)
class Module:
    """One module: a length of backbone with equally spaced disks and its rods.

    Parameters
    ----------
    length : float
        Backbone arc length from the module's base disk to its end disk [m].
    disks : int
        Number of disks of the module, its end disk included and its base
        disk (the previous module's end disk, or the robot base) excluded.
    disk_mass : float
        Mass of each disk [kg]; the centre of mass is the disk centre.
    disk_radius : float
        Outer radius of the disks [m]; every hole must lie inside it.
    rods : ActuationRods
        The module's actuation rods.
    has_backbone : bool
        Whether the central backbone runs through this module. Without it the
        disks are held by the rods alone (a parallel continuum robot).
    tendons : Tendons
        The module's tendons (a module is driven by rods or by tendons, not both).
    """

    length: float
    disks: int
    disk_mass: float
    disk_radius: float
    rods: ActuationRods
    has_backbone: bool = True
    tendons: Tendons = field(default_factory=no_tendons)

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", _positive(self.length, "length", "length"))
        object.__setattr__(self, "disk_mass", _non_negative(self.disk_mass, "disk_mass", "disk_mass"))
        object.__setattr__(self, "disk_radius", _positive(self.disk_radius, "disk_radius", "disk_radius"))
        object.__setattr__(self, "disks", _count(self.disks, "disks", "disks"))
        for name, holes in (("holes_base", self.rods.holes_base), ("holes_end", self.rods.holes_end)):
            for j, radius in enumerate(np.hypot(holes[0], holes[1])):
                assert self.rods.section is not None
                _check_fit(radius, self.rods.section.diameter, self.disk_radius, f"rods.{name}[{j}]", "")
        if self.tendons.count and self.rods.count:
            raise ProblemError("tendons", "a module is driven by rods or by tendons, not both")
        if self.tendons.count and not self.has_backbone:
            raise ProblemError("tendons", "a tendon-driven module needs a backbone")
        for name, holes in (("holes_base", self.tendons.holes_base), ("holes_end", self.tendons.holes_end)):
            for j, radius in enumerate(np.hypot(holes[0], holes[1])):
                assert self.tendons.section is not None
                _check_fit(radius, self.tendons.section.diameter, self.disk_radius, f"tendons.{name}[{j}]", "")


@dataclass(frozen=True)
class Robot:
    """A multi-module continuum robot driven by rods, tendons or both (in different modules).

    Parameters
    ----------
    modules : tuple of Module
        Modules from the base to the tip.
    backbone : RodSection or None
        Cross-section of the central backbone; None if no module has one.
    name : str
        Label.
    """

    modules: tuple[Module, ...]
    backbone: RodSection | None = None
    name: str = "robot"
    _disk_module: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.modules) == 0:
            raise ProblemError("modules", "a robot needs at least one module")
        if any(m.has_backbone for m in self.modules) and self.backbone is None:
            raise ProblemError("backbone", "a module has a backbone but no backbone section is given")
        owner = [0]
        for w, module in enumerate(self.modules):
            owner += [w] * module.disks
        object.__setattr__(self, "_disk_module", tuple(owner))
        self._check_held()
        self._check_diameters()
        self._check_tendons()
        self._check_disk(0, 0)
        for v in range(len(self.modules)):
            for disk in sorted({self.end_disk(v - 1) + 1 if v > 0 else 1, self.end_disk(v)}):
                self._check_disk(disk, v)

    # ------------------------------------------------------------------ validation
    def _check_held(self) -> None:
        """Every module's disks are held by the backbone or by a rod that reaches them."""
        for v, module in enumerate(self.modules):
            if not module.has_backbone and not any(m.rods.count for m in self.modules[v:]):
                raise ProblemError(f"modules[{v}]", "nothing holds its disks: it has no backbone and no actuation "
                                   "rod reaches it (give a [backbone] or rods)")

    def _check_diameters(self) -> None:
        """A rod is not thicker than it is long."""
        if self.backbone is not None:
            run = sum(m.length for m in self.modules if m.has_backbone)
            if run > 0 and self.backbone.diameter > run:
                raise ProblemError("backbone.diameter", f"{self.backbone.diameter:g} m is more than the backbone's "
                                   f"length ({run:g} m)")
        for w, module in enumerate(self.modules):
            reach = sum(m.length for m in self.modules[: w + 1])
            if module.rods.section is not None and module.rods.section.diameter > reach:
                raise ProblemError(f"modules[{w}].rods.diameter", f"{module.rods.section.diameter:g} m is more than "
                                   f"the rods' length ({reach:g} m)")

    def _check_tendons(self) -> None:
        """Tendons end within their module, run along a backbone, fit every disk and miss the backbone."""
        for w, module in enumerate(self.modules):
            tendons = module.tendons
            first = self.end_disk(w - 1) + 1 if w > 0 else 1
            for j, end in enumerate(tendons.end_disks):
                shared = len(set(tendons.end_disks)) == 1  # given once for the module's tendons
                where = f"modules[{w}].tendons.end_disk" + ("" if shared else f"[{j}]")
                if end is not None and (isinstance(end, bool) or not isinstance(end, (int, np.integer))
                                        or not first <= end <= self.end_disk(w)):
                    raise ProblemError(where, f"must be a disk of module {w + 1} ({first}..{self.end_disk(w)}) "
                                       f"or 'module', got {end!r}")
            if tendons.count and not all(m.has_backbone for m in self.modules[:w + 1]):
                raise ProblemError(f"modules[{w}].tendons", "tendons run from the base along the backbone: "
                                   "every module up to this one needs a backbone")
            if tendons.count == 0 or self.backbone is None:
                continue
            assert tendons.section is not None
            clearance = (self.backbone.diameter + tendons.section.diameter) / 2.0
            for j in range(tendons.count):
                end = self.tendon_end_disk(w, j)
                for v in range(w + 1):
                    # holes are linear in the disk index up to the helical turn, which keeps their radius;
                    # their radius is convex in the disk index, so the ends of each module are enough for
                    # the fit, and the closest approach to the centre is checked at every crossed disk
                    for disk in range(self.end_disk(v - 1) + 1 if v > 0 else 0, min(self.end_disk(v), end) + 1):
                        hole = tendons.hole(j, disk / end)[:2]
                        field_name = f"modules[{w}].tendons.holes[{j}]"
                        _check_fit(float(np.hypot(*hole)), tendons.section.diameter, self.modules[v].disk_radius,
                                   field_name, f" of disk {disk}")
                        if float(np.hypot(*hole)) < clearance * (1.0 - 1e-9):
                            raise ProblemError(field_name, f"tendon at radius {np.hypot(*hole):.6g} m overlaps the "
                                               f"backbone at disk {disk}: its centre must be at least "
                                               f"{clearance:.6g} m from the disk centre")

    def _check_disk(self, disk: int, v: int) -> None:
        """Rods crossing `disk` (of module `v`; the base counts as module 0) fit and do not overlap.

        Holes are linear in the disk index, so a hole's distance from the
        centre is largest at the first or last disk of a module, where this
        is called; the base holes and every module's end holes are checked.
        """
        module = self.modules[v]
        backbone = self.backbone.diameter / 2.0 if self.backbone is not None and module.has_backbone else 0.0
        if backbone > module.disk_radius:
            raise ProblemError("backbone.diameter", f"the backbone of diameter {2 * backbone:.6g} m is wider than "
                               f"the disks of modules[{v}] (radius {module.disk_radius:.6g} m)")
        where = " of the base" if disk == 0 else f" of modules[{v}] (disk {disk})"
        placed: list[tuple[str, str, np.ndarray, float]] = []  # field, rod name, hole, rod radius
        names = iter(self.rod_names())
        for w, owner in enumerate(self.modules):
            for j in range(owner.rods.count):
                name = next(names)
                if w < v or owner.rods.section is None:
                    continue
                end = self.end_disk(w)
                field_name = f"modules[{w}].rods.{'holes_base' if disk == 0 else 'holes_end'}[{j}]"
                hole = owner.rods.hole(j, disk / end)[:2]
                radius = owner.rods.section.diameter / 2.0
                distance = float(np.hypot(*hole))
                _check_fit(distance, 2 * radius, module.disk_radius, field_name, where)
                if backbone > 0 and distance < (radius + backbone) * (1.0 - 1e-9):
                    raise ProblemError(field_name, f"{name} at radius {distance:.6g} m overlaps the backbone "
                                       f"in the disk{where}: its centre must be at least "
                                       f"{radius + backbone:.6g} m from the disk centre")
                for _, other, other_hole, other_radius in placed:
                    gap = float(np.hypot(*(hole - other_hole)))
                    if gap < (radius + other_radius) * (1.0 - 1e-9):
                        raise ProblemError(field_name, f"{name} overlaps {other} in the disk{where}: their hole "
                                           f"centres are {gap:.6g} m apart, less than the sum of the rod radii "
                                           f"{radius + other_radius:.6g} m")
                placed.append((field_name, name, hole, radius))

    @property
    def length(self) -> float:
        """Total backbone length [m]."""
        return sum(m.length for m in self.modules)

    @property
    def disk_count(self) -> int:
        """Number of disks, the base (disk 0) included."""
        return 1 + sum(m.disks for m in self.modules)

    def module_of_disk(self, disk: int) -> int:
        """Index of the module a disk belongs to (the base counts as module 0)."""
        return self._disk_module[disk]

    def end_disk(self, module: int) -> int:
        """Global index of the end disk of `module`."""
        return sum(m.disks for m in self.modules[: module + 1])

    def disk_arc_lengths(self) -> np.ndarray:
        """Reference backbone arc length of every disk, shape (disk_count,) [m]."""
        s = [0.0]
        for module in self.modules:
            s += list(s[-1] + module.length * np.arange(1, module.disks + 1) / module.disks)
        return np.array(s)

    @property
    def rod_count(self) -> int:
        """Number of actuation rods."""
        return sum(m.rods.count for m in self.modules)

    def rod_names(self) -> list[str]:
        """Name of every actuation rod in rod order: ``rod_<module>_<j>``, both counted from 1."""
        return [f"rod_{w + 1}_{j + 1}" for w, m in enumerate(self.modules) for j in range(m.rods.count)]

    def rod_modules(self) -> list[int]:
        """Module index of every actuation rod, in rod order."""
        return [w for w, m in enumerate(self.modules) for _ in range(m.rods.count)]

    @property
    def tendon_count(self) -> int:
        """Number of tendons."""
        return sum(m.tendons.count for m in self.modules)

    def tendon_names(self) -> list[str]:
        """Name of every tendon in tendon order: ``tendon_<module>_<j>``, both counted from 1."""
        return [f"tendon_{w + 1}_{j + 1}" for w, m in enumerate(self.modules) for j in range(m.tendons.count)]

    def tendon_end_disk(self, module: int, tendon: int) -> int:
        """Global index of the disk where tendon `tendon` of `module` ends."""
        end = self.modules[module].tendons.end_disks[tendon]
        return self.end_disk(module) if end is None else int(end)

    def is_end_disk(self, disk: int) -> bool:
        """Whether `disk` is the end disk of a module (the base is not)."""
        return any(disk == self.end_disk(w) for w in range(len(self.modules)))

    @property
    def sliding_crossing_count(self) -> int:
        """Number of places where an actuation rod slides through a disk (base holes excluded)."""
        return sum(m.rods.count * (self.end_disk(w) - 1) for w, m in enumerate(self.modules))

    def reference_rod_lengths(self) -> np.ndarray:
        """Rod lengths of the straight, unloaded robot (base to end disk), shape (rod_count,) [m]."""
        s = self.disk_arc_lengths()
        return np.array([s[self.end_disk(w)] for w in self.rod_modules()])


def paper_hole_angles(module: int, module_count: int, rod_count: int = 3) -> np.ndarray:
    """Hole angles of the paper's Eq. 4, generalised to `rod_count` rods [rad].

    ``phi_wej = (2 pi / n) ((w - 1) / W + j - 1)`` with w, j counted from 1;
    here `module` counts from 0.
    """
    j = np.arange(rod_count)
    return 2.0 * np.pi / rod_count * (module / module_count + j)


def holes_on_circle(pitch_radius: float, angles: np.ndarray) -> np.ndarray:
    """Hole positions at `angles` on a circle of radius `pitch_radius`, shape (2, n) [m].

    This is the paper's Eq. 5 scaled by the pitch radius (the paper prints a unit vector).
    """
    angles = np.asarray(angles, dtype=float)
    return pitch_radius * np.vstack([np.cos(angles), np.sin(angles)])
