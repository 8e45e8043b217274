"""Forward statics by shooting: the paper's method (its Sec. 2.4, Table 2, Fig. 2).

An independent solver of the same model as the collocation NLP
(:mod:`rodbot.formulation.statics_nlp`), and the baseline rodbot is measured
against. It guesses the unknowns of the paper's Table 2, integrates every rod
segment from disk to disk with :func:`scipy.integrate.solve_ivp`, and corrects
the guess by Newton's method until the disk equations hold. The
first guess is the paper's constant-curvature preprocessing (its Fig. 2).

Unknowns (Table 2; frictionless, so the axial components of every jump vanish
and are eliminated instead of solved for):

- backbone at the base: internal force n and moment m (6);
- every actuation rod at the base: n (3), and m_x, m_y (2) with m_z = 0 plus
  the twist angle gamma (1) for a torsion-free start, or m (3) for a clamped
  one;
- every actuation rod at every intermediate disk it slides through: the jump
  of n and of m in the disk's x-y plane (2 + 2) and the crossing arc length
  s (1).

The backbone is fixed to every disk, so a disk's pose is the backbone's pose
at that disk, and each intermediate disk's force and moment balance gives the
backbone's force and moment after the disk in closed form (Eqs. 6-9 solved for
the backbone term). Equations (as many as unknowns):

- at every intermediate crossing: the rod is at its hole (3) and
  perpendicular to the disk (2) (Eq. 10);
- at its end disk every actuation rod is clamped: position (3), orientation (3);
- the tip disk's force and moment balance (6).

Within a segment the internal force is known in closed form,
n(s) = n0 - rho A g (s - s0), and the state [p, q, m] is integrated with
:func:`rodbot.model.rod.rod_rhs`. The Jacobian is exact up to the integration
tolerance: the variational equations of every segment (sensitivities of its
end state to its start state, start force and length) are integrated together
with the state in the same :func:`~scipy.integrate.solve_ivp` call, and chained
through the crossings by the chain rule (forward mode). This replaces the
finite-difference Jacobian of the plain method, which would cost one
integration of the whole robot per unknown.

Variants (``ShootingOptions.variant``):

- ``"single"``: the paper's single shooting, as above. Every rod is integrated
  from the base to its end disk, and its pose is carried through the crossings.
- ``"reset"`` (default): shooting reset at every intermediate crossing, i.e.
  multiple shooting at the disks. A rod restarts at its hole, perpendicular to
  the disk. Its unknowns there are the twist angle gamma about its axis, the
  force n and the moment m after the crossing (world frame), and the crossing
  arc length s: 8 per crossing instead of the paper's 5. The equations are that
  the arriving rod is at the hole (3) with the leaving orientation (3: Eq. 10
  plus twist continuity), and that the axial force and moment are continuous
  (2: frictionless). At a solution both variants give the same statics. The
  reset variant differs from the paper in one way only: the integration restarts
  at every disk instead of running along the whole rod.

Why the reset: a rod under tension T behaves like a string with bending
boundary layers, so its lateral modes grow like exp(sqrt(T / EI) s). With
single shooting this growth runs along the whole rod. On the paper's robot
(Conf1, 100 g, 4 disks per module) the Jacobian at the solution has a condition
number of 8.4e12 (2.5e9 after row and column equilibration). Newton's basin
shrinks with the tension: continuation from the straight state needs steps of
1e-3 in the load fraction at 40 % load. With the reset the growth runs over one
segment only: 3.3e9 (2.5e6 equilibrated), and continuation steps of 0.03-0.1.
The smallest singular vector in both variants is the prestress mode of
MODEL_NOTES.md: a uniform tension in one module's rods balanced by the backbone,
which only the rods' axial compliance resists.

Root finding (``root_method``): damped Newton with the exact Jacobian
(default); MINPACK's hybr / lm are kept for comparison. A cold solve first runs
Newton from the constant-curvature guess. On the paper's robot this fails: that
guess puts the rods' tensions newtons away from the solution, and Newton's step
along the prestress mode is enormous. The solve then continues from the straight
state (actuation, gravity and loads ramped together, secant predictor, Newton
corrector), as the collocation solver does when its direct solve fails. Neither
column scaling (``least_squares(x_scale="jac")``, trf or lm) nor Powell's hybrid
method got there from the constant-curvature guess in 100-200 evaluations.

Only robots whose backbone runs from the base through every disk to the tip
are supported (not a parallel robot without a backbone).

Status: it agrees with collocation to about 1e-10 of the length on the
cantilever, the single module and the paper's robot. The paper's robot was
checked in Conf1-Conf4 at 4 disks per module, with and without gravity and a
100 g tip weight (tests/test_shooting.py). A cold solve there takes 30-60 s,
against 0.1-0.3 s for collocation (docs/benchmarks.md). A solve that does not
meet ``tolerance`` is reported as a failure (``success`` False), never as a
result. ``iterations`` counts Jacobian evaluations (one integration of the
robot with its variational equations each).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from rodbot.description.errors import ProblemError
from rodbot.description.problem import Problem
from rodbot.model.constant_curvature import ConstantCurvatureShape, rod_lengths_to_configuration
from rodbot.model.quaternion import (matrix_to_quaternion, quaternion_conjugate, quaternion_product,
                                     quaternion_to_matrix, rotations, twist_quaternion)
from rodbot.model.rod import STATE_SIZE, rod_rhs
from rodbot.model.scales import Scales
from rodbot.model.topology import Topology, build_topology
from rodbot.results.result import RodResult, StaticsResult

_SENS = STATE_SIZE + 3 + 1  # columns of a segment's sensitivity: start state, start force, length
_AUG = STATE_SIZE * (1 + _SENS)  # state plus its sensitivities, per rod


@dataclass(frozen=True)
class ShootingOptions:
    """Settings of the shooting solver.

    Parameters
    ----------
    tolerance : float
        Required largest scaled residual (positions in robot lengths, forces
        in EI/L^2, moments in EI/L; the same scales as the collocation NLP).
        ``success`` is only True if it is met.
    rtol, atol : float
        Relative and absolute (scaled state) tolerance of ``solve_ivp``.
    integrator : str
        ``solve_ivp`` method.
    variant : str
        ``"single"``: the paper's single shooting (Table 2 unknowns; every rod
        is integrated from the base to its end disk, its pose carried through
        the crossings). ``"reset"``: shooting reset at every intermediate
        crossing (multiple shooting at the disks): a rod restarts at its hole,
        perpendicular to the disk, with unknown twist, force and moment, and
        the crossing equations become continuity of pose and of the axial
        force and moment (see the module docstring).
    root_method : str
        ``"newton"``: damped Newton with the exact Jacobian at every iterate;
        or a :func:`scipy.optimize.root` method: ``"hybr"`` (MINPACK's Powell
        hybrid method: exact Jacobian at the start, Broyden updates after) or
        ``"lm"`` (Levenberg-Marquardt, exact Jacobian every iteration).
    max_evaluations : int
        Limit on Newton iterations (``"newton"``) or residual evaluations
        (scipy methods) of the direct solve.
    continuation_tolerance, continuation_iterations, continuation_rtol :
        Scaled residual to which intermediate continuation steps are solved, the
        iteration limit of each step, and the ``solve_ivp`` rtol of those steps
        (the final step uses ``tolerance`` and ``rtol``).
    continuation : bool
        Ramp actuation and loads from the straight state if a cold solve fails
        (as the collocation solver does).
    continuation_steps : int
        Initial number of equal ramp steps.
    max_halvings : int
        Consecutive failed (halved) continuation steps allowed before giving up.
    max_time : float, optional
        Wall-clock limit [s] of one solve; the continuation stops (and the
        solve fails) once it is exceeded. None: no limit.
    verbose : bool
        Print the continuation steps.
    max_rhs_calls : int
        Right-hand side evaluations allowed per segment integration; a wild
        iterate that exceeds them counts as a failed evaluation.
    """

    tolerance: float = 1e-9
    rtol: float = 1e-10
    atol: float = 1e-12
    integrator: str = "DOP853"
    variant: str = "reset"
    root_method: str = "newton"
    max_evaluations: int = 30
    continuation_tolerance: float = 1e-6
    continuation_iterations: int = 6
    continuation_rtol: float = 1e-8
    max_time: float | None = None
    verbose: bool = False
    max_rhs_calls: int = 20000
    max_halvings: int = 8
    continuation: bool = True
    continuation_steps: int = 8


# ---------------------------------------------------------------------------- CasADi pieces
@lru_cache(maxsize=None)
def _segment_rhs(rods: int, sensitivities: bool) -> ca.Function:
    """RHS of `rods` segments integrated together over normalised arc length tau in [0, 1].

    Per rod the parameters are [n0 (3), length, f (3), compliance_bt (3), compliance_se (3)];
    the force is n(tau) = n0 - f length tau. With `sensitivities` the state of each rod is
    augmented by S = d x / d [x0, n0, length] (10 x 14, column-major), whose derivative is the
    variational equation S' = (d rhs / d x) S + d rhs / d [n0, length].
    """
    rhs = rod_rhs()
    x = ca.SX.sym("x", STATE_SIZE)
    tau = ca.SX.sym("tau")
    par = ca.SX.sym("par", 13)
    n0, length, f, cbt, cse = par[0:3], par[3], par[4:7], par[7:10], par[10:13]
    dx = rhs(x, n0 - f * length * tau, length, cbt, cse)
    if sensitivities:
        s = ca.SX.sym("s", STATE_SIZE, _SENS)
        a = ca.jacobian(dx, x)
        b = ca.jacobian(dx, ca.vertcat(n0, length))
        ds = a @ s + ca.horzcat(ca.SX.zeros(STATE_SIZE, STATE_SIZE), b)
        single = ca.Function("seg", [ca.vertcat(x, ca.vec(s)), tau, par], [ca.vertcat(dx, ca.vec(ds))])
        size = _AUG
    else:
        single = ca.Function("seg", [x, tau, par], [dx])
        size = STATE_SIZE
    many = single.map(rods)
    xs = ca.SX.sym("xs", size * rods)
    pars = ca.SX.sym("pars", 13 * rods)
    out = many(ca.reshape(xs, size, rods), tau, ca.reshape(pars, 13, rods))
    return ca.Function("segments", [tau, xs, pars], [ca.vec(out)])


def _with_jacobian(name: str, inputs: list[ca.SX], outputs: list[ca.SX]) -> ca.Function:
    """Function returning the outputs and the Jacobian of each output w.r.t. all inputs stacked."""
    stacked = ca.vertcat(*inputs)
    outs = [ca.vertcat(o) for o in outputs]
    jacs = [ca.jacobian(o, stacked) for o in outs]
    return ca.Function(name, inputs, outs + jacs)


@lru_cache(maxsize=None)
def _crossing_function(length_scale: float, force_scale: float) -> ca.Function:
    """A sliding rod crossing an intermediate disk (Eq. 10 and the jump conditions).

    Inputs: rod state x (10), disk (backbone) state xd (10), hole (3), scaled jumps j (4)
    = [n_x, n_y, m_x, m_y] in the disk frame. Outputs: residual (5: position / L, rod tangent
    in the disk x-y plane), moment after the crossing (3), force jump (3), force (3) and moment
    about the disk centre (3) the rod applies to the disk; then the Jacobians of each output
    with respect to [x, xd, j] (the hole is a constant).
    """
    x = ca.SX.sym("x", STATE_SIZE)
    xd = ca.SX.sym("xd", STATE_SIZE)
    hole = ca.SX.sym("hole", 3)
    jump = ca.SX.sym("jump", 4)
    rd = quaternion_to_matrix(xd[3:7] / ca.norm_2(xd[3:7]))
    rr = quaternion_to_matrix(x[3:7])
    residual = ca.vertcat((x[0:3] - xd[0:3] - rd @ hole) / length_scale, (rd.T @ rr[:, 2])[0:2])
    dn = rd[:, 0:2] @ jump[0:2] * force_scale
    dm = rd[:, 0:2] @ jump[2:4] * (force_scale * length_scale)
    moment_after = x[7:10] + dm
    disk_moment = dm + ca.cross(x[0:3] - xd[0:3], dn)
    stacked = ca.vertcat(x, xd, jump)
    outs = [residual, moment_after, dn, dn, disk_moment]
    return ca.Function("crossing", [x, xd, hole, jump], outs + [ca.jacobian(o, stacked) for o in outs])


@lru_cache(maxsize=None)
def _reset_crossing_function(length_scale: float, force_scale: float) -> ca.Function:
    """A sliding rod crossing an intermediate disk, its state reset there (``variant="reset"``).

    Inputs: rod state x (10) and force n (3) arriving at the disk, disk (backbone) state
    xd (10), hole (3), scaled unknowns c (7) = [twist angle gamma, force after / F (3),
    moment after / (F L) (3)] (world frame). The rod leaves the disk at its hole with
    orientation R_disk Rz(gamma). Outputs: residual (8: arriving position - hole / L (3),
    vector part of the relative quaternion of the arriving and leaving orientations (3),
    continuity of the axial force / F and moment / (F L) in the disk frame (2)), the state
    after the crossing (10), the force after (3), the force (3) and moment about the disk
    centre (3) the rod applies to the disk; then the Jacobians of each output with respect
    to [x, n, xd, c] (the hole is a constant).
    """
    x = ca.SX.sym("x", STATE_SIZE)
    n = ca.SX.sym("n", 3)
    xd = ca.SX.sym("xd", STATE_SIZE)
    hole = ca.SX.sym("hole", 3)
    c = ca.SX.sym("c", 7)
    qd = xd[3:7] / ca.norm_2(xd[3:7])
    rd = quaternion_to_matrix(qd)
    q_after = quaternion_product(qd, twist_quaternion(c[0]))
    n_after = c[1:4] * force_scale
    m_after = c[4:7] * (force_scale * length_scale)
    dn, dm = n_after - n, m_after - x[7:10]
    residual = ca.vertcat((x[0:3] - xd[0:3] - rd @ hole) / length_scale,
                          quaternion_product(quaternion_conjugate(q_after), x[3:7])[1:4],
                          rd[:, 2].T @ dn / force_scale, rd[:, 2].T @ dm / (force_scale * length_scale))
    x_after = ca.vertcat(xd[0:3] + rd @ hole, q_after, m_after)
    disk_moment = dm + ca.cross(x[0:3] - xd[0:3], dn)
    stacked = ca.vertcat(x, n, xd, c)
    outs = [residual, x_after, n_after, dn, disk_moment]
    return ca.Function("reset_crossing", [x, n, xd, hole, c], outs + [ca.jacobian(o, stacked) for o in outs])


@lru_cache(maxsize=None)
def _clamp_function(length_scale: float) -> ca.Function:
    """A rod clamped at its end disk: position (3) / L and orientation (3) residuals.

    Inputs: rod state x (10), disk state xd (10), hole (3), rod force at its end n (3).
    Outputs: residual (6), force and moment (about the disk centre) the rod applies to
    the disk, and their Jacobians with respect to [x, xd, n].
    """
    x = ca.SX.sym("x", STATE_SIZE)
    xd = ca.SX.sym("xd", STATE_SIZE)
    hole = ca.SX.sym("hole", 3)
    n = ca.SX.sym("n", 3)
    qd = xd[3:7] / ca.norm_2(xd[3:7])
    rd = quaternion_to_matrix(qd)
    relative = quaternion_product(quaternion_conjugate(qd), x[3:7])
    residual = ca.vertcat((x[0:3] - xd[0:3] - rd @ hole) / length_scale, relative[1:4])
    force = -n
    moment = -x[7:10] + ca.cross(x[0:3] - xd[0:3], force)
    stacked = ca.vertcat(x, xd, n)
    outs = [residual, force, moment]
    return ca.Function("clamp", [x, xd, hole, n], outs + [ca.jacobian(o, stacked) for o in outs])


# ---------------------------------------------------------------------------- layout
@dataclass
class _RodLayout:
    """Where the unknowns of one rod live in the unknown vector (scaled)."""

    rod: int
    force: slice                # base force (3)
    moment: slice               # base moment: 3 (clamped) or m_x, m_y (2, twist free)
    twist: int | None           # base twist angle (free twist only)
    jumps: list[slice]          # per intermediate crossing k = 1..K-1: [n_x, n_y, m_x, m_y] (single)
    #                             or [gamma, n (3), m (3)] after the crossing (reset)
    arcs: list[int]             # per intermediate crossing k = 1..K-1: arc length s_k / L


class ShootingSolver:
    """Forward statics of one robot by shooting (the paper's method), a baseline and a check.

    Parameters
    ----------
    problem : Problem
        Defines the robot and strain model; its actuation and loads are the
        defaults of :meth:`solve`. Its collocation settings only set how densely
        the result's rods are sampled (the same points as the collocation solver).
    options : ShootingOptions, optional
        Solver settings.

    Raises
    ------
    ValueError
        If the backbone does not run from the base to the tip.

    Examples
    --------
    >>> from rodbot import load_problem
    >>> from rodbot.tasks.shooting import ShootingSolver
    >>> problem = load_problem("problems/paper_robot.toml")      # doctest: +SKIP
    >>> result = ShootingSolver(problem).solve()                 # doctest: +SKIP
    >>> result.success, result.tip_position                      # doctest: +SKIP
    """

    def __init__(self, problem: Problem, options: ShootingOptions | None = None) -> None:
        start = time.perf_counter()
        if problem.friction is not None and problem.friction.coefficient > 0:
            raise ProblemError("friction", "the shooting solver has the frictionless model only (the paper's "
                               "shooting has no friction law here); use the collocation solver, or turn friction "
                               "off (--set friction.enabled=false)")
        self.problem = problem
        self.options = options or ShootingOptions()
        self.topology: Topology = build_topology(problem.robot, problem.discretization, problem.strain_model)
        rods = self.topology.rods
        last = self.topology.disk_count - 1
        if not rods or rods[0].kind != "backbone" or rods[0].disks != tuple(range(last + 1)) or \
                any(r.kind == "backbone" for r in rods[1:]):
            raise ValueError("shooting needs a backbone from the base through every disk to the tip "
                             "(robots without a backbone are not supported)")
        self.scales = Scales.of(self.topology)
        if self.options.variant not in ("single", "reset"):
            raise ValueError(f"options.variant: {self.options.variant!r}; valid: 'single', 'reset'")
        self._reset = self.options.variant == "reset"
        self._build_layout()
        self._crossing = _crossing_function(self.scales.length, self.scales.force)
        self._reset_crossing = _reset_crossing_function(self.scales.length, self.scales.force)
        self._clamp = _clamp_function(self.scales.length)
        # rods active in each step from disk d to d + 1 (all rods start at the base)
        self._active = [[r for r, rod in enumerate(rods) if rod.disks[-1] > d] for d in range(last)]
        for rods_in_step in {len(a) for a in self._active}:
            _segment_rhs(rods_in_step, True)
            _segment_rhs(rods_in_step, False)
        self.build_time = time.perf_counter() - start
        self.evaluations = 0
        self.jacobian_evaluations = 0

    def _build_layout(self) -> None:
        size = 6  # backbone base force and moment
        self._layout: list[_RodLayout] = []
        for r, rod in enumerate(self.topology.rods[1:], start=1):
            force = slice(size, size + 3)
            size += 3
            free = rod.start_twist == "free"
            moment = slice(size, size + (2 if free else 3))
            size += 2 if free else 3
            twist = None
            if free:
                twist, size = size, size + 1
            jumps, arcs = [], []
            block = 7 if self._reset else 4
            for _ in range(1, rod.segment_count):
                jumps.append(slice(size, size + block))
                arcs.append(size + block)
                size += block + 1
            self._layout.append(_RodLayout(r, force, moment, twist, jumps, arcs))
        self.unknown_count = size
        self._scale = np.ones(size)
        self._scale[0:3] = self.scales.force
        self._scale[3:6] = self.scales.moment
        for lay in self._layout:
            self._scale[lay.force] = self.scales.force
            self._scale[lay.moment] = self.scales.moment
            for j in lay.jumps:
                self._scale[j] = np.concatenate([[1.0], np.repeat([self.scales.force, self.scales.moment], 3)]) \
                    if self._reset else np.repeat([self.scales.force, self.scales.moment], 2)
            for a in lay.arcs:
                self._scale[a] = self.scales.length

    # ------------------------------------------------------------------ public API
    def solve(self, problem: Problem | None = None, warm_start: StaticsResult | None = None) -> StaticsResult:
        """Solve the statics of `problem` (default: the one the solver was built for).

        Parameters
        ----------
        problem : Problem, optional
            Same robot and strain model as the solver's; new rod lengths,
            gravity and loads.
        warm_start : StaticsResult, optional
            A previous shooting result of this solver to start from. Without it
            the solve starts cold from the constant-curvature guess.

        Returns
        -------
        StaticsResult
            ``method="shooting"``; check ``success``: a failed solve is returned, not raised.
        """
        problem = self._compatible(problem or self.problem)
        start = time.perf_counter()
        self.evaluations = self.jacobian_evaluations = 0
        if warm_start is not None and warm_start.method == "shooting" and \
                warm_start.solution.size == self.unknown_count and np.all(np.isfinite(warm_start.solution)):
            z0 = warm_start.solution.copy()
        else:
            z0 = self.initial_guess(problem)
        setup = self._setup(problem, 1.0)
        z, ok, status, iterations = self._root(z0, setup)
        message = f"{self.options.root_method}: {status}"
        steps = 0
        if not ok and self.options.continuation:
            z_c, ok_c, steps, its = self._continuation(problem)
            iterations += its
            if ok_c:
                z, ok = z_c, True
                message = (f"cold solve failed ({message}); converged by continuation from the straight "
                           f"state in {steps} steps")
                status = "converged by continuation"
            else:
                message = f"cold solve failed ({message}); continuation from the straight state failed too"
        solve_time = time.perf_counter() - start
        return self._result(problem, setup, z, ok, status, message, iterations, solve_time, steps)

    def residual(self, z: np.ndarray, problem: Problem | None = None) -> np.ndarray:
        """Scaled residual of scaled unknowns `z` (see the module docstring for their order)."""
        setup = self._setup(self._compatible(problem or self.problem), 1.0)
        return self._evaluate(np.asarray(z, dtype=float), setup, jacobian=False)["residual"]

    def jacobian(self, z: np.ndarray, problem: Problem | None = None) -> np.ndarray:
        """Jacobian of :meth:`residual` by the variational equations."""
        setup = self._setup(self._compatible(problem or self.problem), 1.0)
        return self._evaluate(np.asarray(z, dtype=float), setup, jacobian=True)["jacobian"]

    # ------------------------------------------------------------------ problem data
    def _compatible(self, problem: Problem) -> Problem:
        same_robot = problem.robot is self.problem.robot or repr(problem.robot) == repr(self.problem.robot)
        if not (same_robot and problem.strain_model == self.problem.strain_model):
            raise ValueError("problem: this solver was built for another robot or strain model; "
                             "build a new ShootingSolver for it")
        return problem

    def _setup(self, problem: Problem, fraction: float) -> dict:
        """Rod lengths, gravity and disk wrenches, scaled by `fraction` from the straight state."""
        robot = problem.robot
        reference = robot.reference_rod_lengths()
        masses = np.array([0.0] + [robot.modules[robot.module_of_disk(d)].disk_mass
                                   for d in range(1, robot.disk_count)])
        gravity = fraction * problem.gravity
        wrenches = fraction * problem.disk_wrenches()
        wrenches[:3] += masses[None, :] * gravity[:, None]  # disk weights at the disk centres
        return {"rod_lengths": reference + fraction * (problem.rod_lengths - reference), "gravity": gravity,
                "wrenches": wrenches}

    # ------------------------------------------------------------------ the shooting map
    def _evaluate(self, z: np.ndarray, setup: dict, jacobian: bool, dense: bool = False) -> dict:
        """Integrate the robot from the base to the tip for unknowns `z`.

        Returns the scaled residual, with `jacobian` its Jacobian, and with `dense` the
        sampled rods and crossing data for the result.
        """
        self.evaluations += 1
        self.jacobian_evaluations += int(jacobian)
        topology, scales = self.topology, self.scales
        rods = topology.rods
        nz = self.unknown_count
        zp = z * self._scale  # physical unknowns
        lengths_total = setup["rod_lengths"]
        gravity = setup["gravity"]
        wrenches = setup["wrenches"]
        last = topology.disk_count - 1

        # ---- per-rod running state, force, and derivatives ----
        x = [np.zeros(STATE_SIZE) for _ in rods]
        n = [np.zeros(3) for _ in rods]
        dx = [np.zeros((STATE_SIZE, nz)) for _ in rods] if jacobian else None
        dn = [np.zeros((3, nz)) for _ in rods] if jacobian else None
        arcs = []  # per rod: crossing arc lengths (physical) and d/dz rows
        darcs = []
        # backbone start: clamped at the base centre
        x[0][3] = 1.0
        x[0][7:10] = zp[3:6]
        n[0] = zp[0:3].copy()
        if jacobian:
            dn[0][:, 0:3] = np.eye(3) * scales.force
            dx[0][7:10, 3:6] = np.eye(3) * scales.moment
        arcs.append(np.concatenate([[0.0], np.cumsum(rods[0].reference_lengths)]))
        darcs.append(None)
        for lay in self._layout:
            rod = rods[lay.rod]
            hole = rod.holes[:, 0]
            x[lay.rod][0:3] = hole
            n[lay.rod] = zp[lay.force].copy()
            if jacobian:
                dn[lay.rod][:, lay.force] = np.eye(3) * scales.force
            if lay.twist is not None:
                gamma = z[lay.twist]
                x[lay.rod][3:7] = [np.cos(gamma / 2), 0.0, 0.0, np.sin(gamma / 2)]
                x[lay.rod][7:9] = zp[lay.moment]
                if jacobian:
                    dx[lay.rod][3, lay.twist] = -0.5 * np.sin(gamma / 2)
                    dx[lay.rod][6, lay.twist] = 0.5 * np.cos(gamma / 2)
                    dx[lay.rod][7:9, lay.moment] = np.eye(2) * scales.moment
            else:
                x[lay.rod][3] = 1.0
                x[lay.rod][7:10] = zp[lay.moment]
                if jacobian:
                    dx[lay.rod][7:10, lay.moment] = np.eye(3) * scales.moment
            s = np.concatenate([[0.0], [zp[a] for a in lay.arcs], [lengths_total[rod.actuation_index]]])
            arcs.append(s)
            ds = np.zeros((len(s), nz))
            for k, a in enumerate(lay.arcs, start=1):
                ds[k, a] = scales.length
            darcs.append(ds)
        layout_of = {lay.rod: lay for lay in self._layout}

        residuals: list[np.ndarray] = []
        jac_rows: list[np.ndarray] = []
        samples = {r: [] for r in range(len(rods))} if dense else None
        crossing_data = {r: [] for r in range(len(rods))} if dense else None
        if dense:
            for r in range(len(rods)):
                crossing_data[r].append((n[r].copy(), x[r][7:10].copy()))  # after start, before = 0

        for d in range(last):
            active = self._active[d]
            count = len(active)
            weights = [rods[r].section.mass_per_length * gravity for r in active]
            seg_len = [arcs[r][d + 1] - arcs[r][d] for r in active]
            pars = np.concatenate([np.concatenate([n[r], [seg_len[i]], weights[i], rods[r].compliance_bt,
                                                   rods[r].compliance_se]) for i, r in enumerate(active)])
            if jacobian:
                eye = np.zeros((STATE_SIZE, _SENS))
                eye[:, :STATE_SIZE] = np.eye(STATE_SIZE)
                y0 = np.concatenate([np.concatenate([x[r], eye.ravel(order="F")]) for r in active])
                size = _AUG
            else:
                y0 = np.concatenate([x[r] for r in active])
                size = STATE_SIZE
            function = _segment_rhs(count, jacobian)
            atol = np.tile(np.concatenate([np.full(3, scales.length * self.options.atol),
                                           np.full(4, self.options.atol),
                                           np.full(3, scales.moment * self.options.atol),
                                           np.full(size - STATE_SIZE, 1e30)]), count)

            calls = [0]

            def fun(t, y, function=function, pars=pars, calls=calls):
                calls[0] += 1
                if calls[0] > self.options.max_rhs_calls:  # a wild iterate: fail instead of crawling
                    raise _IntegrationFailure(f"more than {self.options.max_rhs_calls} right-hand side "
                                              f"evaluations on the segments after disk {d}")
                return np.asarray(function(t, y, pars)).ravel()

            t_eval = None
            if dense:
                points = [rods[r].elements[d] * self.problem.discretization.samples_per_element for r in active]
                t_eval = np.linspace(0.0, 1.0, max(points) + 1)
            sol = solve_ivp(fun, (0.0, 1.0), y0, method=self.options.integrator, rtol=setup.get("rtol", self.options.rtol),
                            atol=atol, t_eval=t_eval)
            if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
                raise _IntegrationFailure(f"integration of the segments from disk {d} to {d + 1} failed: "
                                          f"{sol.message}")
            y_end = sol.y[:, -1]
            for i, r in enumerate(active):
                block = y_end[i * size:(i + 1) * size]
                if dense:
                    ys = sol.y[i * size:i * size + STATE_SIZE]
                    forces = n[r][:, None] - np.outer(weights[i], seg_len[i] * sol.t)
                    samples[r].append((arcs[r][d] + seg_len[i] * sol.t, ys, forces, d == 0))
                if jacobian:
                    sens = block[STATE_SIZE:].reshape(STATE_SIZE, _SENS, order="F")
                    dl = (darcs[r][d + 1] - darcs[r][d]) if darcs[r] is not None else np.zeros(nz)
                    dx[r] = sens[:, :STATE_SIZE] @ dx[r] + sens[:, STATE_SIZE:STATE_SIZE + 3] @ dn[r] \
                        + np.outer(sens[:, -1], dl)
                    dn[r] = dn[r] - np.outer(weights[i], dl)
                x[r] = block[:STATE_SIZE].copy()
                n[r] = n[r] - weights[i] * seg_len[i]

            # ---- at disk d + 1: crossings, clamps, and the disk balance ----
            disk = d + 1
            xd = x[0]
            dxd = dx[0] if jacobian else None
            force_on_disk = wrenches[:3, disk].copy()
            moment_on_disk = wrenches[3:, disk].copy()
            dforce = np.zeros((3, nz)) if jacobian else None
            dmoment = np.zeros((3, nz)) if jacobian else None
            for r in active[1:]:
                rod, lay = rods[r], layout_of[r]
                hole = rod.holes[:, disk]
                if rod.disks[-1] == disk:  # clamp
                    out = self._clamp(x[r], xd, hole, n[r])
                    res, f_disk, m_disk = (np.asarray(o).ravel() for o in out[:3])
                    residuals.append(res)
                    if jacobian:
                        jr, jf, jm = (np.asarray(o) for o in out[3:])
                        chain = [dx[r], dxd, dn[r]]
                        jac_rows.append(_chain(jr, chain))
                        dforce += _chain(jf, chain)
                        dmoment += _chain(jm, chain)
                    if dense:
                        crossing_data[r].append((n[r].copy(), x[r][7:10].copy(), "end"))
                elif self._reset:
                    k = disk
                    block = lay.jumps[k - 1]
                    out = self._reset_crossing(x[r], n[r], xd, hole, z[block])
                    res, x_after, n_after, f_disk, m_disk = (np.asarray(o).ravel() for o in out[:5])
                    residuals.append(res)
                    if jacobian:
                        jres, jx, jn, jf, jm = (np.asarray(o) for o in out[5:])
                        ec = np.zeros((7, nz))
                        ec[:, block] = np.eye(7)
                        chain = [dx[r], dn[r], dxd, ec]
                        jac_rows.append(_chain(jres, chain))
                        dforce += _chain(jf, chain)
                        dmoment += _chain(jm, chain)
                        dx[r], dn[r] = _chain(jx, chain), _chain(jn, chain)
                    if dense:
                        crossing_data[r].append((n_after - n[r], x_after[7:10] - x[r][7:10]))
                    x[r], n[r] = x_after, n_after
                else:
                    k = disk  # crossing index of this rod (all rods start at the base)
                    jumps = z[lay.jumps[k - 1]]
                    out = self._crossing(x[r], xd, hole, jumps)
                    res, m_after, f_jump, f_disk, m_disk = (np.asarray(o).ravel() for o in out[:5])
                    residuals.append(res)
                    m_before = x[r][7:10].copy()
                    if jacobian:
                        jres, jm_after, jf_jump, jf, jm = (np.asarray(o) for o in out[5:])
                        ej = np.zeros((4, nz))
                        ej[:, lay.jumps[k - 1]] = np.eye(4)
                        chain = [dx[r], dxd, ej]
                        jac_rows.append(_chain(jres, chain))
                        dforce += _chain(jf, chain)
                        dmoment += _chain(jm, chain)
                        dx[r] = dx[r].copy()
                        dx[r][7:10] = _chain(jm_after, chain)
                        dn[r] = dn[r] + _chain(jf_jump, chain)
                    x[r][7:10] = m_after
                    n_before = n[r].copy()
                    n[r] = n[r] + f_jump
                    if dense:
                        crossing_data[r].append((n[r] - n_before, m_after - m_before))
                force_on_disk += f_disk
                moment_on_disk += m_disk
            # backbone: fixed to the disk, at its centre
            if disk < last:
                n_before, m_before = n[0].copy(), x[0][7:10].copy()
                n[0] = n[0] - force_on_disk
                x[0][7:10] = x[0][7:10] - moment_on_disk
                if jacobian:
                    dn[0] = dn[0] - dforce
                    dx[0] = dx[0].copy()
                    dx[0][7:10] = dx[0][7:10] - dmoment
                if dense:
                    crossing_data[0].append((n[0] - n_before, x[0][7:10] - m_before))
            else:
                residuals.append((force_on_disk - n[0]) / scales.force)
                residuals.append((moment_on_disk - x[0][7:10]) / scales.moment)
                if jacobian:
                    jac_rows.append((dforce - dn[0]) / scales.force)
                    jac_rows.append((dmoment - dx[0][7:10]) / scales.moment)
                if dense:
                    crossing_data[0].append((n[0].copy(), x[0][7:10].copy(), "end"))

        out = {"residual": np.concatenate(residuals)}
        if jacobian:
            out["jacobian"] = np.vstack(jac_rows)
        if dense:
            out["samples"], out["crossings"], out["arcs"] = samples, crossing_data, arcs
        return out

    # ------------------------------------------------------------------ root finding
    def _root(self, z0: np.ndarray, setup: dict, tolerance: float | None = None,
              max_iterations: int | None = None) -> tuple[np.ndarray, bool, str, int]:
        """Solve residual(z) = 0 from z0; returns (z, success, status, Jacobian evaluations).

        ``root_method="newton"``: Newton's method with the exact Jacobian at every
        iterate and an Armijo backtracking line search on the 2-norm of the scaled
        residual (a trial point whose integration fails counts as no decrease).
        ``"hybr"`` and ``"lm"``: :func:`scipy.optimize.root` (MINPACK).
        """
        tolerance = self.options.tolerance if tolerance is None else tolerance
        max_iterations = self.options.max_evaluations if max_iterations is None else max_iterations
        if self.options.root_method == "newton":
            return self._newton(z0, setup, tolerance, max_iterations)

        def fun(z):
            try:
                return self._evaluate(z, setup, jacobian=False)["residual"]
            except _IntegrationFailure:
                return np.full(self.unknown_count, 1e6)

        def jac(z):
            try:
                return self._evaluate(z, setup, jacobian=True)["jacobian"]
            except _IntegrationFailure:
                return np.eye(self.unknown_count)

        before = self.jacobian_evaluations
        try:
            if self.options.root_method == "lm":
                sol = root(fun, z0, jac=jac, method="lm",
                           options={"maxiter": max_iterations, "xtol": 1e-14, "ftol": 1e-14})
            else:
                sol = root(fun, z0, jac=jac, method="hybr", options={"maxfev": max_iterations, "xtol": 1e-13})
        except Exception as error:  # noqa: BLE001 - a failed solve is returned, not raised
            return z0, False, f"root finding raised {type(error).__name__}: {error}", 0
        z = np.asarray(sol.x, dtype=float)
        residual = fun(z) if np.all(np.isfinite(z)) else np.full(self.unknown_count, np.inf)
        worst = np.max(np.abs(residual), initial=0.0)
        ok = bool(np.all(np.isfinite(residual)) and worst <= tolerance)
        return z, ok, f"{sol.message.strip()} (max scaled residual {worst:.2e})", \
            self.jacobian_evaluations - before

    def _newton(self, z: np.ndarray, setup: dict, tolerance: float,
                max_iterations: int) -> tuple[np.ndarray, bool, str, int]:
        """Damped Newton iteration (see :meth:`_root`)."""
        try:
            out = self._evaluate(z, setup, jacobian=True)
        except _IntegrationFailure as error:
            return z, False, f"the start could not be integrated: {error}", 1
        residual, evaluations = out["residual"], 1
        for _ in range(max_iterations):
            worst = np.max(np.abs(residual), initial=0.0)
            if worst <= tolerance:
                return z, True, f"Newton converged (max scaled residual {worst:.2e})", evaluations
            try:
                step = np.linalg.solve(out["jacobian"], -residual)
            except np.linalg.LinAlgError:
                return z, False, f"singular shooting Jacobian (max scaled residual {worst:.2e})", evaluations
            norm, damping = np.linalg.norm(residual), 1.0
            while True:
                try:
                    trial = self._evaluate(z + damping * step, setup, jacobian=True)
                    evaluations += 1
                    if np.linalg.norm(trial["residual"]) <= (1.0 - 1e-4 * damping) * norm:
                        break
                except _IntegrationFailure:
                    evaluations += 1
                damping /= 4.0
                if damping < 1e-3:
                    return z, False, f"line search failed (max scaled residual {worst:.2e})", evaluations
            z, out, residual = z + damping * step, trial, trial["residual"]
        worst = np.max(np.abs(residual), initial=0.0)
        ok = worst <= tolerance
        return z, bool(ok), f"Newton {'converged' if ok else 'iteration limit'} (max scaled residual " \
            f"{worst:.2e})", evaluations

    def _continuation(self, problem: Problem) -> tuple[np.ndarray, bool, int, int]:
        """Ramp actuation and loads from the straight robot to `problem`.

        Each step starts from a predictor (the tangent -J^-1 dr/dlambda, by a finite
        difference in lambda, for the first step; the secant through the last two
        solutions after that) and is corrected to ``continuation_tolerance`` (the final
        step to ``tolerance``); the step grows by 1.3 after a success and is halved
        after a failure (at most ``max_halvings`` times in a row). Returns (z, success, steps, Jacobian evaluations).
        """
        fraction = 0.0
        z = self.initial_guess(problem, fraction=0.0)
        step, steps, evaluations, halvings = 1.0 / self.options.continuation_steps, 0, 0, 0
        previous: tuple[float, np.ndarray] | None = None
        started = time.perf_counter()
        while fraction < 1.0:
            if self.options.max_time is not None and time.perf_counter() - started > self.options.max_time:
                return z, False, steps, evaluations
            target = min(1.0, fraction + step)
            if previous is not None:
                guess = z + (target - fraction) / (fraction - previous[0]) * (z - previous[1])
            else:
                try:
                    out = self._evaluate(z, self._setup(problem, fraction), jacobian=True)
                    h = 1e-6
                    shifted = self._evaluate(z, self._setup(problem, fraction + h), jacobian=False)["residual"]
                    guess = z + (target - fraction) * -np.linalg.solve(out["jacobian"],
                                                                      (shifted - out["residual"]) / h)
                    evaluations += 1
                except (_IntegrationFailure, np.linalg.LinAlgError):
                    guess = z
            final = target >= 1.0
            setup = self._setup(problem, target)
            if not final:
                setup["rtol"] = self.options.continuation_rtol
            z_new, ok, _, its = self._root(guess, setup, self.options.tolerance if final else
                                           self.options.continuation_tolerance, self.options.continuation_iterations)
            evaluations += its
            steps += 1
            if self.options.verbose:
                print(f"continuation {fraction:.3f} -> {target:.3f}: {'ok' if ok else 'failed'}, {its} evaluations")
            if ok:
                previous = (fraction, z)
                z, fraction = z_new, target
                step, halvings = step * 1.3, 0
            else:
                halvings += 1
                step /= 2.0
                if halvings > self.options.max_halvings:
                    return z, False, steps, evaluations
        return z, True, steps, evaluations

    # ------------------------------------------------------------------ initial guess
    def initial_guess(self, problem: Problem | None = None, fraction: float = 1.0) -> np.ndarray:
        """Scaled unknowns from the constant-curvature shape of the rod lengths (the paper's Fig. 2).

        The configuration is the least-squares constant-curvature fit of the rod lengths.
        On that shape every rod's bending moment is ``K_bt u``; the rods' axial
        forces T are the smallest that balance, at the middle of every module, the
        bending moments of all rods crossing it plus the moment of the loads and disk
        weights beyond; the backbone carries the rest of the force. A rod under tension T
        on an arc of curvature kappa is pushed sideways by each disk by
        ``T kappa * segment length``; the moment jumps follow the change of curvature
        between modules; the crossing arc lengths follow the offset of each rod from
        the backbone.
        """
        problem = self._compatible(problem or self.problem)
        setup = self._setup(problem, fraction)
        robot, topology, scales = problem.robot, self.topology, self.scales
        rods = topology.rods
        shape = ConstantCurvatureShape(robot, rod_lengths_to_configuration(robot, setup["rod_lengths"]))
        arc = robot.disk_arc_lengths()
        last = topology.disk_count - 1
        z = np.zeros(self.unknown_count)
        poses = [shape.pose(s) for s in arc]

        # ---- axial forces: balance the moments at mid-module sections ----
        modules = len(robot.modules)
        module_start = np.concatenate([[0.0], np.cumsum([m.length for m in robot.modules])])
        actuation = [lay.rod for lay in self._layout]
        rows, rhs = [], []
        for v in range(modules):
            s_mid = 0.5 * (module_start[v] + module_start[v + 1])
            p_mid, r_mid = shape.pose(s_mid)
            u = shape.curvature(s_mid)
            required = np.zeros(3)  # moment the rods' axial forces must supply, world frame
            for r, rod in enumerate(rods):
                if arc[rod.disks[-1]] > s_mid:
                    required -= r_mid @ (rod.section.bending_stiffness * u)
            for disk in range(1, last + 1):
                if arc[disk] > s_mid:
                    required += np.cross(poses[disk][0] - p_mid, setup["wrenches"][:3, disk]) \
                        + setup["wrenches"][3:, disk]
            row = np.zeros((2, len(actuation)))
            for i, r in enumerate(actuation):
                rod = rods[r]
                if arc[rod.disks[-1]] > s_mid:
                    lever = r_mid @ rod.holes[:, 0]
                    row[:, i] = (r_mid.T @ np.cross(lever, r_mid[:, 2]))[:2]
            rows.append(row)
            rhs.append((r_mid.T @ required)[:2])
        tension = np.zeros(len(actuation))
        if actuation:
            tension, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)

        # ---- per rod: base force and moment, jumps, crossing arc lengths ----
        total_force = setup["wrenches"][:3, 1:].sum(axis=1)
        total_moment = sum(np.cross(poses[d][0], setup["wrenches"][:3, d]) + setup["wrenches"][3:, d]
                           for d in range(1, last + 1))
        for r, rod in enumerate(rods):
            total_force = total_force + rod.section.mass_per_length * setup["gravity"] * \
                (setup["rod_lengths"][rod.actuation_index] if rod.actuation_index is not None
                 else rod.reference_lengths.sum())
        base_force_sum, base_moment_sum = np.zeros(3), np.zeros(3)
        for i, lay in enumerate(self._layout):
            rod = rods[lay.rod]
            # a rod under tension T runs nearly straight between disks: its force is T along the chord
            points = np.column_stack([poses[d][0] + poses[d][1] @ rod.holes[:, k] for k, d in enumerate(rod.disks)])
            chords = np.diff(points, axis=1)
            chords /= np.linalg.norm(chords, axis=0)
            force = tension[i] * chords[:, 0]
            moment = rod.section.bending_stiffness * shape.curvature(0.0)
            z[lay.force] = force / scales.force
            z[lay.moment] = (moment[:2] if lay.twist is not None else moment) / scales.moment
            base_force_sum += force
            base_moment_sum += moment + np.cross(rod.holes[:, 0], force)
            # crossing arc lengths: a rod offset by h from an arc of curvature u is shorter by 1 - (u x e3).h
            segs = []
            for k in range(rod.segment_count):
                mid = 0.5 * (arc[rod.disks[k]] + arc[rod.disks[k + 1]])
                hole = 0.5 * (rod.holes[:, k] + rod.holes[:, k + 1])
                segs.append(rod.reference_lengths[k] * (1.0 - np.cross(shape.curvature(mid), [0, 0, 1.0]) @ hole))
            segs = np.array(segs) * setup["rod_lengths"][rod.actuation_index] / np.sum(segs)
            cumulative = np.cumsum(segs)
            for k in range(1, rod.segment_count):
                z[lay.arcs[k - 1]] = cumulative[k - 1] / scales.length
                s_disk = arc[rod.disks[k]]
                rotation = poses[rod.disks[k]][1]
                # the disk turns the rod's force from one chord to the next, and its bending moment
                # from one module's curvature to the next
                jump_n = rotation.T @ (tension[i] * (chords[:, k] - chords[:, k - 1]))
                jump_m = rod.section.bending_stiffness * (shape.curvature(s_disk + 1e-9)
                                                          - shape.curvature(s_disk - 1e-9))
                if self._reset:  # the state after the crossing: untwisted, force along the next chord
                    moment_after = rotation @ (rod.section.bending_stiffness * shape.curvature(s_disk + 1e-9))
                    z[lay.jumps[k - 1]] = np.concatenate([[0.0], tension[i] * chords[:, k] / scales.force,
                                                          moment_after / scales.moment])
                else:
                    z[lay.jumps[k - 1]] = np.concatenate([jump_n[:2] / scales.force, jump_m[:2] / scales.moment])
        # backbone: what the rods do not carry at the base
        z[0:3] = (total_force - base_force_sum) / scales.force
        z[3:6] = (total_moment - base_moment_sum) / scales.moment
        return z

    # ------------------------------------------------------------------ result
    def _result(self, problem: Problem, setup: dict, z: np.ndarray, success: bool, status: str, message: str,
                iterations: int, solve_time: float, steps: int) -> StaticsResult:
        topology = self.topology
        disk_count = topology.disk_count
        try:  # the same integration (with sensitivities) as the converged iterate, so the same residual
            out = self._evaluate(z, setup, jacobian=True, dense=True)
        except _IntegrationFailure as error:
            return self._failed(problem, z, f"{message}; {error}", iterations, solve_time, steps)
        residual = out["residual"]
        if not np.all(np.isfinite(residual)) or np.max(np.abs(residual)) > self.options.tolerance:
            success = False
        tip = residual[-6:]
        rods = []
        disk_p = np.zeros((3, disk_count))
        disk_r = np.zeros((3, 3, disk_count))
        for r, rod in enumerate(topology.rods):
            arc_l, states, forces = [], [], []
            for arcs_k, ys, fs, first in out["samples"][r]:
                take = slice(0, None) if first else slice(1, None)
                arc_l.append(arcs_k[take])
                states.append(ys[:, take])
                forces.append(fs[:, take])
            state = np.hstack(states)
            rotation = rotations(state[3:7])
            crossing = out["crossings"][r]
            reaction_f = np.zeros((3, len(rod.disks)))
            reaction_m = np.zeros((3, len(rod.disks)))
            for k, entry in enumerate(crossing):
                if k == 0:
                    reaction_f[:, k], reaction_m[:, k] = -entry[0], -entry[1]
                elif len(entry) == 3:  # end: the rod applies -n, -m; the disk applies n, m
                    reaction_f[:, k], reaction_m[:, k] = entry[0], entry[1]
                else:
                    reaction_f[:, k], reaction_m[:, k] = -entry[0], -entry[1]
            crossing_arcs = np.asarray(out["arcs"][r], dtype=float)
            base_force = forces[0][:, 0].copy()
            rods.append(RodResult(
                name=rod.name, kind=rod.kind, disks=rod.disks, arc_length=np.concatenate(arc_l),
                position=state[:3], rotation=rotation, force=np.hstack(forces), moment=state[7:],
                segment_lengths=np.diff(crossing_arcs), crossing_arc_lengths=crossing_arcs,
                reaction_force=reaction_f, reaction_moment=reaction_m, base_force=base_force,
                base_axial_force=float(base_force @ rotation[:, 2, 0])))
            if r == 0:
                # disk poses are the backbone's at the disks: the samples at segment ends
                ends = np.searchsorted(rods[0].arc_length, crossing_arcs - 1e-12 * self.scales.length)
                ends = np.clip(ends, 0, rods[0].arc_length.size - 1)
                disk_p = rods[0].position[:, ends].copy()
                disk_r = rods[0].rotation[:, :, ends].copy()
        return StaticsResult(
            success=bool(success), status=status, message=message, iterations=int(iterations),
            build_time=self.build_time, solve_time=solve_time, method="shooting", continuation_steps=steps,
            tip_position=disk_p[:, -1].copy(), tip_rotation=disk_r[:, :, -1].copy(), disk_positions=disk_p,
            disk_rotations=disk_r, rods=tuple(rods), rod_lengths=problem.rod_lengths.copy(),
            max_residual=float(np.max(np.abs(residual), initial=0.0)),
            force_residual=float(np.max(np.abs(tip[:3])) * self.scales.force),
            moment_residual=float(np.max(np.abs(tip[3:])) * self.scales.moment),
            verification_deviation=float("nan"), solution=z.copy(), multipliers=np.zeros(0))

    def _failed(self, problem: Problem, z: np.ndarray, message: str, iterations: int, solve_time: float,
                steps: int) -> StaticsResult:
        """A failed result whose shape could not even be integrated (NaN fields)."""
        count = self.topology.disk_count
        nan3 = np.full(3, np.nan)
        return StaticsResult(
            success=False, status="integration failed", message=message, iterations=int(iterations),
            build_time=self.build_time, solve_time=solve_time, method="shooting", continuation_steps=steps,
            tip_position=nan3, tip_rotation=np.full((3, 3), np.nan), disk_positions=np.full((3, count), np.nan),
            disk_rotations=np.full((3, 3, count), np.nan), rods=(), rod_lengths=problem.rod_lengths.copy(),
            max_residual=float("inf"), force_residual=float("inf"), moment_residual=float("inf"),
            solution=z.copy(), multipliers=np.zeros(0))


class _IntegrationFailure(RuntimeError):
    """solve_ivp failed on a segment."""


def _chain(jacobian: np.ndarray, derivatives: list[np.ndarray]) -> np.ndarray:
    """Chain rule: Jacobian w.r.t. stacked inputs times the inputs' derivatives w.r.t. the unknowns."""
    out, offset = 0.0, 0
    for d in derivatives:
        rows = d.shape[0]
        out = out + jacobian[:, offset:offset + rows] @ d
        offset += rows
    return out
