"""Forward statics: actuation and loads in, shape and forces out.

The NLP is built once per robot, strain model and discretisation; every solve
only sets parameter values and an initial point. A cold solve starts from the
constant-curvature guess; if it fails, the solver ramps actuation and loads
from the straight, unloaded robot and says so in the result.

With friction the statics depend on history: friction opposes each rod's slip
relative to a reference state, the straight robot by default, or the previous
step of a quasi-static path (``history``; see :mod:`rodbot.tasks.path`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import scipy.sparse.linalg as spla

from rodbot.description.problem import Problem
from rodbot.formulation.chord_newton import ChordNewton
from rodbot.formulation.extraction import NlpValues, dense_segment, evaluate
from rodbot.model.quaternion import rotations
from rodbot.formulation.initial_guess import constant_curvature_guess, friction_start
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.model.constant_curvature import rod_lengths_to_configuration
from rodbot.model.topology import build_topology
from rodbot.results.result import RodResult, StaticsResult
from rodbot.results.verification import reintegration_deviation


# A crossing whose friction is within 1 % of its bound counts as slipping: with the relaxed law
# its slip has then exceeded about 100 times the regularisation length.
STICK_LIMIT = 0.99
# Looser relaxation lengths [m] of the friction law, tried in turn before the requested one
RELAXATION_LEVELS = (1e-4, 1e-6, 1e-8)


def _jamming_hint(problem: Problem) -> str:
    """Why a solve with contact friction may have no solution: the capstan growth of rod forces."""
    friction = problem.friction
    if friction is None or friction.coefficient == 0 or not friction.contact_friction:
        return ""
    beta = np.abs(rod_lengths_to_configuration(problem.robot, problem.rod_lengths)[:, 0])
    factor = float(np.exp(friction.coefficient * np.cumsum(beta)).max(initial=1.0))
    if factor < 5.0:
        return ""
    return (f"; note: with friction on the contact reaction, rod forces grow along the rods like a capstan's, "
            f"here by up to exp(mu * total bending) = {factor:.0f} times, and the rods may jam (no equilibrium "
            f"of the frictional model near this actuation; docs/friction.md)")


@dataclass(frozen=True)
class _Attempt:
    """Outcome of one attempt to solve the square system."""

    x: np.ndarray
    lam: np.ndarray
    success: bool
    iterations: int
    status: str
    message: str


@dataclass(frozen=True)
class SolverOptions:
    """Settings of the collocation solver.

    Parameters
    ----------
    tolerance : float
        Ipopt's ``tol`` and ``constr_viol_tol`` on the scaled equations
        (positions in robot lengths, forces in EI/L^2).
    max_iterations : int
        Ipopt iteration limit per solve.
    continuation : bool
        Ramp actuation and loads from the straight state when a cold solve fails.
    continuation_steps : int
        Initial number of equal ramp steps (halved on failure, up to 6 times).
    verify : bool
        Re-integrate every segment with scipy after the solve (costs time,
        not counted in ``solve_time``).
    print_level : int
        Ipopt's print level (0 is silent).
    warm_newton : bool
        Warm re-solves first try chord Newton with a reused sparse LU
        (:mod:`rodbot.formulation.chord_newton`), falling back to Ipopt if it
        does not converge; False sends every solve to Ipopt.
    tuned : bool
        Use the measured fast settings of :func:`square_system_options`; False
        gives Ipopt's defaults (exact Hessian, automatic MUMPS ordering and
        scaling), the baseline of ``scripts/bench_forward.py``.
    ipopt : dict
        Further Ipopt options, applied last (e.g. ``{"print_timing_statistics": "yes"}``).
    """

    tolerance: float = 1e-10
    max_iterations: int = 100
    continuation: bool = True
    continuation_steps: int = 4
    verify: bool = True
    print_level: int = 0
    warm_newton: bool = True
    tuned: bool = True
    ipopt: dict = field(default_factory=dict)


def square_system_options(nlp: StaticsNLP, options: SolverOptions) -> dict:
    """CasADi/Ipopt options for solving the square statics system g(x, p) = 0.

    Measured on the paper's robot (docs/benchmarks.md), these are what make
    Ipopt with MUMPS fast here:

    - a zero Lagrangian Hessian: with as many equations as unknowns and a
      nonsingular Jacobian, Newton's step on g = 0 does not depend on the
      Hessian, so computing it only costs build time (half of it) and
      evaluations;
    - MUMPS with AMD ordering and without its scaling/permutation
      preprocessing: the default automatic choice took 3-4 times longer per
      factorisation and the MC64 permutation dominated the analysis phase.
    """
    ipopt = {
        "tol": options.tolerance,
        "constr_viol_tol": options.tolerance,
        "max_iter": options.max_iterations,
        "print_level": options.print_level,
        "sb": "yes",
        "warm_start_init_point": "yes",
    }
    casadi_options = {"ipopt": ipopt, "print_time": False, "error_on_fail": False}
    if options.tuned:
        n = nlp.variable_count
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n)
        casadi_options["hess_lag"] = ca.Function("nlp_hess_l", [nlp.x, nlp.p, lam_f, lam_g], [ca.SX(n, n)],
                                                 ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        ipopt.update({"mumps_pivot_order": 0, "mumps_permuting_scaling": 0, "mumps_scaling": 0})
    ipopt.update(options.ipopt)
    return casadi_options


class ForwardSolver:
    """Collocation solver of the forward statics of one robot.

    Parameters
    ----------
    problem : Problem
        Defines the robot, strain model and discretisation the NLP is built
        for; its actuation and loads are the defaults of :meth:`solve`.
    options : SolverOptions, optional
        Solver settings.

    Attributes
    ----------
    build_time : float
        Time to build the NLP and the Ipopt solver [s].
    last_stats : dict
        CasADi/Ipopt statistics of the last Ipopt call (iterations, timings
        of function evaluations ``t_wall_nlp_*`` and in total ``t_wall_total``).

    Examples
    --------
    >>> from rodbot import ForwardSolver, load_problem
    >>> problem = load_problem("problems/paper_robot.toml")      # doctest: +SKIP
    >>> solver = ForwardSolver(problem)                          # doctest: +SKIP
    >>> result = solver.solve()                                  # doctest: +SKIP
    >>> result.success, result.tip_position                      # doctest: +SKIP
    """

    def __init__(self, problem: Problem, options: SolverOptions | None = None) -> None:
        self.problem = problem
        self.options = options or SolverOptions()
        start = time.perf_counter()
        self.topology = build_topology(problem.robot, problem.discretization, problem.strain_model)
        self.nlp = StaticsNLP(self.topology, problem.discretization.degree, friction=problem.friction is not None)
        self._solver = ca.nlpsol("statics", "ipopt", {"x": self.nlp.x, "p": self.nlp.p, "g": self.nlp.g, "f": 0},
                                 square_system_options(self.nlp, self.options))
        self._residual = ca.Function("residual", [self.nlp.x, self.nlp.p], [self.nlp.g])
        # the Jacobian Ipopt already uses: no derivative is built twice
        self._newton = ChordNewton(self._residual, self.constraint_jacobian(), self.options.tolerance)
        self.build_time = time.perf_counter() - start
        self.last_stats: dict = {}

    # ------------------------------------------------------------------ public API
    def solve(self, problem: Problem | None = None, warm_start: StaticsResult | None = None,
              history: StaticsResult | None = None) -> StaticsResult:
        """Solve the statics of `problem` (default: the one the solver was built for).

        Parameters
        ----------
        problem : Problem, optional
            Same robot, strain model and discretisation as the solver's, and
            friction if the solver's has it; new rod lengths, gravity, loads
            and friction settings.
        warm_start : StaticsResult, optional
            A previous result of this solver to start from (for example the
            previous step of a sweep). Without it the solve starts cold from
            the constant-curvature guess.
        history : StaticsResult, optional
            With friction: the state the rods slip from (the previous step of
            a quasi-static path). Default: the straight, unloaded robot, so
            each rod slides the way its actuation moves it. Ignored without
            friction.

        Returns
        -------
        StaticsResult
            Check ``success``: a failed solve is returned, not raised.
        """
        problem = self._compatible(problem or self.problem)
        references = self.slip_references(history)
        if warm_start is None:
            return self._solve(problem, None, time.perf_counter(), references)
        if warm_start.solution.size != self.nlp.variable_count:
            raise ValueError("warm_start: that result does not come from this solver's NLP")
        return self._solve(problem, warm_start.solution, time.perf_counter(), references)

    def solve_from_state(self, problem: Problem, state: np.ndarray) -> StaticsResult:
        """Solve `problem` warm from a scaled NLP vector `state` (for example an IK iterate)."""
        return self._solve(self._compatible(problem), np.asarray(state, dtype=float), time.perf_counter(),
                           self.slip_references(None))

    def slip_references(self, history: StaticsResult | None) -> np.ndarray:
        """Rod length between each friction crossing's disk and the rod's end in the reference state [m].

        Shape (len(nlp.friction_crossings),): from `history`, or from the
        straight robot if it is None.
        """
        if history is not None and len(history.rods) != len(self.topology.rods):
            raise ValueError("history: that result does not come from this robot")
        values = []
        for crossing in self.nlp.friction_crossings:
            rod = self.topology.rods[crossing.rod]
            if history is None:
                values.append(float(np.sum(rod.reference_lengths[crossing.crossing:])))
            else:
                arc = history.rods[crossing.rod].crossing_arc_lengths
                values.append(float(arc[-1] - arc[crossing.crossing]))
        return np.array(values)

    def _solve(self, problem: Problem, x0: np.ndarray | None, start: float,
               slip_references: np.ndarray) -> StaticsResult:
        params = self._parameters(problem, 1.0, slip_references)
        warm = x0 is not None
        if x0 is None:
            x0 = constant_curvature_guess(self.nlp, problem.rod_lengths)
        attempt = self._converge(x0, params, warm and self.options.warm_newton)
        x, lam, iterations, status, message = attempt.x, attempt.lam, attempt.iterations, attempt.status, \
            attempt.message
        success, steps = attempt.success, 0
        if not success and self.options.continuation:
            x_c, lam_c, ok, steps, its = self._continuation(problem, slip_references)
            iterations += its
            if ok:
                x, lam, success, status = x_c, lam_c, True, "Solve_Succeeded"
                message = (f"direct solve failed ({message}); converged by continuation from the straight "
                           f"state in {steps} steps")
            else:
                message = f"direct solve failed ({message}); continuation from the straight state failed too"
        if not success and self.options.continuation and problem.friction is not None \
                and problem.friction.coefficient > 0:
            x_c, lam_c, reached, steps_mu, its = self._friction_continuation(problem, slip_references)
            iterations += its
            steps += steps_mu
            coefficient = problem.friction.coefficient
            if reached == coefficient:
                x, lam, success, status = x_c, lam_c, True, "Solve_Succeeded"
                message += (f"; converged by continuation in the friction coefficient from 0 in {steps_mu} steps")
            else:
                message += (f"; continuation in the friction coefficient from 0 reached {reached:.3g} of "
                            f"{coefficient:.3g} only")
        if not success:
            message += _jamming_hint(problem)
        solve_time = time.perf_counter() - start
        return self._result(problem, x, lam, params, success, status, message,
                            int(iterations), solve_time, steps)

    def parameter_values(self, problem: Problem | None = None, history: StaticsResult | None = None) -> np.ndarray:
        """NLP parameter vector of `problem` (default: the solver's), in the order of ``nlp.p``."""
        return self._parameters(self._compatible(problem or self.problem), 1.0, self.slip_references(history))

    def constraint_jacobian(self) -> ca.Function:
        """(x, p) -> (g, dg/dx): the scaled equations and their Jacobian, as Ipopt uses them."""
        return self._solver.get_function("nlp_jac_g")

    def factorise(self, state: np.ndarray, params: np.ndarray, reuse_within: float = 0.0) -> spla.SuperLU | None:
        """LU of dg/dx at the scaled state `state` and parameters `params`, kept for the next warm solve.

        None if the Jacobian is exactly singular. Sensitivities (implicit
        function theorem) use this, so the warm solve that follows them reuses
        the same factorisation. `reuse_within` > 0 accepts the stored
        factorisation of a point within that distance (max norm, scaled) of
        `state` instead (an approximate Jacobian, for iterations that correct
        themselves such as IK).
        """
        return self._newton.factorise(state, params, reuse_within)

    def converge(self, problem: Problem, state: np.ndarray) -> tuple[np.ndarray, bool]:
        """Solve `problem` from the scaled state `state` without building a result (inner loops such as IK).

        Chord Newton with the stored factorisation first, then Ipopt; no
        continuation. Returns the scaled solution, shape (nlp.variable_count,),
        and whether it converged.
        """
        params = self.parameter_values(problem)
        attempt = self._converge(np.asarray(state, dtype=float), params, self.options.warm_newton)
        return attempt.x, attempt.success

    def discard_factorisation(self) -> None:
        """Make the next warm solve factorise the Jacobian afresh (benchmarks, or after a big jump)."""
        self._newton.reset()

    # ------------------------------------------------------------------ internals
    def _compatible(self, problem: Problem) -> Problem:
        same_robot = problem.robot is self.problem.robot or repr(problem.robot) == repr(self.problem.robot)
        if not (same_robot and problem.strain_model == self.problem.strain_model
                and problem.discretization == self.problem.discretization):
            raise ValueError("problem: this solver was built for another robot, strain model or discretisation; "
                             "build a new ForwardSolver for it")
        if (problem.friction is None) != (self.problem.friction is None):
            raise ValueError("problem.friction: this solver was built " + ("without" if self.problem.friction is None
                             else "with") + " friction; build a new ForwardSolver for it (a coefficient of 0 "
                             "turns friction off without a rebuild)")
        return problem

    def _parameters(self, problem: Problem, fraction: float, slip_references: np.ndarray) -> np.ndarray:
        """NLP parameters with actuation and loads scaled by `fraction` from the straight state."""
        robot = problem.robot
        reference = robot.reference_rod_lengths()
        masses = np.array([0.0] + [robot.modules[robot.module_of_disk(d)].disk_mass
                                   for d in range(1, robot.disk_count)])
        lengths = reference + fraction * (problem.rod_lengths - reference)
        friction = {}
        if problem.friction is not None:
            crossings = self.nlp.friction_crossings
            roped = [problem.friction.rope_disks == "all" or not robot.is_end_disk(c.disk) for c in crossings]
            friction = dict(friction_coefficients=np.full(len(crossings), problem.friction.coefficient),
                            clamping_forces=problem.friction.clamping_force * np.array(roped, dtype=float),
                            contact_factors=np.full(len(crossings), float(problem.friction.contact_friction)),
                            slip_references=slip_references, relaxation=problem.friction.regularisation)
        return self.nlp.parameter_vector(lengths, fraction * problem.gravity, fraction * problem.disk_wrenches(),
                                         masses, **friction)

    def _converge(self, x0: np.ndarray, params: np.ndarray, newton_first: bool) -> "_Attempt":
        """Solve g(x; params) = 0 from `x0`: chord Newton first if asked, then Ipopt.

        With friction the law's unknowns are first made consistent with the
        slip at `x0` (:func:`friction_start`). If the direct attempt fails
        (for a warm start: chord Newton alone), the solve goes through looser
        relaxations of the friction law, each solved from the last, because
        Coulomb's law is nearly non-smooth at the default relaxation: a
        crossing that starts a path step at zero slip is nearly indifferent to
        its friction sign, which a direct Newton step overshoots.
        """
        x0 = friction_start(self.nlp, x0, params)
        if not self.nlp.friction_crossings:
            return self._single(x0, params, newton_first)
        attempt = self._newton_attempt(x0, params) if newton_first else self._single(x0, params, False)
        if attempt.success:
            return attempt
        x, iterations, notes = x0, attempt.iterations, [attempt.message]
        levels = self._relaxation_levels(params)
        for level, p in enumerate(levels):
            if level == 0:
                x = friction_start(self.nlp, x, p)
            attempt = self._single(x, p, newton_first=newton_first or level > 0)
            iterations += attempt.iterations
            if not attempt.success:
                break
            x = attempt.x
        notes.append(f"then friction relaxed in {len(levels)} levels: {attempt.message}")
        return replace(attempt, iterations=iterations, message="; ".join(notes))

    def _relaxation_levels(self, params: np.ndarray) -> list[np.ndarray]:
        """`params` with looser friction relaxations first (every 100 times), the requested one last."""
        where = self.nlp.parameter_slices()["relaxation"]
        target = float(params[where][0])
        levels = []
        for relaxation in [*RELAXATION_LEVELS, target]:
            if relaxation == target or relaxation > 10 * target:
                level = params.copy()
                level[where] = relaxation
                levels.append(level)
        return levels

    def _newton_attempt(self, x0: np.ndarray, params: np.ndarray) -> "_Attempt":
        """Chord Newton alone from `x0`."""
        outcome = self._newton.solve(x0, params)
        message = f"warm start: chord Newton, {outcome.iterations} iterations, {outcome.factorisations} factorisations"
        if not outcome.converged:
            message += f" did not converge (residual {outcome.residual:.1e})"
        # with a zero objective the multipliers of the square system are zero
        return _Attempt(outcome.x, np.zeros(self.nlp.variable_count), outcome.converged, outcome.iterations,
                        "Newton_Converged", message)

    def _single(self, x0: np.ndarray, params: np.ndarray, newton_first: bool) -> "_Attempt":
        """One solve at fixed parameters: chord Newton (if asked), Ipopt if that fails."""
        message, newton_iterations = "", 0
        if newton_first:
            newton = self._newton_attempt(x0, params)
            if newton.success:
                return newton
            message, newton_iterations = newton.message + "; Ipopt from the warm start: ", newton.iterations
        x, lam, stats = self._run(x0, np.zeros(self.nlp.variable_count), params)
        return _Attempt(x, lam, bool(stats["success"]), newton_iterations + int(stats["iter_count"]),
                        str(stats["return_status"]), message + f"Ipopt: {stats['return_status']}")

    def _run(self, x0: np.ndarray, lam0: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        solution = self._solver(x0=x0, lam_g0=lam0, p=params, lbg=0, ubg=0)
        stats = dict(self._solver.stats())
        self.last_stats = stats
        x = np.asarray(solution["x"]).ravel()
        # CasADi also calls "Solved_To_Acceptable_Level" a success; that is Ipopt's looser
        # acceptable tolerance, not ours, so it is reported as a failure with its status
        stats["success"] = stats["return_status"] == "Solve_Succeeded" and bool(np.all(np.isfinite(x)))
        return x, np.asarray(solution["lam_g"]).ravel(), stats

    def _continuation(self, problem: Problem, slip_references: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, bool, int, int]:
        """Ramp from the straight robot to `problem`; halve the step on failure."""
        x = constant_curvature_guess(self.nlp, problem.robot.reference_rod_lengths())
        lam = np.zeros(self.nlp.variable_count)
        fraction, step, steps, iterations, halvings = 0.0, 1.0 / self.options.continuation_steps, 0, 0, 0
        while fraction < 1.0:
            target = min(1.0, fraction + step)
            params = self._parameters(problem, target, slip_references)
            # each step starts from a solved state: chord Newton first, Ipopt if it fails
            attempt = self._converge(x, params, newton_first=True)
            iterations += attempt.iterations
            steps += 1
            if attempt.success:
                x, lam, fraction = attempt.x, attempt.lam, target
                step *= 1.5
            else:
                halvings += 1
                step /= 2.0
                if halvings > 6:
                    return x, lam, False, steps, iterations
        return x, lam, True, steps, iterations

    def _friction_continuation(self, problem: Problem, slip_references: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray, float, int, int]:
        """Raise the friction coefficient from 0 to the problem's, each step from the last solution.

        Every step solves the same equations as the target but for the
        coefficient, from the same slip reference, so its end is a solution
        of the problem itself. Returns (x, lam, the largest coefficient
        solved, steps, iterations); the largest coefficient short of the
        target is where the branch of solutions ends (the rods jam) or where
        the steps got too small.
        """
        target = problem.friction.coefficient
        frictionless = problem.with_friction(replace(problem.friction, coefficient=0.0))
        start = self._converge(constant_curvature_guess(self.nlp, problem.rod_lengths),
                               self._parameters(frictionless, 1.0, slip_references), newton_first=False)
        if not start.success:
            return start.x, start.lam, float("nan"), 1, start.iterations
        x, lam, reached, step, steps, iterations, halvings = start.x, start.lam, 0.0, target / 4, 1, \
            start.iterations, 0
        while reached < target and halvings <= 6:
            trial = min(target, reached + step)
            stage = problem.with_friction(replace(problem.friction, coefficient=trial))
            attempt = self._converge(x, self._parameters(stage, 1.0, slip_references), newton_first=True)
            iterations += attempt.iterations
            steps += 1
            if attempt.success:
                x, lam, reached, step = attempt.x, attempt.lam, trial, step * 1.5
            else:
                step, halvings = step / 2, halvings + 1
        return x, lam, reached, steps, iterations

    def _result(self, problem: Problem, x: np.ndarray, lam: np.ndarray, params: np.ndarray, success: bool,
                status: str, message: str, iterations: int, solve_time: float, steps: int) -> StaticsResult:
        nlp = self.nlp
        values = evaluate(nlp, x, params, problem.gravity)
        residual = np.abs(np.asarray(self._residual(x, params)).ravel())
        force_res = max((residual[a:b].max() for name, a, b in nlp.equation_blocks()
                         if name.endswith("force_balance")), default=0.0) * nlp.scales.force
        moment_res = max((residual[a:b].max() for name, a, b in nlp.equation_blocks()
                          if name.endswith("moment_balance")), default=0.0) * nlp.scales.moment
        blocks = nlp.variable_blocks()
        physical = x * nlp.x_scale
        disk_p = [np.zeros(3)] + [physical[blocks[f"disk{d}.p"]] for d in range(1, self.topology.disk_count)]
        disk_q = [np.array([1.0, 0, 0, 0])] + [physical[blocks[f"disk{d}.q"]]
                                               for d in range(1, self.topology.disk_count)]
        disk_positions = np.column_stack(disk_p)
        disk_rotations = rotations(np.column_stack(disk_q))
        rods = self._rod_results(values, problem, params)
        deviation = float("nan")
        if self.options.verify and np.all(np.isfinite(x)):
            deviation = reintegration_deviation(nlp, values, problem.discretization.samples_per_element)
        return StaticsResult(
            success=success, status=status, message=message, iterations=iterations, build_time=self.build_time,
            solve_time=solve_time, method="collocation", continuation_steps=steps,
            tip_position=disk_positions[:, -1].copy(), tip_rotation=disk_rotations[:, :, -1].copy(),
            disk_positions=disk_positions, disk_rotations=disk_rotations, rods=rods,
            rod_lengths=problem.rod_lengths.copy(), max_residual=float(residual.max(initial=0.0)),
            force_residual=float(force_res), moment_residual=float(moment_res),
            verification_deviation=deviation, solution=x, multipliers=lam)

    def _rod_results(self, values: NlpValues, problem: Problem, params: np.ndarray) -> tuple[RodResult, ...]:
        samples = problem.discretization.samples_per_element
        crossings_by_rod: dict[int, list[int]] = {}
        for crossing in self.nlp.crossings:
            crossings_by_rod.setdefault(crossing.rod, []).append(crossing.index)
        contacts = self._friction_contacts(values, params)
        rods = []
        for r, rod in enumerate(self.topology.rods):
            segments = sorted((s for s in values.segments if s.rod == r), key=lambda s: s.segment)
            arc, states, forces = [], [], []
            offset = 0.0
            for k, segment in enumerate(segments):
                tau, state, force = dense_segment(self.nlp, segment, samples, include_start=(k == 0))
                arc.append(offset + segment.length * tau)
                states.append(state)
                forces.append(force)
                offset += segment.length
            state = np.hstack(states)
            lengths = np.array([s.length for s in segments])
            base_force = segments[0].start_force
            base_tangent = rotations(state[3:7, :1])[:, 2, 0]
            index = crossings_by_rod[r]
            rods.append(RodResult(
                name=rod.name, kind=rod.kind, disks=rod.disks, arc_length=np.concatenate(arc),
                position=state[:3], rotation=rotations(state[3:7]), force=np.hstack(forces), moment=state[7:],
                segment_lengths=lengths, crossing_arc_lengths=np.concatenate([[0.0], np.cumsum(lengths)]),
                reaction_force=values.crossing_force[:, index], reaction_moment=values.crossing_moment[:, index],
                base_force=base_force.copy(), base_axial_force=float(base_force @ base_tangent),
                **contacts.get(r, {})))
        return tuple(rods)

    def _friction_contacts(self, values: NlpValues, params: np.ndarray) -> dict[int, dict]:
        """Per rod with friction crossings: friction and normal force, slip and contact state at every disk."""
        out: dict[int, dict] = {}
        coefficients = params[self.nlp.parameter_slices()["friction_coefficients"]]
        for c, crossing in enumerate(self.nlp.friction_crossings):
            if crossing.rod not in out:
                count = len(self.topology.rods[crossing.rod].disks)
                out[crossing.rod] = dict(friction_force=np.zeros(count), normal_force=np.zeros(count),
                                         slip=np.zeros(count), contact=["start"] + ["free"] * (count - 2) + ["clamped"])
            entry, k = out[crossing.rod], crossing.crossing
            friction, normal, slip, sign = values.friction[:, c]
            entry["friction_force"][k], entry["normal_force"][k], entry["slip"][k] = friction, normal, slip
            if coefficients[c] * normal > 0:
                # the relaxed law gives |sign| < 1 always; near the bound it is slipping
                entry["contact"][k] = ("stick" if abs(sign) < STICK_LIMIT
                                       else "slip_distal" if sign > 0 else "slip_proximal")
        return out
