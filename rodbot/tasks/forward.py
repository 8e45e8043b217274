"""Forward statics: actuation and loads in, shape and forces out.

The NLP is built once per robot, strain model and discretisation; every solve
only sets parameter values and an initial point. A cold solve starts from the
constant-curvature guess; if it fails, the solver ramps actuation and loads
from the straight, unloaded robot and says so in the result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rodbot.description.problem import Problem
from rodbot.formulation.chord_newton import ChordNewton
from rodbot.formulation.extraction import NlpValues, dense_segment, evaluate, rotations
from rodbot.formulation.initial_guess import constant_curvature_guess
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.model.topology import build_topology
from rodbot.results.result import RodResult, StaticsResult
from rodbot.results.verification import reintegration_deviation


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
        self.nlp = StaticsNLP(self.topology, problem.discretization.degree)
        self._solver = ca.nlpsol("statics", "ipopt", {"x": self.nlp.x, "p": self.nlp.p, "g": self.nlp.g, "f": 0},
                                 square_system_options(self.nlp, self.options))
        self._residual = ca.Function("residual", [self.nlp.x, self.nlp.p], [self.nlp.g])
        # the Jacobian Ipopt already uses: no derivative is built twice
        self._newton = ChordNewton(self._residual, self.constraint_jacobian(), self.options.tolerance)
        self.build_time = time.perf_counter() - start
        self.last_stats: dict = {}

    # ------------------------------------------------------------------ public API
    def solve(self, problem: Problem | None = None, warm_start: StaticsResult | None = None) -> StaticsResult:
        """Solve the statics of `problem` (default: the one the solver was built for).

        Parameters
        ----------
        problem : Problem, optional
            Same robot, strain model and discretisation as the solver's; new
            rod lengths, gravity and loads.
        warm_start : StaticsResult, optional
            A previous result of this solver to start from (for example the
            previous step of a sweep). Without it the solve starts cold from
            the constant-curvature guess.

        Returns
        -------
        StaticsResult
            Check ``success``: a failed solve is returned, not raised.
        """
        problem = self._compatible(problem or self.problem)
        if warm_start is None:
            return self._solve(problem, None, time.perf_counter())
        if warm_start.solution.size != self.nlp.variable_count:
            raise ValueError("warm_start: that result does not come from this solver's NLP")
        return self._solve(problem, warm_start.solution, time.perf_counter())

    def solve_from_state(self, problem: Problem, state: np.ndarray) -> StaticsResult:
        """Solve `problem` warm from a scaled NLP vector `state` (for example an IK iterate)."""
        return self._solve(self._compatible(problem), np.asarray(state, dtype=float), time.perf_counter())

    def _solve(self, problem: Problem, x0: np.ndarray | None, start: float) -> StaticsResult:
        params = self._parameters(problem, 1.0)
        stats: dict = {"success": False, "iter_count": 0}
        message = ""
        # with a zero objective the multipliers of the square system are zero
        lam0 = np.zeros(self.nlp.variable_count)
        if x0 is not None and self.options.warm_newton:
            outcome = self._newton.solve(x0, params)
            x, lam = outcome.x, lam0
            stats = {"success": outcome.converged, "iter_count": outcome.iterations,
                     "return_status": "Newton_Converged"}
            message = (f"warm start: chord Newton, {outcome.iterations} iterations, "
                       f"{outcome.factorisations} factorisations")
            if not outcome.converged:
                message += f" did not converge (residual {outcome.residual:.1e}); Ipopt from the warm start: "
        if x0 is None:
            x0 = constant_curvature_guess(self.nlp, problem.rod_lengths)
        newton_iterations = stats["iter_count"]
        if not stats["success"]:
            x, lam, stats = self._run(x0, lam0, params)
            message += f"Ipopt: {stats['return_status']}"
        iterations = newton_iterations + stats["iter_count"]
        steps = 0
        if not stats["success"] and self.options.continuation:
            x_c, lam_c, ok, steps, its = self._continuation(problem)
            iterations += its
            if ok:
                x, lam, stats = x_c, lam_c, {"success": True, "return_status": "Solve_Succeeded"}
                message = (f"direct solve failed ({message}); converged by continuation from the straight "
                           f"state in {steps} steps")
            else:
                message = f"direct solve failed ({message}); continuation from the straight state failed too"
        solve_time = time.perf_counter() - start
        return self._result(problem, x, lam, params, bool(stats["success"]), str(stats["return_status"]), message,
                            int(iterations), solve_time, steps)

    def parameter_values(self, problem: Problem | None = None) -> np.ndarray:
        """NLP parameter vector of `problem` (default: the solver's), in the order of ``nlp.p``."""
        return self._parameters(self._compatible(problem or self.problem), 1.0)

    def constraint_jacobian(self) -> ca.Function:
        """(x, p) -> (g, dg/dx): the scaled equations and their Jacobian, as Ipopt uses them."""
        return self._solver.get_function("nlp_jac_g")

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
        return problem

    def _parameters(self, problem: Problem, fraction: float) -> np.ndarray:
        """NLP parameters with actuation and loads scaled by `fraction` from the straight state."""
        robot = problem.robot
        reference = robot.reference_rod_lengths()
        masses = np.array([0.0] + [robot.modules[robot.module_of_disk(d)].disk_mass
                                   for d in range(1, robot.disk_count)])
        lengths = reference + fraction * (problem.rod_lengths - reference)
        return self.nlp.parameter_vector(lengths, fraction * problem.gravity, fraction * problem.disk_wrenches(),
                                         masses)

    def _run(self, x0: np.ndarray, lam0: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        solution = self._solver(x0=x0, lam_g0=lam0, p=params, lbg=0, ubg=0)
        stats = dict(self._solver.stats())
        self.last_stats = stats
        x = np.asarray(solution["x"]).ravel()
        # CasADi also calls "Solved_To_Acceptable_Level" a success; that is Ipopt's looser
        # acceptable tolerance, not ours, so it is reported as a failure with its status
        stats["success"] = stats["return_status"] == "Solve_Succeeded" and bool(np.all(np.isfinite(x)))
        return x, np.asarray(solution["lam_g"]).ravel(), stats

    def _continuation(self, problem: Problem) -> tuple[np.ndarray, np.ndarray, bool, int, int]:
        """Ramp from the straight robot to `problem`; halve the step on failure."""
        x = constant_curvature_guess(self.nlp, problem.robot.reference_rod_lengths())
        lam = np.zeros(self.nlp.variable_count)
        fraction, step, steps, iterations, halvings = 0.0, 1.0 / self.options.continuation_steps, 0, 0, 0
        while fraction < 1.0:
            target = min(1.0, fraction + step)
            params = self._parameters(problem, target)
            # each step starts from a solved state: chord Newton first, Ipopt if it fails
            outcome = self._newton.solve(x, params)
            x_new, lam_new = outcome.x, lam
            stats = {"success": outcome.converged, "iter_count": outcome.iterations}
            if not outcome.converged:
                x_new, lam_new, stats = self._run(x, lam, params)
            iterations += stats["iter_count"]
            steps += 1
            if stats["success"]:
                x, lam, fraction = x_new, lam_new, target
                step *= 1.5
            else:
                halvings += 1
                step /= 2.0
                if halvings > 6:
                    return x, lam, False, steps, iterations
        return x, lam, True, steps, iterations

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
        rods = self._rod_results(values, problem)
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

    def _rod_results(self, values: NlpValues, problem: Problem) -> tuple[RodResult, ...]:
        samples = problem.discretization.samples_per_element
        crossings_by_rod: dict[int, list[int]] = {}
        for crossing in self.nlp.crossings:
            crossings_by_rod.setdefault(crossing.rod, []).append(crossing.index)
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
                base_force=base_force.copy(), base_axial_force=float(base_force @ base_tangent)))
        return tuple(rods)
