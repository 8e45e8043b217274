"""The paper's studies on its two-module robot: workspace, in-plane shapes, configurations under loads.

Each study sweeps actuation or loads on one built solver, warm-starting every
solve from the previous one. Configurations are quadruples
``[beta_1, phi_1, beta_2, phi_2]`` (the paper's printed order, docs/model-notes.md).

With friction the order of events matters, and the studies follow the
experiments': a configuration is reached from the straight robot unloaded,
then the weight is hung on it (a second step of a quasi-static path whose
slip reference is the unloaded state).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from rodbot.description.problem import STANDARD_GRAVITY, DiskLoad, Problem
from rodbot.model.constant_curvature import configuration_to_rod_lengths
from rodbot.results.result import StaticsResult
from rodbot.tasks.forward import ForwardSolver

PAPER_CONFIGURATIONS = {
    "Conf1": (np.pi / 6, np.pi, np.pi / 6, np.pi),
    "Conf2": (np.pi / 5, np.pi, np.pi / 4, 0.0),
    "Conf3": (np.pi / 5, 0.0, np.pi / 4, np.pi),
    "Conf4": (np.pi / 6, 0.0, np.pi / 6, 0.0),
    "Conf5": (np.pi / 6, 0.0, np.pi / 5, np.pi),
    "Conf6": (np.pi / 10, np.pi, np.pi / 10, np.pi),
}
# loads of the paper's experiments (Figs. 7-9), as tip masses [kg] along +x
PAPER_LOADS = {"Conf1": (0.0, 0.1, 0.2), "Conf2": (0.0, 0.1, 0.2), "Conf3": (0.0, 0.1, 0.2),
               "Conf4": (0.0, 0.1, 0.2), "Conf5": (0.0, 0.15, 0.25, -0.15, -0.25),
               "Conf6": (0.0, 0.15, -0.15, -0.25)}
# Table 3: bending-plane angles of the two modules relative to the plane angle phi
IN_PLANE_SHAPES = {"S1": (0.0, np.pi), "S2": (np.pi, 0.0), "C1": (0.0, 0.0), "C2": (np.pi, np.pi)}


def configured(problem: Problem, quadruple: tuple[float, ...], tip_mass: float = 0.0,
               load_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> Problem:
    """`problem` at configuration `quadruple` with a tip weight of `tip_mass` [kg] along `load_direction`."""
    configuration = np.reshape(np.asarray(quadruple, dtype=float), (2, 2))
    direction = np.asarray(load_direction, dtype=float) / np.linalg.norm(load_direction)
    load = DiskLoad(problem.robot.disk_count - 1, tip_mass * STANDARD_GRAVITY * direction)
    return replace(problem, rod_lengths=configuration_to_rod_lengths(problem.robot, configuration), loads=(load,))


def _solve(solver: ForwardSolver, problem: Problem, previous: StaticsResult | None,
           history: StaticsResult | None = None) -> StaticsResult:
    """Solve warm from `previous` if it converged, cold if that fails; friction slips from `history`."""
    warm = previous if previous is not None and previous.success else None
    result = solver.solve(problem, warm_start=warm, history=history)
    return result if result.success or warm is None else solver.solve(problem, history=history)


def _hang(solver: ForwardSolver, unloaded: StaticsResult, problem: Problem) -> StaticsResult:
    """The configured robot `unloaded` with the load of `problem` hung on it."""
    if not unloaded.success:
        return unloaded
    return _solve(solver, problem, unloaded, history=unloaded)


def in_plane_deflection(solver: ForwardSolver, betas: np.ndarray, tip_mass: float = 0.1,
                        plane: float = 0.0) -> dict[str, np.ndarray]:
    """Tip deflection along x under a tip weight, per in-plane shape (the paper's Fig. 6).

    Returns, for S1, S2, C1 and C2, the x displacement of the tip [m] caused by
    `tip_mass` along +x, over the grid ``beta_1, beta_2 in betas`` (shape
    (len(betas), len(betas)); NaN where a solve failed).
    """
    out = {}
    for name, (offset_1, offset_2) in IN_PLANE_SHAPES.items():
        deflection = np.full((betas.size, betas.size), np.nan)
        previous = None
        for i, beta_1 in enumerate(betas):
            for j, beta_2 in enumerate(betas):
                quadruple = (beta_1, plane + offset_1, beta_2, plane + offset_2)
                unloaded = _solve(solver, configured(solver.problem, quadruple), previous)
                loaded = _hang(solver, unloaded, configured(solver.problem, quadruple, tip_mass))
                if unloaded.success and loaded.success:
                    deflection[i, j] = loaded.tip_position[0] - unloaded.tip_position[0]
                previous = unloaded
        out[name] = deflection
    return out


def workspace(solver: ForwardSolver, betas: np.ndarray, phis: np.ndarray) -> np.ndarray:
    """Tip positions over configurations (the paper's Fig. 4), shape (3, n) [m]; failed solves left out."""
    tips = []
    previous = None
    for beta_1 in betas:
        for phi_1 in phis:
            for beta_2 in betas:
                for phi_2 in phis:
                    result = _solve(solver, configured(solver.problem, (beta_1, phi_1, beta_2, phi_2)), previous)
                    if result.success:
                        tips.append(result.tip_position)
                        previous = result
    return np.array(tips).T


def configurations_under_loads(solver: ForwardSolver) -> dict[str, list[tuple[float, StaticsResult]]]:
    """Conf1-Conf6 under the paper's tip loads (Figs. 7-9): (tip mass [kg], result) per configuration."""
    out = {}
    for name, quadruple in PAPER_CONFIGURATIONS.items():
        unloaded = _solve(solver, configured(solver.problem, quadruple), None)
        results = [(mass, _hang(solver, unloaded, configured(solver.problem, quadruple, mass)) if mass else unloaded)
                   for mass in PAPER_LOADS[name]]
        out[name] = results
    return out
