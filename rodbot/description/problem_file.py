"""TOML problem files (docs/problem-format.md) -> validated :class:`Problem` objects.

Every field is checked for its type, range and spelling; an error names the
field by its path in the file (``modules[2].rods.pitch_radius``) and says why.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Any, cast

import numpy as np

from rodbot.description.errors import ProblemError
from rodbot.description.files import read_text_file
from rodbot.description.ranges import RANGES, check_range, check_vector, safe_norm
from rodbot.description.problem import (DEFAULT_SLIDING_CROSSING, SLIDING_CROSSING_LAWS, STANDARD_GRAVITY, DiskLoad,
                                        Discretization, Friction, Problem, RopeDisks, SlidingCrossingLaw,
                                        SpringAnchors, StrainModel)
from rodbot.description.robot import (ActuationRods, Material, Module, Robot, RodSection, TendonControl,
                                      TENDON_DISK_FORCES, TendonDiskForce, TendonModel, Tendons, TwistCondition, holes_on_circle, no_tendons,
                                      paper_hole_angles)
from rodbot.description.configuration import configuration_to_rod_lengths

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_ACTUATION_MODES = ("rod_lengths", "length_changes", "configuration")
_TOP_LEVEL = {"name", "description", "materials", "backbone", "modules", "gravity", "loads", "actuation",
              "model", "discretization", "friction"}


# ---------------------------------------------------------------------------- small readers
def _numbers_only(value: Any) -> bool:
    """Whether `value` is a (nested) list whose leaves are all TOML integers or floats (no booleans, strings)."""
    if isinstance(value, list):
        return all(_numbers_only(item) for item in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)



class _Table:
    """A TOML table with its path, that hands out typed fields and rejects unknown keys."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise ProblemError(path, f"must be a table, got {type(data).__name__}")
        self.data, self.path = data, path
        self.used: set[str] = set()

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ProblemError(self.where(key), "is required")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., quantity: str | None = None) -> float:
        """A finite number, within ``RANGES[quantity]`` if `quantity` is given."""
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ProblemError(self.where(key), f"must be a number, got {value!r}")
        return float(value) if quantity is None else check_range(quantity, float(value), self.where(key))

    def positive(self, key: str, default: Any = ..., quantity: str | None = None) -> float:
        """A number > 0 (within ``RANGES[quantity]``; the key itself if `quantity` is None)."""
        value = self.number(key, default)
        if value <= 0:
            raise ProblemError(self.where(key), f"must be positive, got {value!r}")
        return check_range(quantity or key, value, self.where(key))

    def non_negative(self, key: str, default: Any = ..., quantity: str | None = None) -> float:
        """A number >= 0 (within ``RANGES[quantity]``; the key itself if `quantity` is None)."""
        value = self.number(key, default)
        if value < 0:
            raise ProblemError(self.where(key), f"must be zero or positive, got {value!r}")
        return check_range(quantity or key, value, self.where(key))

    def integer(self, key: str, default: Any = ..., minimum: int = 1) -> int:
        """An integer from `minimum` to ``RANGES[key].high``."""
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProblemError(self.where(key), f"must be an integer, got {value!r}")
        if value < minimum:
            raise ProblemError(self.where(key), f"must be at least {minimum}, got {value}")
        if value > RANGES[key].high:
            raise ProblemError(self.where(key), f"must be at most {RANGES[key].high:g}, got {value}")
        return value

    def string(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise ProblemError(self.where(key), f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise ProblemError(self.where(key), f"must be one of {', '.join(repr(c) for c in choices)}, "
                               f"got {value!r}")
        return value

    def boolean(self, key: str, default: Any = ...) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise ProblemError(self.where(key), f"must be true or false, got {value!r}")
        return value

    def array(self, key: str, shape: tuple[int | None, ...], default: Any = ...) -> np.ndarray:
        value = self.raw(key, default)
        try:
            if not _numbers_only(value):
                raise TypeError
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ProblemError(self.where(key), f"must be an array of numbers, got {value!r}") from None
        if array.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, array.shape)):
            wanted = " x ".join("n" if n is None else str(n) for n in shape)
            raise ProblemError(self.where(key), f"must be an array of shape {wanted}, got shape {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ProblemError(self.where(key), "must contain finite numbers only")
        return array

    def table(self, key: str, default: Any = ...) -> "_Table":
        return _Table(self.raw(key, default), self.where(key))

    def tables(self, key: str) -> list["_Table"]:
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise ProblemError(self.where(key), "must be an array of tables ([[...]])")
        return [_Table(item, f"{self.where(key)}[{i}]") for i, item in enumerate(value)]

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ProblemError(self.where(unknown[0]), "unknown field" + (
                f" (valid fields here: {', '.join(sorted(self.used))})" if self.used else ""))


# ---------------------------------------------------------------------------- sections
def _materials(table: _Table) -> dict[str, Material]:
    materials = {}
    for name in table.data:
        entry = table.table(name)
        youngs = entry.positive("youngs_modulus")
        density = entry.non_negative("density")
        if entry.has("shear_modulus") and entry.has("poisson_ratio"):
            raise ProblemError(entry.where("shear_modulus"), "give either shear_modulus or poisson_ratio, not both")
        # read outside the try: these errors already carry the full path
        shear = entry.positive("shear_modulus") if entry.has("shear_modulus") else None
        poisson = entry.number("poisson_ratio") if shear is None else 0.0
        stress, strain = (entry.positive(key) if entry.has(key) else None
                          for key in ("allowable_stress", "allowable_strain"))
        try:
            if shear is not None:
                material = Material(name, youngs, shear, density, stress, strain)
            else:
                material = Material.from_poisson_ratio(name, youngs, poisson, density, stress, strain)
        except ProblemError as error:
            raise error.within(entry.path) from None
        entry.finish()
        materials[name] = material
    if not materials:
        raise ProblemError("materials", "define at least one material")
    return materials


def _section(table: _Table, materials: dict[str, Material]) -> RodSection:
    name = table.string("material")
    if name not in materials:
        raise ProblemError(table.where("material"), f"unknown material {name!r}; defined: {', '.join(materials)}")
    return RodSection(table.positive("diameter"), materials[name])


def _hole_layout(table: _Table, w: int, module_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Base and end holes of module `w`: ``holes``, ``holes_base``/``holes_end`` or ``pitch_radius``/``angles``.

    Returns two arrays of shape (2, count) [m].
    """
    explicit = [k for k in ("holes", "holes_base", "holes_end") if table.has(k)]
    if explicit:
        if table.has("pitch_radius") or table.has("angles"):
            raise ProblemError(table.where(explicit[0]), "give hole positions or pitch_radius/angles, not both")
        if "holes" in explicit:
            if len(explicit) > 1:
                raise ProblemError(table.where("holes"), "give holes, or holes_base with holes_end, not both")
            base = end = table.array("holes", (None, 2)).T
        else:
            base = table.array("holes_base", (None, 2)).T
            end = table.array("holes_end", (None, 2)).T
            if base.shape != end.shape:
                raise ProblemError(table.where("holes_end"), f"has {end.shape[1]} holes, holes_base has "
                                   f"{base.shape[1]}")
        if table.has("count") and table.integer("count") != base.shape[1]:
            raise ProblemError(table.where("count"), f"is {table.data['count']} but {base.shape[1]} holes are given")
    else:
        count = table.integer("count", 3, minimum=0)
        radius = table.positive("pitch_radius")
        if table.has("angles"):
            angles = table.array("angles", (count,))
            for angle in angles:
                check_range("angle", float(angle), table.where("angles"))
        else:
            angles = paper_hole_angles(w, module_count, count)
        base = end = holes_on_circle(radius, angles)
    return base, end


def _rods(table: _Table, w: int, module_count: int, materials: dict[str, Material]) -> ActuationRods:
    if table.has("count") and table.integer("count", minimum=0) == 0:
        table.finish()
        return ActuationRods(None, np.zeros((2, 0)), np.zeros((2, 0)))
    section = _section(table, materials)
    twist = cast(TwistCondition, table.string("base_twist", "free", ("free", "clamped")))
    base, end = _hole_layout(table, w, module_count)
    table.finish()
    return ActuationRods(section, base, end, twist)


def _tendons(table: _Table, w: int, module_count: int, materials: dict[str, Material]) -> Tendons:
    """A module's ``[modules.tendons]`` table: count, section, hole layout, helical turn and end disks."""
    if table.has("count") and table.integer("count", minimum=0) == 0:
        table.finish()
        return no_tendons()
    section = _section(table, materials)
    base, end = _hole_layout(table, w, module_count)
    turn = table.number("helix_turn", 0.0, quantity="angle")
    ends = _end_disks(table, base.shape[1])
    table.finish()
    return Tendons(section, base, end, ends, turn)


def _end_disks(table: _Table, count: int) -> tuple[int | None, ...]:
    """``end_disk``: ``"module"`` (the default), one global disk index, or one per tendon (None: module end)."""
    value = table.raw("end_disk", "module")
    values = value if isinstance(value, list) else [value] * count
    if len(values) != count:
        raise ProblemError(table.where("end_disk"), f"needs one entry per tendon ({count}), got {len(values)}")
    ends: list[int | None] = []
    for item in values:
        if item == "module":
            ends.append(None)
        elif isinstance(item, int) and not isinstance(item, bool):
            ends.append(item)
        else:
            raise ProblemError(table.where("end_disk"), f"must be 'module' or a disk index, got {item!r}")
    return tuple(ends)


def _hole_key(rods: dict[str, Any]) -> str | None:
    """The key of a rods table that placed its holes (None for holes_base/holes_end, named as they are)."""
    for key in ("holes", "angles", "pitch_radius"):
        if key in rods:
            return key
    return None


def _in_layout(error: ProblemError, layouts: list[str | None]) -> ProblemError:
    """`error` with a hole field ``modules[w].rods.holes_base[j]`` named by the key the file used."""
    match = re.fullmatch(r"modules\[(\d+)\]\.rods\.holes_(?:base|end)\[(\d+)\]", error.field)
    if match is None:
        return error
    w, j = int(match.group(1)), int(match.group(2))
    key = layouts[w] if w < len(layouts) else None
    if key is None:
        return error
    return ProblemError(f"modules[{w}].rods.{key}" + (f"[{j}]" if key == "holes" else ""), error.reason)


def _robot(root: _Table, materials: dict[str, Material]) -> Robot:
    backbone = None
    if root.has("backbone"):
        table = root.table("backbone")
        backbone = _section(table, materials)
        table.finish()
    modules = []
    entries = root.tables("modules")
    if not entries:
        raise ProblemError("modules", "define at least one module ([[modules]])")
    layouts: list[str | None] = []
    for w, table in enumerate(entries):
        tendon_driven = table.has("tendons")
        rods = _rods(table.table("rods", {"count": 0} if tendon_driven else ...), w, len(entries), materials)
        layouts.append(_hole_key(table.data["rods"]) if table.has("rods") else None)
        tendons = (_tendons(table.table("tendons"), w, len(entries), materials) if tendon_driven
                   else no_tendons())
        has_backbone = table.boolean("backbone", backbone is not None)
        if has_backbone and backbone is None:
            raise ProblemError(table.where("backbone"), "is true but there is no [backbone] section")
        fields = (table.positive("length"), table.integer("disks"), table.non_negative("disk_mass", 0.0),
                  table.positive("disk_radius"))
        try:
            module = Module(*fields, rods, has_backbone, tendons)
        except ProblemError as error:
            raise _in_layout(error.within(table.path), layouts) from None
        table.finish()
        modules.append(module)
    try:
        return Robot(tuple(modules), backbone, str(root.data.get("name", "robot")))
    except ProblemError as error:
        raise _in_layout(error, layouts) from None


def _disk_index(table: _Table, robot: Robot) -> int:
    value = table.raw("disk")
    if value == "tip":
        return robot.disk_count - 1
    if isinstance(value, str) and value.startswith("end:"):
        try:
            module = int(value[4:])
        except ValueError:
            module = 0
        if not 1 <= module <= len(robot.modules):
            raise ProblemError(table.where("disk"), f"'end:<module>' needs a module number in "
                               f"1..{len(robot.modules)}, got {value!r}")
        return robot.end_disk(module - 1)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value < robot.disk_count:
        raise ProblemError(table.where("disk"), f"must be 'tip', 'end:<module>' or a disk index in "
                           f"1..{robot.disk_count - 1}, got {value!r}")
    return value


def _gravity(root: _Table) -> np.ndarray:
    if not root.has("gravity"):
        return np.zeros(3)
    table = root.table("gravity")
    vector = check_vector("gravity", table.array("vector", (3,)), table.where("vector"))
    table.finish()
    return vector


def _loads(root: _Table, robot: Robot, gravity: np.ndarray) -> tuple[DiskLoad, ...]:
    loads = []
    for table in root.tables("loads"):
        disk = _disk_index(table, robot)
        force = check_vector("force", table.array("force", (3,), [0.0, 0.0, 0.0]), table.where("force"))
        moment = check_vector("moment", table.array("moment", (3,), [0.0, 0.0, 0.0]), table.where("moment"))
        if table.has("mass"):
            mass = table.number("mass", quantity="mass")  # negative masses pull the other way (the paper's -150 g)
            if table.has("direction"):
                direction = table.array("direction", (3,))
            elif np.linalg.norm(gravity) > 0:
                direction = gravity
            else:
                raise ProblemError(table.where("mass"), "a weight needs a direction: give 'direction' or set "
                                   "[gravity] vector")
            if safe_norm(direction) == 0:
                raise ProblemError(table.where("direction"), "must not be the zero vector")
            unit = direction / np.abs(direction).max()
            force = check_vector("force", force + mass * STANDARD_GRAVITY * unit / np.linalg.norm(unit),
                                 table.where("mass"))
        table.finish()
        loads.append(DiskLoad(disk, force, moment))
    return tuple(loads)


def _actuation(root: _Table, robot: Robot) -> np.ndarray:
    if not root.has("actuation"):
        return robot.reference_rod_lengths()
    table = root.table("actuation")
    table.used.update({"tendon_tensions", "tendon_retractions"})  # read by _tendon_actuation
    given = [k for k in ("rod_lengths", "length_changes", "configuration") if table.has(k)]
    if len(given) > 1:
        raise ProblemError(table.where(given[1]), f"give only one of rod_lengths, length_changes, configuration "
                           f"(also got {given[0]})")
    count = robot.rod_count
    if not given:
        lengths = robot.reference_rod_lengths()
    elif given[0] == "rod_lengths":
        lengths = table.array("rod_lengths", (count,))
    elif given[0] == "length_changes":
        lengths = robot.reference_rod_lengths() + table.array("length_changes", (count,))
    else:
        configuration = table.array("configuration", (len(robot.modules), 2))
        beta = configuration[:, 0]
        if np.any(np.abs(beta) > np.pi):
            raise ProblemError(table.where("configuration"), "bending angles beta must lie in [-pi, pi]")
        for phi in configuration[:, 1]:
            check_range("angle", float(phi), table.where("configuration"))
        lengths = configuration_to_rod_lengths(robot, configuration)
    table.finish()
    return lengths


def _tendon_actuation(root: _Table, robot: Robot) -> tuple[TendonControl, np.ndarray]:
    """``actuation.tendon_tensions`` [N] or ``actuation.tendon_retractions`` [m] (default: zero tensions)."""
    table = root.table("actuation", {})
    given = [k for k in ("tendon_tensions", "tendon_retractions") if table.has(k)]
    if len(given) > 1:
        raise ProblemError(table.where(given[1]), "give tendon_tensions or tendon_retractions, not both")
    count = robot.tendon_count
    if given and count == 0:
        raise ProblemError(table.where(given[0]), "the robot has no tendons")
    if not given:
        return "tension", np.zeros(count)
    control: TendonControl = "tension" if given[0] == "tendon_tensions" else "displacement"
    return control, table.array(given[0], (count,))


def _friction(root: _Table, robot: Robot) -> Friction | None:
    """The [friction] table. A robot whose rods slide through disks must say whether they rub."""
    if not root.has("friction"):
        if robot.sliding_crossing_count > 0:
            raise ProblemError("friction", "is required for a robot whose rods slide through disks: give "
                               "[friction] coefficient = ... (the paper's is 1.5), or enabled = false")
        return None
    table = root.table("friction")
    enabled = table.boolean("enabled", True)
    if not enabled:
        # the other settings stay in the file for when it is switched back on (--set friction.enabled=false)
        table.used.update(table.data)
        return None
    if table.has("spring_tension") and (table.has("spring_stiffness") or table.has("spring_extension")):
        raise ProblemError(table.where("spring_tension"), "give either spring_tension or spring_stiffness "
                           "with spring_extension, not both")
    if table.has("spring_stiffness") or table.has("spring_extension"):
        tension = table.non_negative("spring_stiffness") * table.non_negative("spring_extension")
        check_range("spring_tension", tension, table.where("spring_stiffness"))
    else:
        tension = table.non_negative("spring_tension", 0.0)
    coefficient = table.non_negative("coefficient")
    wrap = table.number("rope_wrap_angle", Friction.rope_wrap_angle)
    rope_disks = cast(RopeDisks, table.string("rope_disks", Friction.rope_disks, ("intermediate", "all")))
    regularisation = table.positive("regularisation", Friction.regularisation)
    contact = table.boolean("contact_friction", Friction.contact_friction)
    tendon = table.non_negative("tendon_coefficient", quantity="coefficient") if table.has("tendon_coefficient") else None
    anchors = cast(SpringAnchors, table.string("spring_anchors", Friction.spring_anchors, ("folded", "anchored")))
    anchor_radius = table.positive("spring_anchor_radius") if table.has("spring_anchor_radius") else None
    anchor_angle = table.number("spring_anchor_angle", Friction.spring_anchor_angle)
    try:
        friction = Friction(coefficient, tension, wrap, rope_disks, regularisation, contact,
                            tendon_coefficient=tendon, spring_anchors=anchors, spring_anchor_radius=anchor_radius,
                            spring_anchor_angle=anchor_angle)
    except ProblemError as error:
        raise error.within("friction") from None
    table.finish()
    return friction


def problem_from_dict(data: dict[str, Any], source: str = "problem") -> Problem:
    """Build a :class:`Problem` from the parsed contents of a problem file.

    Raises
    ------
    ProblemError
        For any invalid field, with its path and the reason.
    """
    root = _Table(data, "")
    materials = _materials(root.table("materials"))
    robot = _robot(root, materials)
    gravity = _gravity(root)
    loads = _loads(root, robot, gravity)
    lengths = _actuation(root, robot)
    control, tendon_values = _tendon_actuation(root, robot)
    friction = _friction(root, robot)
    model = root.table("model", {})
    strain = cast(StrainModel, model.string("strain", "cosserat", ("cosserat", "kirchhoff")))
    tendon_model = cast(TendonModel, model.string("tendons", "per_disk", ("per_disk", "continuous")))
    sliding = cast(SlidingCrossingLaw, model.string("sliding_crossing", DEFAULT_SLIDING_CROSSING,
                                                    SLIDING_CROSSING_LAWS))
    disk_force = cast(TendonDiskForce, model.string("tendon_disk_force", "resultant", TENDON_DISK_FORCES))
    model.finish()
    disc = root.table("discretization", {})
    settings = (disc.integer("degree", Discretization.degree),
                disc.integer("elements_per_length", Discretization.elements_per_length),
                disc.integer("samples_per_element", Discretization.samples_per_element))
    try:
        discretization = Discretization(*settings)
    except ProblemError as error:
        raise error.within("discretization") from None
    disc.finish()
    root.string("name", "problem")
    root.string("description", "")
    unknown = sorted(set(data) - _TOP_LEVEL)
    if unknown:
        raise ProblemError(unknown[0], f"unknown section (valid: {', '.join(sorted(_TOP_LEVEL))})")
    return Problem(robot, lengths, gravity, loads, strain, discretization, str(data.get("name", source)), friction,
                   tendon_model, control, tendon_values, sliding, disk_force)


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b[2].c``-style `key` in nested `data`."""
    parts: list[str | int] = []
    for piece in key.split("."):
        while "[" in piece:
            head, _, rest = piece.partition("[")
            if head:
                parts.append(head)
            index, _, piece = rest.partition("]")
            if not index.isdigit():
                raise ProblemError(key, "index in brackets must be a number")
            if piece and not piece.startswith("["):
                raise ProblemError(key, "a dot must follow ']' before the next key")
            parts.append(int(index))
        if piece:
            parts.append(piece)
    node: Any = data
    for part, following in zip(parts[:-1], parts[1:]):
        try:
            if isinstance(part, int):
                node = node[part]
            else:
                node = node.setdefault(part, [] if isinstance(following, int) else {})
        except (IndexError, KeyError, TypeError, AttributeError):
            raise ProblemError(key, f"no such entry ({part!r})") from None
    try:
        node[parts[-1]] = value
    except (IndexError, TypeError):
        raise ProblemError(key, f"no such entry ({parts[-1]!r})") from None


def parse_override(text: str) -> tuple[str, Any]:
    """Parse a ``key=value`` override; the value is read as a TOML value."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ProblemError(text, "an override must look like key=value")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()  # bare words are strings
    return key.strip(), parsed


def load_problem(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Problem:
    """Read and validate a TOML problem file.

    Parameters
    ----------
    path : str or Path
        The file.
    overrides : list of str
        ``key=value`` settings applied before validation, for example
        ``actuation.configuration=[[0.5, 0], [0.5, 3.14]]`` or ``loads[0].mass=0.2``.

    Raises
    ------
    ProblemError
        If the file is not valid TOML or a field is invalid.
    """
    path = Path(path)
    text = read_text_file(path, "problem file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProblemError(str(path), f"is not valid TOML: {error}") from None
    for text in overrides:
        key, value = parse_override(text)
        mode = key.removeprefix("actuation.")
        if key.startswith("actuation.") and mode in _ACTUATION_MODES and isinstance(data.get("actuation"), dict):
            # setting one way of actuating replaces the file's other way
            for other in _ACTUATION_MODES:
                data["actuation"].pop(other, None)
        _set_dotted(data, key, value)
    return problem_from_dict(data, path.stem)
