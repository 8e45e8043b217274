"""Compiled constraint Jacobians (and residuals) beside the build cache's entries, made in the background.

Loading a cache entry is mostly CasADi deserialising the constraint Jacobian
(a fully expanded graph of about 650 k instructions for the paper's robot,
about a microsecond each); the same function compiled to a shared library loads
in milliseconds. Compiling its generated C takes minutes (cut into translation
units of :data:`PART_LINES` lines, compiled side by side at ``-O1``: about 140 s of
CPU for the paper's robot), so it is never waited for: :func:`start_compiling` starts a
detached, low-priority process (:data:`WORKER` KEY: :func:`main`)
that writes ``<key>.so`` beside ``<key>.nlp`` when done, and
:func:`load_compiled` returns the library's Jacobian and residual (the second
largest function of an entry, 0.1 s to deserialise) when it is there, None
otherwise (the caller then deserialises the entry's own functions).

The compiled Jacobian gives the virtual machine's numbers to the last bit and
evaluates about 1.5 times faster (docs/benchmarks.md, *Compiled evaluation*);
:class:`~rodbot.tasks.forward.SolverOptions` ``compiled`` chooses it (on in the
command line's ``rodbot solve``, off by default in the API, whose timings then
do not depend on whether a compile has finished).

Nothing is compiled without a C compiler (``$CC``, else ``cc`` or ``gcc`` on
the PATH), with the cache off, or with ``RODBOT_NO_COMPILE=1``. A compile in
progress holds ``<key>.so.lock``; a lock older than :data:`STALE_LOCK` seconds
(a compile that died, or failed) is taken over, so a failing compiler is tried
again at most that often.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca

from rodbot.formulation.build_cache import cache_dir, cache_enabled, load_entry

NO_COMPILE_VARIABLE = "RODBOT_NO_COMPILE"
# a lock file older than this [s] belongs to a compile that died or failed
STALE_LOCK = 3600.0
FUNCTION_NAME = "nlp_jac_g"
RESIDUAL_NAME = "residual"
# the command of the background compile, followed by the entry's key (not ``-m``: the package imports
# this module, and runpy warns about running a module that is already imported)
WORKER = (sys.executable, "-c", "import sys; from rodbot.formulation.compiled import main; sys.exit(main(sys.argv[1]))")


def library_path(key: str) -> Path:
    """Where the compiled Jacobian of the cache entry `key` is (or will be) kept."""
    return cache_dir() / f"{key}.so"


def compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc`` or ``gcc`` on the PATH; None if there is none."""
    chosen = os.environ.get("CC")
    if chosen:
        return shutil.which(chosen)
    return shutil.which("cc") or shutil.which("gcc")


def compiling_enabled() -> bool:
    """Whether background compiles may start: the cache on, ``RODBOT_NO_COMPILE`` unset, a compiler found."""
    return (cache_enabled() and os.environ.get(NO_COMPILE_VARIABLE, "") in ("", "0")
            and compiler() is not None)


def load_compiled(key: str, variables: int, parameters: int) -> tuple[ca.Function, ca.Function] | None:
    """The compiled Jacobian (x, p) -> (g, dg/dx) and residual (x, p) -> g of entry `key`, or None if they
    are not there or do not load.

    A library that does not load, or whose functions' inputs and outputs are not of
    `variables` unknowns and `parameters` parameters, is removed, so that it is
    compiled again.
    """
    path = library_path(key)
    if not path.is_file():
        return None
    expected = {FUNCTION_NAME: [(variables, 1), (variables, variables)], RESIDUAL_NAME: [(variables, 1)]}
    try:
        functions = []
        for name, outputs in expected.items():
            function = ca.external(name, str(path))
            shapes = ([function.size_in(i) for i in range(function.n_in())],
                      [function.size_out(i) for i in range(function.n_out())])
            if shapes != ([(variables, 1), (parameters, 1)], outputs):
                raise ValueError(f"{name}: inputs and outputs of sizes {shapes}, not those of the entry's")
            functions.append(function)
        return functions[0], functions[1]
    except Exception as error:  # a damaged library: back to the virtual machine, compiled anew later
        warnings.warn(f"rodbot: the compiled Jacobian {path} does not load ({type(error).__name__}: {error}); "
                      f"using CasADi's virtual machine", RuntimeWarning, stacklevel=2)
        path.unlink(missing_ok=True)
        return None


def start_compiling(key: str) -> bool:
    """Start compiling the Jacobian of entry `key` in a detached process, unless it is done or under way.

    Returns whether a process was started. It runs at the lowest priority, outlives
    the caller and prints nothing.
    """
    if not compiling_enabled() or library_path(key).is_file() or not (cache_dir() / f"{key}.nlp").is_file():
        return False
    if not _take_lock(key):
        return False
    _remove_stale_folders()
    try:
        subprocess.Popen([*WORKER, key], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                         close_fds=True, env=os.environ.copy())
    except OSError:
        _lock_path(key).unlink(missing_ok=True)
        return False
    return True


def _remove_stale_folders() -> None:
    """Remove the working folders of compiles that died (older than :data:`STALE_LOCK`)."""
    for folder in cache_dir().glob("rodbot-compile-*"):
        try:
            if time.time() - folder.stat().st_mtime > STALE_LOCK:
                shutil.rmtree(folder, ignore_errors=True)
        except OSError:
            pass


def _lock_path(key: str) -> Path:
    return cache_dir() / f"{key}.so.lock"


def _take_lock(key: str) -> bool:
    """Create the lock of `key` (or take over a stale one); False if a compile holds it."""
    lock = _lock_path(key)
    try:
        if lock.is_file() and time.time() - lock.stat().st_mtime > STALE_LOCK:
            lock.unlink(missing_ok=True)
        descriptor = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except OSError:
        return False
    os.write(descriptor, f"{os.getpid()}\n".encode())
    os.close(descriptor)
    return True


# lines of generated code per translation unit: GCC's memory and time grow faster than linearly with
# the size of one function (one unit of the paper robot's 760 k lines needed more than 13 GB)
PART_LINES = 20000


def split_source(source: str, name: str) -> list[str] | None:
    """The generated C of one SX function (``avoid_stack``) as several translation units, or None.

    CasADi generates the function as one straight-line body of statements on a work
    vector ``w``; the body is cut into parts of :data:`PART_LINES` lines, each a
    function ``<name>_part<k>(arg, res, w)`` in a unit of its own with the file's
    helpers, and the original function calls them in turn (the last unit). None if
    the file does not have that shape (it is then compiled whole).
    """
    lines = source.splitlines()
    header = next((k for k, line in enumerate(lines) if line.startswith("static int casadi_f0(")), None)
    helpers = next((k for k, line in enumerate(lines) if line.startswith("/* Configuration this file")), None)
    if header is None or helpers is None or helpers > header or source.count("static int casadi_f") != 1:
        return None
    end = next((k for k in range(header + 1, len(lines)) if lines[k] == "  return 0;"), None)
    if end is None or not all(line.endswith(";") for line in lines[header + 1:end]):
        return None
    body = lines[header + 1:end]
    prologue = "\n".join(lines[:helpers])
    signature = "(const casadi_real** arg, casadi_real** res, casadi_real* w)"
    units, calls = [], []
    for k, start in enumerate(range(0, len(body), PART_LINES)):
        part = f"{name}_part{k}"
        # the helpers' symbols get a prefix of their own in every unit (CasADi's CASADI_CODEGEN_PREFIX)
        units.append(f"#define CASADI_CODEGEN_PREFIX\n#define CODEGEN_PREFIX {part}_\n{prologue}\n"
                     f"void {part}{signature} {{\n" + "\n".join(body[start:start + PART_LINES]) + "\n}\n")
        calls.append(f"  {part}(arg, res, w);")
    declarations = "\n".join(f"void {name}_part{k}{signature};" for k in range(len(calls)))
    units.append("\n".join([*lines[:header], declarations, lines[header], *calls, *lines[end:]]) + "\n")
    return units


# -O1 on units of 20000 lines: the paper robot's Jacobian in about 140 s of CPU, evaluating 1.5 times faster
# than CasADi's virtual machine (-O0: 110 s, 3 times slower); no contraction into fused multiply-adds, so
# that the library computes what the virtual machine does, to the last bit
FLAGS = ("-O1", "-ffp-contract=off")


def compile_functions(functions: list[ca.Function], target: Path, flags: tuple[str, ...] = FLAGS,
                      jobs: int | None = None) -> Path:
    """Generate C for `functions`, compile them into one shared library `target` (written atomically).

    The generated code of each is split into translation units (:func:`split_source`),
    compiled by `jobs` compilers at a time (default: the processors), then linked.

    Raises
    ------
    RuntimeError
        If there is no C compiler or it fails.
    """
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install cc)")
    jobs = jobs or os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="rodbot-compile-", dir=target.parent) as folder:
        sources = []
        for index, function in enumerate(functions):
            # a generator of its own per function: its name prefixes the file's internal symbols
            generator = ca.CodeGenerator(f"function{index}", {"avoid_stack": True})
            generator.add(function)
            code = generator.dump()
            del generator
            for k, unit in enumerate(split_source(code, f"rodbot_function{index}") or [code]):
                sources.append(Path(folder) / f"function{index}_unit{k}.c")
                sources[-1].write_text(unit)
            del code
        pending = list(sources)
        running: list[tuple[Path, subprocess.Popen]] = []
        while pending or running:
            while pending and len(running) < jobs:
                unit_path = pending.pop(0)
                running.append((unit_path, subprocess.Popen([cc, *flags, "-fPIC", "-c", str(unit_path), "-o",
                                                             str(unit_path.with_suffix(".o"))],
                                                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)))
            unit_path, process = running.pop(0)
            _, errors = process.communicate()
            if process.returncode != 0:
                for _, other in running:
                    other.kill()
                raise RuntimeError(f"{cc} failed on {unit_path.name} ({process.returncode}): "
                                   f"{errors.decode()[-2000:]}")
        library = Path(folder) / "functions.so"
        done = subprocess.run([cc, "-shared", *(str(s.with_suffix(".o")) for s in sources), "-o", str(library)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{cc} failed to link ({done.returncode}): {done.stderr[-2000:]}")
        os.replace(library, target)
    return target


def compile_entry(key: str) -> Path | None:
    """Compile the Jacobian and the residual of cache entry `key` into :func:`library_path` (None if the
    entry is absent)."""
    entry = load_entry(key)
    if entry is None:
        return None
    functions = [entry[name].function() if hasattr(entry[name], "function") else entry[name]
                 for name in ("jacobian", "residual")]
    del entry
    return compile_functions(functions, library_path(key))


def main(key: str) -> int:
    """The background compile of entry `key`: at the lowest priority, then the lock released (kept on
    failure, so that no new attempt starts before it is stale). Returns the exit status."""
    try:
        os.nice(19)
    except OSError:  # pragma: no cover - not permitted: compile at the normal priority
        pass
    try:
        compile_entry(key)
    except Exception:  # the lock stays: no new attempt before it is stale
        return 1
    _lock_path(key).unlink(missing_ok=True)
    return 0

