"""Natural-parameter continuation: the one ramp both solvers follow when a direct solve fails.

A family of problems ``params(t)``, t from 0 (a state that is solved) to 1 (the
target), is followed in steps: each step starts from the last solution; a
step that converges makes the next one 1.5 times longer, one that fails is
halved. The ramp gives up after a number of failed steps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# (state, parameters) -> (solution, multipliers, converged, iterations)
StepSolver = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, bool, int]]


@dataclass(frozen=True)
class RampResult:
    """Where a continuation got to.

    Attributes
    ----------
    x, lam : numpy.ndarray
        The last converged state and its multipliers (the start if no step converged).
    reached : float
        The largest t in [0, 1] that was solved (1.0: the target).
    steps : int
        Steps tried, failed ones included.
    iterations : int
        Solver iterations over all steps.
    """

    x: np.ndarray
    lam: np.ndarray
    reached: float
    steps: int
    iterations: int


def ramp(parameters: Callable[[float], np.ndarray], start: np.ndarray, solve_step: StepSolver, initial_steps: int,
         max_halvings: int = 6, start_lam: np.ndarray | None = None, growth: float = 1.5) -> RampResult:
    """Follow ``parameters(t)`` from t = 0 (solved by `start`) to t = 1.

    Parameters
    ----------
    parameters : callable
        t -> the parameter vector of the problem at t.
    start : numpy.ndarray
        The state at t = 0 (a solution, or a guess that the first step corrects).
    solve_step : callable
        (state, parameters) -> (solution, multipliers, converged, iterations).
    initial_steps : int
        The first step is 1 / initial_steps long.
    max_halvings : int
        Failed steps allowed (in total) before giving up.
    start_lam : numpy.ndarray, optional
        Multipliers at `start` (zeros by default).
    growth : float
        Factor on the step after a converged one.
    """
    x = np.asarray(start, dtype=float)
    lam = np.zeros_like(x) if start_lam is None else np.asarray(start_lam, dtype=float)
    reached, step, steps, iterations, halvings = 0.0, 1.0 / initial_steps, 0, 0, 0
    while reached < 1.0 and halvings <= max_halvings:
        target = min(1.0, reached + step)
        solution, multipliers, converged, its = solve_step(x, parameters(target))
        iterations += its
        steps += 1
        if converged:
            x, lam, reached = solution, multipliers, target
            step *= growth
        else:
            halvings += 1
            step /= 2.0
    return RampResult(x, lam, reached, steps, iterations)
