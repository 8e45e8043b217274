"""Sensitivities of a solved equilibrium by the implicit function theorem.

At a solution g(x; p) = 0 with a nonsingular Jacobian, dx/dp = -(dg/dx)^-1 dg/dp:
one sparse factorisation and a few back-substitutions give how the whole
robot moves per unit change of any parameter. From it:

- the tip Jacobian with respect to the rod lengths (and the tendon tensions or retractions), and
- the tip compliance: tip twist per tip wrench, and along a direction,

both in the world frame, with the tip twist [dp (3) [m], dtheta (3) [rad]]
where dtheta is the small rotation vector of the tip frame (dR = [dtheta]x R).
"""

from __future__ import annotations

import numpy as np

from rodbot.description.problem import Problem
from rodbot.formulation.sparse_lu import Factorisation
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.results.result import StaticsResult
from rodbot.results.sensitivity import TipSensitivity
from rodbot.tasks.forward import ForwardSolver


def rotation_increment(q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Small rotation vectors dtheta (world frame, dR = [dtheta]x R) of quaternion changes.

    Parameters
    ----------
    q : numpy.ndarray
        Unit quaternion (w, x, y, z), shape (4,).
    dq : numpy.ndarray
        Its first-order changes, shape (4, m).

    Returns
    -------
    numpy.ndarray
        Shape (3, m) [rad]: (0, dtheta) = 2 dq * conj(q).
    """
    return rotation_increments(np.asarray(q)[None, :], np.asarray(dq)[None])[0]


def rotation_increments(q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """:func:`rotation_increment` of k quaternions at once: `q` shape (k, 4), `dq` (k, 4, m); returns (k, 3, m)."""
    w, v = q[:, 0, None], q[:, 1:]
    dw, dv = dq[:, 0], dq[:, 1:]
    # dv x v, component by component (as np.cross(dv, v))
    cross = np.stack([dv[:, 1] * v[:, 2, None] - dv[:, 2] * v[:, 1, None],
                      dv[:, 2] * v[:, 0, None] - dv[:, 0] * v[:, 2, None],
                      dv[:, 0] * v[:, 1, None] - dv[:, 1] * v[:, 0, None]], axis=1)
    norm = np.einsum("ki,ki->k", q, q)[:, None, None]
    return 2.0 * (w[:, :, None] * dv - dw[:, None, :] * v[:, :, None] - cross) / norm


def state_derivative(solver: ForwardSolver, problem: Problem, result: StaticsResult,
                     columns: np.ndarray) -> np.ndarray:
    """dx/dp for the parameter entries `columns` (scaled x), shape (n_x, len(columns))."""
    if not result.success:
        raise ValueError("result: sensitivities need a converged equilibrium")
    return state_derivative_at(solver, result.solution, solver.parameter_values(problem), columns)


def state_derivative_at(solver: ForwardSolver, state: np.ndarray, params: np.ndarray,
                        columns: np.ndarray, reuse_within: float = 0.0) -> np.ndarray:
    """dx/dp of a solved scaled `state` at NLP parameters `params`, for the entries `columns` of p.

    Returns shape (n_x, len(columns)). The factorisation of dg/dx is the
    solver's (:meth:`ForwardSolver.factorise`, with `reuse_within`), so its
    next warm solve from `state` reuses it.
    """
    rhs = solver.nlp.parameter_derivative(state, params, columns)
    return -equilibrium_factorisation(solver, state, params, reuse_within).solve(rhs)


def equilibrium_factorisation(solver: ForwardSolver, state: np.ndarray, params: np.ndarray,
                              reuse_within: float = 0.0) -> Factorisation:
    """Sparse LU of dg/dx at a solved scaled `state`, shared with the solver's next warm solve.

    Raises
    ------
    ValueError
        If dg/dx is exactly singular (a bifurcation or fold point).
    """
    lu = solver.factorise(state, params, reuse_within)
    if lu is None:
        raise ValueError("result: the equilibrium is singular (a bifurcation or fold point)")
    return lu


def tip_twist(nlp: StaticsNLP, state: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """Tip twist [dp; dtheta] (world frame) of scaled state changes `dx` (n_x, m) at `state`, shape (6, m)."""
    tip = nlp.topology.disk_count - 1
    p_slice, q_slice = nlp.disk_pose_slices(tip)
    dp = nlp.x_scale[p_slice, None] * dx[p_slice]
    q = state[q_slice] * nlp.x_scale[q_slice]
    return np.vstack([dp, rotation_increment(q, dx[q_slice])])


def tip_sensitivity(solver: ForwardSolver, result: StaticsResult, problem: Problem | None = None) -> TipSensitivity:
    """Tip Jacobian and tip compliance of a converged `result` of `solver`.

    Parameters
    ----------
    solver : ForwardSolver
        The solver that produced `result`.
    result : StaticsResult
        A converged equilibrium.
    problem : Problem, optional
        The problem that was solved (default: the solver's own).
    """
    problem = problem or solver.problem
    nlp = solver.nlp
    slices = nlp.parameter_slices()
    tip = nlp.topology.disk_count - 1
    rods = np.arange(slices["rod_lengths"].start, slices["rod_lengths"].stop)
    wrench = slices["disk_wrenches"].start + 6 * tip + np.arange(6)
    tendon_block = "tendon_tensions" if nlp.topology.tendon_control == "tension" else "tendon_retractions"
    tendons = np.arange(slices[tendon_block].start, slices[tendon_block].stop)
    dx = state_derivative(solver, problem, result, np.concatenate([rods, wrench, tendons]))
    twist = tip_twist(nlp, result.solution, dx)
    return TipSensitivity(jacobian=twist[:, :rods.size], compliance=twist[:, rods.size:rods.size + 6],
                          tendon_jacobian=twist[:, rods.size + 6:])


def compliance_along(solver: ForwardSolver, result: StaticsResult, direction: np.ndarray,
                     problem: Problem | None = None) -> float:
    """Tip compliance along a direction: ``d . (d p_tip / d F) d`` for a tip force ``F d`` [m/N].

    Parameters
    ----------
    solver : ForwardSolver
        The solver of `result`'s robot.
    result : StaticsResult
        A converged equilibrium.
    direction : numpy.ndarray
        Shape (3,); normalised here.
    problem : Problem, optional
        The problem that was solved (default: the solver's own).
    """
    unit = np.asarray(direction, dtype=float)
    unit = unit / np.linalg.norm(unit)
    compliance = tip_sensitivity(solver, result, problem).compliance[:3, :3]
    return float(unit @ compliance @ unit)
