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


@pytest.mark.slow  # an entry written, damaged and rebuilt (about 10 s)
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


@pytest.mark.slow  # several entries of the single module written and read back (about 10 s)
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
    # the compiled residual alone, with the entry's Jacobian (the virtual machine's): the same solve
    residual_only = ForwardSolver(problem, SolverOptions(compiled="residual"))
    assert residual_only.compiled
    assert residual_only.residual_function().class_name() == compiled.residual_function().class_name()
    assert residual_only.residual_function().class_name() != vm.residual_function().class_name()
    assert residual_only.constraint_jacobian().class_name() == vm.constraint_jacobian().class_name()
    again = residual_only.solve(problem)
    assert again.iterations == expected.iterations
    assert np.abs(again.solution - expected.solution).max() <= 1e-12
    with pytest.raises(ValueError, match="compiled"):
        SolverOptions(compiled="jacobian")  # type: ignore[arg-type]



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


# ---------------------------------------------------------------------------- the optimiser's build
def _optimiser_module():
    """The bundled single module, coarse (2 disks, 2 elements per length): an optimiser builds in about a second."""
    return load_problem(PROBLEMS / "single_module.toml", ["modules[0].disks=2", "discretization.elements_per_length=2"])


def _ik(optimiser, problem):
    """A pose IK with 3 mm strokes towards a target the strokes let it reach: the tip of a forward
    solve at 1.5 and -1 mm from the straight lengths, so that the answer is known without the optimiser."""
    from rodbot.tasks.optimise import Limits, Objective
    from rodbot.tasks.targets import ActuationBounds, IKTarget

    reference = problem.robot.reference_rod_lengths()
    pose = optimiser.forward.solve(problem.with_rod_lengths(reference + 1e-3 * np.array([1.5, -1.0, 0.0])))
    assert pose.success
    # from the straight module (within the strokes)
    result = optimiser.solve(Objective(pose=1.0), Limits(ActuationBounds.stroke(problem, 0.003)),
                             problem=problem.with_rod_lengths(reference), target=IKTarget(pose.tip_position))
    return result, pose


@pytest.mark.slow  # an optimiser built, cached and read back (about 8 s); the forward entry's test stays default
def test_a_cached_optimiser_solves_exactly_like_a_fresh_one(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rodbot.tasks.optimise import OptimiserOptions, StaticsOptimiser

    problem = _optimiser_module()
    monkeypatch.setenv("RODBOT_NO_CACHE", "1")
    fresh = StaticsOptimiser(problem)
    assert not fresh.from_cache and _entries(cache) == []  # RODBOT_NO_CACHE stores nothing
    monkeypatch.delenv("RODBOT_NO_CACHE")
    stored = StaticsOptimiser(problem)
    assert not stored.from_cache and len(_entries(cache)) == 2  # the forward NLP's entry and the optimiser's
    cached = StaticsOptimiser(problem)
    assert cached.from_cache and cached.forward.from_cache and len(_entries(cache)) == 2
    (expected, pose), (result, _) = _ik(fresh, problem), _ik(cached, problem)
    assert expected.success and result.success, (expected.message, result.message)
    # the forward solve's tip is reached (independent of the optimiser)
    assert np.linalg.norm(expected.statics.tip_position - pose.tip_position) < 1e-9
    # the same Ipopt iterates: the same iterations, unknowns and multipliers, to the last bit
    assert result.iterations == expected.iterations
    assert np.array_equal(result.solution, expected.solution) and np.array_equal(result.multipliers,
                                                                                expected.multipliers)
    assert result.objective == expected.objective and result.active_limits == expected.active_limits
    # the Ipopt options are not part of the entry: other options load it and take effect
    capped = StaticsOptimiser(problem, options=OptimiserOptions(max_iterations=3))
    assert capped.from_cache
    stopped, _ = _ik(capped, problem)
    assert not stopped.success and stopped.iterations <= 3
    # other rows: another NLP, another entry
    assert not StaticsOptimiser(problem, tip_box=True).from_cache and len(_entries(cache)) == 3


@pytest.mark.slow  # six optimiser builds, 10 s; the default run has the tip box's miss above
def test_a_change_of_what_the_optimiser_promotes_misses_the_cache(cache: Path) -> None:
    from rodbot.tasks.forward import ForwardSolver as Forward
    from rodbot.tasks.optimise import LoadDirection, StaticsOptimiser

    problem = _optimiser_module()
    # a forward solver built without the cache: the optimiser does not use the cache either
    uncached = StaticsOptimiser(problem, forward=Forward(problem, SolverOptions(verify=False, cache=False)))
    assert not uncached.from_cache and _entries(cache) == []
    assert not StaticsOptimiser(problem).from_cache
    # tendons promoted on a robot without tendons: the same optimisation NLP
    assert StaticsOptimiser(problem, tendons=True).from_cache
    load = LoadDirection(problem.robot.disk_count - 1, np.array([1.0, 0.0, 0.0]))
    changed = [dict(tip_box=True), dict(rod_lengths=False, configuration=True), dict(rod_lengths=False, load=load)]
    for flags in changed:
        optimiser = StaticsOptimiser(problem, **flags)
        assert optimiser.forward.from_cache and not optimiser.from_cache, flags
    assert len(_entries(cache)) == 2 + len(changed)
    # another load direction is a parameter of the same NLP
    other = LoadDirection(problem.robot.disk_count - 1, np.array([0.0, 1.0, 0.0]))
    assert StaticsOptimiser(problem, rod_lengths=False, load=other).from_cache
    # another robot: both entries anew
    assert not StaticsOptimiser(load_problem(PROBLEMS / "single_module.toml", [
        "modules[0].disks=2", "discretization.elements_per_length=2", "modules[0].length=0.21"])).from_cache
    assert len(_entries(cache)) == 4 + len(changed)


def test_cached_material_rows_evaluate_like_freshly_derived_ones(cache: Path) -> None:
    from rodbot.formulation.optimisation import material_rows
    from rodbot.tasks.reduced_space import cached_material_rows

    problem = _module("materials.niti.allowable_strain=0.02")
    forward = ForwardSolver(problem)
    fresh = material_rows(forward.nlp)
    assert fresh is not None
    stored = cached_material_rows(forward)
    assert len(_entries(cache)) == 2  # the forward NLP's and the rows'
    cached = cached_material_rows(forward)
    assert len(_entries(cache)) == 2
    solved = forward.solve(problem)
    assert solved.success
    x, p = solved.solution, forward.parameter_values(problem)
    for rows in (stored, cached):
        assert rows is not None and np.array_equal(rows.rods, fresh.rods)
        assert np.array_equal(np.asarray(rows.function(x, p)), np.asarray(fresh.function(x, p)))
        assert np.array_equal(np.asarray(rows.arcs(x, p)), np.asarray(fresh.arcs(x, p)))
        for mine, theirs in zip(rows.jacobian(x, p), fresh.jacobian(x, p)):
            assert np.array_equal(np.asarray(mine), np.asarray(theirs))
    # the allowable stress is a constant of the rows: another allowable, other entries and other rows
    weaker = ForwardSolver(_module("materials.niti.allowable_strain=0.01"))
    rows = cached_material_rows(weaker)
    assert rows is not None and len(_entries(cache)) == 4
    assert not np.allclose(np.asarray(rows.function(x, p)), np.asarray(fresh.function(x, p)))
