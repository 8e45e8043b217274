"""Inverse kinematics as one square system: the statics and the pose error, solved together by chord Newton.

When the robot has as many actuation unknowns as the target has equations (six rod lengths and a
full pose target, as on the continuum Stewart-Gough robot; three and a position target), the IK is
a square system of equations, as in Till's own solvers of that robot: the unknowns are the state x
and the rod lengths L, the equations the statics and the tip's pose error,

    G(x, u; p, tau) = [ g(x; L(u), p)                      ]
                      [ (p_tip(x) - p_target) / l          ]  = 0,      L(u) = L_ref + 1 mm * u,
                      [ 2 vec(q_target^* q_tip(x))         ]

with ``l`` the robot length (the NLP's length scale, as for the statics' positions) and the last
block, for a target with orientation, the vector part of the quaternion error (the rotation vector
to first order, zero exactly when the tip is at the target orientation, for either sign of the
stored quaternion). Its Jacobian is

    [ dg/dx    1 mm * dg/dL ]
    [ de/dx    0            ]

whose blocks exist already: dg/dx is the forward solver's constraint Jacobian and dg/dL the
NLP's rod-length block Jacobian (both built with the NLP and kept in the build cache), de/dx a
function of the tip's seven unknowns. The square functions are CasADi MX functions that call
those (with the rod-length parameters replaced by L(u)), so nothing is derived again: the build
takes milliseconds, needs no cache entry of its own, and evaluates the forward solver's compiled
library when that is in use.

One chord Newton solve (:class:`~rodbot.formulation.chord_newton.ChordNewton`) of G = 0 from the
previous point of a trajectory, with the factorisation of the augmented Jacobian kept across
points, costs about one warm forward solve: its first step is the first-order (implicit function
theorem) predictor of the new target. Nothing here knows the limits: the caller checks strokes,
force and material limits at the solution and solves again by a method that imposes them when one
is violated (:class:`rodbot.tasks.inverse.InverseSolver`, method ``"square"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rodbot.description.errors import ProblemError
from rodbot.formulation.chord_newton import ChordNewton, NewtonTimings
from rodbot.formulation.condensed_lu import collocation_blocks
from rodbot.formulation.optimisation import LENGTH_SCALE
from rodbot.model.quaternion import matrix_to_quaternion, quaternion_conjugate, quaternion_product
from rodbot.tasks.forward import ForwardSolver
from rodbot.tasks.targets import IKTarget

# a failing square solve (an unreachable target, a jump too far for Newton) gives up after this many
# factorisations, so that the fallback method is not kept waiting
MAX_FACTORISATIONS = 4
# the secant predictor combines the moves from the last SECANT_MOVES earlier solves (three points span a
# planar path's plane), with coefficients of at most MAX_EXTRAPOLATION (beyond it the start is the last solution)
SECANT_MOVES = 2
MAX_EXTRAPOLATION = 3.0
# before it, the unknowns are extrapolated along the path by a polynomial through up to this many last solves
# (degree one less), the highest degree whose extrapolation of the targets themselves lands within
# PATH_TOLERANCE of the new target's step and whose weights sum to at most MAX_PATH_WEIGHTS in magnitude
# (equal steps: 2 ** HISTORY - 1 = 127). On the benchmark's circle each degree takes about a tenth off the
# start's residual, from 1e-5 with the secant predictor alone to 2e-8 at degree five and 4e-9 at six, about
# where the converged states' own errors, amplified by the weights, stop it (degree seven gains nothing)
HISTORY = 7
PATH_TOLERANCE = 0.05
MAX_PATH_WEIGHTS = 130.0


def angle_between(first: np.ndarray, second: np.ndarray) -> float:
    """Angle [rad] of the rotation from `second` to `first` (rotation matrices, shape (3, 3)), in [0, pi].

    ``atan2(sin, cos)`` of the relative rotation (its axial vector and its trace): accurate at small
    angles, and a tenth of the time of ``scipy.spatial.transform.Rotation`` for one matrix.
    """
    relative = first @ second.T
    axial = 0.5 * np.array([relative[2, 1] - relative[1, 2], relative[0, 2] - relative[2, 0],
                            relative[1, 0] - relative[0, 1]])
    return float(np.arctan2(np.linalg.norm(axial), 0.5 * (np.trace(relative) - 1.0)))


def target_equations(target: IKTarget) -> int:
    """Number of equations of a tip target: 3 for a position, 6 for a position and orientation."""
    return 3 if target.rotation is None else 6


def path_extrapolation(targets: np.ndarray, target: np.ndarray) -> np.ndarray | None:
    """Weights of the last solves in a polynomial extrapolation along the path to `target`, or None.

    The path's parameter is the arc length of the polyline through `targets` (in the pose
    rows' units), continued by the distance from the last of them to `target`. Of the
    Lagrange extrapolations through the last m of them (m from all of them down to 3), the
    first whose weights sum to at most :data:`MAX_PATH_WEIGHTS` in magnitude and which
    extrapolates the targets themselves to within :data:`PATH_TOLERANCE` times the new step
    of `target` gives the weights (a path that turns sharply, or a step much longer than the
    ones before, has none). The same weights extrapolate the unknowns.

    Parameters
    ----------
    targets : numpy.ndarray
        The targets of the last solves, oldest first, shape (count, k).
    target : numpy.ndarray
        The new target, shape (k,).

    Returns
    -------
    numpy.ndarray or None
        Weights of the last m solves, oldest first, shape (m,); they sum to one.
    """
    step = float(np.linalg.norm(target - targets[-1]))
    if targets.shape[0] < 3 or step == 0.0:
        return None
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(targets, axis=0), axis=1))])
    new = arc[-1] + step
    if np.any(np.diff(arc) <= 0.0):
        return None  # a repeated target: no parameter along the path
    for m in range(targets.shape[0], 2, -1):
        nodes = arc[-m:]
        # Lagrange: l_j = prod over i != j of (s - s_i) / (s_j - s_i); s is beyond every node
        differences = nodes[:, None] - nodes[None, :]
        np.fill_diagonal(differences, 1.0)
        ahead = new - nodes
        weights = np.prod(ahead) / ahead / np.prod(differences, axis=1)
        if np.abs(weights).sum() > MAX_PATH_WEIGHTS:
            continue
        if np.linalg.norm(weights @ targets[-m:] - target) <= PATH_TOLERANCE * step:
            return weights
    return None


@dataclass(frozen=True)
class SquareOutcome:
    """End of a square solve.

    Attributes
    ----------
    lengths : numpy.ndarray
        Rod lengths [m], shape (rod_count,).
    state : numpy.ndarray
        Scaled NLP state, shape (n_x,).
    converged : bool
        max |G| within the forward solver's tolerance (statics and pose rows alike).
    iterations, factorisations : int
    residual : float
        max |G| at the end.
    statics_residual : numpy.ndarray
        The statics equations g(x; L) at the end, shape (n_x,) (for the result, without a re-evaluation).
    """

    lengths: np.ndarray
    state: np.ndarray
    converged: bool
    iterations: int
    factorisations: int
    residual: float
    statics_residual: np.ndarray


class SquareIK:
    """Chord Newton on the statics and the pose error together, for one kind of target (see the module docstring).

    Parameters
    ----------
    forward : ForwardSolver
        The forward solver whose NLP, constraint Jacobian and residual are used.
    orientation : bool
        Targets with orientation (6 equations) or position only (3).

    Raises
    ------
    ProblemError
        ``method``, if the rod lengths are not as many as the target's equations, or the robot has
        tendons or friction (their actuation and history are not rod lengths alone).
    """

    def __init__(self, forward: ForwardSolver, orientation: bool) -> None:
        nlp = forward.nlp
        self.forward = forward
        self.orientation = orientation
        lengths_slice = nlp.parameter_slices()["rod_lengths"]
        rods = lengths_slice.stop - lengths_slice.start
        equations = 6 if orientation else 3
        if rods != equations:
            raise ProblemError("method", f"the square IK needs as many rod lengths as target equations; this robot "
                               f"has {rods} rods and a {'pose' if orientation else 'position'} target has "
                               f"{equations} equations (use 'reduced_space' or 'nlp')")
        if nlp.topology.tendons:
            raise ProblemError("method", "the square IK moves rod lengths only; tendon robots use 'nlp'")
        if nlp.friction_crossings:
            raise ProblemError("method", "the square IK is for frictionless models (with friction the equilibrium "
                               "depends on the path); use 'reduced_space' or 'nlp'")
        self.reference = np.asarray(forward.problem.robot.reference_rod_lengths(), dtype=float)
        self._lengths_slice = lengths_slice
        n, n_p = nlp.variable_count, int(nlp.p.numel())
        self.state_count = n
        x, u = ca.MX.sym("x", n), ca.MX.sym("u", rods)
        p, tau = ca.MX.sym("p", n_p), ca.MX.sym("target", 7 if orientation else 3)
        promoted = ca.vertcat(p[:lengths_slice.start], ca.DM(self.reference) + LENGTH_SCALE * u, p[lengths_slice.stop:])
        pose, pose_jacobian = self._pose_functions(orientation)
        error, error_x = pose_jacobian(x, tau)
        g, g_x = forward.constraint_jacobian()(x, promoted)
        g_lengths = nlp.block_jacobian("rod_lengths")(x, promoted) * LENGTH_SCALE
        w, parameters = ca.vertcat(x, u), ca.vertcat(p, tau)
        residual = ca.Function("square_ik_residual", [w, parameters],
                               [ca.vertcat(forward.residual_function()(x, promoted), pose(x, tau))])
        jacobian = ca.Function("square_ik_jacobian", [w, parameters],
                               [ca.vertcat(g, error), ca.blockcat([[g_x, g_lengths], [error_x, ca.MX(equations, rods)]])],
                               ["x", "p"], ["g", "jac_g_x"])
        # the statics' collocation blocks are the augmented Jacobian's too (the rod-length columns and
        # pose rows only border them): the same condensed factorisation as the forward solve's
        structure = collocation_blocks(nlp) if forward.options.condensed_lu else None
        self.newton = ChordNewton(residual, jacobian, forward.options.tolerance, structure=structure)
        self.target_count = int(tau.numel())
        # the parameters a solve depends on (not the rod lengths, which it replaces by L(u)), then the target
        self._used = np.ones(n_p + self.target_count, dtype=bool)
        self._used[lengths_slice] = False
        # the last converged solves, oldest first, (parameters, unknowns): the secant predictor of the next
        self._solved: list[tuple[np.ndarray, np.ndarray]] = []
        # the target's entries in the units of the pose rows (position by the robot length, quaternion times 2)
        self._target_weights = np.concatenate([np.full(3, 1 / nlp.scales.length), np.full(self.target_count - 3, 2.0)])

    def _pose_functions(self, orientation: bool) -> tuple[ca.Function, ca.Function]:
        """(x, tau) -> the pose rows, and (x, tau) -> (the rows, their Jacobian by x): small SX functions."""
        nlp = self.forward.nlp
        x = ca.SX.sym("x", nlp.variable_count)
        tau = ca.SX.sym("target", 7 if orientation else 3)
        p_slice, q_slice = nlp.disk_pose_slices(nlp.topology.disk_count - 1)
        position = x[p_slice] * ca.DM(nlp.x_scale[p_slice])
        rows = [(position - tau[:3]) / nlp.scales.length]
        if orientation:
            quaternion = x[q_slice] * ca.DM(nlp.x_scale[q_slice])
            rows.append(2 * quaternion_product(quaternion_conjugate(tau[3:7]), quaternion)[1:])
        value = ca.vertcat(*rows)
        return (ca.Function("square_ik_pose", [x, tau], [value]),
                ca.Function("square_ik_pose_jacobian", [x, tau], [value, ca.jacobian(value, x)]))

    def _predicted(self, w0: np.ndarray, parameters: np.ndarray) -> np.ndarray:
        """The start of a solve from `w0`: a predictor where `w0` continues a trajectory, else `w0`.

        Where `w0` is the last solve's solution and the solves kept before it (at most
        :data:`HISTORY` in all) were converged at the same loads, the unknowns are first
        extrapolated along the path (:func:`path_extrapolation`: a polynomial in the targets'
        arc length through the last solves, where the targets follow it), then the new
        target's move from that extrapolation's target is written as a combination of the
        moves from the :data:`SECANT_MOVES` targets before the last one to the last,
        ``tau - tau_e ~ sum_j c_j (tau_k - tau_{k-j})`` (least squares, in the pose rows'
        units), and the start is ``w_e + sum_j c_j (w_k - w_{k-j})``. Without an extrapolation
        (``w_e, tau_e = w_k, tau_k``) this is the secant predictor, exact to first order in the
        step along a smooth planar path; the extrapolation of degree m makes it exact to order
        m there. Whatever the prediction leaves out is left to the chord Newton.
        """
        k = self.target_count
        solved = self._solved  # all at the same loads (see solve)
        if len(solved) < 2 or not self._same_loads(solved[-1][0], parameters):
            return w0
        w_last = solved[-1][1]
        if np.abs(w0 - w_last).max(initial=0.0) > 1e-9:
            return w0
        weights = self._target_weights
        targets = np.array([p[-k:] * weights for p, _ in solved])
        target = parameters[-k:] * weights
        # the start as a combination of the kept solves, sum_j a_j w_j (the a_j sum to one)
        combination = np.zeros(len(solved))
        combination[-1] = 1.0
        path = path_extrapolation(targets, target)
        if path is not None:
            combination[-path.size:] = path
        earlier = np.arange(max(0, len(solved) - 1 - SECANT_MOVES), len(solved) - 1)
        moves = (targets[-1] - targets[earlier]).T
        coefficients = np.linalg.lstsq(moves, target - combination @ targets, rcond=1e-3)[0]
        if not np.all(np.isfinite(coefficients)) or np.abs(coefficients).max(initial=0.0) > MAX_EXTRAPOLATION:
            return w0
        combination[-1] += coefficients.sum()
        combination[earlier] -= coefficients
        start = combination[-1] * w_last
        for a, (_, w) in zip(combination[:-1], solved[:-1]):
            if a != 0.0:
                start += a * w
        return start

    def forward_parameters(self, params: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """The forward NLP's parameters `params` with the rod lengths `lengths` [m] in their place.

        What :meth:`ForwardSolver.parameter_values` gives for the problem of `params` at those rod
        lengths (frictionless: nothing else depends on them), without packing them again.
        """
        out = np.array(params, dtype=float)
        out[self._lengths_slice] = lengths
        return out

    def _same_loads(self, first: np.ndarray, second: np.ndarray) -> bool:
        """Whether two parameter vectors of the square functions differ in their targets alone."""
        used, k = self._used, self.target_count
        return bool(np.array_equal(first[used][:-k], second[used][:-k]))

    @property
    def timings(self) -> NewtonTimings:
        """Time spent in each part of the square chord Newton iterations since the last reset (benchmarks)."""
        return self.newton.timings

    def reset(self) -> None:
        """Forget the kept factorisation (the next solve factorises afresh)."""
        self.newton.reset()
        self._solved.clear()

    def target_values(self, target: IKTarget) -> np.ndarray:
        """The target's parameters of the square functions: position [m], then its quaternion (w, x, y, z)."""
        if (target.rotation is None) == self.orientation:
            raise ProblemError("target.rotation", f"this square IK is built for {'pose' if self.orientation else 'position'}"
                               f" targets")
        if target.rotation is None:
            return target.position.copy()
        return np.concatenate([target.position, matrix_to_quaternion(target.rotation)])

    def solve(self, params: np.ndarray, target: IKTarget, lengths: np.ndarray, state: np.ndarray,
              max_iterations: int = 30) -> SquareOutcome:
        """Chord Newton on G = 0 from the rod lengths `lengths` [m] and the scaled state `state`.

        Parameters
        ----------
        params : numpy.ndarray
            The forward NLP's parameters (loads, gravity; their rod lengths are not used).
        target : IKTarget
        lengths : numpy.ndarray
            Starting rod lengths [m], shape (rod_count,).
        state : numpy.ndarray
            Starting scaled state, shape (n_x,), e.g. the previous point's equilibrium.
        max_iterations : int
        """
        w0 = np.concatenate([state, (np.asarray(lengths, dtype=float) - self.reference) / LENGTH_SCALE])
        parameters = np.concatenate([params, self.target_values(target)])
        outcome = self.newton.solve(self._predicted(w0, parameters), parameters, max_iterations,
                                    max_factorisations=MAX_FACTORISATIONS)
        n = self.state_count
        converged = bool(outcome.converged and np.all(np.isfinite(outcome.x)))
        if converged:
            # the kept solves share their loads: a solve at other loads starts the history again
            same = bool(self._solved) and self._same_loads(self._solved[-1][0], parameters)
            kept = self._solved[1 - HISTORY:] if same else []
            self._solved = [*kept, (parameters, outcome.x.copy())]
        else:
            self._solved.clear()
        return SquareOutcome(self.reference + LENGTH_SCALE * outcome.x[n:], outcome.x[:n].copy(), converged,
                             outcome.iterations, outcome.factorisations, outcome.residual, outcome.g[:n].copy())
