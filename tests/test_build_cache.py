"""The on-disk build cache: a cached build solves exactly like a fresh one, and only the same model hits.

Every test here uses its own empty cache folder (RODBOT_CACHE_DIR set to tmp_path), so the
hits and misses are this test's own.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rodbot import Discretization, ForwardSolver, SolverOptions, load_problem
from rodbot.cli import main
from tests.factories import PROBLEMS, with_tip_wrench

SMALL = ["modules[0].disks=4", "discretization.elements_per_length=4"]


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("RODBOT_CACHE_DIR", str(folder))
    monkeypatch.delenv("RODBOT_NO_CACHE", raising=False)
    return folder


def _module(*overrides: str):
    """The bundled single module, small, bent by 2 mm of rod-length difference and a tip force."""
    problem = load_problem(PROBLEMS / "single_module.toml", [*SMALL, *overrides])
    return with_tip_wrench(problem.with_rod_lengths(problem.rod_lengths + 2e-3 * np.array([1.0, -1.0, 0.0])),
                           force=(0.3, 0.0, 0.0))


def _entries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.nlp")) if folder.exists() else []


def test_a_cached_build_solves_exactly_like_a_fresh_one(cache: Path) -> None:
    problem = _module()
    fresh = ForwardSolver(problem, SolverOptions(cache=False))
    assert not fresh.from_cache and _entries(cache) == []  # cache=False stores nothing
    stored = ForwardSolver(problem)
    assert not stored.from_cache and len(_entries(cache)) == 1
    cached = ForwardSolver(problem)
    assert cached.from_cache
    results = [solver.solve(problem) for solver in (fresh, stored, cached)]
    assert all(r.success for r in results)
    for result in results[1:]:
        assert np.abs(result.solution - results[0].solution).max() <= 1e-12
        assert np.abs(result.disk_positions - results[0].disk_positions).max() <= 1e-12 * problem.robot.length
    # a warm re-solve (chord Newton) and the parameter Jacobian of a cached build agree too
    heavier = with_tip_wrench(problem, force=(0.33, 0.0, 0.0))
    warm_fresh = fresh.solve(heavier, warm_start=results[0])
    warm_cached = cached.solve(heavier, warm_start=results[2])
    assert warm_fresh.success and warm_cached.success
    assert np.abs(warm_cached.solution - warm_fresh.solution).max() <= 1e-12
    params = fresh.parameter_values(problem)
    difference = fresh.nlp.parameter_jacobian(results[0].solution, params) - \
        cached.nlp.parameter_jacobian(results[0].solution, params)
    assert np.abs(np.asarray(difference)).max(initial=0.0) <= 1e-12
    # the cached NLP's symbols are shared: its equations depend on its own unknowns
    import casadi as ca

    assert ca.depends_on(cached.nlp.g, cached.nlp.x[:3])


@pytest.mark.slow  # three builds, 7.5 s; keeps the default run under its 5 minutes
def test_a_changed_discretisation_or_model_option_misses_the_cache(cache: Path) -> None:
    problem = _module()
    assert not ForwardSolver(problem).from_cache
    # actuation and loads are parameters of one NLP: the same build
    assert ForwardSolver(with_tip_wrench(problem, force=(0.0, 0.5, 0.0))).from_cache
    changed = [replace(problem, discretization=Discretization(problem.discretization.degree, 5)),
               replace(problem, discretization=Discretization(3, problem.discretization.elements_per_length)),
               replace(problem, strain_model="kirchhoff"),
               _module("modules[0].disks=5"),
               _module("modules[0].length=0.21")]
    for other in changed:
        assert not ForwardSolver(other).from_cache, other
    assert len(_entries(cache)) == 1 + len(changed)
    assert ForwardSolver(changed[0]).from_cache


def test_a_corrupt_cache_entry_is_rebuilt_with_a_warning(cache: Path) -> None:
    problem = _module()
    expected = ForwardSolver(problem, SolverOptions(cache=False)).solve(problem)
    ForwardSolver(problem)
    (entry,) = _entries(cache)
    intact = entry.read_bytes()
    flipped = bytearray(intact)
    flipped[len(intact) // 2] ^= 0x20  # one bit inside CasADi's serialised functions
    for damage in (b"not a pickle", intact[: len(intact) // 2], bytes(flipped)):
        entry.write_bytes(damage)
        with pytest.warns(RuntimeWarning, match="unreadable"):
            rebuilt = ForwardSolver(problem)
        assert not rebuilt.from_cache
        result = rebuilt.solve(problem)
        assert result.success and np.abs(result.solution - expected.solution).max() <= 1e-12
        assert ForwardSolver(problem).from_cache  # and stored again


def test_the_command_line_no_cache_flag_stores_nothing(cache: Path, tmp_path: Path) -> None:
    module = str(PROBLEMS / "single_module.toml")
    small = [arg for override in SMALL for arg in ("--set", override)]
    assert main(["solve", module, *small, "--no-stability", "--no-cache"]) == 0
    assert _entries(cache) == []
    assert main(["solve", module, *small, "--no-stability"]) == 0
    assert len(_entries(cache)) == 1


def test_the_least_recently_used_entries_go_beyond_the_size_limit(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # three robots of one structure (other lengths): entries of about one size
    first, second, third = (_module(f"modules[0].length={length}") for length in (0.24, 0.25, 0.26))
    ForwardSolver(first)
    ForwardSolver(second)
    sizes = [path.stat().st_size for path in _entries(cache)]
    # room for two and a half entries: storing a third removes the least recently used one
    monkeypatch.setenv("RODBOT_CACHE_MAX_MB", str(1.25 * sum(sizes) / 1e6))
    assert ForwardSolver(first).from_cache  # used again: now the second is the oldest
    ForwardSolver(third)
    remaining = _entries(cache)
    assert len(remaining) == 2
    assert ForwardSolver(first).from_cache and ForwardSolver(third).from_cache
    assert not ForwardSolver(second).from_cache


def test_an_entry_that_cannot_be_stored_warns_and_the_solve_goes_on(cache: Path) -> None:
    from rodbot.formulation.build_cache import save_entry

    with pytest.warns(RuntimeWarning, match="cannot be cached"):
        assert save_entry("unpicklable", {"callback": lambda: None}) is None
    assert not cache.exists()
    cache.write_text("a file where the cache folder should be")  # not writable as a folder, even by root
    problem = _module()
    with pytest.warns(RuntimeWarning, match="not writable"):
        solver = ForwardSolver(problem)
    assert not solver.from_cache and solver.solve(problem).success


def _tiny():
    """A cantilever of two elements under a tip force: its Jacobian compiles in about a second."""
    from tests.factories import cantilever

    return with_tip_wrench(cantilever(elements=2), force=(0.3, 0.0, 0.1))


needs_compiler = pytest.mark.skipif(__import__("rodbot.formulation.compiled", fromlist=["compiler"]).compiler() is None,
                                    reason="no C compiler")


@needs_compiler
def test_a_compiled_jacobian_solves_like_the_virtual_machine(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled Jacobian and residual beside a cache entry (their generated code cut into translation
    units of 300 lines) give the virtual machine's (the same instructions in C), so the solve, its
    iterations and the stability check come out alike; a damaged library is removed with a warning
    and the entry's own function is used."""
    from rodbot.formulation import compiled as module
    from rodbot.formulation.build_cache import cache_key
    from rodbot.formulation.compiled import compile_entry, library_path
    from rodbot.tasks.forward import model_key
    from rodbot.tasks.stability import stability

    problem = _tiny()
    vm = ForwardSolver(problem, SolverOptions(cache=False))
    ForwardSolver(problem)  # stores the entry
    key = cache_key(model_key(problem))
    expected = vm.solve(problem)
    # a damaged library (before any is loaded: a process keeps the library it opened at a path)
    cache.joinpath(f"{key}.so").write_bytes(b"not a shared library")
    with pytest.warns(RuntimeWarning, match="does not load"):
        fallback = ForwardSolver(problem, SolverOptions(compiled=True))
    assert not fallback.compiled and not library_path(key).exists()
    assert np.abs(fallback.solve(problem).solution - expected.solution).max() <= 1e-12

    monkeypatch.setattr(module, "PART_LINES", 300)
    import casadi as ca

    generator = ca.CodeGenerator("tiny.c", {"avoid_stack": True})
    generator.add(vm.constraint_jacobian())
    units = module.split_source(generator.dump(), "tiny")
    assert units is not None and len(units) >= 3  # the split path, not the whole file
    assert compile_entry(key) == library_path(key) and library_path(key).is_file()
    assert not ForwardSolver(problem).compiled  # not unless asked for
    compiled = ForwardSolver(problem, SolverOptions(compiled=True))
    assert compiled.from_cache and compiled.compiled
    result = compiled.solve(problem)
    assert expected.success and result.success and result.iterations == expected.iterations
    assert np.abs(result.solution - expected.solution).max() <= 1e-12
    x, params = expected.solution, vm.parameter_values(problem)
    pairs = [*zip(vm.constraint_jacobian()(x, params), compiled.constraint_jacobian()(x, params)),
             (vm.residual_function()(x, params), compiled.residual_function()(x, params))]
    for a, b in pairs:
        assert a.sparsity() == b.sparsity()
        assert np.abs(np.asarray(a.nonzeros()) - np.asarray(b.nonzeros())).max() <= 1e-14 * np.abs(a.nonzeros()).max()
    assert stability(compiled, result, problem).smallest_eigenvalue == pytest.approx(
        stability(vm, expected, problem).smallest_eigenvalue, rel=1e-10)



@needs_compiler
def test_the_background_compile_writes_the_library_once(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A solver asking for the compiled Jacobian starts one detached compile (a second start finds its
    lock), which leaves the library beside the entry; RODBOT_NO_COMPILE=1 (the test suite's) starts none."""
    import time

    from rodbot.formulation.build_cache import cache_key
    from rodbot.formulation.compiled import library_path, start_compiling
    from rodbot.tasks.forward import model_key

    problem = _tiny()
    key = cache_key(model_key(problem))
    ForwardSolver(problem, SolverOptions(compiled=True))  # stores the entry; compiles nothing here
    assert not start_compiling(key) and not library_path(key).exists()
    monkeypatch.setenv("RODBOT_NO_COMPILE", "0")
    assert not ForwardSolver(problem, SolverOptions(compiled=True)).compiled  # starts the compile
    assert not start_compiling(key)  # under way: its lock is held
    deadline = time.monotonic() + 120.0
    while not library_path(key).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert library_path(key).is_file()
    while (cache / f"{key}.so.lock").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not (cache / f"{key}.so.lock").exists()
    assert ForwardSolver(problem, SolverOptions(compiled=True)).compiled
    assert not start_compiling(key)  # done
