"""Push-pull cycle of one module of the paper's robot, with and without friction (docs/friction.md).

Module 1 bends in the x-z plane from straight to +beta, through straight to
-beta and back (constant-curvature rod lengths; module 2's rods follow so that
it stays straight), as a quasi-static path: every step starts from, and slips
relative to, the previous one. Gravity and the tip weight are the problem
file's. Prints the tip along the cycle and the hysteresis, and writes the
figure of docs/friction.md.

    python scripts/friction_cycle.py [--disks 8] [--beta 0.5] [--steps 10] [--out docs/figures]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from rodbot import ForwardSolver, SolverOptions, configuration_to_rod_lengths, load_problem
from rodbot.description.problem import Friction
from rodbot.plotting import plot_path
from rodbot.tasks.path import solve_path, waypoint_problems

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_robot.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--disks", type=int, default=8, help="disks per module")
    parser.add_argument("--beta", type=float, default=0.5, help="largest bending angle of module 1 [rad]")
    parser.add_argument("--steps", type=int, default=10, help="steps per quarter cycle")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help="folder of the figure")
    args = parser.parse_args()

    problem = load_problem(PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}",
                                     "actuation={}"])  # start straight
    robot = problem.robot
    bend = configuration_to_rod_lengths(robot, np.array([[args.beta, 0.0], [0.0, 0.0]])) - problem.rod_lengths
    waypoints = np.vstack([bend, np.zeros_like(bend), -bend, np.zeros_like(bend)])
    beta = np.concatenate([[0.0], *[np.linspace(a, b, args.steps + 1)[1:] for a, b in
                                    ((0, args.beta), (args.beta, 0), (0, -args.beta), (-args.beta, 0))]])
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    paths = {}
    for label, friction in ((f"friction, coefficient {problem.friction.coefficient:g}", problem.friction),
                            ("frictionless (coefficient 0)", Friction(0.0))):
        start = time.perf_counter()
        steps = [problem.with_friction(friction)] + waypoint_problems(problem.with_friction(friction), waypoints,
                                                                         args.steps)
        path = solve_path(solver, steps)
        paths[label] = path
        tips = 1e3 * path.tip_positions
        quarter = args.steps
        print(f"{label}: {path.message}, {time.perf_counter() - start:.1f} s "
              f"({(time.perf_counter() - start) / len(steps) * 1e3:.0f} ms per step)")
        if path.success:
            print(f"  tip x [mm] at beta = 0: start {tips[0, 0]:.3f}, after +beta {tips[0, 2 * quarter]:.3f}, "
                  f"after -beta {tips[0, 4 * quarter]:.3f}")
            half = quarter // 2
            print(f"  tip x [mm] at beta = {beta[half]:+.3f}: out {tips[0, half]:.3f}, "
                  f"back {tips[0, 2 * quarter - half]:.3f} (gap {tips[0, half] - tips[0, 2 * quarter - half]:+.3f})")
    args.out.mkdir(parents=True, exist_ok=True)
    figure = args.out / "friction_cycle.png"
    plot_path(paths, figure, abscissa=beta, xlabel="commanded bending angle of module 1, beta_1 [rad]",
              title=f"Paper robot ({args.disks} disks/module), push-pull cycle of module 1")
    print(f"figure written to {figure}")


if __name__ == "__main__":
    main()
