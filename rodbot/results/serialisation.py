"""JSON and CSV forms of the result types, written once for all of them.

Every result type is a frozen dataclass of numpy arrays, numbers, strings,
enumerations and nested results. :class:`JsonResult` turns its fields into
JSON-ready values and back, guided by the fields' type annotations, so a new
result type gets ``to_dict``, ``from_dict``, ``write_json`` and ``read_json``
by inheriting it. JSON has no NaN: non-finite numbers are written as null and
read back as NaN.
"""

from __future__ import annotations

import csv
import json
import types
import typing
from dataclasses import fields
from enum import Enum
from pathlib import Path
from typing import Any, ClassVar, Sequence, TypeVar

import numpy as np

ResultType = TypeVar("ResultType", bound="JsonResult")


class JsonResult:
    """Base of the result dataclasses: their dict, JSON and file forms.

    Subclasses list fields that are not written (warm-start vectors) in
    ``json_exclude``; those fields need defaults.
    """

    json_exclude: ClassVar[tuple[str, ...]] = ()
    format_version: ClassVar[int | None] = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field (but ``json_exclude``); nested results become dicts."""
        out: dict[str, Any] = {}
        if self.format_version is not None:
            out["format_version"] = self.format_version
        for f in fields(self):  # type: ignore[arg-type]
            if f.name not in self.json_exclude:
                out[f.name] = _jsonable(getattr(self, f.name))
        return out

    @classmethod
    def from_dict(cls: type[ResultType], data: dict[str, Any]) -> ResultType:
        """Inverse of :meth:`to_dict` (excluded fields take their defaults)."""
        hints = typing.get_type_hints(cls)
        values = {f.name: _decode(hints[f.name], data[f.name])
                  for f in fields(cls) if f.name in data and f.name not in cls.json_exclude}  # type: ignore[arg-type]
        return cls(**values)

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text, numbers at full precision."""
        return json.dumps(self.to_dict(), indent=1)

    def write_json(self, path: str | Path) -> None:
        """Write :meth:`to_json` to `path`."""
        Path(path).write_text(self.to_json())

    @classmethod
    def read_json(cls: type[ResultType], path: str | Path) -> ResultType:
        """Read a result written by :meth:`write_json`."""
        return cls.from_dict(json.loads(Path(path).read_text()))


def write_csv(path: str | Path, header: Sequence[str], rows: Sequence[Sequence[float | int | str]]) -> None:
    """Write a table with one header line; floats at full precision (``repr``)."""
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for row in rows:
            writer.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])


def _jsonable(value: Any) -> Any:
    if isinstance(value, JsonResult):
        return value.to_dict()
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, np.ndarray):
        if np.issubdtype(value.dtype, np.floating) and not np.all(np.isfinite(value)):
            return [_jsonable(v) for v in value]  # element by element: non-finite entries become null
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    return value


def _decode(hint: Any, value: Any) -> Any:
    """`value` read from JSON as the annotated type `hint`."""
    origin, arguments = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in arguments:
            return None
        return _decode(next(a for a in arguments if a is not type(None)), value)
    if origin is tuple:
        item = arguments[0] if arguments else Any
        return tuple(_decode(item, v) for v in value)
    if hint is np.ndarray:
        return np.array(value, dtype=float)  # null entries come back as NaN
    if isinstance(hint, type) and issubclass(hint, JsonResult):
        return hint.from_dict(value)
    if isinstance(hint, type) and issubclass(hint, Enum):
        return hint(value)
    if hint is float:
        return float("nan") if value is None else float(value)
    if hint in (int, bool, str):
        return hint(value)
    return value
