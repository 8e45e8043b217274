"""On-disk cache of built statics NLPs: a build is paid once per robot and discretisation.

Building the NLP of the paper's robot takes seconds, most of them CasADi deriving
the constraint Jacobian. A cache entry holds what a solver needs to start at once:
the :class:`~rodbot.formulation.statics_nlp.StaticsNLP` (its registries, blocks,
symbolic expressions and small functions), the residual function and the Jacobian
function: every CasADi object serialised into one CasADi stream (so that expressions
keep sharing their symbols), read straight from the file, then a pickle of the rest.
The Jacobian comes last in the stream and is read on first use only
(:class:`DeferredFunction`): a process that evaluates its compiled library
(:mod:`rodbot.formulation.compiled`) never deserialises it.

:class:`~rodbot.tasks.optimise.StaticsOptimiser` keeps its build here too, one entry per
optimisation NLP: the :class:`~rodbot.formulation.optimisation.OptimisationNLP` (without the
statics NLP, which is the forward entry's) and the objective's gradient, the constraint Jacobian
and the exact Hessian of the Lagrangian that Ipopt would otherwise derive (CasADi's
``nlp_grad_f``, ``nlp_jac_g`` and ``nlp_hess_l``, given back to ``nlpsol`` as ``grad_f``,
``jac_g`` and ``hess_lag``). Its key (:func:`rodbot.tasks.optimise.optimiser_key`) is the
statics NLP's with what the optimisation promotes and builds (rod lengths, a load, the
configuration, tendons, the compliance tangent, the tip box rows) and the source of the module
that derives the functions; not the Ipopt options, which go to the solver built from the entry.
On the paper's robot without friction such an entry is about 330 MB (the Hessian 70 % of it) and
loads in about 3.5 s, where the build takes 13 to 19 s; it is not compressed (zlib at level 1
makes it 43 MB, but inflating takes longer than reading the whole file from the page cache).

Entries are keyed by a hash of everything the equations depend on (the robot, the
strain model, the discretisation, friction on or off, the tendon model and control,
what is prebuilt) and of the code that writes them (the rodbot and CasADi versions
and the source of the description, model and formulation packages), so a change of
any of them misses the cache. The folder is ``$RODBOT_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME/rodbot`` or ``~/.cache/rodbot``. ``RODBOT_NO_CACHE=1`` (the command
line's ``--no-cache``) bypasses it: nothing is read or written. An entry that cannot
be read (a truncated or corrupt file: each carries a CRC-32 of its contents) is rebuilt
with a warning. The folder is kept within ``$RODBOT_CACHE_MAX_MB`` (default 2000 MB) by
removing the least recently used entries. Entries are pickles: like any cache of code, the
folder must be writable by its user only.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import io
import os
import pickle
import tempfile
import warnings
import zlib
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

CACHE_DIR_VARIABLE = "RODBOT_CACHE_DIR"
NO_CACHE_VARIABLE = "RODBOT_NO_CACHE"
# the folder's size limit [MB]; the least recently used entries go first (an entry of the
# paper's robot at 8 disks per module is about 70 MB, an optimiser's of its IK about 330 MB)
SIZE_LIMIT_VARIABLE = "RODBOT_CACHE_MAX_MB"
DEFAULT_SIZE_LIMIT_MB = 2000.0
# bumped when the layout of an entry changes
FORMAT = 3
# an entry file: CasADi's serialised objects (read by its FileDeserializer straight from the file,
# without copies of tens of MB in Python), then the pickle, then this trailer: MAGIC, the CRC-32
# of everything before the trailer, the pickle's length, the number of CasADi objects read with the
# entry and the number of deferred functions after them (DeferredFunction; hex); the checksum keeps a damaged file from reaching CasADi's deserialiser
MAGIC = b"rodbot build cache\n"
TRAILER = len(MAGIC) + 8 + 16 + 8 + 8 + 1
_CHUNK = 1 << 20
_CASADI_TYPES = (ca.SX, ca.MX, ca.DM, ca.Function, ca.Sparsity)
_PACKAGES = ("description", "model", "formulation")


def cache_enabled() -> bool:
    """Whether the cache is in use: not when ``RODBOT_NO_CACHE`` is set to anything but "" or "0"."""
    return os.environ.get(NO_CACHE_VARIABLE, "") in ("", "0")


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    explicit = os.environ.get(CACHE_DIR_VARIABLE)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rodbot"


def _canonical(value: Any) -> Any:
    """A structure of builtins that compares (and reprs) equal exactly when `value` does: floats in hex."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__qualname__,
                tuple((f.name, _canonical(getattr(value, f.name))) for f in dataclasses.fields(value)))
    if isinstance(value, np.ndarray):
        return ("ndarray", str(value.dtype), value.shape, hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest())
    if isinstance(value, enum.Enum):
        return ("enum", type(value).__qualname__, value.name)
    if isinstance(value, (bool, int, str, type(None))):
        return value
    if isinstance(value, (float, np.floating)):
        return float(value).hex()
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, tuple(_canonical(v) for v in value))
    if isinstance(value, dict):
        return ("dict", tuple(sorted((repr(_canonical(k)), _canonical(v)) for k, v in value.items())))
    raise TypeError(f"no canonical form for a {type(value).__name__} in a cache key")


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the rodbot and CasADi versions and the source files that define the equations."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        rodbot_version = version("rodbot")
    except PackageNotFoundError:  # pragma: no cover - run from a source tree without installing
        rodbot_version = "unknown"
    casadi_version = str(getattr(ca, "__version__", "unknown"))
    digest = hashlib.sha256(f"{FORMAT} {rodbot_version} {casadi_version}".encode())
    root = Path(__file__).resolve().parents[1]
    for package in _PACKAGES:
        for path in sorted((root / package).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_key(parts: dict[str, Any]) -> str:
    """The entry name of a build defined by `parts` (dataclasses, arrays, numbers, strings)."""
    text = repr(_canonical(parts)) + code_fingerprint()
    return hashlib.sha256(text.encode()).hexdigest()[:32]


class DeferredFunction:
    """A CasADi function of a cache entry that is deserialised on first use, not with the entry.

    For large functions a process may not need: the constraint Jacobian of a process
    that evaluates the compiled one instead (:mod:`rodbot.formulation.compiled`). An
    entry stores these functions last in its CasADi stream; loading the entry stops
    before them and keeps the stream open, and :meth:`function` reads on from there.
    Pickled otherwise (outside the cache) it travels as CasADi's serialised text.
    """

    def __init__(self, function: ca.Function | None = None, reader: Callable[[], ca.Function] | None = None) -> None:
        self._function = function
        self._reader = reader
        self._text: str | None = None

    def function(self) -> ca.Function:
        """The function (read at the first call after a load from the cache)."""
        if self._function is None:
            if self._reader is not None:
                self._function, self._reader = self._reader(), None
            else:
                assert self._text is not None
                self._function, self._text = ca.Function.deserialize(self._text), None
        return self._function

    def __getstate__(self) -> dict[str, str]:
        return {"text": self.function().serialize()}

    def __setstate__(self, state: dict[str, str]) -> None:
        self._function, self._reader, self._text = None, None, state["text"]


class _Rest:
    """The deferred objects at the end of an entry's CasADi stream, unpacked in order on demand."""

    def __init__(self, deserializer: Any, count: int) -> None:
        self._deserializer: Any = deserializer if count else None
        self._count = count
        self._objects: list[Any] = []

    def get(self, index: int) -> Any:
        while len(self._objects) <= index:
            self._objects.append(self._deserializer.unpack())
        if len(self._objects) == self._count:
            self._deserializer = None  # all read: the file is closed
        return self._objects[index]


def _dump(value: Any) -> tuple[bytes, list[Any], list[Any]]:
    """Pickle `value` with every CasADi object in it left out as a reference, and those objects in order,
    then the functions of its :class:`DeferredFunction` objects.

    The objects are then serialised into one CasADi stream, so that shared symbols stay shared.
    """
    objects: list[Any] = []
    deferred: list[Any] = []
    seen: dict[int, int] = {}
    seen_deferred: dict[int, int] = {}

    class _Pickler(pickle.Pickler):
        def persistent_id(self, obj: Any) -> int | tuple[str, int] | None:
            if isinstance(obj, DeferredFunction):  # one function behind several wrappers: stored once
                function = obj.function()
                if id(function) not in seen_deferred:
                    seen_deferred[id(function)] = len(deferred)
                    deferred.append(function)
                return ("deferred", seen_deferred[id(function)])
            if not isinstance(obj, _CASADI_TYPES):
                return None
            if id(obj) not in seen:
                seen[id(obj)] = len(objects)
                objects.append(obj)
            return seen[id(obj)]

    buffer = io.BytesIO()
    _Pickler(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump({"format": FORMAT, "entry": value})
    return buffer.getvalue(), objects, deferred


def _load(pickled: bytes, objects: list[Any], rest: _Rest) -> Any:
    """Inverse of :func:`_dump`: the deferred functions are read from `rest` on first use."""

    class _Unpickler(pickle.Unpickler):
        def persistent_load(self, pid: Any) -> Any:
            if isinstance(pid, tuple):
                index = pid[1]
                return DeferredFunction(reader=lambda: rest.get(index))
            return objects[pid]

    return _Unpickler(io.BytesIO(pickled)).load()


def _checksum(path: Path, length: int) -> int:
    """CRC-32 of the first `length` bytes of `path`, read in chunks."""
    crc, left = 0, length
    with path.open("rb") as handle:
        while left > 0:
            chunk = handle.read(min(_CHUNK, left))
            if not chunk:
                break
            crc, left = zlib.crc32(chunk, crc), left - len(chunk)
    return crc


def save_entry(key: str, entry: dict[str, Any]) -> Path | None:
    """Write an entry, atomically (a temporary file renamed).

    Returns the file written, or None if the cache is off, its folder is not writable or
    the entry does not pickle (a warning: the solve goes on without the cache).
    """
    if not cache_enabled():
        return None
    folder = cache_dir()
    try:
        pickled, objects, deferred = _dump(entry)
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=f".{key}.", delete=False) as handle:
            temporary = Path(handle.name)
        try:
            serializer = ca.FileSerializer(str(temporary))
            for obj in objects + deferred:
                serializer.pack(obj)
            del serializer  # closes the file
            with temporary.open("ab") as handle:
                handle.write(pickled)
            crc = _checksum(temporary, temporary.stat().st_size)
            with temporary.open("ab") as handle:
                handle.write(MAGIC + f"{crc:08x}{len(pickled):016x}{len(objects):08x}"
                             f"{len(deferred):08x}\n".encode())
            os.replace(temporary, folder / f"{key}.nlp")
        finally:
            temporary.unlink(missing_ok=True)
        _evict(folder, keep=folder / f"{key}.nlp")
    except OSError as error:
        warnings.warn(f"rodbot: the build cache in {folder} is not writable ({error}); continuing without it",
                      RuntimeWarning, stacklevel=3)
        return None
    except Exception as error:  # something in the build that does not pickle: solve on without the cache
        warnings.warn(f"rodbot: this build cannot be cached ({type(error).__name__}: {error}); continuing "
                      f"without the cache", RuntimeWarning, stacklevel=3)
        return None
    return folder / f"{key}.nlp"


def _evict(folder: Path, keep: Path) -> None:
    """Remove the least recently used entries until the folder is within its size limit (never `keep`)."""
    limit = float(os.environ.get(SIZE_LIMIT_VARIABLE) or DEFAULT_SIZE_LIMIT_MB) * 1e6
    for library in folder.glob("*.so"):  # a compile that finished after its entry was removed
        if not library.with_suffix(".nlp").exists():
            library.unlink(missing_ok=True)
    entries = sorted(folder.glob("*.nlp"), key=lambda path: path.stat().st_mtime)
    # an entry with its compiled Jacobian (rodbot.formulation.compiled), if it has one
    sizes = {path: sum(p.stat().st_size for p in (path, path.with_suffix(".so")) if p.is_file()) for path in entries}
    total = sum(sizes.values())
    for path in entries:
        if total <= limit:
            break
        if path != keep:
            total -= sizes[path]
            path.unlink(missing_ok=True)
            path.with_suffix(".so").unlink(missing_ok=True)


def load_entry(key: str) -> dict[str, Any] | None:
    """The entry `key`, or None if absent, off or unreadable (with a warning)."""
    if not cache_enabled():
        return None
    path = cache_dir() / f"{key}.nlp"
    if not path.is_file():
        return None
    try:
        size = path.stat().st_size
        with path.open("rb") as handle:
            handle.seek(max(size - TRAILER, 0))
            trailer = handle.read()
            if size < TRAILER or not trailer.startswith(MAGIC) or not trailer.endswith(b"\n"):
                raise ValueError("not an entry of this format (a damaged or truncated file)")
            fields = trailer[len(MAGIC):-1].decode("ascii")
            crc, length = int(fields[:8], 16), int(fields[8:24], 16)
            count, deferred = int(fields[24:32], 16), int(fields[32:], 16)
            body = size - TRAILER
            if not 0 < length <= body:
                raise ValueError("its lengths do not fit the file (a damaged file)")
            handle.seek(body - length)
            pickled = handle.read(length)
        if _checksum(path, body) != crc:
            raise ValueError("its checksum does not match (a damaged file)")
        deserializer = ca.FileDeserializer(str(path))
        objects = [deserializer.unpack() for _ in range(count)]
        # the deferred functions follow in the stream: read on first use, the file kept open until then
        payload = _load(pickled, objects, _Rest(deserializer, deferred))
        del deserializer
        if not isinstance(payload, dict) or payload.get("format") != FORMAT:
            raise ValueError(f"format {payload.get('format') if isinstance(payload, dict) else None!r}, "
                             f"expected {FORMAT}")
        entry = payload["entry"]
        if not isinstance(entry, dict):
            raise ValueError("not a cache entry")
        os.utime(path)  # recently used: the last to be evicted
        return entry
    except Exception as error:  # a corrupt entry of any kind is rebuilt, never a crash
        warnings.warn(f"rodbot: the cached build {path} is unreadable ({type(error).__name__}: {error}); "
                      f"rebuilding it", RuntimeWarning, stacklevel=3)
        for stale in (path, path.with_suffix(".so")):
            try:
                stale.unlink()
            except OSError:
                pass
        return None


def cached_build(key_parts: dict[str, Any], build: Callable[[], dict[str, Any]],
                 use_cache: bool = True) -> tuple[dict[str, Any], bool]:
    """The entry of `key_parts` from the cache, or built by `build()` and stored.

    Returns (entry, whether it came from the cache). With `use_cache` False, or
    the cache off, `build()` runs and nothing is stored.
    """
    if not use_cache or not cache_enabled():
        return build(), False
    key = cache_key(key_parts)
    loaded = load_entry(key)
    if loaded is not None:
        return loaded, True
    entry = build()
    save_entry(key, entry)
    return entry, False
