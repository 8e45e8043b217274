"""Benchmark of the forward statics solvers on the paper's robot: collocation against shooting.

For 4, 8 and 16 disks per module (gravity along +x, a 100 g tip weight, Conf1):
NLP size, build time, cold solve (constant-curvature guess) and warm re-solve
after a 10 g load change (medians of repeats), Ipopt iterations, and where the
time of a solve goes (CasADi function evaluations vs. Ipopt + MUMPS linear
algebra). The baseline, run in the same process, is the same NLP with Ipopt's
default settings (exact Hessian, automatic MUMPS ordering and scaling). Then the
side-by-side table: the shooting solver (the paper's method,
rodbot.tasks.shooting) on the same problems, cold and warm, against collocation.

    python scripts/bench_forward.py [--repeats 7] [--shooting-repeats 3] [--disks 4 8 16] [--no-baseline]
    python scripts/bench_forward.py --quick      # 4 disks, one repeat, no Ipopt-default baseline
    python scripts/bench_forward.py --no-shooting
    python scripts/bench_forward.py --ipopt-timing 8     # Ipopt's own timing split of one cold solve
    python scripts/bench_forward.py --breakdown 8        # where the time of each kind of solve goes
    python scripts/bench_forward.py --disks 8 --no-baseline --no-shooting --cold-newton --plain-steps   # Broyden steps or not
    python scripts/bench_forward.py --disks 8 --no-baseline --no-shooting --compiled-solves   # the compiled library's solves
    python scripts/bench_forward.py --compiled 4 -O0     # generated C against CasADi's virtual machine
    python scripts/bench_forward.py --condensed 8 --repeats 21   # condensed factorisation against SuperLU
    python scripts/bench_forward.py --steps 8 --repeats 21       # Broyden steps against plain chord steps
    python scripts/bench_forward.py --evaluation 8 --repeats 21  # the compiled library (both, residual) against the VM
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

# as rodbot's own import sets it, but before numpy's: one OpenBLAS thread (docs/benchmarks.md)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from rodbot import DiskLoad, ForwardSolver, SolverOptions, load_problem  # noqa: E402
from rodbot.tasks.shooting import ShootingSolver  # noqa: E402

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def _problems(disks: int, friction: bool = False):
    """The benchmark problem with `disks` per module, and the same with 10 g more at the tip.

    Frictionless unless asked: the shooting baseline has no friction law, and the
    friction rows (the file's friction) are reported separately.
    """
    overrides = [f"modules[0].disks={disks}", f"modules[1].disks={disks}"]
    problem = load_problem(PROBLEM, overrides + ([] if friction else ["friction.enabled=false"]))
    tip = problem.robot.disk_count - 1
    return problem, problem.with_loads((DiskLoad(tip, problem.loads[0].force * 1.1),))


def measure(disks: int, repeats: int, tuned: bool, friction: bool = False, cold_newton: bool | None = False,
            broyden: bool | None = None, compiled: bool = False) -> dict:
    """Build time, cold, warm1 and warm medians of one solver (`broyden` None: the options' default;
    `compiled`: SolverOptions(compiled=True), the compiled library if it is there)."""
    problem, heavier = _problems(disks, friction)
    steps = {} if broyden is None else {"broyden": broyden}
    solver = ForwardSolver(problem, SolverOptions(verify=False, tuned=tuned, continuation=False, warm_newton=tuned,
                                                  cold_newton=cold_newton, compiled=compiled, **steps))
    cold, cold_eval, warm_fresh, warm_stored = [], [], [], []
    for _ in range(repeats):
        result = solver.solve(problem)
        cold.append(result.solve_time)
        cold_eval.append(_evaluation_time(solver.last_stats))
        solver.discard_factorisation()
        warm_fresh.append(solver.solve(heavier, warm_start=result).solve_time)  # factorises once
        warmed = solver.solve(heavier, warm_start=result)  # reuses the stored factorisation
        warm_stored.append(warmed.solve_time)
    jacobian_nonzeros = int(solver.constraint_jacobian().sparsity_out(1).nnz())
    # which solver finished the warm solve: chord Newton alone, or Ipopt after it
    finished_by = "Ipopt" if "Ipopt" in warmed.message else "chord Newton"
    return {"disks": disks, "variables": solver.nlp.variable_count, "jac_nnz": jacobian_nonzeros,
            "build": solver.build_time, "cold": np.median(cold), "cold_it": result.iterations,
            "cold_eval": np.median(cold_eval), "warm_fresh": np.median(warm_fresh),
            "warm": np.median(warm_stored), "warm_it": warmed.iterations, "warm_status": finished_by,
            "success": result.success and warmed.success, "tip": result.tip_position,
            "compiled": solver.compiled}


def measure_path(disks: int, steps: int, friction: bool) -> dict:
    """Median time of quasi-static path steps: 10 g more at the tip per step, each from the previous (its history)."""
    problem, _ = _problems(disks, friction)
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    previous = solver.solve(problem)
    times, ok, force = [], previous.success, problem.loads[0].force
    tip = problem.robot.disk_count - 1
    for k in range(1, steps + 1):
        step = problem.with_loads((DiskLoad(tip, force * (1 + 0.1 * k)),))
        previous = solver.solve(step, warm_start=previous, history=previous)
        times.append(previous.solve_time)
        ok = ok and previous.success
    return {"path": float(np.median(times)), "path_max": float(np.max(times)), "success": ok}


def _friction_ratios(disks: int, frictionless: dict, friction: dict[str, dict], steps: int) -> None:
    """Friction against frictionless, side by side: cold, warm and path-step medians and their ratios.

    One line per friction row (`friction`: its name -> its measurement), each against the same
    frictionless row; the path steps (default options) are measured once.
    """
    paths = {name: measure_path(disks, steps, name == "friction") for name in ("frictionless", "friction")}
    warm = frictionless["warm_fresh"]
    for name, row in friction.items():
        print(f"{disks:>9} {name:>9} {1e3 * frictionless['cold']:>10.1f} {1e3 * row['cold']:>10.1f} "
              f"{row['cold'] / frictionless['cold']:>6.2f} {1e3 * warm:>10.1f} {1e3 * row['warm_fresh']:>10.1f} "
              f"{row['warm_fresh'] / warm:>6.2f} {1e3 * frictionless['warm']:>10.1f} {1e3 * row['warm']:>10.1f} "
              f"{row['warm'] / frictionless['warm']:>6.2f} {1e3 * paths['frictionless']['path']:>10.1f} "
              f"{1e3 * paths['friction']['path']:>10.1f} {paths['friction']['path'] / warm:>6.2f} "
              f"{'yes' if paths['friction']['success'] and paths['frictionless']['success'] else 'NO':>3}")


def measure_shooting(disks: int, repeats: int) -> dict:
    """Cold (constant-curvature guess, continuation fallback) and warm (10 g more) shooting solves."""
    problem, heavier = _problems(disks)
    solver = ShootingSolver(problem)
    cold, warm, ok = [], [], True
    for _ in range(repeats):
        result = solver.solve(problem)
        cold.append(result.solve_time)
        warmed = solver.solve(heavier, warm_start=result)
        warm.append(warmed.solve_time)
        ok = ok and result.success and warmed.success
    return {"unknowns": solver.unknown_count, "build": solver.build_time, "cold": np.median(cold),
            "cold_steps": result.continuation_steps, "warm": np.median(warm), "success": ok,
            "tip": result.tip_position}


def _side_by_side(collocation: dict, shooting: dict) -> None:
    """Print the comparison table (medians; ratio = shooting / collocation)."""
    header = (f"{'disks/mod':>9} {'col unknowns':>12} {'shoot unknowns':>14} {'col cold ms':>11} "
              f"{'shoot cold ms':>13} {'ratio':>7} {'col warm ms':>11} {'shoot warm ms':>13} {'ratio':>7} "
              f"{'tip diff m':>10} {'ok':>3}")
    print(header)
    print("-" * len(header))
    for disks, s in shooting.items():
        c = collocation[disks]
        ok = c["success"] and s["success"]
        print(f"{disks:>9} {c['variables']:>12} {s['unknowns']:>14} {1e3 * c['cold']:>11.1f} "
              f"{1e3 * s['cold']:>13.1f} {s['cold'] / c['cold']:>7.0f} {1e3 * c['warm_fresh']:>11.1f} "
              f"{1e3 * s['warm']:>13.1f} {s['warm'] / c['warm_fresh']:>7.0f} "
              f"{np.linalg.norm(s['tip'] - c['tip']):>10.1e} {'yes' if ok else 'NO':>3}")
    print("\ncollocation: tuned settings; its warm time is warm1 (a fresh factorisation), the fairer match for a "
          "shooting warm solve,\nwhich is Newton from the previous solution. shooting cold: damped Newton from the "
          "constant-curvature guess,\nthen continuation from the straight state (variant 'reset', docs/benchmarks.md).")


def _print_exponents(rows: dict[int, dict]) -> None:
    """Least-squares exponents b of time ~ disks^b and time ~ variables^b over the tuned rows."""
    disks = np.array(sorted(rows), dtype=float)
    variables = np.array([rows[d]["variables"] for d in sorted(rows)], dtype=float)
    print(f"\nfitted exponents over {', '.join(str(int(d)) for d in disks)} disks per module (tuned rows): "
          "time ~ disks^b (~ variables^b)")
    for key in ("build", "cold", "warm_fresh", "warm"):
        times = np.log([rows[d][key] for d in sorted(rows)])
        by_disks = np.polyfit(np.log(disks), times, 1)[0]
        by_variables = np.polyfit(np.log(variables), times, 1)[0] if np.ptp(variables) > 0 else float("nan")
        print(f"  {key:>10}: b = {by_disks:.2f} ({by_variables:.2f})")


def _evaluation_time(stats: dict) -> float:
    return sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_"))


# ---------------------------------------------------------------------------- the time breakdown
IPOPT_LINE = re.compile(r"^\s*(\w+(?: \w+)*?)\.*:\s+[\d.]+ \(sys:\s+[\d.]+ wall:\s+([\d.]+)\)")
PARTS = ("function evaluation", "Jacobian assembly", "symbolic analysis", "numeric factorisation",
         "back-substitution", "rest of Ipopt", "Python overhead")


def _with_captured_stdout(call: Callable[[], object]) -> tuple[object, str]:
    """Run `call` with the process's file descriptor 1 sent to a file (Ipopt prints from C)."""
    with tempfile.TemporaryFile(mode="w+") as capture:
        saved = os.dup(1)
        os.dup2(capture.fileno(), 1)
        try:
            value = call()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        capture.seek(0)
        return value, capture.read()


def _ipopt_timing(text: str) -> dict[str, float]:
    """Ipopt's timing statistics (wall seconds) by name, from its printed output."""
    return {m.group(1): float(m.group(2)) for m in map(IPOPT_LINE.match, text.splitlines()) if m}


def _ipopt_parts(solve_time: float, timing: dict[str, float]) -> dict[str, float]:
    """An Ipopt solve of `solve_time` seconds split into PARTS by Ipopt's wall-clock statistics.

    MUMPS's numeric factorisation has no timer of its own in Ipopt: it is the
    rest of the augmented-system solves after the analysis, the back-solves and the scaling.
    """
    evaluation = timing["Function Evaluations"]
    jacobian = timing["Equality constraint Jacobian"]
    symbolic = timing["LinearSystemSymbolicFactorization"]
    back = timing["LinearSystemBackSolve"]
    numeric = timing["StdAugSystemSolverMultiSolve"] - symbolic - back - timing["LinearSystemScaling"]
    # Ipopt's Jacobian evaluation includes CasADi writing the values into Ipopt's triplets
    return {"function evaluation": evaluation, "Jacobian assembly": 0.0, "symbolic analysis": symbolic,
            "numeric factorisation": numeric, "back-substitution": back,
            "rest of Ipopt": timing["OverallAlgorithm"] - timing["PDSystemSolverTotal"] - evaluation,
            "Python overhead": solve_time - timing["OverallAlgorithm"], "_jacobian": jacobian}


def _newton_parts(solve_time: float, seconds: dict[str, float]) -> dict[str, float]:
    """A chord Newton solve split into PARTS, SuperLU's factorisation whole as numeric (split later)."""
    factorisation = seconds.get("factorisation", 0.0)
    counted = sum(seconds.values())
    return {"function evaluation": seconds.get("residual", 0.0) + seconds.get("jacobian", 0.0),
            "Jacobian assembly": seconds.get("assembly", 0.0), "symbolic analysis": 0.0,
            "numeric factorisation": factorisation,
            "back-substitution": seconds.get("back_substitution", 0.0), "rest of Ipopt": 0.0,
            "Python overhead": solve_time - counted}


def _superlu_ordering_share(solver: ForwardSolver, result, repeats: int) -> tuple[float, float, float]:
    """SuperLU at a solution: (COLAMD + factorisation, factorisation with the ordering kept) [s], and the share
    of the first that is the ordering and symbolic analysis."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    jacobian = solver.constraint_jacobian()(result.solution, solver.parameter_values(solver.problem))[1]
    matrix = sp.csc_matrix(jacobian.sparse())
    ordered = spla.splu(matrix, permc_spec="COLAMD")
    permuted = matrix[:, np.argsort(ordered.perm_c)].tocsc()
    full, kept = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        spla.splu(matrix, permc_spec="COLAMD")
        full.append(time.perf_counter() - start)
        start = time.perf_counter()
        spla.splu(permuted, permc_spec="NATURAL")
        kept.append(time.perf_counter() - start)
    full_median, kept_median = float(np.median(full)), float(np.median(kept))
    return full_median, kept_median, max(0.0, 1 - kept_median / full_median)


def _timed_cold(solver: ForwardSolver, solve: Callable[[], object]) -> dict[str, float]:
    """A cold solve split by Ipopt's statistics, or by chord Newton's counters when chord Newton alone solved it."""
    solver.newton_timings.reset()
    result, text = _with_captured_stdout(solve)
    if "Ipopt" in result.message:
        return _ipopt_parts(result.solve_time, _ipopt_timing(text)) | {"total": result.solve_time,
                                                                       "iterations": result.iterations}
    return _newton_parts(result.solve_time, dict(solver.newton_timings.seconds)) | {
        "total": result.solve_time, "iterations": result.iterations}


def _timed_newton(solver: ForwardSolver, solve: Callable[[], object]) -> dict[str, float]:
    solver.newton_timings.reset()
    result = solve()
    if "Ipopt" in result.message:
        raise RuntimeError(f"a warm solve of the breakdown needed Ipopt: {result.message}")
    seconds = dict(solver.newton_timings.seconds)
    return _newton_parts(result.solve_time, seconds) | {"total": result.solve_time,
                                                               "iterations": result.iterations}


def breakdown(disks: int, repeats: int) -> None:
    """Print where the time of each kind of solve goes (medians of `repeats`)."""
    rows: dict[str, list[dict[str, float]]] = {}
    for friction in (False, True):
        problem, heavier = _problems(disks, friction)
        options = SolverOptions(verify=False, continuation=False, print_level=3,
                                ipopt={"print_timing_statistics": "yes"})
        solver = ForwardSolver(problem, options)
        label = " (friction)" if friction else ""
        for _ in range(repeats):
            cold, _ = _with_captured_stdout(lambda: solver.solve(problem))  # untimed: the warm solves start here
            rows.setdefault(f"cold{label}", []).append(_timed_cold(solver, lambda: solver.solve(problem)))
            solver.discard_factorisation()
            rows.setdefault(f"warm1{label}", []).append(
                _timed_newton(solver, lambda: solver.solve(heavier, warm_start=cold)))
            rows.setdefault(f"warm{label}", []).append(
                _timed_newton(solver, lambda: solver.solve(heavier, warm_start=cold)))
        if not friction:
            full, kept, share = _superlu_ordering_share(solver, cold, repeats)
    rows["IK (reduced space, warm)"] = _ik_rows(disks, repeats)
    # chord Newton keeps COLAMD's column order after its first factorisation, so its SuperLU calls (after
    # the untimed first solve) are numeric factorisations with no ordering: nothing to split off
    header = f"{'solve kind':>26} {'total ms':>9} {'it':>3} " + " ".join(f"{p:>12.12}" for p in PARTS)
    print(f"time breakdown, {disks} disks per module, medians of {repeats} (ms)\n")
    print(header)
    print("-" * len(header))
    for name, values in rows.items():
        median = {key: float(np.median([v[key] for v in values])) for key in values[0]}
        print(f"{name:>26} {1e3 * median['total']:>9.1f} {median['iterations']:>3.0f} "
              + " ".join(f"{1e3 * median[p]:>12.2f}" for p in PARTS))
    print(f"\nSuperLU at the solution: {1e3 * full:.1f} ms with COLAMD, {1e3 * kept:.1f} ms with that column "
          f"ordering kept (NATURAL on the permuted matrix, as chord Newton factorises after its first):\nkeeping "
          f"the ordering saves {100 * share:.0f} % of a factorisation.\n"
          "cold: chord Newton from the constant-curvature guess (the frictionless default), split by its counters "
          "as warm1;\nwith friction Ipopt, split by Ipopt's wall-clock timing statistics; its "
          "numeric\nfactorisation (MUMPS) is the augmented-system solve time less analysis, back-solves and "
          "scaling, and\nfunction evaluation includes CasADi filling Ipopt's Jacobian values. warm1 / warm: chord "
          "Newton after a\n10 g change with a fresh / the kept SuperLU factorisation (numeric only: the column "
          "order is kept). Python overhead: the rest of the "
          "solve's time\n(the guess, parameter packing, residual checks, the Ipopt call through CasADi; for IK "
          "also its\nsensitivity solves and least-squares steps).")


def _ik_rows(disks: int, repeats: int) -> list[dict[str, float]]:
    """Warm reduced-space IK along 1 mm target steps: the chord Newton parts, the rest as Python overhead."""
    from rodbot.tasks.inverse import IKTarget, InverseSolver

    problem = load_problem(PROBLEM, [f"modules[0].disks={disks}", f"modules[1].disks={disks}",
                                     "friction.enabled=false"])
    solver = InverseSolver(problem, method="reduced_space")
    start = solver.forward.solve(problem)
    previous = solver.solve(IKTarget(start.tip_position + np.array([1e-3, 0.0, 0.0])))
    rows = []
    for k in range(2, 2 + max(repeats, 5)):
        solver.forward.newton_timings.reset()
        previous = solver.solve(IKTarget(start.tip_position + np.array([1e-3 * k, 0.5e-3 * k, 0.0])),
                                warm_start=previous)
        seconds = dict(solver.forward.newton_timings.seconds)
        parts = _newton_parts(previous.solve_time, seconds)
        rows.append(parts | {"total": previous.solve_time, "iterations": previous.iterations})
    return rows


# ---------------------------------------------------------------------------- compiled evaluation
def compiled_evaluation(disks: int, flags: list[str], repeats: int) -> None:
    """Residual and Jacobian generated as C, compiled with the system compiler, against CasADi's VM."""
    import shutil
    import subprocess

    import casadi as ca

    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        print("no C compiler found: nothing to compare (rodbot evaluates with CasADi's virtual machine)")
        return
    problem, _ = _problems(disks)
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    result = solver.solve(problem)
    params = solver.parameter_values(problem)
    functions = {"residual": solver.residual_function(), "jacobian": solver.constraint_jacobian()}
    with tempfile.TemporaryDirectory() as folder:
        generator = ca.CodeGenerator("rodbot_statics.c")
        for function in functions.values():
            generator.add(function)
        start = time.perf_counter()
        generator.generate(folder + "/")
        generated = time.perf_counter() - start
        source = Path(folder) / "rodbot_statics.c"
        library = Path(folder) / "rodbot_statics.so"
        start = time.perf_counter()
        subprocess.run([compiler, *flags, "-fPIC", "-shared", str(source), "-o", str(library)], check=True)
        compiled = time.perf_counter() - start
        start = time.perf_counter()
        external = {name: ca.external(function.name(), str(library)) for name, function in functions.items()}
        loaded = time.perf_counter() - start
        print(f"{disks} disks per module; C source {source.stat().st_size / 1e6:.1f} MB generated in "
              f"{generated:.2f} s, compiled with {Path(compiler).name} {' '.join(flags)} in {compiled:.1f} s, "
              f"loaded in {1e3 * loaded:.1f} ms\n")
        print(f"{'function':>10} {'instructions':>12} {'VM ms':>8} {'compiled ms':>12} {'ratio':>6} {'max diff':>9}")
        for name, function in functions.items():
            times = {}
            for label, f in (("vm", function), ("compiled", external[name])):
                f(result.solution, params)
                samples = []
                for _ in range(max(repeats, 20)):
                    start = time.perf_counter()
                    f(result.solution, params)
                    samples.append(time.perf_counter() - start)
                times[label] = float(np.median(samples))
            difference = max(float(np.abs(np.asarray(a - b)).max(initial=0.0)) for a, b in
                             zip(function(result.solution, params) if name == "jacobian" else
                                 [function(result.solution, params)],
                                 external[name](result.solution, params) if name == "jacobian" else
                                 [external[name](result.solution, params)]))
            print(f"{name:>10} {function.n_instructions():>12} {1e3 * times['vm']:>8.2f} "
                  f"{1e3 * times['compiled']:>12.2f} {times['compiled'] / times['vm']:>6.2f} {difference:>9.1e}")


# ---------------------------------------------------------------------------- interleaved comparisons
# comparisons of SolverOptions side by side: option -> (what it times, variants: name -> options);
# the first variant is the reference of the ratios
COMPARISONS: dict[str, tuple[str, dict[str, dict]]] = {
    "condensed": ("chord Newton with the condensed factorisation against SuperLU of the whole Jacobian "
                  "(SolverOptions.condensed_lu)",
                  {"condensed": {"condensed_lu": True}, "SuperLU": {"condensed_lu": False}}),
    "steps": ("warm solves by Broyden steps against plain chord steps (SolverOptions.broyden)",
              {"Broyden": {"broyden": True}, "plain": {"broyden": False}}),
    "evaluation": ("solves with CasADi's virtual machine, the compiled library, and its residual alone "
                   "(SolverOptions.compiled False, True, 'residual')",
                   {"VM": {"compiled": False}, "compiled": {"compiled": True}, "residual": {"compiled": "residual"}}),
}


# warm solves with the kept factorisation timed back to back in each repeat (the "loop" column)
LOOP = 5


def interleaved_comparison(disks: int, repeats: int, variants: dict[str, dict]) -> None:
    """Chord Newton solves of solvers that differ in their options (`variants`: name -> SolverOptions
    fields), all in this process, their repeats interleaved; medians [ms] and ratios to the first."""
    problem, heavier = _problems(disks)
    solvers = {name: ForwardSolver(problem, SolverOptions(verify=False, **fields)) for name, fields in variants.items()}
    samples: dict[str, dict[str, list[float]]] = {name: {} for name in solvers}
    results: dict[str, list] = {}
    rhs = np.random.default_rng(0).normal(size=next(iter(solvers.values())).nlp.variable_count)
    for name, solver in solvers.items():  # untimed: first factorisations find the column orders
        start = solver.solve(problem)
        solver.solve(heavier, warm_start=start)
    for _ in range(repeats):
        for name, solver in solvers.items():
            times = samples[name]
            cold = solver.solve(problem)
            solver.discard_factorisation()
            fresh = solver.solve(heavier, warm_start=cold)
            kept = solver.solve(heavier, warm_start=cold)
            # a control loop: the same warm solve again and again, nothing else in between (caches warm)
            loop = float(np.median([solver.solve(heavier, warm_start=cold).solve_time for _ in range(LOOP)]))
            results[name] = [cold, fresh, kept]
            p = solver.parameter_values(heavier)
            start = time.perf_counter()
            lu = solver.factorise(kept.solution, p)
            factorised = time.perf_counter()
            lu.solve(rhs)
            solved = time.perf_counter()
            for key, value in (("cold", cold.solve_time), ("warm1", fresh.solve_time), ("warm", kept.solve_time),
                               ("loop", loop), ("factorise", factorised - start), ("solve", solved - factorised)):
                times.setdefault(key, []).append(value)
            for key, result in (("cold_it", cold), ("warm1_it", fresh), ("warm_it", kept)):
                times.setdefault(key, []).append(result.iterations)
            ok = all(r.success and "chord Newton" in r.message for r in (fresh, kept)) and cold.success
            times.setdefault("ok", []).append(float(ok))
    names = list(solvers)
    reference = names[0]
    length = max(float(rod.arc_length[-1]) for rod in results[reference][0].rods)
    difference = max(float(np.abs(ra.position - rb.position).max()) / length for name in names[1:]
                     for a, b in zip(results[name], results[reference]) for ra, rb in zip(a.rods, b.rods))
    solver = solvers[reference]
    factoriser = solver._newton._factoriser
    interior = solver.nlp.variable_count - getattr(factoriser, "boundary", solver.nlp.variable_count)
    print(f"{disks} disks per module: {solver.nlp.variable_count} unknowns, {interior} of them interior "
          f"(condensed), Schur complement {getattr(factoriser, 'boundary', 0)} x "
          f"{getattr(factoriser, 'boundary', 0)}; medians of {repeats} interleaved repeats; load average at the "
          f"start {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for name, fields in variants.items():
        if fields.get("compiled") and not solvers[name].compiled:
            print(f"{name}: the compiled library is not there yet (its compile started in the background), so this "
                  f"row measures the virtual machine")
    header = (f"\n{'options':>13} {'cold ms':>8} {'it':>3} {'warm1 ms':>9} {'it':>3} {'warm ms':>8} {'it':>3} "
              f"{'loop ms':>8} {'factorise ms':>13} {'solve ms':>9} {'ok':>3}")
    print(header)
    print("-" * (len(header) - 1))
    for name, times in samples.items():
        m = {key: float(np.median(values)) for key, values in times.items()}
        print(f"{name:>13} {1e3 * m['cold']:>8.1f} {m['cold_it']:>3.0f} {1e3 * m['warm1']:>9.1f} "
              f"{m['warm1_it']:>3.0f} {1e3 * m['warm']:>8.1f} {m['warm_it']:>3.0f} {1e3 * m['loop']:>8.2f} "
              f"{1e3 * m['factorise']:>13.2f} {1e3 * m['solve']:>9.3f} {'yes' if min(times['ok']) else 'NO':>3}")
    for name in names[1:]:
        ratio = {key: float(np.median(samples[name][key]) / np.median(samples[reference][key]))
                 for key in ("cold", "warm1", "warm", "loop", "factorise", "solve")}
        print(f"{'ratio':>13} {ratio['cold']:>8.2f} {'':>3} {ratio['warm1']:>9.2f} {'':>3} {ratio['warm']:>8.2f} "
              f"{'':>3} {ratio['loop']:>8.2f} {ratio['factorise']:>13.2f} {ratio['solve']:>9.2f}     "
              f"{name} / {reference}")
    print(f"\nlargest centreline difference against {reference} (cold, warm1, warm): {difference:.1e} of "
          f"the robot length.\ncold: chord Newton from the constant-curvature guess; warm1: after a 10 g load "
          f"change, factorising once;\nwarm: the same with the factorisation kept; loop: the median of {LOOP} such warm solves one after the other\n(a control loop, caches warm). factorise: ForwardSolver.factorise "
          f"at a solution (evaluating dg/dx,\nassembly, condensation, SuperLU; column orders kept); solve: one "
          f"back-substitution (one right-hand side).")


def stability_comparison(disks: int, repeats: int) -> None:
    """The stability check of the file's robot (with its friction, as `rodbot solve` runs it) through the
    condensed factorisation's block-by-block probe solves (the default), against the same factorisation
    solving every probe column whole, and against SuperLU of the whole Jacobian (the check's earlier
    path); all in this process, repeats interleaved; medians [ms]."""
    from rodbot.tasks import stability as module

    problem = load_problem(PROBLEM, [f"modules[0].disks={disks}", f"modules[1].disks={disks}"])
    condensed = ForwardSolver(problem, SolverOptions(verify=False))
    whole = ForwardSolver(problem, SolverOptions(verify=False, condensed_lu=False))
    results = {"condensed": condensed.solve(problem), "SuperLU": whole.solve(problem)}
    assert all(r.success for r in results.values())

    runs = {"condensed, block by block (default)": lambda: module.flexibility(condensed, results["condensed"]),
            "condensed, whole columns": lambda: module.flexibility(condensed, results["condensed"], block_solves=False),
            "SuperLU, whole columns": lambda: module.flexibility(whole, results["SuperLU"])}
    samples: dict[str, list[float]] = {name: [] for name in runs}
    matrices = {}
    for _ in range(repeats + 1):  # the first round untimed
        for name, run in runs.items():
            start = time.perf_counter()
            matrices[name] = run()
            samples[name].append(time.perf_counter() - start)
    report_samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        report = module.stability(condensed, results["condensed"])
        report_samples.append(time.perf_counter() - start)
    reference = matrices["SuperLU, whole columns"]
    print(f"{disks} disks per module, the file's friction: {condensed.nlp.variable_count} unknowns, G of "
          f"{reference.shape[0]} probes; medians of {repeats} interleaved repeats; load average at the start "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}\n")
    base = float(np.median(samples["SuperLU, whole columns"][1:]))
    print(f"{'flexibility G':>38} {'ms':>8} {'/ SuperLU':>10} {'max |G - G_SuperLU| / max |G|':>31}")
    for name, values in samples.items():
        median = float(np.median(values[1:]))
        difference = float(np.abs(matrices[name] - reference).max() / np.abs(reference).max())
        print(f"{name:>38} {1e3 * median:>8.1f} {median / base:>10.2f} {difference:>31.1e}")
    print(f"\nthe whole stability check (flexibility, eigenvalues of its symmetric part, norm of its skew part): "
          f"{1e3 * float(np.median(report_samples)):.1f} ms; {report.message.split(';')[0]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--disks", type=int, nargs="+", default=[4, 8, 16])
    parser.add_argument("--no-baseline", action="store_true", help="skip Ipopt-default runs")
    parser.add_argument("--shooting-repeats", type=int, default=3, help="repeats of the (slow) shooting solves")
    parser.add_argument("--no-shooting", action="store_true", help="skip the shooting comparison")
    parser.add_argument("--no-friction", action="store_true", help="skip the rows with the file's friction")
    parser.add_argument("--path-steps", type=int, default=7, help="path steps of the friction comparison")
    parser.add_argument("--quick", action="store_true",
                        help="4 disks per module, one repeat of each, no Ipopt-default baseline")
    parser.add_argument("--ipopt-timing", type=int, metavar="DISKS",
                        help="print Ipopt's timing statistics of one cold solve (tuned, then default) and stop")
    parser.add_argument("--cold-newton", action="store_true",
                        help="add rows whose cold solves try chord Newton before Ipopt (SolverOptions.cold_newton)")
    parser.add_argument("--plain-steps", action="store_true",
                        help="add a row of cold chord Newton whose warm solves take plain chord steps "
                             "(SolverOptions(broyden=False); Broyden steps are the default)")
    parser.add_argument("--compiled-solves", action="store_true",
                        help="add a row solving with the compiled library (SolverOptions(compiled=True)); "
                             "the first run of a build starts its compile in the background")
    parser.add_argument("--breakdown", type=int, metavar="DISKS",
                        help="print where the time of each kind of solve goes and stop")
    parser.add_argument("--compiled", type=int, metavar="DISKS",
                        help="time generated, compiled C against CasADi's virtual machine and stop "
                             "(compiler flags follow, e.g. --compiled 4 -O0)")
    for comparison, (what, _) in COMPARISONS.items():
        parser.add_argument(f"--{comparison}", type=int, metavar="DISKS", help=f"time {what} and stop")
    parser.add_argument("--stability", type=int, metavar="DISKS",
                        help="time the stability check's flexibility: the condensed factorisation block by block, "
                             "solving whole columns, and SuperLU of the whole Jacobian, and stop")
    args, flags = parser.parse_known_args()
    if args.compiled:
        compiled_evaluation(args.compiled, flags or ["-O0"], args.repeats)
        return
    if flags:
        parser.error(f"unrecognised arguments: {' '.join(flags)}")
    if args.breakdown:
        breakdown(args.breakdown, args.repeats)
        return
    for comparison, (_, variants) in COMPARISONS.items():
        if getattr(args, comparison):
            interleaved_comparison(getattr(args, comparison), args.repeats, variants)
            return
    if args.stability:
        stability_comparison(args.stability, args.repeats)
        return
    if args.quick:
        args.repeats, args.shooting_repeats, args.disks, args.no_baseline = 1, 1, [4], True
    if args.ipopt_timing:
        for tuned in (True, False):
            print(f"---- {'tuned' if tuned else 'default'} settings, {args.ipopt_timing} disks per module ----")
            problem = load_problem(PROBLEM, ["friction.enabled=false", f"modules[0].disks={args.ipopt_timing}",
                                             f"modules[1].disks={args.ipopt_timing}"])
            options = SolverOptions(verify=False, tuned=tuned, print_level=3,
                                    ipopt={"print_timing_statistics": "yes"})
            ForwardSolver(problem, options).solve()
        return
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}; "
          f"load average at the start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"problem: {PROBLEM.name} (Conf1, gravity +x, 100 g tip weight); medians of {args.repeats} repeats\n")
    header = (f"{'disks/mod':>9} {'settings':>9} {'vars':>6} {'jac nnz':>8} {'build s':>8} {'cold ms':>8} "
              f"{'it':>3} {'eval %':>6} {'warm1 ms':>9} {'warm ms':>8} {'it':>3} {'warm solver':>16} {'ok':>3}")
    print(header)
    print("-" * len(header))
    tuned_rows: dict[int, dict] = {}
    friction_rows: dict[int, dict[str, dict]] = {}
    frictionless_rows: dict[int, dict] = {}  # the frictionless default (cold chord Newton), with --cold-newton
    for disks in args.disks:
        rows = [("tuned", measure(disks, args.repeats, tuned=True))]
        tuned_rows[disks] = rows[0][1]
        if not args.no_baseline:
            rows.append(("default", measure(disks, args.repeats, tuned=False)))
        if args.cold_newton:
            rows.append(("newton", measure(disks, args.repeats, tuned=True, cold_newton=True)))
            frictionless_rows[disks] = rows[-1][1]
        if args.plain_steps:
            rows.append(("plain", measure(disks, args.repeats, tuned=True, cold_newton=True, broyden=False)))
        if args.compiled_solves:
            compiled = measure(disks, args.repeats, tuned=True, cold_newton=None, compiled=True)
            rows.append(("compiled" if compiled["compiled"] else "no-lib", compiled))
        if not args.no_friction:
            rows.append(("friction", measure(disks, args.repeats, tuned=True, friction=True)))
            friction_rows[disks] = {"friction": rows[-1][1]}
            if args.cold_newton:
                rows.append(("fr-newton", measure(disks, args.repeats, tuned=True, friction=True, cold_newton=True)))
                friction_rows[disks]["fr-newton"] = rows[-1][1]
                # the default with friction: bounded chord Newton, then Ipopt on the relaxed law
                rows.append(("fr-default", measure(disks, args.repeats, tuned=True, friction=True, cold_newton=None)))
                friction_rows[disks]["fr-default"] = rows[-1][1]
        for name, r in rows:
            print(f"{r['disks']:>9} {name:>9} {r['variables']:>6} {r['jac_nnz']:>8} {r['build']:>8.2f} "
                  f"{1e3 * r['cold']:>8.1f} {r['cold_it']:>3} {100 * r['cold_eval'] / r['cold']:>6.0f} "
                  f"{1e3 * r['warm_fresh']:>9.1f} {1e3 * r['warm']:>8.1f} {r['warm_it']:>3} "
                  f"{r['warm_status']:>16} {'yes' if r['success'] else 'NO':>3}")
        if not args.no_baseline:
            tuned, default = rows[0][1], rows[1][1]
            print(f"{'':>9} {'ratio':>9} {'':>6} {'':>8} {default['build'] / tuned['build']:>8.2f} "
                  f"{default['cold'] / tuned['cold']:>8.2f} {'':>3} {'':>6} "
                  f"{default['warm_fresh'] / tuned['warm_fresh']:>9.2f} {default['warm'] / tuned['warm']:>8.2f}"
                  f"   default / tuned; tip difference {np.linalg.norm(default['tip'] - tuned['tip']):.1e} m")
    print("\ncold: from the constant-curvature guess. warm1: after a 10 g load change from the solved state, "
          "factorising\nthe Jacobian once; warm: the same with the factorisation kept from the previous warm solve "
          "(a control loop).\n'eval %': share of the cold solve spent in CasADi function evaluations; the rest is "
          "Ipopt itself,\nalmost all of it MUMPS (analysis, factorisation, solves). 'default' is Ipopt with its "
          "default options\nand an exact Hessian for every solve, warm ones included. 'friction': tuned, with the "
          "file's friction\n(docs/friction.md; slip from the straight state, the warm solve keeps that history).")
    if args.cold_newton or args.plain_steps or args.compiled_solves:
        print("'newton': cold chord Newton first (the frictionless default). 'plain': the same with plain chord "
              "steps in\nthe warm solves instead of Broyden steps. 'compiled': the default options with the "
              "compiled residual and\nJacobian (SolverOptions(compiled=True)); 'no-lib' if its library was not "
              "built yet (a compile starts in\nthe background: run again in a few minutes).")
    if friction_rows:
        against = "the frictionless default, row 'newton'" if frictionless_rows else "row 'tuned'"
        print(f"\n---- friction against frictionless ({against}; medians; path: {args.path_steps} steps of "
              f"+10 g, each from the last) ----")
        header = (f"{'disks/mod':>9} {'friction':>9} {'cold ms':>10} {'fric ms':>10} {'ratio':>6} {'warm1 ms':>10} "
                  f"{'fric ms':>10} {'ratio':>6} {'warm ms':>10} {'fric ms':>10} {'ratio':>6} {'path ms':>10} "
                  f"{'fric ms':>10} {'ratio':>6} {'ok':>3}")
        print(header)
        print("-" * len(header))
        for disks, rows_of_disks in friction_rows.items():
            _friction_ratios(disks, frictionless_rows.get(disks, tuned_rows[disks]), rows_of_disks, args.path_steps)
        print("ratios: friction over frictionless cold, warm1 over warm1, warm over warm (the factorisation kept); "
              "the path step\n(default options) over the frictionless warm1 (a fresh factorisation). The "
              "frictionless path step is printed\nfor reference (the same steps with mu = 0 physics, no friction "
              "unknowns). 'friction' rows: Ipopt cold;\n'fr-newton': chord Newton with friction from the guess; "
              "'fr-default': the default, bounded chord Newton,\nthen Ipopt on the relaxed friction law and on to the requested relaxation.")
    if len(tuned_rows) >= 2:
        _print_exponents(tuned_rows)
    if not args.no_shooting:
        print(f"\n---- collocation against shooting (the paper's method); shooting medians of "
              f"{args.shooting_repeats} repeats ----")
        _side_by_side(tuned_rows, {disks: measure_shooting(disks, args.shooting_repeats) for disks in args.disks})


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"benchmark wall time: {time.perf_counter() - start:.0f} s; load average at the end: "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
