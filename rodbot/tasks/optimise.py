"""Optimisation on the statics NLP with Ipopt: build once, re-solve with new targets and limits.

:class:`StaticsOptimiser` wraps one :class:`OptimisationNLP` (the statics
equations with promoted inputs, limit rows and a weighted objective) in one
Ipopt solver with CasADi's exact Hessian of the Lagrangian. Targets, weights
and reference poses are parameters and limits are bounds, so a new target or
a new set of limits never rebuilds anything. Every solve starts from a solved
forward equilibrium (a point that satisfies the statics equations), or from a
previous solution with its multipliers.

What makes Ipopt converge here (measured on the paper's robot, docs/optimisation.md):

- ``bound_relax_factor = 0``: Ipopt otherwise relaxes every bound by 1e-8
  relative, and hard limits would not hold exactly;
- the unknowns and rows are scaled to order one by the NLP's scales, and the
  tip error of the objective is measured in millimetres;
- MUMPS with AMD ordering and without its scaling preprocessing, as for the
  square system (:func:`rodbot.tasks.forward.square_system_options`);
- a start on the equilibrium manifold and within the limits: a start outside
  a limit reaches it by a limit homotopy (each limit moved from the start's
  value to its own in steps), so that every solve starts feasible;
- with such starts, a smaller initial barrier parameter (``mu_init = 1e-3``):
  with Ipopt's default 0.1 a force-limited IK on one module wandered for 200
  iterations instead of converging in 17; with 1e-6 the barrier no longer
  lends curvature to the redundant directions of the rod lengths, and the
  first step of a redundant IK on the paper's robot went 1e3 (scaled) along them.
"""

from __future__ import annotations

import copy
import hashlib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np

from rodbot.description.errors import ProblemError
from rodbot.description.problem import DiskLoad, Problem
from rodbot.formulation.assembly import assemble_result
from rodbot.formulation.build_cache import cached_build
from rodbot.description.configuration import configuration_to_rod_lengths, rod_lengths_to_configuration
from rodbot.formulation.optimisation import LENGTH_SCALE, WEIGHTS, LimitRow, OptimisationNLP, Promotion
from rodbot.formulation.problem_values import parameter_values
from rodbot.model.quaternion import matrix_to_quaternion
from rodbot.results.optimisation import ActiveLimit, OptimisationResult
from rodbot.results.result import SolveOutcome, SolveStatus, StaticsResult
from rodbot.tasks.forward import ForwardSolver, SolverOptions, model_key, residual_is_small
from rodbot.tasks.sensitivity import state_derivative_at
from rodbot.tasks.stability import stability
from rodbot.tasks.targets import ActuationBounds, IKTarget

# a limit row counts as active within this distance of its bound (scaled units)
ACTIVE_WITHIN = 1e-6
# friction relaxation lengths [m] solved first with friction, as the forward solver does
FRICTION_RELAXATIONS = (1e-4, 1e-6)


@dataclass(frozen=True)
class Objective:
    """Weights of the objective's terms (:mod:`rodbot.formulation.optimisation`).

    Parameters
    ----------
    pose : float
        Tip pose error, ``(|dp|^2 + (l_o theta)^2) / (2 mm^2)``.
    load : float
        Minus the promoted load scale (in units of the NLP force scale).
    energy : float
        Elastic energy in units of F L.
    actuation : float
        Distance from the reference actuation, ``|dL / 1 mm|^2 / 2``.
    compliance : float
        Tip compliance along `compliance_direction`, in units of L / F (needs an optimiser built
        with ``compliance=True``).
    compliance_direction : tuple of float
        Direction of the tip force of the compliance, shape (3,) (normalised when used).
    """

    pose: float = 0.0
    load: float = 0.0
    energy: float = 0.0
    actuation: float = 0.0
    compliance: float = 0.0
    compliance_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def vector(self) -> np.ndarray:
        """The weights in the order of ``WEIGHTS``, shape (5,)."""
        return np.array([getattr(self, name) for name in WEIGHTS], dtype=float)

    def direction(self) -> np.ndarray:
        """The unit compliance direction, shape (3,)."""
        direction = np.asarray(self.compliance_direction, dtype=float)
        norm = float(np.linalg.norm(direction))
        if direction.shape != (3,) or not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"objective.compliance_direction: a non-zero 3-vector is needed, got "
                             f"{self.compliance_direction!r}")
        return direction / norm


@dataclass(frozen=True)
class LoadDirection:
    """The load a promoted load scale multiplies: a force (and moment) per newton on one disk.

    Parameters
    ----------
    disk : int
        Loaded disk.
    force : numpy.ndarray
        Force per unit load scale, shape (3,) [N/N].
    moment : numpy.ndarray
        Moment per unit load scale, shape (3,) [N m/N].
    """

    disk: int
    force: np.ndarray
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def wrench(self, disk_count: int) -> np.ndarray:
        """The unit wrench table, shape (6, disk_count)."""
        table = np.zeros((6, disk_count))
        table[:3, self.disk] = self.force
        table[3:, self.disk] = self.moment
        return table

    def applied(self, problem: Problem, load: float) -> Problem:
        """`problem` with `load` [N] times this direction added to its loads."""
        return problem.with_loads(problem.loads + (DiskLoad(self.disk, load * np.asarray(self.force, float),
                                                            load * np.asarray(self.moment, float)),))


@dataclass(frozen=True)
class Limits:
    """Hard limits of an optimisation; None switches a limit off.

    Parameters
    ----------
    actuation : ActuationBounds, optional
        Rod length (stroke), actuator force and tendon tension (or retraction) limits.
    material : bool
        Hold every rod below its material's allowable normal stress
        (``Material.allowable_stress`` / ``allowable_strain``; rods without one are unlimited).
    tip_deflection : float, optional
        Largest distance of the tip from ``reference_tip`` [m].
    reference_tip : numpy.ndarray, optional
        Shape (3,) [m], needed with ``tip_deflection``.
    target_distance : float, optional
        Largest distance of the tip from the target [m].
    tip_box : (numpy.ndarray, numpy.ndarray), optional
        Bounds (lower, upper) on the tip's offset from the target, shape (3,) each [m]: zeros put
        the tip exactly at the target, a box around zero keeps it in a region.
    load_upper : float
        Largest promoted load scale [N].
    unknowns : mapping of str to (numpy.ndarray, numpy.ndarray)
        Bounds (lower, upper) on promoted unknowns by promotion name, in physical units (e.g.
        ``{"configuration": (lower, upper)}`` in rad, shape (2 W,) each: ``[beta_1, phi_1, ...]``;
        equal bounds fix an entry); +-inf leaves an entry free.
    """

    actuation: ActuationBounds | None = None
    material: bool = True
    tip_deflection: float | None = None
    reference_tip: np.ndarray | None = None
    target_distance: float | None = None
    tip_box: tuple[np.ndarray, np.ndarray] | None = None
    load_upper: float = 1e6
    unknowns: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


@dataclass(frozen=True)
class OptimiserOptions:
    """Ipopt settings of :class:`StaticsOptimiser`.

    Parameters
    ----------
    tolerance : float
        Ipopt's ``tol`` and ``constr_viol_tol``.
    max_iterations : int
        Ipopt's iteration limit per solve.
    limit_tolerance : float
        A limit counts as held within this fraction of its scale.
    check_stability : bool
        Check the stability of the final equilibrium.
    homotopy_steps : int
        If the direct solve from a start outside the limits fails, the limits are reached in
        this many solves, each limit moving from the start's value to its own in equal steps.
    ipopt : dict
        Further Ipopt options, applied last.
    """

    tolerance: float = 1e-10
    max_iterations: int = 150
    limit_tolerance: float = 1e-6
    check_stability: bool = True
    homotopy_steps: int = 4
    ipopt: dict | None = None


def optimiser_ipopt_options(options: OptimiserOptions) -> dict:
    """CasADi/Ipopt options of the optimisation solver (exact Hessian; see the module docstring)."""
    ipopt = {"tol": options.tolerance, "constr_viol_tol": options.tolerance, "max_iter": options.max_iterations,
             "print_level": 0, "sb": "yes", "bound_relax_factor": 0.0,
             # every solve starts on the equilibrium manifold: a smaller initial barrier parameter
             # than Ipopt's 0.1 keeps it near that point, a much smaller one leaves the redundant
             # directions of the rod lengths without curvature (docs/optimisation.md)
             "mu_init": 1e-3,
             "mumps_pivot_order": 0, "mumps_permuting_scaling": 0, "mumps_scaling": 0}
    ipopt.update(options.ipopt or {})
    # no multipliers of the parameters: CasADi would derive the Lagrangian's gradient for them (0.7 s
    # of a solver built from the cache on the paper's robot); Ipopt's iterates do not use it
    return {"ipopt": ipopt, "print_time": False, "error_on_fail": False, "calc_lam_p": False, "no_nlp_grad": True}


# the derivative functions of Ipopt's solver that a build cache entry keeps: nlpsol's option, the function's name
DERIVATIVES = (("grad_f", "nlp_grad_f"), ("jac_g", "nlp_jac_g"), ("hess_lag", "nlp_hess_l"))


def optimiser_key(problem: Problem, rod_lengths: bool, load: bool, configuration: bool, tendons: bool,
                  compliance: bool, tip_box: bool) -> dict:
    """What an optimiser's build depends on: the key of its entry in the build cache.

    The statics NLP's key (:func:`rodbot.tasks.forward.model_key`), the flags of
    :class:`~rodbot.formulation.optimisation.OptimisationNLP` (what is promoted, the rows built)
    and the source of this module, which derives the functions; not the Ipopt options, which
    are given to the solver built from the entry. Arguments as :class:`StaticsOptimiser`'s,
    `load` whether a load direction is given.
    """
    return {**model_key(problem), "kind": "optimisation", "rod_lengths": rod_lengths, "load": load,
            "configuration": configuration, "tendons": tendons, "compliance": compliance, "tip_box": tip_box,
            "optimiser_source": hashlib.sha256(Path(__file__).read_bytes()).hexdigest()}


def _oracle(opt: OptimisationNLP) -> dict:
    """nlpsol's symbolic problem of `opt`."""
    return {"x": opt.w, "p": opt.p, "f": opt.f, "g": opt.g}


class IterationCap(ca.Callback):
    """Ipopt's iteration callback of :class:`StaticsOptimiser`: stops a solve after ``limit`` iterations.

    CasADi sets Ipopt's ``max_iter`` when the solver is built; this callback lowers it per solve
    (``StaticsOptimiser.solve(iteration_limit=...)``) without a rebuild. It returns 1 (stop) once
    it was called more than ``limit`` times since ``count`` was reset (Ipopt calls it once per
    iteration, the restoration phase's included; the stopped runs measured reported 44 to 47
    iterations for a limit of 50).

    Parameters
    ----------
    unknowns, rows, parameters : int
        Sizes of the NLP's x, g and p.
    """

    def __init__(self, unknowns: int, rows: int, parameters: int) -> None:
        ca.Callback.__init__(self)
        self.sizes = {"x": unknowns, "lam_x": unknowns, "g": rows, "lam_g": rows, "f": 1, "lam_p": parameters}
        self.limit: int | None = None
        self.count = 0
        self.stopped = False
        self.construct("iteration_cap", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        size = self.sizes.get(ca.nlpsol_out(i))
        return ca.Sparsity(0, 0) if size is None else ca.Sparsity.dense(size)

    def eval(self, arg: Sequence[ca.DM]) -> list:
        self.count += 1
        self.stopped = self.limit is not None and self.count > self.limit
        return [1 if self.stopped else 0]


class StaticsOptimiser:
    """Optimisation problems on one robot's statics NLP.

    Parameters
    ----------
    problem : Problem
        Robot, discretisation, loads and gravity; its actuation is the default start.
    rod_lengths : bool
        Rod lengths are unknowns.
    load : LoadDirection, optional
        A load scale along this direction is an unknown.
    options : OptimiserOptions, optional
    forward : ForwardSolver, optional
        A forward solver of the same problem to share (its NLP is used).
    configuration : bool
        The module configurations ``[beta_w, phi_w]`` are unknowns (they set the rod lengths;
        not with `rod_lengths`).
    promotions : sequence of Promotion
        Further parameter blocks made unknowns (:class:`rodbot.formulation.optimisation.Promotion`).
    tendons : bool
        Tendon tensions (tension control) or retractions (displacement control) are unknowns.
    compliance : bool
        Carry the equilibrium's tangent along a tip force, so that the tip compliance can be an
        objective (``Objective.compliance``); the build takes about three times as long.
    tip_box : bool
        Build the rows of ``Limits.tip_box`` (the tip at the target, or in a box around it).

    Attributes
    ----------
    build_time : float
        Time to build (or load) this optimiser [s], the forward solver's build included if it is built here.
    from_cache : bool
        Whether the build came from the build cache (:mod:`rodbot.formulation.build_cache`): the
        optimisation NLP and the gradient, Jacobian and exact Hessian Ipopt would otherwise derive,
        keyed by :func:`optimiser_key`; the Ipopt options are not part of it. Not with custom
        `promotions`, a forward solver built without the cache or a Hessian approximation.
    """

    def __init__(self, problem: Problem, rod_lengths: bool = True, load: LoadDirection | None = None,
                 options: OptimiserOptions | None = None, forward: ForwardSolver | None = None,
                 configuration: bool = False, promotions: Sequence[Promotion] = (), tendons: bool = False,
                 compliance: bool = False, tip_box: bool = False) -> None:
        start = time.perf_counter()
        self.problem = problem
        self.options = options or OptimiserOptions()
        self.forward = forward or ForwardSolver(problem, SolverOptions(verify=False))
        self.load_direction = load
        self.nlp = self.forward.nlp
        ipopt_options = optimiser_ipopt_options(self.options)
        built: dict = {}
        # custom promotions (their own symbols and callables) and a Hessian other than the exact one: not cached
        cacheable = (not promotions and self.forward.options.tuned and self.forward.options.cache
                     and ipopt_options["ipopt"].get("hessian_approximation", "exact") == "exact")

        def build() -> dict:
            # the symbolic NLP, and Ipopt on it deriving the gradient, the Jacobian and the exact Hessian
            opt = OptimisationNLP(self.nlp, rod_lengths, load is not None, configuration, promotions, tendons,
                                  compliance, tip_box)
            cap = IterationCap(opt.size, opt.g.numel(), opt.p.numel())
            built.update(opt=opt, cap=cap, solver=ca.nlpsol("optimisation", "ipopt", _oracle(opt),
                                                            {**ipopt_options, "iteration_callback": cap}))
            if not cacheable:
                return {}
            stored = copy.copy(opt)  # the entry's copy leaves out the statics NLP, the forward entry's
            stored.nlp = None  # type: ignore[assignment]
            return {"opt": stored, **{option: built["solver"].get_function(name) for option, name in DERIVATIVES}}

        # tendons promoted on a robot without any: the same NLP as without
        key = optimiser_key(self.forward.problem, rod_lengths, load is not None, configuration,
                            tendons and bool(self.nlp.topology.tendons), compliance, tip_box)
        entry, self.from_cache = cached_build(key, build, use_cache=cacheable)
        if built:
            self.opt, self._cap, self._solver = built["opt"], built["cap"], built["solver"]
        else:  # from the cache: Ipopt on the stored NLP with the stored derivatives, nothing derived
            self.opt = entry["opt"]
            self.opt.nlp = self.nlp
            self._cap = IterationCap(self.opt.size, self.opt.g.numel(), self.opt.p.numel())
            self._solver = ca.nlpsol("optimisation", "ipopt", _oracle(self.opt),
                                     {**ipopt_options, "iteration_callback": self._cap,
                                      **{option: entry[option] for option, _ in DERIVATIVES}})
        # the derivatives Ipopt uses, for the KKT residuals of the result: none is built twice
        self._gradient = self.ipopt_function("nlp_grad_f")
        self._jacobian = self.ipopt_function("nlp_jac_g")
        self.build_time = time.perf_counter() - start
        self.last_stats: dict = {}

    def ipopt_function(self, name: str) -> ca.Function:
        """One of the derivative functions of the optimisation's Ipopt solver, as Ipopt evaluates them.

        Parameters
        ----------
        name : str
            ``"nlp_grad_f"`` (the objective's gradient), ``"nlp_jac_g"`` (the constraints and
            their Jacobian) or ``"nlp_hess_l"`` (the Lagrangian's Hessian), CasADi's names.

        Returns
        -------
        casadi.Function
            Built with the solver (nothing is built again); arguments ``(w, p[, ...])`` in the
            optimisation's scaled unknowns and parameters.
        """
        return self._solver.get_function(name)

    # ------------------------------------------------------------------ values
    def parameters(self, problem: Problem, objective: Objective, target: IKTarget | None = None,
                   reference_rod_lengths: np.ndarray | None = None,
                   reference_tip: np.ndarray | None = None,
                   reference_tendon_actuation: np.ndarray | None = None) -> np.ndarray:
        """The optimisation's parameter vector (statics parameters that stay, then the task's)."""
        nlp, opt = self.nlp, self.opt
        statics = nlp.parameters.pack(nlp.parameters.unpack(parameter_values(nlp, problem)), opt.statics_names)
        values: dict[str, np.ndarray | float] = {
            "target_position": np.zeros(3) if target is None else target.position,
            "target_quaternion": (np.array([1.0, 0, 0, 0]) if target is None or target.rotation is None
                                  else matrix_to_quaternion(target.rotation)),
            "orientation_weight": 0.0 if target is None or target.rotation is None else target.orientation_weight,
            "weights": objective.vector(),
            "reference_rod_lengths": problem.rod_lengths if reference_rod_lengths is None else reference_rod_lengths,
            "reference_tendon_actuation": (problem.applied_tendon_actuation if reference_tendon_actuation is None
                                           else reference_tendon_actuation),
            "reference_tip": np.zeros(3) if reference_tip is None else reference_tip,
            "compliance_direction": objective.direction(),
            "allowable_stress": np.array([rod.section.material.allowable_normal_stress
                                          or rod.section.material.youngs_modulus for rod in nlp.topology.rods])}
        if self.load_direction is not None:
            values["fixed_wrenches"] = problem.disk_wrenches()
            values["unit_wrenches"] = self.load_direction.wrench(nlp.topology.disk_count)
        return np.concatenate([statics, opt.task.pack(values)])

    def _bounds(self, problem: Problem, limits: Limits) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """lbx, ubx, lbg, ubg of `limits` (scaled)."""
        opt, nlp = self.opt, self.nlp
        n = nlp.variable_count
        lbx, ubx = np.full(opt.size, -np.inf), np.full(opt.size, np.inf)
        lbg, ubg = np.zeros(opt.g.numel()), np.zeros(opt.g.numel())
        lbg[n:], ubg[n:] = -np.inf, np.inf
        reference = problem.robot.reference_rod_lengths()
        bounds = limits.actuation
        if bounds is not None:
            for row in opt.limit_rows("stroke"):
                j = row.actuator
                lower, upper = (lbx, ubx) if row.on_unknowns else (lbg, ubg)
                lower[row.row] = (bounds.length_lower[j] - reference[j]) / LENGTH_SCALE
                upper[row.row] = (bounds.length_upper[j] - reference[j]) / LENGTH_SCALE
        if opt.promotes_tendons:
            where = opt.unknown_slices["tendons"]
            if bounds is not None and bounds.tendon_lower is not None:
                lbx[where] = bounds.tendon_lower / opt.tendon_scale
            if bounds is not None and bounds.tendon_upper is not None:
                ubx[where] = bounds.tendon_upper / opt.tendon_scale
            if opt.limit_rows("tension"):  # a tendon cannot push
                lbx[where] = np.maximum(lbx[where], 0.0)
        # displacement control: the tension, an unknown of the statics, below its limit; it cannot
        # fall below zero, since the smoothed slack law (an equality) holds it strictly positive
        for row in opt.limit_rows("tendon_tension"):
            if bounds is not None and bounds.tension_upper is not None:
                ubx[row.row] = bounds.tension_upper[row.actuator] / row.scale
        if opt.promotes_load:
            where = opt.unknown_slices["load"].start
            lbx[where], ubx[where] = 0.0, limits.load_upper / nlp.scales.force
        scales = {promotion.name: promotion.scale for promotion in opt.promotions}
        for name, (low, high) in limits.unknowns.items():
            if name not in opt.unknown_slices:
                raise ValueError(f"limits.unknowns: no promoted unknowns {name!r}; promoted are "
                                 f"{list(opt.unknown_slices)}")
            where = opt.unknown_slices[name]
            lbx[where] = np.maximum(lbx[where], np.asarray(low, dtype=float) / scales[name])
            ubx[where] = np.minimum(ubx[where], np.asarray(high, dtype=float) / scales[name])
        if bounds is not None:
            for j, row in enumerate(opt.limit_rows("force")):
                if bounds.force_lower is not None:
                    lbg[row.row] = bounds.force_lower[j] / row.scale
                if bounds.force_upper is not None:
                    ubg[row.row] = bounds.force_upper[j] / row.scale
        if limits.material:
            for row in opt.limit_rows("stress"):
                if nlp.topology.rods[row.rod_index].section.material.allowable_normal_stress is not None:
                    ubg[row.row] = 0.0
        if limits.tip_deflection is not None:
            if limits.reference_tip is None:
                raise ValueError("limits.reference_tip: a deflection limit needs the reference tip position")
            (row,) = opt.limit_rows("deflection")
            ubg[row.row] = limits.tip_deflection**2 / row.scale
        if limits.target_distance is not None:
            (row,) = opt.limit_rows("target_distance")
            ubg[row.row] = limits.target_distance**2 / row.scale
        if limits.tip_box is not None:
            if not opt.limit_rows("tip_box"):
                raise ValueError("limits.tip_box: this optimiser has no tip rows (build it with tip_box=True)")
            low, high = (np.asarray(bound, dtype=float) for bound in limits.tip_box)
            if low.shape != (3,) or high.shape != (3,) or np.any(low > high):
                raise ValueError("limits.tip_box: (lower, upper) offsets of shape (3,) with lower <= upper are needed")
            for axis, row in enumerate(opt.limit_rows("tip_box")):
                lbg[row.row], ubg[row.row] = low[axis] / row.scale, high[axis] / row.scale
        lbg[opt.tangent_rows], ubg[opt.tangent_rows] = 0.0, 0.0
        return lbx, ubx, lbg, ubg

    # ------------------------------------------------------------------ solve
    def solve(self, objective: Objective, limits: Limits, problem: Problem | None = None,
              target: IKTarget | None = None, start: StaticsResult | None = None, load: float = 0.0,
              warm: np.ndarray | None = None, reference_rod_lengths: np.ndarray | None = None,
              label: str = "optimum", iteration_limit: int | None = None) -> OptimisationResult:
        """Minimise `objective` subject to the statics and `limits`.

        Parameters
        ----------
        objective : Objective
        limits : Limits
        problem : Problem, optional
            Loads, gravity, and (when the rod lengths are not unknowns) the actuation; default the
            optimiser's problem.
        target : IKTarget, optional
            Tip target of the pose objective and the target-distance limit.
        start : StaticsResult, optional
            A solved equilibrium of `problem` (with `load` applied) to start from; default a forward solve.
        load : float
            Starting load scale [N] (with a promoted load).
        warm : numpy.ndarray, optional
            A previous solution of this optimiser, ``concatenate([solution, multipliers])`` of its
            result: its unknowns and multipliers start the solve (takes precedence over `start`).
        reference_rod_lengths : numpy.ndarray, optional
            L_0 of the actuation term [m]; default the problem's.
        label : str
            What the message calls a converged solution.
        iteration_limit : int, optional
            Ipopt iterations per Ipopt run of this solve, below ``OptimiserOptions.max_iterations``
            (a run stopped there ends as ``Maximum_Iterations_Exceeded``); default that.
        """
        clock = time.perf_counter()
        self._cap.limit = iteration_limit
        problem = self.problem.require_same_model(problem or self.problem)
        nlp, opt = self.nlp, self.opt
        params = self.parameters(problem, objective, target, reference_rod_lengths, limits.reference_tip)
        lbx, ubx, lbg, ubg = self._bounds(problem, limits)
        rows = opt.g.numel()
        relaxations: list[float] = []
        if warm is not None and warm.size == 2 * opt.size + rows:
            w0, lam_g0, lam_x0 = warm[:opt.size], warm[opt.size:opt.size + rows], warm[opt.size + rows:]
        else:
            relaxations = self._relaxations(problem)
            loaded = self._with_load(problem, load)
            if relaxations:  # the start on the loosest friction law (Coulomb's is nearly non-smooth)
                assert loaded.friction is not None
                loose = loaded.with_friction(replace(loaded.friction, regularisation=relaxations[0]))
                start = self.forward.solve(loose, warm_start=start)
            elif start is None:
                start = self.forward.solve(loaded)
            if start.success and opt.promotes_configuration:
                # a configuration's rod lengths are constant-curvature ones: start at the fitted one's,
                # moved into the configuration's bounds, so that the start is an equilibrium within
                # them (clipped after the forward solve instead, a start was off the manifold where
                # a bound held a bending angle away from the start's: Ipopt 3.14.19 with MUMPS 5.8.2
                # (casadi 3.8) then ran into its iteration limit on one module where Ipopt 3.14.11
                # with MUMPS 5.4.1 (casadi 3.7) had converged in 33 iterations; now 5 with either)
                part = opt.unknown_slices["configuration"]  # the configuration's scale is 1 rad
                configuration = np.clip(rod_lengths_to_configuration(problem.robot, start.rod_lengths).ravel(),
                                        lbx[part], ubx[part])
                fitted = configuration_to_rod_lengths(problem.robot, configuration.reshape(-1, 2))
                if np.abs(fitted - start.rod_lengths).max() > 1e-12:
                    moved = self.forward.solve(loaded.with_rod_lengths(fitted), warm_start=start)
                    start = moved if moved.success else start
            if not start.success:
                return self.failed_result(problem, start, clock, "the forward solve at the start failed: "
                                          + start.message)
            w0 = self.start_vector(start, problem, load, objective.direction() if opt.promotes_tangent else None)
            lam_g0, lam_x0 = np.zeros(rows), np.zeros(opt.size)
        w0 = np.clip(w0, lbx, ubx)
        first = self._relaxed(params, relaxations[0]) if relaxations else params
        g0 = np.asarray(self._jacobian(w0, first)[0]).ravel()
        excess = np.maximum(lbg - g0, 0.0) + np.maximum(g0 - ubg, 0.0)
        excess[:nlp.variable_count] = 0.0
        excess[opt.tangent_rows] = 0.0
        # with friction the law is tightened to its own relaxation, each solve starting where the
        # last ended; if that fails from a start outside the limits, the limits are reached in
        # steps first (a limit homotopy), each moving from the start's value to its own
        tightening = [(f"friction relaxation {level:g} m", self._relaxed(params, level), lbg, ubg)
                      for level in relaxations]
        attempts = [tightening]
        if np.any(excess > 0) and np.all(np.isfinite(excess)) and self.options.homotopy_steps > 1:
            attempts.append([(f"limit homotopy step {fraction:.2f}", first,
                              np.where(g0 < lbg, g0 + fraction * (lbg - g0), lbg),
                              np.where(g0 > ubg, g0 + fraction * (ubg - g0), ubg))
                             for fraction in np.linspace(0.0, 1.0, self.options.homotopy_steps + 1)[1:-1]]
                            + tightening)
        iterations, notes = 0, []
        for number, stages in enumerate(attempts):
            w_k, lam_g_k, lam_x_k = w0, lam_g0, lam_x0
            failed = False
            for name, stage_params, stage_lbg, stage_ubg in stages:
                w, lam_g, lam_x, stats = self._run(w_k, stage_params, lbx, ubx, stage_lbg, stage_ubg, lam_g_k,
                                                   lam_x_k)
                iterations += int(stats["iter_count"])
                if stats["return_status"] != "Solve_Succeeded":
                    notes.append(f"{name} failed ({stats['return_status']})")
                    failed = True
                    break
                w_k, lam_g_k, lam_x_k = w, lam_g, lam_x
            if not failed:
                w, lam_g, lam_x, stats = self._run(w_k, params, lbx, ubx, lbg, ubg, lam_g_k, lam_x_k)
                iterations += int(stats["iter_count"])
                if stats["return_status"] == "Solve_Succeeded":
                    if stages:
                        notes.append(f"{len(stages)} homotopy stages before the final solve")
                    break
                notes.append(f"{'direct solve' if number == 0 else 'final solve'} failed ({stats['return_status']})")
        stats["iter_count"] = iterations
        try:
            return self._result(problem, params, w, lam_g, lam_x, (lbx, ubx, lbg, ubg), stats, clock, label,
                                "; ".join(notes))
        except ProblemError as error:  # the last iterate is no robot (a rod length <= 0: a diverged solve)
            reason = "; ".join([f"Ipopt: {stats['return_status']}", *notes, f"the last iterate is no robot ({error})"])
            return self.failed_result(problem, start if start is not None else self.forward.solve(problem), clock,
                                      reason)

    def start_vector(self, start: StaticsResult, problem: Problem, load: float,
                     direction: np.ndarray | None = None) -> np.ndarray:
        """The optimisation's unknowns at a solved equilibrium `start` of `problem` with load scale `load` [N].

        With a tangent, `direction` (shape (3,), a unit vector) sets it: the equilibrium's
        derivative along a tip force there (zero if None).
        """
        parts = [start.solution]
        solved = problem.with_rod_lengths(start.rod_lengths)
        for promotion in self.opt.promotions:
            if promotion.name == "load":
                parts.append(np.array([load / self.nlp.scales.force]))
            elif promotion.name == "tangent":
                parts.append(np.zeros(promotion.size) if direction is None
                             else self._tangent(start, self._with_load(solved, load), direction))
            elif promotion.value is not None:
                parts.append(np.asarray(promotion.value(solved), dtype=float).ravel())
            else:
                raise ValueError(f"promotion {promotion.name!r} has no start value")
        return np.concatenate(parts)

    def _tangent(self, start: StaticsResult, problem: Problem, direction: np.ndarray) -> np.ndarray:
        """The equilibrium's derivative along a tip force of one force scale along `direction` (scaled x)."""
        nlp = self.nlp
        tip_force = nlp.parameter_slices()["disk_wrenches"].start + 6 * (nlp.topology.disk_count - 1) + np.arange(3)
        dx = state_derivative_at(self.forward, start.solution, self.forward.parameter_values(problem), tip_force)
        return nlp.scales.force * dx @ direction

    def violated(self, problem: Problem, limits: Limits, start: StaticsResult) -> list[LimitRow]:
        """The limit rows a solved equilibrium `start` of `problem` (load scale 0) violates."""
        params = self.parameters(problem, Objective(), reference_tip=limits.reference_tip)
        _, ubx, lbg, ubg = self._bounds(problem, limits)
        w = self.start_vector(start, problem, 0.0)
        g = np.asarray(self._jacobian(w, params)[0]).ravel()
        tolerance = self.options.limit_tolerance
        broken = [row for row in self.opt.rows if row.kind not in ("stroke", "tension", "retraction", "tendon_tension")
                  and (g[row.row] > ubg[row.row] + tolerance or g[row.row] < lbg[row.row] - tolerance)]
        # displacement-controlled tendons: a tension (an unknown of the statics) above its limit
        return broken + [row for row in self.opt.limit_rows("tendon_tension") if w[row.row] > ubx[row.row] + tolerance]

    def _relaxations(self, problem: Problem) -> list[float]:
        """Looser friction relaxations [m] to solve first, loosest first (none without friction)."""
        if (not self.nlp.friction or problem.friction is None
                or max(problem.friction.coefficient, problem.friction.tendon_friction_coefficient) == 0):
            return []
        target = problem.friction.regularisation
        return [level for level in FRICTION_RELAXATIONS if level > 10 * target]

    def _relaxed(self, params: np.ndarray, relaxation: float) -> np.ndarray:
        """`params` with the friction law's relaxation length set to `relaxation` [m]."""
        offset = 0
        for name in self.opt.statics_names:
            block = self.nlp.parameters.blocks[name]
            if name == "relaxation":
                out = np.array(params, dtype=float)
                out[offset:offset + block.size] = relaxation
                return out
            offset += block.size
        return params

    def _run(self, w0: np.ndarray, params: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
             ubg: np.ndarray, lam_g0: np.ndarray, lam_x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """One Ipopt solve: unknowns, row multipliers, bound multipliers and statistics."""
        self._cap.count, self._cap.stopped = 0, False
        solution = self._solver(x0=w0, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=lam_g0, lam_x0=lam_x0)
        stats = dict(self._solver.stats())
        if self._cap.stopped and stats["return_status"] == "User_Requested_Stop":  # the solve's iteration limit
            stats["return_status"] = "Maximum_Iterations_Exceeded"
        self.last_stats = stats
        return (np.asarray(solution["x"]).ravel(), np.asarray(solution["lam_g"]).ravel(),
                np.asarray(solution["lam_x"]).ravel(), stats)

    def _with_load(self, problem: Problem, load: float) -> Problem:
        if self.load_direction is None or load == 0.0:
            return problem
        return self.load_direction.applied(problem, load)

    def unknowns(self, w: np.ndarray, problem: Problem) -> tuple[np.ndarray, np.ndarray, float]:
        """Scaled statics state, rod lengths [m] and load scale [N] of optimisation unknowns `w`."""
        n = self.nlp.variable_count
        slices = self.opt.unknown_slices
        lengths = problem.rod_lengths
        if self.opt.promotes_rod_lengths:
            lengths = problem.robot.reference_rod_lengths() + LENGTH_SCALE * w[slices["rod_lengths"]]
        configuration = self.configuration(w)
        if configuration.size:
            lengths = configuration_to_rod_lengths(problem.robot, configuration)
        load = float(w[slices["load"]][0]) * self.nlp.scales.force if self.opt.promotes_load else float("nan")
        return w[:n], lengths, load

    def configuration(self, w: np.ndarray) -> np.ndarray:
        """The promoted configuration ``[[beta_w, phi_w]]`` [rad] of unknowns `w`, shape (W, 2) (empty if none)."""
        where = self.opt.unknown_slices.get("configuration")
        return np.zeros((0, 2)) if where is None else np.asarray(w[where], dtype=float).reshape(-1, 2)

    def tendon_values(self, w: np.ndarray, problem: Problem) -> np.ndarray:
        """Tendon tensions [N] (or retractions [m]) of optimisation unknowns `w`, shape (tendon_count,)."""
        if not self.opt.promotes_tendons:
            return problem.tendon_actuation.copy()
        return self.opt.tendon_scale * np.asarray(w[self.opt.unknown_slices["tendons"]], dtype=float)

    def _result(self, problem: Problem, params: np.ndarray, w: np.ndarray, lam_g: np.ndarray, lam_x: np.ndarray,
                bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], stats: dict, clock: float,
                label: str, notes: str = "") -> OptimisationResult:
        nlp, opt = self.nlp, self.opt
        lbx, ubx, lbg, ubg = bounds
        x, lengths, load = self.unknowns(w, problem)
        tendons = self.tendon_values(w, problem)
        solved = problem.with_rod_lengths(lengths).with_tendon_actuation(tendons)
        if opt.promotes_load:
            solved = self._with_load(solved, load)
        for promotion in opt.promotions:  # further promotions put their values into the problem solved
            if promotion.apply is not None:
                solved = promotion.apply(solved, np.asarray(w[opt.unknown_slices[promotion.name]], dtype=float))
        status = (SolveStatus.of_ipopt(str(stats["return_status"])) if np.all(np.isfinite(w))
                  else SolveStatus.DIVERGED)
        f_dm, gradient_dm = self._gradient(w, params)
        g_dm, jacobian_dm = self._jacobian(w, params)
        gradient, g = np.asarray(gradient_dm).ravel(), np.asarray(g_dm).ravel()
        jacobian = jacobian_dm.sparse()
        stationarity = float(np.abs(gradient + jacobian.T @ lam_g + lam_x).max(initial=0.0))
        violation = float(max(np.max(lbg - g, initial=0.0), np.max(g - ubg, initial=0.0),
                              np.max(lbx - w, initial=0.0), np.max(w - ubx, initial=0.0)) if np.all(np.isfinite(g))
                          else np.inf)
        complementarity = _complementarity(g[nlp.variable_count:], lam_g[nlp.variable_count:],
                                           lbg[nlp.variable_count:], ubg[nlp.variable_count:])
        complementarity = max(complementarity, _complementarity(w, lam_x, lbx, ubx))
        statics_params = parameter_values(nlp, solved)
        residual = g[:nlp.variable_count]
        message = f"Ipopt: {stats['return_status']}" + (f"; {notes}" if notes else "")
        if status.converged and not residual_is_small(residual, self.options.tolerance):
            status = SolveStatus.RESIDUAL_TOO_LARGE
            message += f"; but the largest statics residual is {np.abs(residual).max():.3g}"
        limits_hold = violation <= self.options.limit_tolerance
        if status.converged and not limits_hold:
            status = SolveStatus.FAILED
            message += f"; but a limit is violated by {violation:.3g} of its scale"
        # the equilibrium is an answer if its equations hold, whatever the optimisation's status
        equilibrium = SolveStatus.CONVERGED if residual_is_small(residual, self.options.tolerance) else (
            SolveStatus.RESIDUAL_TOO_LARGE)
        outcome = SolveOutcome(equilibrium, message, int(stats["iter_count"]), time.perf_counter() - clock)
        statics = assemble_result(nlp, solved, x, lam_g[:nlp.variable_count], statics_params, residual, outcome,
                                  self.forward.build_time, False)
        active = self._active(w, params, g, lam_g, lam_x, bounds)
        report = None
        if self.options.check_stability and statics.success:
            report = stability(self.forward, statics, solved)
        success = status.converged and limits_hold
        if success:
            message = f"{label} found ({message})"
        return OptimisationResult(success, status, message, float(f_dm), int(stats["iter_count"]),
                                  time.perf_counter() - clock, np.array(lengths, dtype=float), load, active,
                                  violation, stationarity, complementarity, statics, report,
                                  self.configuration(w), w, np.concatenate([lam_g, lam_x]), tendons,
                                  float(opt.compliance(w, params)) if opt.promotes_tangent else float("nan"))

    def _active(self, w: np.ndarray, params: np.ndarray, g: np.ndarray, lam_g: np.ndarray, lam_x: np.ndarray,
                bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> tuple[ActiveLimit, ...]:
        lbx, ubx, lbg, ubg = bounds
        opt = self.opt
        arcs = np.asarray(opt.node_arc_lengths(w, params)).ravel()
        stresses = np.asarray(opt.node_stresses(w, params)).ravel()
        out: list[ActiveLimit] = []
        nodes: dict[int, int] = {}  # stress node -> its entry in out: one per node, the costliest row
        for row in opt.rows:
            on_x = row.on_unknowns
            value, lower, upper, lam = ((w[row.row], lbx[row.row], ubx[row.row], lam_x[row.row]) if on_x
                                        else (g[row.row], lbg[row.row], ubg[row.row], lam_g[row.row]))
            for side, bound in (("lower", lower), ("upper", upper)):
                if not np.isfinite(bound) or abs(value - bound) > ACTIVE_WITHIN:
                    continue
                if row.kind == "stress":
                    limit = self._stress_limit(row, lam, stresses, arcs[row.node], params)
                    if row.node not in nodes:
                        nodes[row.node] = len(out)
                        out.append(limit)
                    elif abs(limit.multiplier) > abs(out[nodes[row.node]].multiplier):
                        out[nodes[row.node]] = limit
                else:
                    out.append(self._limit(row, side, value, bound, lam))
        return tuple(out)

    def _stress_limit(self, row: LimitRow, lam: float, stresses: np.ndarray, arc: float,
                      params: np.ndarray) -> ActiveLimit:
        """An active stress row: the node's largest normal stress against the allowable [Pa].

        The bending row is ``(flexural^2 - (sigma -+ N / A)^2) / S^2``, so relaxing sigma by
        d sigma lowers it by ``2 flexural / S^2`` d sigma at the limit, where
        ``sigma -+ N / A = flexural``; the axial row lowers by ``d sigma / S``.
        """
        allowable = float(self.opt.task.unpack(params[-self.opt.task.size:])["allowable_stress"].ravel()[row.rod_index])
        plus, minus = stresses[2 * row.node], stresses[2 * row.node + 1]
        flexural = 0.5 * (plus + minus)
        value = flexural + abs(0.5 * (plus - minus))
        slope = 1.0 / row.scale if row.axial else 2.0 * flexural / row.scale**2
        return ActiveLimit("stress", row.rod, "upper", float(value), allowable, float(arc), float(lam),
                           float(-lam * slope))

    def _limit(self, row: LimitRow, side: str, value: float, bound: float, lam: float) -> ActiveLimit:
        """An active row in physical units (squared distances back to distances)."""
        reference = self.problem.robot.reference_rod_lengths()
        if row.kind == "stroke":
            j = row.actuator
            physical, limit = reference[j] + row.scale * value, reference[j] + row.scale * bound
            cost = -lam / row.scale
        elif row.kind in ("tension", "retraction", "tendon_tension"):
            physical, limit, cost = row.scale * value, row.scale * bound, -lam / row.scale
        elif row.kind in ("deflection", "target_distance"):
            physical, limit = float(np.sqrt(max(value, 0.0) * row.scale)), float(np.sqrt(max(bound, 0.0) * row.scale))
            # d f / d(limit) with the row (limit^2 / scale): chain rule
            cost = -lam * 2 * limit / row.scale
        else:
            physical, limit = value * row.scale, bound * row.scale
            cost = -lam / row.scale
        return ActiveLimit(row.kind, row.rod, side, float(physical), float(limit), float("nan"),  # type: ignore[arg-type]
                           float(lam), float(cost))

    def failed_result(self, problem: Problem, start: StaticsResult, clock: float, message: str) -> OptimisationResult:
        """A result that is no answer: `start` as its equilibrium, `message` says why."""
        return OptimisationResult(False, start.status if not start.success else SolveStatus.FAILED, message,
                                  float("nan"), 0, time.perf_counter() - clock, problem.rod_lengths.copy(),
                                  float("nan"), (), float("nan"), float("nan"), float("nan"), start)


def _complementarity(values: np.ndarray, multipliers: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Largest |multiplier x distance to the bound it acts on| (positive multipliers on upper bounds)."""
    distance = np.where(multipliers > 0, upper - values, values - lower)
    finite = np.isfinite(distance)
    return float(np.abs(multipliers[finite] * distance[finite]).max(initial=0.0))
