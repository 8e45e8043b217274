"""The closest pose to a far target: a start near it and the exact curvature of the reduced objective.

Far from the workspace, the closest pose of the tip lies on the workspace's boundary, where the
tip Jacobian by the rod lengths has rank 2 (measured on the paper's robot: singular values 25,
18 and 0 mm/mm, no limit active) and the remaining error is about 100 mm. There Gauss-Newton's
model ``J^T J`` has no curvature along the boundary's normal directions, and the second-order
term ``-sum_i e_i d^2 p_i / dL^2`` of the Hessian of ``|e|^2 / 2`` is what holds the optimum:
a Gauss-Newton search crawls (50 iterations, still 0.2 mm from the optimum per iteration on the
paper's robot). Two pieces here:

- :func:`constant_curvature_start`: the rod lengths of the constant-curvature configuration whose
  kinematic tip comes closest to the target within the strokes
  (:func:`rodbot.description.configuration.closest_constant_curvature`), milliseconds to find;
- :class:`ReducedCurvature`: that second-order term exactly, at a solved equilibrium, from the
  optimisation NLP's own Hessian of the Lagrangian (the one Ipopt uses): with the adjoint
  ``lambda = -g_x^-T grad_x f`` and ``Z = [dx/du; I]``, the reduced Hessian is
  ``Z^T H_L(lambda) Z``, one Hessian evaluation and one transposed back-substitution with the
  equilibrium's factorisation.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from rodbot.description.configuration import closest_constant_curvature, length_change_matrix
from rodbot.description.problem import Problem
from rodbot.formulation.optimisation import LENGTH_SCALE, POSE_SCALE
from rodbot.tasks.optimise import Objective, StaticsOptimiser
from rodbot.tasks.sensitivity import equilibrium_factorisation
from rodbot.tasks.targets import ActuationBounds, IKTarget


def constant_curvature_start(problem: Problem, target: np.ndarray, bounds: ActuationBounds
                             ) -> tuple[np.ndarray, float]:
    """Rod lengths [m] (rod_count,) of the constant-curvature configuration closest to `target`, and its
    kinematic distance [m] (the unloaded arcs' tip; the statics' deflection is not in it)."""
    robot = problem.robot
    planar, distance = closest_constant_curvature(robot, target, bounds.length_lower, bounds.length_upper)
    lengths = robot.reference_rod_lengths() + length_change_matrix(robot) @ planar
    return np.clip(lengths, bounds.length_lower, bounds.length_upper), distance


class ReducedCurvature:
    """Second-order term of the reduced pose objective's Hessian, from the optimisation NLP (see the module).

    Parameters
    ----------
    optimiser : StaticsOptimiser
        With the rod lengths as unknowns (its Ipopt solver's ``nlp_hess_l`` is used; nothing is built).
    """

    def __init__(self, optimiser: StaticsOptimiser) -> None:
        if not optimiser.opt.promotes_rod_lengths:
            raise ValueError("optimiser: the rod lengths must be its unknowns")
        self.optimiser = optimiser
        self._hessian = optimiser.ipopt_function("nlp_hess_l")
        self._gradient = optimiser.ipopt_function("nlp_grad_f")
        self.slice = optimiser.opt.unknown_slices["rod_lengths"]
        # the Hessian's CSC pattern, kept, and its values written by CasADi straight into a numpy
        # array (DM.sparse() converts through Python lists: 18 ms of the 56 ms of one evaluation on
        # the paper's robot; DM.nonzeros() 2.6 ms of 16.5)
        pattern = self._hessian.sparsity_out(0)
        self._pattern = (np.array(pattern.row()), np.array(pattern.colind()), (pattern.size1(), pattern.size2()))
        # Ipopt's Hessian holds the upper triangle only
        self._upper = not sp.tril(sp.csc_matrix((np.ones(pattern.nnz()), *self._pattern[:2]),
                                                shape=self._pattern[2]), -1).nnz
        self._w = np.zeros(optimiser.opt.size)
        self._p = np.zeros(optimiser.opt.p.numel())
        self._lam_f = np.ones(1)
        self._lam_g = np.zeros(optimiser.opt.g.numel())
        self._values = np.zeros(pattern.nnz())
        self._buffer, self._evaluate = self._hessian.buffer()
        for i, argument in enumerate((self._w, self._p, self._lam_f, self._lam_g)):
            self._buffer.set_arg(i, memoryview(argument))  # type: ignore[call-arg, arg-type]
        self._buffer.set_res(0, memoryview(self._values))  # type: ignore[call-arg, arg-type]

    def __call__(self, problem: Problem, target: IKTarget, lengths: np.ndarray, state: np.ndarray,
                 params: np.ndarray, jacobian: np.ndarray, reuse_within: float = 0.0,
                 state_derivative: np.ndarray | None = None) -> np.ndarray:
        """``H - J^T J`` of ``|e / 1 mm|^2 / 2`` by the rod lengths in mm, at a solved `state` at `lengths` [m].

        Parameters
        ----------
        problem : Problem
            Loads and gravity.
        target : IKTarget
            Position only (the orientation term is left out).
        lengths : numpy.ndarray
            Rod lengths [m], shape (rods,).
        state : numpy.ndarray
            Solved scaled statics state at `lengths`.
        params : numpy.ndarray
            The forward NLP's parameters at `lengths`.
        jacobian : numpy.ndarray
            Tip position Jacobian by the rod lengths [m/m], shape (3, rods) (``J^T J`` is subtracted).
        reuse_within : float
            Use the forward solver's stored factorisation of dg/dx when it was made within this
            distance (max norm, scaled state) of `state` (e.g. the one the tip Jacobian was just
            taken with); 0 factorises afresh (the exact curvature).
        state_derivative : numpy.ndarray, optional
            dx/dL of the scaled state by the rod lengths [1/m], shape (n_x, rods), if already
            solved with the same factorisation (:func:`rodbot.tasks.sensitivity.state_derivative_at`).

        Returns
        -------
        numpy.ndarray
            Shape (rods, rods), dimensionless (mm of error squared per mm^2 of rod length).
        """
        optimiser = self.optimiser
        forward = optimiser.forward
        n = forward.nlp.variable_count
        solved = problem.with_rod_lengths(lengths)
        # pose term alone, weight 1: |e|^2 / (2 POSE_SCALE^2)
        p = optimiser.parameters(solved, Objective(pose=1.0), IKTarget(target.position), lengths)
        w = self._w
        w[:n] = state
        w[self.slice] = (lengths - problem.robot.reference_rod_lengths()) / LENGTH_SCALE
        gradient = np.asarray(self._gradient(w, p)[1]).ravel()
        lu = equilibrium_factorisation(forward, state, params, reuse_within)
        self._p[:] = p
        self._lam_g[:n] = -lu.solve(gradient[:n], trans="T")  # the adjoint; the other rows' multipliers are 0
        self._evaluate()
        rows, colind, shape = self._pattern
        h = sp.csc_matrix((self._values, rows, colind), shape=shape)
        if state_derivative is None:
            rhs = -np.asarray(forward.nlp.parameter_derivative(state, params, forward.nlp.parameter_slices()
                                                               ["rod_lengths"].start + np.arange(lengths.size)))
            state_derivative = lu.solve(rhs)
        z = np.zeros((optimiser.opt.size, lengths.size))
        z[:n] = state_derivative * LENGTH_SCALE  # scaled state per mm of rod length
        z[np.arange(self.slice.start, self.slice.stop), np.arange(lengths.size)] = 1.0
        reduced = z.T @ (h @ z)
        if self._upper:  # Ipopt's Hessian holds the upper triangle U only: H = U + U^T - diag(U)
            reduced = reduced + reduced.T - (z.T * h.diagonal()) @ z
        a = jacobian * (LENGTH_SCALE / POSE_SCALE)
        return np.asarray(0.5 * (reduced + reduced.T) - a.T @ a)

