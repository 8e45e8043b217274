"""Elastic stability of a solved equilibrium (frictionless, conservative loads).

Criterion
---------
A conservative elastic system is in stable equilibrium when its potential
energy has a strict local minimum on the constraint manifold, i.e. when the
reduced Hessian ``H`` (second variation of the energy on the tangent space of
the constraints) is positive definite; the number of its negative eigenvalues
(the Morse index) counts the unstable modes.

The collocation NLP is a mixed formulation (poses *and* internal moments and
forces are unknowns), so its square Jacobian is not a stiffness matrix and the
sign of its determinant says nothing about double eigenvalues (a round rod
buckles in two planes at once). Instead this module measures the *flexibility*
of the equilibrium, the symmetric matrix that is the inverse of ``H`` seen
through a complete set of probe loads:

    G = D^T H^-1 D

where the columns of ``D`` are generalised probe forces: a concentrated moment
at every collocation point of every rod (conjugate to the small rotation of
the cross-section there) and a force and a moment on every disk (conjugate to
its translation and rotation). ``G`` is obtained from the implicit function
theorem on the solved system, dx = -(dg/dx)^-1 (dg/dQ) dQ, with one sparse LU,
then mapped to the conjugate displacements. By Sylvester's law of inertia,
``G`` has exactly as many negative eigenvalues as ``H`` when the probes span
the rotational degrees of freedom of the discretised rods and the disk poses;
the remaining unknowns (shear and extension strains of Cosserat rods, the
arc lengths at which rods cross disks) are eliminated at positive definite
stiffness (a Schur complement), which does not change the count.

Two checks come with the answer:

- ``asymmetry``: a conservative system has a symmetric flexibility
  (Maxwell-Betti). Its relative asymmetry measures how far the discrete
  system is from that (discretisation error, or a non-conservative load such as
  a moment fixed in the world frame).
- ``G`` blows up near a critical point; ``dg/dx`` is singular exactly at it,
  which is reported as not stable (``critical``).

Probe moments are scaled by the robot's moment scale ``F L`` and disk forces
by ``F``, translations by ``L``, so ``G`` is dimensionless; a congruence does
not change the inertia.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rodbot.description.problem import Problem
from rodbot.formulation.condensed_lu import CondensedLU
from rodbot.formulation.sparse_lu import Factorisation
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.model.rod import MOMENT, QUATERNION
from rodbot.results.result import StaticsResult
from rodbot.results.stability import StabilityReport
from rodbot.tasks.forward import ForwardSolver
from rodbot.tasks.sensitivity import equilibrium_factorisation, rotation_increment, rotation_increments


@dataclass(frozen=True)
class _Probes:
    """Probe loads of a NLP: dg/dQ (rows of x) and where the conjugate displacements sit."""

    equation_rows: np.ndarray        # (m,) row of g per moment probe component
    equation_weights: np.ndarray     # (m,) dg/dQ entry (dimensionless probe moments)
    rotation_nodes: list[slice]      # per probe node: quaternion slice in x
    disks: list[tuple[slice, slice]]  # per disk >= 1: position and quaternion slices in x


def _probes(nlp: StaticsNLP) -> _Probes:
    """Moment probes at every collocation point, and the disks (a few ms: not cached).

    A concentrated moment ``Q_j`` at collocation point j of an element of
    length ``h l`` stands for the distributed moment ``l_j = Q_j / (b_j h l)``
    (``b_j`` the Gauss weight), so that the quadrature of the element's moment
    balance receives exactly ``Q_j``. In the collocation equation of ``m``,
    ``(slope - h l (-p' x n - l_j)) / (F L)``, it enters as ``+Q_j / (b_j F L)``.
    """
    d = nlp.scheme.degree
    _, gauss_weights = np.polynomial.legendre.leggauss(d)
    weights = gauss_weights / 2.0  # on [0, 1]
    rows_of = {block.key: block.rows.start for block in nlp.equations if block.kind == "collocation"}
    equation_rows: list[int] = []
    equation_weights: list[float] = []
    nodes: list[slice] = []
    for element in nlp.elements:
        for j in range(1, d + 1):
            key = (element.rod, element.segment, element.element, j)
            start = rows_of[key]
            equation_rows.extend(range(start + MOMENT.start, start + MOMENT.stop))
            equation_weights.extend([1.0 / weights[j - 1]] * 3)
            offset = nlp.variables.index(("node", *key)).start
            nodes.append(slice(offset + QUATERNION.start, offset + QUATERNION.stop))
    disks = [nlp.disk_pose_slices(disk) for disk in range(1, nlp.topology.disk_count)]
    return _Probes(np.array(equation_rows), np.array(equation_weights), nodes, disks)


def _displacement_rows(probes: _Probes) -> np.ndarray:
    """The unknowns the conjugate displacements are made of: the probe nodes' quaternions, then every
    disk's position and quaternion, shape (r,)."""
    parts = [np.arange(q.start, q.stop) for q in probes.rotation_nodes]
    for p_slice, q_slice in probes.disks:
        parts += [np.arange(p_slice.start, p_slice.stop), np.arange(q_slice.start, q_slice.stop)]
    return np.concatenate(parts)


def _conjugate_displacements(nlp: StaticsNLP, probes: _Probes, x: np.ndarray, picked: np.ndarray) -> np.ndarray:
    """Rotations at the probe nodes, then translation and rotation of every disk (dimensionless).

    `picked` holds the rows :func:`_displacement_rows` of scaled state changes, in that
    order, shape (r, m).
    """
    rows = _displacement_rows(probes)
    node_count = len(probes.rotation_nodes)
    nodes = rows[:4 * node_count].reshape(-1, 4)
    out = [rotation_increments(x[nodes], picked[:4 * node_count].reshape(node_count, 4, -1)).reshape(-1, picked.shape[1])]
    at = 4 * node_count
    for p_slice, q_slice in probes.disks:
        width = p_slice.stop - p_slice.start
        out.append(picked[at:at + width])  # scaled x: positions are already in robot lengths
        out.append(rotation_increment(x[q_slice] * nlp.x_scale[q_slice], picked[at + width:at + width + 4]))
        at += width + 4
    return np.vstack(out)


def flexibility(solver: ForwardSolver, result: StaticsResult, problem: Problem | None = None,
                block_solves: bool = True) -> np.ndarray:
    """Dimensionless flexibility ``G`` of a solved equilibrium, shape (probes, probes).

    With the condensed factorisation (the default) the probe columns are solved block by block,
    keeping only the rows G needs (:meth:`CondensedLU.solve_rows`); `block_solves` False solves
    every column whole instead (the same G to rounding; for comparisons).

    Raises
    ------
    ValueError
        If `result` did not converge or its Jacobian is singular.
    """
    if not result.success:
        raise ValueError("result: stability needs a converged equilibrium")
    problem = problem or solver.problem
    nlp = solver.nlp
    n = nlp.variable_count
    params = solver.parameter_values(problem)
    probes = _probes(nlp)
    count = probes.equation_rows.size
    # dg/dQ: a moment probe enters one collocation equation; then the disk probes
    # dg/dW of the disks >= 1 (the base's wrench, columns 0-5, acts on the fixed world frame)
    wrench_columns = nlp.parameter_slices()["disk_wrenches"].start + 6 + np.arange(6 * (nlp.topology.disk_count - 1))
    wrench_scale = np.tile(np.r_[np.full(3, nlp.scales.force), np.full(3, nlp.scales.moment)],
                           nlp.topology.disk_count - 1)
    moments = sp.csc_matrix((probes.equation_weights, (probes.equation_rows, np.arange(count))), shape=(n, count))
    wrenches = sp.csc_matrix(nlp.parameter_derivative(result.solution, params, wrench_columns) * wrench_scale)
    rhs = sp.hstack([moments, wrenches], format="csc")
    lu = equilibrium_factorisation(solver, result.solution, params)
    rows = _displacement_rows(probes)
    # dx = -J^-1 rhs, of which only the conjugate displacements are kept (linear in dx)
    if block_solves and isinstance(lu, CondensedLU):  # a probe's column touches one element: block by block
        dx = lu.solve_rows(rhs, rows, schur_solve=lambda b: solve_columns(lu.schur, b))
    else:  # column-major, as SuperLU reads it: its column blocks are views
        dx = solve_columns(lu, rhs.toarray(order="F"), lambda solved: solved[rows])
    return -_conjugate_displacements(nlp, probes, result.solution, dx)


def solve_columns(lu: Factorisation | spla.SuperLU, rhs: np.ndarray,
                  keep: Callable[[np.ndarray], np.ndarray] | None = None, workers: int | None = None) -> np.ndarray:
    """``keep(lu.solve(rhs))`` with the columns of `rhs` (n, m) split between threads; returns (k, m).

    `keep` maps solved columns (n, j) to what is kept of them (k, j), column by
    column (default: all of them). SciPy's SuperLU releases the GIL in its
    triangular solves, so `workers` threads (default: the processors this process
    may use, at most 2; one thread below 64 columns) solve blocks of columns side
    by side, and only the kept rows of each block are put together. Each column
    is solved alike whatever the split (to rounding: SuperLU's blocked kernels may
    round a column differently in a different block of columns).
    """
    keep = keep or (lambda dx: dx)
    if workers is None:
        workers = min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    if workers < 2 or rhs.shape[1] < 64:
        return keep(lu.solve(rhs))
    bounds = np.linspace(0, rhs.shape[1], workers + 1).astype(int)
    with ThreadPoolExecutor(workers) as pool:
        return np.hstack(list(pool.map(lambda ab: keep(lu.solve(rhs[:, ab[0]:ab[1]])), zip(bounds[:-1], bounds[1:]))))


def _spectral_norm(matrix: np.ndarray) -> float:
    """Largest singular value of a dense matrix (a few Lanczos steps, not a full SVD)."""
    if not np.any(matrix):
        return 0.0
    if min(matrix.shape) < 3:
        return float(np.linalg.norm(matrix, 2))
    return float(spla.svds(matrix, k=1, return_singular_vectors=False)[0])


def stability(solver: ForwardSolver, result: StaticsResult, problem: Problem | None = None,
              tolerance: float = 1e-8, neutral_flexibility: float = 1e8) -> StabilityReport:
    """Stability of a converged `result` of `solver` (see the module docstring).

    Parameters
    ----------
    solver, result, problem
        As for :func:`rodbot.tasks.sensitivity.tip_sensitivity`: the solver,
        its converged result, and the problem solved (default: the solver's).
    tolerance : float
        An eigenvalue of ``G`` counts as negative below ``-max(tolerance *
        max|eig|, |G_skew|_2)``: ``G`` has exact zeros (probes that only load
        the supports), and its symmetric part is only as certain as the
        discrete system is conservative (the spectral norm of its skew part).
    neutral_flexibility : float
        A dimensionless flexibility eigenvalue larger than this in magnitude (a
        stiffness below its inverse, in units of F/L, of either sign) is a
        critical or neutral mode, not an unstable one: the sign of a stiffness
        that small is not determined at the solver's tolerance.

    Returns
    -------
    StabilityReport
    """
    try:
        matrix = flexibility(solver, result, problem)
    except ValueError as error:
        if not result.success:
            raise
        return StabilityReport(False, 0, True, float("nan"), float("nan"), float("nan"), 0,
                               f"critical: {error}")
    symmetric = 0.5 * (matrix + matrix.T)
    skew = 0.5 * (matrix - matrix.T)
    eigenvalues = np.linalg.eigvalsh(symmetric)
    scale = float(np.abs(eigenvalues).max(initial=0.0))
    asymmetry = float(np.linalg.norm(skew)) / max(float(np.linalg.norm(symmetric)), 1e-300)
    # the symmetric part is as uncertain as the discrete system is non-conservative:
    # eigenvalues within the skew part's norm of zero are not counted
    noise = max(tolerance * scale, _spectral_norm(skew))
    # a (near-)zero stiffness: a critical point, or a continuous family of equilibria (a perfectly
    # round buckled rod may turn about its load axis). Its flexibility eigenvalue is huge and of
    # either sign: a state that moved within the solver's tolerance along the neutral direction flips
    # it (+1.9e11 by chord steps, -3.6e12 by Broyden steps on the buckled column), so it is not counted as
    # an unstable mode
    neutral = np.abs(eigenvalues) > neutral_flexibility
    negative = int(np.sum((eigenvalues < -noise) & ~neutral))
    smallest, largest = float(eigenvalues[0]), float(eigenvalues[-1])
    critical = bool(neutral.any())
    stable = negative == 0 and not critical
    if negative:
        message = (f"UNSTABLE: {negative} unstable mode{'s' if negative > 1 else ''} "
                   f"(smallest flexibility eigenvalue {smallest:.3g}; asymmetry {asymmetry:.1e})")
    elif critical:
        softest = float(eigenvalues[np.argmax(np.abs(eigenvalues))])
        message = (f"critical or neutral: a near-zero stiffness mode (flexibility {softest:.3g}); "
                   "no negative mode")
    else:
        message = (f"stable (softest stiffness ~ {1.0 / largest:.3g} in units of F/L; asymmetry {asymmetry:.1e})")
    friction = (problem or solver.problem).friction
    if friction is not None and friction.coefficient > 0:
        # friction is not conservative: there is no energy whose Hessian this measures
        message += ("; with friction this linearises the friction law at this state (slipping crossings go "
                    "on slipping, sticking ones stick), so it is indicative only (docs/stability.md)")
    return StabilityReport(stable, negative, critical, smallest, largest, asymmetry, matrix.shape[1], message)
