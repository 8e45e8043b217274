"""Benchmark of the build cache: wall time of whole `rodbot solve` commands, built afresh and from the cache.

Each command runs in its own process (what a user waits for), with a temporary
cache folder (RODBOT_CACHE_DIR): first `--no-cache` (the baseline: today's
build), then one run that builds and stores, then repeats that load the stored
build (CasADi's virtual machine evaluating the Jacobian). With ``--compile`` the
entry's Jacobian is then compiled (``rodbot.formulation.compiled.main``, as the
first ``rodbot solve`` does in the background; minutes) and the cached
runs are repeated with the compiled library. Also the wall time of starting Python, importing CasADi and importing
rodbot's command line, and in one process the parts of a cached solve (imports,
loading the entry, making Ipopt's solver, the solve, the stability check).
Medians of the repeats.

    python scripts/bench_cache.py [--problem problems/paper_robot.toml] [--repeats 3] [--compile] [-- extra rodbot args]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _wall(command: list[str], env: dict[str, str]) -> tuple[float, str]:
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(command)} failed ({done.returncode}): {done.stderr}")
    return elapsed, done.stdout


def _times(line: str) -> str:
    """The 'time: solve ..., build ...' line of a solve summary."""
    return next((row.strip() for row in line.splitlines() if row.strip().startswith("time:")), "")


def _parts(problem: str, overrides: list[str]) -> str:
    """In this process, the parts of a cached `rodbot solve`: imports, loading the entry, the rest of the
    build (Ipopt's solver), the solve (with the result and its re-integration check), the stability check."""
    code = f"""
import time
start = time.perf_counter()
import rodbot.cli, rodbot.tasks.methods
from rodbot import load_problem, ForwardSolver, SolverOptions
from rodbot.formulation.build_cache import cache_key, load_entry
from rodbot.tasks.forward import model_key
from rodbot.tasks.methods import stability_of
imported = time.perf_counter()
problem = load_problem({problem!r}, {overrides!r})
loaded = time.perf_counter()
load_entry(cache_key(model_key(problem)))
entry = time.perf_counter()
solver = ForwardSolver(problem, SolverOptions(compiled=True))  # as rodbot solve
built = time.perf_counter()
result = solver.solve()
solved = time.perf_counter()
report = stability_of(solver, result, problem)
checked = time.perf_counter()
print(f"imports {{imported - start:.2f}} s; problem file {{loaded - imported:.2f}} s; loading the entry "
      f"(without its Jacobian) {{entry - loaded:.2f}} s; cached build (the entry again, its Jacobian, Ipopt's "
      f"solver) {{built - entry:.2f}} s (from cache: {{solver.from_cache}}, compiled Jacobian: {{solver.compiled}}); "
      f"solve with result and re-integration {{solved - built:.2f}} s ({{result.status.value}}); "
      f"stability {{checked - solved:.2f}} s")
"""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ.copy(),
                          check=True).stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--problem", default=str(ROOT / "problems" / "paper_robot.toml"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--parts", type=int, default=1, help="runs of the in-process split")
    parser.add_argument("--compile", action="store_true",
                        help="then compile the entry's Jacobian and time the cached runs with it")
    parser.add_argument("extra", nargs="*", help="further arguments of rodbot solve (after --)")
    args = parser.parse_args()
    rodbot = [sys.executable, "-m", "rodbot.cli", "solve", args.problem, *args.extra]
    with tempfile.TemporaryDirectory(prefix="rodbot-bench-cache-") as folder:
        # no background compile: the cached runs below first time the virtual machine
        env = os.environ | {"RODBOT_CACHE_DIR": folder, "RODBOT_NO_COMPILE": "1"}
        env.pop("RODBOT_NO_CACHE", None)
        python = [_wall([sys.executable, "-c", "pass"], env)[0] for _ in range(args.repeats)]
        casadi = [_wall([sys.executable, "-c", "import casadi"], env)[0] for _ in range(args.repeats)]
        cli = [_wall([sys.executable, "-c", "import rodbot.cli, rodbot.tasks.methods"], env)[0]
               for _ in range(args.repeats)]
        fresh = [_wall(rodbot + ["--no-cache"], env) for _ in range(args.repeats)]
        storing = _wall(rodbot, env)
        cached = [_wall(rodbot, env) for _ in range(args.repeats)]
        compiled: list[tuple[float, str]] = []
        if args.compile:
            (key,) = [p.stem for p in Path(folder).glob("*.nlp")]
            start = time.perf_counter()
            from rodbot.formulation.compiled import WORKER

            subprocess.run([*WORKER, key], env=env, check=True)
            compile_wall = time.perf_counter() - start
            compiled = [_wall(rodbot, env) for _ in range(args.repeats)]
        os.environ.update(RODBOT_CACHE_DIR=folder, RODBOT_NO_COMPILE="1")
        parts = [_parts(args.problem, []) for _ in range(args.parts)]
        size = sum(p.stat().st_size for p in Path(folder).glob("*.nlp"))
    print(f"rodbot solve {Path(args.problem).name} {' '.join(args.extra)}; medians of {args.repeats} "
          f"(load average {os.getloadavg()[0]:.1f})\n")
    print(f"{'run':>34} {'wall s':>7}   summary")
    print(f"{'python -c pass':>34} {np.median(python):>7.2f}")
    print(f"{'python -c import casadi':>34} {np.median(casadi):>7.2f}")
    print(f"{'import rodbot.cli, tasks.methods':>34} {np.median(cli):>7.2f}")
    print(f"{'--no-cache (builds, the baseline)':>34} {np.median([t for t, _ in fresh]):>7.2f}   "
          f"{_times(fresh[-1][1])}")
    print(f"{'first with the cache (stores)':>34} {storing[0]:>7.2f}   {_times(storing[1])}")
    print(f"{'second and later (from the cache)':>34} {np.median([t for t, _ in cached]):>7.2f}   "
          f"{_times(cached[-1][1])}")
    if compiled:
        print(f"{'compiled Jacobian (compile ' + format(compile_wall, '.0f') + ' s)':>34} "
              f"{np.median([t for t, _ in compiled]):>7.2f}   {_times(compiled[-1][1])}")
    print(f"\nratio baseline / cached: {np.median([t for t, _ in fresh]) / np.median([t for t, _ in cached]):.1f}; "
          f"cache entry {size / 1e6:.0f} MB")
    for line in parts:
        print(f"in one process: {line}")


if __name__ == "__main__":
    main()
