"""Per-target IK on bench_ik.py's targets, with Ipopt settings from the command line.

The targets are ``scripts/bench_ik.py``'s reachable ones, drawn and forward-solved exactly as there
(seed 1 unless ``--seed``, 8 disks per module, frictionless, the forward solver's factorisation
discarded before each target's solve), or with ``--unreachable`` its ten unreachable ones (drawn
after ``--after`` reachable configurations, as the script draws them after ``--reachable``), each
IK started cold from the file's actuation with the default strokes and the material limits, by
the in-NLP IK or (``--method``) the reduced space. One row per target: reached, converged, Ipopt
iterations, time, tip error, limit violation, method of the result and its message; then the
success share, the median and the worst time. Several settings (``--setting``, repeated) run one after the other
in the same process, each with its own optimiser (built once per setting), on the same targets.

    python scripts/ik_reach.py                                  # all 50, the library's defaults
    python scripts/ik_reach.py 19 25 --setting nlp_scaling_method=none
    python scripts/ik_reach.py 19 --setting "" --setting "mumps_pivot_order=7" --max-iter 300
    python scripts/ik_reach.py --unreachable [--method reduced_space]   # the ten unreachable targets

A setting is a comma-separated list of Ipopt options ``name=value`` (numbers are converted; an
empty setting is the library's defaults, ``rodbot.tasks.inverse.IK_IPOPT`` on the optimiser's; the
pseudo-option ``cc=first|retry|off`` sets ``CONSTANT_CURVATURE_START``, ``stationary=X`` the
reduced space's ``STATIONARY_GRADIENT``, ``trials=full|chord`` how a far search solves its trial
points, ``FAR_FULL_STEPS``); ``--max-iter`` sets ``OptimiserOptions.max_iterations``.

    python scripts/ik_reach.py --unreachable --after 0 --method reduced_space --setting "" --setting trials=chord
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from rodbot import configuration_to_rod_lengths, load_problem
from rodbot.tasks import inverse, reduced_space
from rodbot.tasks.inverse import IKTarget, InverseSolver
from rodbot.tasks.optimise import OptimiserOptions

# short names of Ipopt's return statuses in the per-run list
STATUS = {"Solve_Succeeded": "ok", "Maximum_Iterations_Exceeded": "MAX", "Restoration_Failed": "RESTO",
          "Error_In_Step_Computation": "STEP", "Infeasible_Problem_Detected": "INF",
          "Solved_To_Acceptable_Level": "acc", "Search_Direction_Becomes_Too_Small": "SMALL"}
STATIONARY_GRADIENT = reduced_space.STATIONARY_GRADIENT  # the library's
PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def parse_setting(text: str) -> dict:
    """Ipopt options of a ``name=value,name=value`` string (ints, floats or strings)."""
    options: dict = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, _, value = item.partition("=")
        for kind in (int, float):
            try:
                options[name] = kind(value)
                break
            except ValueError:
                continue
        else:
            options[name] = value
    return options


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("targets", nargs="*", type=int, default=None,
                        help="indices 0 to 49 (reachable) or 0 to 9 (--unreachable); default all")
    parser.add_argument("--unreachable", action="store_true",
                        help="bench_ik.py's ten unreachable targets (1.2 robot lengths out) instead")
    parser.add_argument("--method", default="nlp", choices=("nlp", "reduced_space"))
    parser.add_argument("--after", type=int, default=50,
                        help="--unreachable: as bench_ik.py draws them after this many reachable configurations "
                             "(its --reachable)")
    parser.add_argument("--setting", action="append", default=None, help="Ipopt options name=value,...")
    parser.add_argument("--max-iter", type=int, default=None, help="OptimiserOptions.max_iterations")
    parser.add_argument("--disks", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1, help="of the draws (bench_ik.py's default: 1)")
    args = parser.parse_args()
    settings = args.setting if args.setting is not None else [""]
    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}",
                                     "friction.enabled=false"])
    print(f"load average at the start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)
    solver = InverseSolver(problem, method="square")  # the forward solver only (square builds nothing)
    bounds = solver.default_bounds()
    rng = np.random.default_rng(args.seed)  # bench_ik.py's order of draws
    tips = []
    for _ in range(args.after if args.unreachable else 50):
        configuration = np.column_stack([rng.uniform(0, np.pi / 4, 2), rng.uniform(0, 2 * np.pi, 2)])
        solver.forward.discard_factorisation()
        pose = solver.forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot,
                                                                                          configuration)))
        tips.append(pose.tip_position if pose.success else None)
    if args.unreachable:  # drawn after the reachable ones, as in bench_ik.py
        directions = rng.normal(size=(10, 3))
        directions[:, 2] = np.abs(directions[:, 2])
        tips = [1.2 * problem.robot.length * d / np.linalg.norm(d) for d in directions]
    if not args.targets:
        args.targets = list(range(len(tips)))
    for setting in settings:
        ipopt = parse_setting(setting)
        # pseudo-option cc=first|retry|off: rodbot.tasks.inverse.CONSTANT_CURVATURE_START for this setting
        mode = str(ipopt.pop("cc", "first"))
        inverse.CONSTANT_CURVATURE_START = None if mode == "off" else mode
        # pseudo-option stationary=X: rodbot.tasks.reduced_space.STATIONARY_GRADIENT for this setting
        reduced_space.STATIONARY_GRADIENT = float(ipopt.pop("stationary", STATIONARY_GRADIENT))
        # pseudo-option trials=full|chord: rodbot.tasks.inverse.FAR_FULL_STEPS for this setting
        inverse.FAR_FULL_STEPS = str(ipopt.pop("trials", "full")) == "full"
        options = OptimiserOptions(check_stability=False, ipopt=ipopt or None,
                                   **({} if args.max_iter is None else {"max_iterations": args.max_iter}))
        ik = InverseSolver(problem, method="nlp", optimiser_options=options)
        runs: list[str] = []  # every Ipopt run of the current target: iterations and return status
        optimiser = ik.optimiser
        run = optimiser._run

        def counted(*a, _run=run, _runs=runs):  # type: ignore[no-untyped-def]
            out = _run(*a)
            _runs.append(f"{out[3]['iter_count']}{STATUS.get(str(out[3]['return_status']), '?')}")
            return out

        optimiser._run = counted  # type: ignore[method-assign]
        trials = "full Newton steps" if inverse.FAR_FULL_STEPS else "chord Newton"
        print(f"\nsetting: {ipopt or 'defaults'} on the IK's {inverse.IK_IPOPT}; constant-curvature start "
              f"{inverse.CONSTANT_CURVATURE_START}; far trials by {trials}; max_iterations {options.max_iterations}; "
              f"build {ik.build_time:.1f} s", flush=True)
        print(f"{'target':>6} {'reached':>7} {'conv':>5} {'iters':>5} {'s':>7} {'error mm':>12} {'viol':>8} "
              f"{'method':>13}  message", flush=True)
        times, reached, converged = [], 0, 0
        for i in args.targets:
            if tips[i] is None:
                print(f"{i:>6} forward solve failed: not a target", flush=True)
                continue
            runs.clear()
            result = ik.solve(IKTarget(tips[i]), bounds, method=args.method)
            times.append(result.solve_time)
            reached += result.reached
            converged += result.success
            print(f"{i:>6} {str(result.reached):>7} {str(result.success):>5} {result.iterations:>5} "
                  f"{result.solve_time:7.1f} {1e3 * result.position_error:12.6f} {result.limit_violation:8.1e} "
                  f"{result.method:>13}  ipopt runs [{' '.join(runs)}]  {result.message[:200]}", flush=True)
        if times:
            print(f"summary {ipopt or 'defaults'}: reached {reached}/{len(times)}, converged {converged}, median {np.median(times):.2f} s, "
                  f"worst {max(times):.1f} s, total {sum(times):.0f} s", flush=True)
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)


if __name__ == "__main__":
    main()
