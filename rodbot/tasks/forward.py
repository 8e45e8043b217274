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
from typing import Literal

import casadi as ca
import numpy as np

from rodbot.description.configuration import rod_lengths_to_configuration
from rodbot.description.problem import Problem
from rodbot.formulation.assembly import assemble_result
from rodbot.formulation.build_cache import DeferredFunction, cache_enabled, cache_key, cached_build
from rodbot.formulation.chord_newton import ChordNewton, NewtonOutcome, NewtonTimings
from rodbot.formulation.condensed_lu import collocation_blocks
from rodbot.formulation.compiled import load_compiled, start_compiling
from rodbot.formulation.initial_guess import constant_curvature_guess, friction_start
from rodbot.formulation.problem_values import parameter_values, slip_references, with_relaxation
from rodbot.formulation.sparse_lu import Factorisation
from rodbot.formulation.statics_nlp import PREBUILT_BLOCKS, BuildProgress, StaticsNLP
from rodbot.model.topology import build_topology
from rodbot.results.result import SolveOutcome, SolveStatus, StaticsResult
from rodbot.tasks.continuation import ramp
# Looser relaxation lengths [m] of the friction law, tried in turn before the requested one
RELAXATION_LEVELS = (1e-4, 1e-6, 1e-8)


def _given_tensions(problem: Problem) -> np.ndarray | None:
    """The tendon tensions of a tension-controlled problem [N] (slack at zero), else None."""
    return problem.applied_tendon_actuation if problem.tendon_control == "tension" else None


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
    status: SolveStatus
    message: str
    # the parameters and the equations g(x, parameters) where the solve evaluated them at x (chord Newton)
    residual_at: tuple[np.ndarray, np.ndarray] | None = None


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
        Re-integrate every segment after the solve (milliseconds; costs time,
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
    cold_newton : bool or None
        Cold solves first try chord Newton from the constant-curvature guess,
        at most ``cold_newton_iterations`` iterations; if it does not converge
        (max |g| <= tolerance) the solve goes on exactly as without it (Ipopt
        from the guess, then continuation). None (default): on for
        frictionless models. With friction, None is a chord Newton attempt
        bounded in iterations and factorisations, then Ipopt on the friction
        law relaxed to 1e-4 m and chord Newton (Ipopt if needed) from there to
        the requested relaxation (``ForwardSolver._cold_friction``;
        docs/friction.md, *Cold solves with friction*), the fastest on the
        benchmark and on the robustness grid. True forces an unbounded chord
        Newton attempt (``cold_newton_iterations``) from the guess, False
        sends cold solves to Ipopt.
    cold_newton_iterations : int
        Iteration limit of the cold chord Newton attempt.
    cold_line_search : bool
        A frictionless cold chord Newton attempt that fails is followed by Newton's method with a
        fresh factorisation per iterate and a line search on ``|g|^2`` from the guess
        (:meth:`rodbot.formulation.chord_newton.ChordNewton.line_search_newton`, at most
        ``LINE_SEARCH_ITERATIONS``) before Ipopt: at strongly bent configurations of the paper's
        robot it converged in 6 to 9 iterations where Ipopt took 18 to 43 (0.1 against 0.5-1.6 s).
    broyden : bool
        Warm chord Newton solves correct their steps on a stored factorisation
        by Broyden's rank-one updates
        (:class:`rodbot.formulation.chord_newton.BroydenSteps`): a warm solve
        after a 10 g load change on the paper's robot takes 5 iterations
        instead of 6 to the same tolerance (docs/benchmarks.md). On by default.
        The converged state can differ from plain chord steps' within the
        tolerance along nearly neutral directions (the tip by 3e-10 of the length on the
        perfect buckled column of ``tests/test_stability.py``), which the
        stability check reports as neutral either way. Cold chord Newton
        attempts (with or without friction) always take plain steps.
    cache : bool
        Read and write built NLPs in the on-disk build cache
        (:mod:`rodbot.formulation.build_cache`; tuned settings only): a robot
        built once starts solving at once in the next process. False builds
        afresh and stores nothing (so does ``RODBOT_NO_CACHE=1``).
    compiled : bool or "residual"
        Evaluate the constraint Jacobian and the residual with the compiled
        library kept beside the cache entry when there is one (:mod:`rodbot.formulation.compiled`:
        it loads in milliseconds where CasADi deserialises its function in
        about half a second and gives the same numbers), and start compiling it
        in the background when there is none (minutes of CPU at the lowest
        priority, once per build). On in the command line's ``rodbot solve``,
        where loading is most of the time. ``"residual"`` takes only the
        compiled residual (about 4 times faster than the virtual machine's)
        and keeps the entry's Jacobian: for a process that solves many times,
        since the compiled Jacobian, 11 MB of straight-line code on the paper's
        robot, runs at 0.45 ms only while it stays in the processor's cache
        and at 3-5 ms after other work, against 1.3-2.3 ms for the virtual
        machine (docs/benchmarks.md). The default False keeps CasADi's virtual
        machine for both, so that timings do not depend on whether a compile
        has finished.
    condensed_lu : bool
        Factorise dg/dx (chord Newton, and through :meth:`ForwardSolver.factorise`
        sensitivities, stability and IK) by static condensation of the
        collocation elements' interior unknowns
        (:mod:`rodbot.formulation.condensed_lu`): the same solutions to
        rounding, a factorisation about twice as fast on the paper's robot
        (docs/benchmarks.md). False gives SuperLU of the whole Jacobian.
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
    cold_newton: bool | None = None
    cold_newton_iterations: int = 10
    cold_line_search: bool = True
    broyden: bool = True
    cache: bool = True
    compiled: bool | Literal["residual"] = False
    condensed_lu: bool = True

    def __post_init__(self) -> None:
        if self.compiled not in (True, False, "residual"):
            raise ValueError(f"compiled: True, False or 'residual', not {self.compiled!r}")


# the cold chord Newton iterates towards this fraction of the tolerance (ForwardSolver._cold_newton)
COLD_NEWTON_POLISH = 1e-2
# iterations of the line-search Newton after a failed cold chord attempt (it converged in 6 to 9 at
# the strongly bent starts of far IKs on the paper's robot, each a factorisation, about 12 ms)
LINE_SEARCH_ITERATIONS = 15
# the iterations and factorisations allowed to friction's cold chord Newton attempt (ForwardSolver._cold_friction)
FRICTION_COLD_NEWTON_LIMITS = (10, 2)
# the tolerance of its Ipopt solve of the relaxed friction law, a start for the requested relaxation
RELAXED_START_TOLERANCE = 1e-6


def model_key(problem: Problem) -> dict:
    """What the statics NLP of `problem` depends on: the key of its entry in the build cache."""
    return {"kind": "statics", **problem.model_fields(), "prebuilt": ("parameter_jacobian", *PREBUILT_BLOCKS)}


def ipopt_solver(nlp: StaticsNLP, residual: ca.Function, jacobian: ca.Function, options: SolverOptions) -> ca.Function:
    """Ipopt on g(x, p) = 0 from built functions: the residual `residual` and its Jacobian `jacobian`.

    For the tuned options only (a zero Lagrangian Hessian): nothing is derived, so
    this takes a fraction of a second where the symbolic NLP takes seconds.
    """
    x, p = ca.MX.sym("x", nlp.variable_count), ca.MX.sym("p", residual.sparsity_in(1).numel())
    oracle = ca.Function("nlp", [x, p], [ca.MX(0), residual(x, p)], ["x", "p"], ["f", "g"])
    casadi_options = square_system_options(nlp, options)
    casadi_options["jac_g"] = jacobian
    # no gradient of the Lagrangian: CasADi would derive it (a reverse sweep of the residual, a third of
    # a second) only for the multipliers of x and p, which a square system's solve does not use
    casadi_options.update({"no_nlp_grad": True, "calc_lam_x": False, "calc_lam_p": False})
    return ca.nlpsol("statics", "ipopt", oracle, casadi_options)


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
    progress : callable, optional
        ``progress(stage, fraction)`` while building: stage ``"equations"``
        (per rod), then ``"derivatives"`` (0 when CasADi starts deriving the
        Jacobian, 1 when done).

    Attributes
    ----------
    build_time : float
        Time to build the NLP and the Ipopt solver [s].
    last_stats : dict
        CasADi/Ipopt statistics of the last Ipopt call (iterations, timings
        of function evaluations ``t_wall_nlp_*`` and in total ``t_wall_total``).
    from_cache : bool
        Whether the build came from the build cache.
    compiled : bool
        Whether the residual is the compiled library's (``options.compiled``), and with
        ``options.compiled=True`` the constraint Jacobian too.

    Examples
    --------
    >>> from rodbot import ForwardSolver, load_problem
    >>> problem = load_problem("problems/paper_robot.toml")      # doctest: +SKIP
    >>> solver = ForwardSolver(problem)                          # doctest: +SKIP
    >>> result = solver.solve()                                  # doctest: +SKIP
    >>> result.success, result.tip_position                      # doctest: +SKIP
    """

    def __init__(self, problem: Problem, options: SolverOptions | None = None,
                 progress: BuildProgress | None = None) -> None:
        self.problem = problem
        self.options = options or SolverOptions()
        start = time.perf_counter()
        self.from_cache = False
        if self.options.tuned:
            entry, self.from_cache = cached_build(model_key(problem), lambda: self._build_functions(problem, progress),
                                                  use_cache=self.options.cache)
        else:  # the baseline with Ipopt's exact Hessian, derived from the symbolic NLP
            entry = self._build_functions(problem, progress, keep_solver=True)
        self.nlp: StaticsNLP = entry["nlp"]
        self.topology = self.nlp.topology
        self._residual, jacobian = self._functions(problem, entry)
        # tuned: built from the functions whether they come from the cache or not, so both solve alike
        self._solver = entry.get("solver") or ipopt_solver(self.nlp, self._residual, jacobian, self.options)
        structure = collocation_blocks(self.nlp) if self.options.condensed_lu else None
        self._newton = ChordNewton(self._residual, jacobian, self.options.tolerance, broyden=self.options.broyden,
                                   structure=structure)
        self._relaxed_solver: ca.Function | None = None  # Ipopt to RELAXED_START_TOLERANCE (_cold_friction)
        if progress is not None:
            progress("derivatives", 1.0)
        self.build_time = time.perf_counter() - start
        self.last_stats: dict = {}

    def _functions(self, problem: Problem, entry: dict) -> tuple[ca.Function, ca.Function]:
        """The residual and the constraint Jacobian: the entry's own, or with ``options.compiled`` the
        compiled library beside the cache entry if it is there (else its compile is started in the background)."""
        self.compiled = False
        residual, jacobian = entry["residual"], entry["jacobian"]
        if not isinstance(jacobian, DeferredFunction):  # the baseline's, from Ipopt on the symbolic NLP
            return residual, jacobian
        if self.options.compiled and self.options.cache and cache_enabled():
            key = cache_key(model_key(problem))
            library = load_compiled(key, self.nlp.variable_count, self.nlp.p.numel()) if self.from_cache else None
            if library is not None:
                self.compiled = True
                return library[1], (jacobian.function() if self.options.compiled == "residual" else library[0])
            start_compiling(key)
        return residual.function(), jacobian.function()

    def _build_functions(self, problem: Problem, progress: BuildProgress | None, keep_solver: bool = False) -> dict:
        """Build the NLP and its residual and Jacobian functions (the build cache's entry), and Ipopt's
        solver on the symbolic NLP if `keep_solver`."""
        topology = build_topology(problem.robot, problem.discretization, problem.strain_model,
                                  problem.tendon_model, problem.tendon_control)
        nlp = StaticsNLP(topology, problem.discretization.degree, friction=problem.friction is not None,
                         progress=progress, sliding_crossing=problem.sliding_crossing,
                         tendon_disk_force=problem.tendon_disk_force)
        if progress is not None:
            progress("derivatives", 0.0)
        residual = nlp.residual_function
        if keep_solver:  # Ipopt on the symbolic NLP derives the constraint Jacobian and the exact Hessian
            solver = ca.nlpsol("statics", "ipopt", {"x": nlp.x, "p": nlp.p, "g": nlp.g, "f": 0},
                               square_system_options(nlp, self.options))
            return {"nlp": nlp, "residual": residual, "jacobian": solver.get_function("nlp_jac_g"), "solver": solver}
        # the same function as the one Ipopt derives on the symbolic NLP (same instructions), made directly
        jacobian = ca.Function("nlp_jac_g", [nlp.x, nlp.p], [nlp.g, ca.jacobian(nlp.g, nlp.x)], ["x", "p"],
                               ["g", "jac_g_x"])
        # the bulk of a cache entry's load: last in its stream, read only if used (not with a compiled library)
        entry = {"nlp": nlp, "residual": DeferredFunction(residual), "jacobian": DeferredFunction(jacobian)}
        if self.options.cache and cache_enabled():
            # sensitivities and stability: built now, so that the cache has them
            nlp.parameter_jacobian  # noqa: B018
            for block in PREBUILT_BLOCKS:
                nlp.block_jacobian(block)
        return entry

    # ------------------------------------------------------------------ public API
    def solve(self, problem: Problem | None = None, warm_start: StaticsResult | None = None,
              history: StaticsResult | None = None, cold_factorisations: int | None = None,
              cold_iterations: int | None = None) -> StaticsResult:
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
        cold_factorisations : int, optional
            Frictionless cold solves: give the chord Newton attempt from the guess up (and go on
            with Ipopt) once it has factorised more than this many times; None: unbounded. A
            converging attempt on the paper's robot factorises twice, a failing one up to 19
            times (about 30 ms each), e.g. at the strongly bent start of a far IK.
        cold_iterations : int, optional
            Frictionless cold solves: the chord Newton attempt's iteration limit; None:
            ``SolverOptions.cold_newton_iterations``.

        Returns
        -------
        StaticsResult
            Check ``success``: a failed solve is returned, not raised.
        """
        start = time.perf_counter()
        problem = self.problem.require_same_model(problem or self.problem)
        references = slip_references(self.nlp, history)
        if warm_start is None:
            return self._solve(problem, None, start, references, cold_factorisations, cold_iterations)
        if warm_start.solution.size != self.nlp.variable_count:
            raise ValueError("warm_start: that result does not come from this solver's NLP")
        return self._solve(problem, warm_start.solution, start, references)

    def solve_from_state(self, problem: Problem, state: np.ndarray) -> StaticsResult:
        """Solve `problem` warm from a scaled NLP vector `state` (for example an IK iterate)."""
        return self._solve(self.problem.require_same_model(problem), np.asarray(state, dtype=float),
                           time.perf_counter(), slip_references(self.nlp, None))

    def result_at(self, problem: Problem, state: np.ndarray, residual: np.ndarray, message: str,
                  iterations: int, solve_time: float, params: np.ndarray | None = None) -> StaticsResult:
        """The result of a state another solve converged (frictionless), without solving again.

        Parameters
        ----------
        problem : Problem
            The problem `state` solves (its rod lengths are the solve's).
        state : numpy.ndarray
            Scaled NLP state, shape (nlp.variable_count,).
        residual : numpy.ndarray
            g(`state`; parameters of `problem`), shape (nlp.variable_count,): the status is
            converged only if it is within the tolerance.
        message : str
        iterations : int
        solve_time : float
            [s]
        params : numpy.ndarray, optional
            :meth:`parameter_values` of `problem`, if the caller has them.
        """
        problem = self.problem.require_same_model(problem)
        if params is None:
            params = parameter_values(self.nlp, problem, slip_references(self.nlp, None))
        converged = bool(np.all(np.isfinite(residual)) and np.abs(residual).max(initial=0.0) <= self.options.tolerance)
        outcome = SolveOutcome(SolveStatus.CONVERGED if converged else SolveStatus.RESIDUAL_TOO_LARGE, message,
                               iterations, solve_time)
        return assemble_result(self.nlp, problem, np.asarray(state, dtype=float), np.zeros(self.nlp.variable_count),
                               params, residual, outcome, self.build_time, self.options.verify)

    def _solve(self, problem: Problem, x0: np.ndarray | None, start: float,
               references: np.ndarray, cold_factorisations: int | None = None,
               cold_iterations: int | None = None) -> StaticsResult:
        params = parameter_values(self.nlp, problem, references)
        warm = x0 is not None
        newton_first, on_tendon_arc = self.options.warm_newton, False
        if x0 is None:
            x0 = constant_curvature_guess(self.nlp, problem.rod_lengths, _given_tensions(problem))
            # a tension-controlled tendon robot's guess is its equilibrium without gravity and loads
            # (docs/tendons.md), a start as good as a warm one: chord Newton first, Ipopt if it fails
            on_tendon_arc = (problem.robot.tendon_count > 0 and problem.tendon_control == "tension"
                             and not self.nlp.friction_crossings)
            newton_first = on_tendon_arc and self.options.warm_newton
        cold = None
        if not (warm or newton_first):
            if self._cold_newton_applies():
                cold = self._cold_newton(x0, params, cold_iterations, cold_factorisations)
            elif self.options.cold_newton is None:  # with friction: bounded chord Newton, then the relaxed law
                cold = self._cold_friction(x0, params)
        attempt = cold if cold is not None and cold.success else self._converge(x0, params, newton_first)
        if cold is not None and not cold.success:
            attempt = replace(attempt, iterations=cold.iterations + attempt.iterations,
                              message=f"{cold.message}; then {attempt.message}")
        if on_tendon_arc and newton_first:
            self.discard_factorisation()  # made at the guess: a warm solve from this one refactorises
            attempt = replace(attempt, message=attempt.message.replace("warm start: chord Newton",
                                                                       "cold start on the tendons' arc: chord Newton"))
        steps = 0
        if not attempt.success and self.options.continuation:
            attempt, steps = self._continue(problem, references, attempt)
        if not attempt.success:
            attempt = replace(attempt, message=attempt.message + _jamming_hint(problem))
        if attempt.residual_at is not None and attempt.residual_at[0] is params:
            residual = attempt.residual_at[1]  # chord Newton's last evaluation, at this x and these parameters
        else:
            residual = self._newton.residual(attempt.x, params)
        status = attempt.status
        if status.converged and not residual_is_small(residual, self.options.tolerance):
            # the solver's own stopping test passed but the equations do not hold: not an answer
            status = SolveStatus.RESIDUAL_TOO_LARGE
            attempt = replace(attempt, message=attempt.message + f"; but the largest scaled residual is "
                              f"{np.abs(residual).max():.3g} (tolerance {self.options.tolerance:g})")
        outcome = SolveOutcome(status, attempt.message, attempt.iterations, time.perf_counter() - start, steps)
        return assemble_result(self.nlp, problem, attempt.x, attempt.lam, params, residual, outcome,
                               self.build_time, self.options.verify)

    def _continue(self, problem: Problem, references: np.ndarray, direct: "_Attempt") -> tuple["_Attempt", int]:
        """After a failed direct solve: continuation from the straight state, then in the friction coefficient."""
        ramped = ramp(lambda t, x: self._step_from(x, parameter_values(self.nlp, problem.ramped(t), references)),
                      constant_curvature_guess(self.nlp, problem.robot.reference_rod_lengths()),
                      self.options.continuation_steps)
        iterations, steps = direct.iterations + ramped.iterations, ramped.steps
        if ramped.reached == 1.0:
            message = (f"direct solve failed ({direct.message}); converged by continuation from the straight "
                       f"state in {steps} steps")
            return _Attempt(ramped.x, ramped.lam, True, iterations, SolveStatus.CONVERGED_BY_CONTINUATION,
                            message), steps
        message = f"direct solve failed ({direct.message}); continuation from the straight state failed too"
        friction = problem.friction
        if friction is None or max(friction.coefficient, friction.tendon_friction_coefficient) <= 0:
            return replace(direct, iterations=iterations, message=message), steps
        # every stage solves the target's equations but for the coefficient, from the same slip
        # reference, so the last one is a solution of the problem itself; where it stalls short of
        # the target the branch of solutions ends (the rods jam) or the steps became too small
        coefficient = friction.coefficient
        frictionless = parameter_values(self.nlp, problem.with_friction(friction.scaled(0.0)),
                                        references)
        first = self._converge(constant_curvature_guess(self.nlp, problem.rod_lengths, _given_tensions(problem)),
                               frictionless,
                               newton_first=False)
        iterations += first.iterations
        if not first.success:
            return replace(direct, iterations=iterations, message=message + "; the frictionless problem failed "
                           "too"), steps + 1
        def stage(t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, int]:
            staged = problem.with_friction(friction.scaled(t))
            return self._step_from(x, parameter_values(self.nlp, staged, references))

        stages = ramp(stage, first.x, 4, start_lam=first.lam)
        iterations += stages.iterations
        steps += 1 + stages.steps
        if stages.reached == 1.0:
            message += (f"; converged by continuation in the friction coefficient from 0 in {stages.steps + 1} "
                        f"steps")
            return _Attempt(stages.x, stages.lam, True, iterations, SolveStatus.CONVERGED_BY_CONTINUATION,
                            message), steps
        message += (f"; continuation in the friction coefficient from 0 reached {stages.reached * coefficient:.3g} of "
                    f"{coefficient:.3g} only")
        return replace(direct, iterations=iterations, message=message), steps

    def _step_from(self, x: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, int]:
        """One continuation step from a solved state: chord Newton first, Ipopt if it fails."""
        attempt = self._converge(x, params, newton_first=True)
        return attempt.x, attempt.lam, attempt.success, attempt.iterations

    def parameter_values(self, problem: Problem | None = None, history: StaticsResult | None = None) -> np.ndarray:
        """NLP parameter vector of `problem` (default: the solver's), in the order of ``nlp.p``."""
        problem = self.problem.require_same_model(problem or self.problem)
        return parameter_values(self.nlp, problem, slip_references(self.nlp, history))

    def residual_function(self) -> ca.Function:
        """(x, p) -> g: the scaled equations."""
        return self._residual

    def constraint_jacobian(self) -> ca.Function:
        """(x, p) -> (g, dg/dx): the scaled equations and their Jacobian, as Ipopt uses them."""
        return self._newton.jacobian

    def factorise(self, state: np.ndarray, params: np.ndarray, reuse_within: float = 0.0) -> Factorisation | None:
        """LU of dg/dx at the scaled state `state` and parameters `params`, kept for the next warm solve.

        None if the Jacobian is exactly singular. Sensitivities (implicit
        function theorem) use this, so the warm solve that follows them reuses
        the same factorisation. `reuse_within` > 0 accepts the stored
        factorisation of a point within that distance (max norm, scaled) of
        `state` instead (an approximate Jacobian, for iterations that correct
        themselves such as IK).
        """
        return self._newton.factorise(state, params, reuse_within)

    def converge(self, problem: Problem, state: np.ndarray, newton_only: bool = False,
                 max_iterations: int = 30, max_factorisations: int | None = None,
                 full_steps: bool = False) -> tuple[np.ndarray, bool]:
        """Solve `problem` from the scaled state `state` without building a result (inner loops such as IK).

        Chord Newton with the stored factorisation first, then Ipopt; no
        continuation. With `newton_only`, no Ipopt: a trial step of an outer iteration that can
        shrink its step instead of waiting for Ipopt. Chord Newton, at most `max_iterations` steps
        and (if given) `max_factorisations` factorisations, which bounds what a failing attempt
        costs; with friction from the law's unknowns made consistent with the slip at `state`, and
        if chord Newton fails, Newton with a line search on |g|^2 / 2 (at most `max_iterations`
        factorisations: chord steps stall at the friction law's stick/slip kinks). With
        `newton_only` and `full_steps`, full Newton steps with a fresh factorisation each instead of
        chord Newton, at most `max_factorisations` (default `max_iterations`) of them
        (:meth:`ChordNewton.line_search_newton` without its line search).
        Returns the scaled solution, shape (nlp.variable_count,), and whether it converged.
        """
        params = self.parameter_values(problem)
        x0 = np.asarray(state, dtype=float)
        if newton_only:
            x0 = friction_start(self.nlp, x0, params)
            if full_steps:
                outcome = self._newton.line_search_newton(x0, params, max_factorisations or max_iterations,
                                                          line_search=False)
                attempt = self._attempt_of(outcome, params, "Newton with full steps")
            else:
                attempt = self._newton_attempt(x0, params, max_iterations, max_factorisations=max_factorisations)
            if not attempt.success and self.nlp.friction_crossings:
                outcome = self._newton.line_search_newton(x0, params, max_iterations)
                attempt = self._attempt_of(outcome, params, "Newton with a line search")
        else:
            attempt = self._converge(x0, params, self.options.warm_newton)
        return attempt.x, attempt.success

    @property
    def newton_timings(self) -> NewtonTimings:
        """Time spent in each part of the chord Newton iterations since the last reset (benchmarks)."""
        return self._newton.timings

    def discard_factorisation(self) -> None:
        """Make the next warm solve factorise the Jacobian afresh (benchmarks, or after a big jump)."""
        self._newton.reset()

    # ------------------------------------------------------------------ internals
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
        target = float(params[self.nlp.parameters.index("relaxation")][0])
        return [with_relaxation(self.nlp, params, relaxation) for relaxation in [*RELAXATION_LEVELS, target]
                if relaxation == target or relaxation > 10 * target]

    def _cold_newton_applies(self) -> bool:
        """Whether cold solves try chord Newton first (``SolverOptions.cold_newton``; None: frictionless only)."""
        chosen = self.options.cold_newton
        return not self.nlp.friction_crossings if chosen is None else chosen

    def _cold_newton(self, guess: np.ndarray, params: np.ndarray, iterations: int | None = None,
                     factorisations: int | None = None, start: str = "cold start") -> "_Attempt":
        """Chord Newton from the cold `guess`, at most `iterations` (default ``cold_newton_iterations``)
        iterations and `factorisations` factorisations (default unbounded).

        It iterates towards a hundredth of the tolerance and succeeds if it
        ends within the tolerance: a chord iteration contracts only linearly,
        and one more back-substitution takes its solution as close to Ipopt's
        as Ipopt's quadratic last step does (1e-12 of the robot length rather
        than 1e-10). A failed attempt forgets its factorisation (made far from
        any solution) and is returned for the caller to go on from the guess.
        """
        self._newton.reset()
        # plain chord steps: Broyden's updates saved none of the 7 iterations of the paper's robot
        # from its guess (two factorisations either way), and the cold solution stays chord Newton's
        x0 = friction_start(self.nlp, guess, params)
        attempt = self._newton_attempt(x0, params, iterations or self.options.cold_newton_iterations, start,
                                       COLD_NEWTON_POLISH * self.options.tolerance, factorisations, broyden=False)
        if not attempt.success and self.options.cold_line_search and not self.nlp.friction_crossings:
            # Newton with a line search on |g|^2 from the guess again, before Ipopt (its docstring);
            # not with friction, whose cold start goes on to the relaxed law (its sign changes make
            # the sum of squares a poor merit)
            outcome = self._newton.line_search_newton(x0, params, LINE_SEARCH_ITERATIONS,
                                                      COLD_NEWTON_POLISH * self.options.tolerance)
            searched = self._attempt_of(outcome, params, "Newton with a line search")
            attempt = replace(searched, iterations=attempt.iterations + searched.iterations,
                              message=f"{attempt.message}; {searched.message}")
        if not attempt.success:
            self._newton.reset()
        return attempt

    def _cold_friction(self, guess: np.ndarray, params: np.ndarray) -> "_Attempt":
        """Friction's default cold start: bounded chord Newton, then Ipopt on the relaxed law.

        First chord Newton from the cold `guess` at the problem's own parameters, bounded by
        ``FRICTION_COLD_NEWTON_LIMITS`` (iterations, factorisations) so that a failure is cheap
        (unbounded, its failing attempts refactorised 9-22 times). If it fails, Ipopt solves
        the problem with the friction law relaxed to the loosest level of ``RELAXATION_LEVELS``,
        where the law is smooth and Ipopt needs fewer iterations than at the requested
        relaxation, and only to ``RELAXED_START_TOLERANCE``: that solution is a start, not an
        answer. From it the problem itself is solved, bounded chord Newton first and Ipopt (at
        the solver's tolerance) if that fails. A failed attempt forgets its factorisation and is
        returned for the caller to go on from the guess (Ipopt at the requested relaxation, the
        relaxation ladder, continuation), as after :meth:`_cold_newton`.
        """
        iterations, factorisations = FRICTION_COLD_NEWTON_LIMITS
        first = self._cold_newton(guess, params, iterations, factorisations)
        levels = self._relaxation_levels(params)
        if first.success or len(levels) == 1:  # converged, or the requested relaxation is the loosest
            return first
        x, lam, stats = self._run(friction_start(self.nlp, guess, levels[0]), np.zeros(self.nlp.variable_count),
                                  levels[0], self._relaxed_start_solver())
        total = first.iterations + int(stats["iter_count"])
        message = (f"{first.message}; Ipopt with the friction law relaxed to {RELAXATION_LEVELS[0]:g} m, to "
                   f"{RELAXED_START_TOLERANCE:g}: {stats['return_status']}")
        if not stats["success"]:
            return _Attempt(x, lam, False, total, SolveStatus.of_ipopt(str(stats["return_status"])), message)
        attempt = self._cold_newton(x, params, iterations, factorisations, "then at the requested relaxation")
        if not attempt.success:
            fallback = self._single(friction_start(self.nlp, x, params), params, newton_first=False)
            attempt = replace(fallback, iterations=attempt.iterations + fallback.iterations,
                              message=f"{attempt.message}; {fallback.message}")
        return replace(attempt, iterations=total + attempt.iterations, message=f"{message}; {attempt.message}")

    def _relaxed_start_solver(self) -> ca.Function:
        """Ipopt to ``RELAXED_START_TOLERANCE`` (built once, on first use; the solver's own if not tuned)."""
        if not self.options.tuned:
            return self._solver
        if self._relaxed_solver is None:
            self._relaxed_solver = ipopt_solver(self.nlp, self._residual, self._newton.jacobian,
                                                replace(self.options, tolerance=RELAXED_START_TOLERANCE))
        return self._relaxed_solver

    def _newton_attempt(self, x0: np.ndarray, params: np.ndarray, max_iterations: int = 30,
                        start: str = "warm start", tolerance: float | None = None,
                        max_factorisations: int | None = None, broyden: bool | None = None) -> "_Attempt":
        """Chord Newton alone from `x0` (towards `tolerance`; converged if within the solver's tolerance;
        `broyden` None: ``SolverOptions.broyden``)."""
        outcome = self._newton.solve(x0, params, max_iterations, tolerance, max_factorisations, broyden=broyden)
        return self._attempt_of(outcome, params, f"{start}: chord Newton")

    def _attempt_of(self, outcome: NewtonOutcome, params: np.ndarray, method: str) -> "_Attempt":
        """The attempt of a Newton `outcome` at `params`, converged if within the solver's tolerance."""
        converged = outcome.residual <= self.options.tolerance  # False for a non-finite residual
        message = f"{method}, {outcome.iterations} iterations, {outcome.factorisations} factorisations"
        if not converged:
            message += f" did not converge (residual {outcome.residual:.1e})"
        # with a zero objective the multipliers of the square system are zero
        status = SolveStatus.CONVERGED if converged else SolveStatus.FAILED
        return _Attempt(outcome.x, np.zeros(self.nlp.variable_count), converged, outcome.iterations,
                        status, message, (params, outcome.g))

    def _single(self, x0: np.ndarray, params: np.ndarray, newton_first: bool) -> "_Attempt":
        """One solve at fixed parameters: chord Newton (if asked), Ipopt if that fails."""
        message, newton_iterations = "", 0
        if newton_first:
            newton = self._newton_attempt(x0, params)
            if newton.success:
                return newton
            message, newton_iterations = newton.message + "; Ipopt from the warm start: ", newton.iterations
        x, lam, stats = self._run(x0, np.zeros(self.nlp.variable_count), params)
        success = bool(stats["success"])
        status = SolveStatus.of_ipopt(str(stats["return_status"])) if np.all(np.isfinite(x)) else SolveStatus.DIVERGED
        if not success and status.converged:  # non-finite x reported as solved
            status = SolveStatus.DIVERGED
        return _Attempt(x, lam, success, newton_iterations + int(stats["iter_count"]), status,
                        message + f"Ipopt: {stats['return_status']}")

    def _run(self, x0: np.ndarray, lam0: np.ndarray, params: np.ndarray,
             solver: ca.Function | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
        solver = self._solver if solver is None else solver
        solution = solver(x0=x0, lam_g0=lam0, p=params, lbg=0, ubg=0)
        stats = dict(solver.stats())
        self.last_stats = stats
        x = np.asarray(solution["x"]).ravel()
        # CasADi also calls "Solved_To_Acceptable_Level" a success; that is Ipopt's looser
        # acceptable tolerance, not ours, so it is reported as a failure with its status
        stats["success"] = stats["return_status"] == "Solve_Succeeded" and bool(np.all(np.isfinite(x)))
        return x, np.asarray(solution["lam_g"]).ravel(), stats


def residual_is_small(residual: np.ndarray, tolerance: float) -> bool:
    """Whether scaled equations `residual` hold: finite, and within 1000 times the solver tolerance.

    Ipopt and chord Newton stop on their own (internally scaled) tests; this
    is the check of the equations as the NLP states them, so that no solve
    with overflowing or unbalanced values is reported as converged.
    """
    residual = np.asarray(residual, dtype=float)
    return bool(np.all(np.isfinite(residual)) and np.abs(residual).max(initial=0.0) <= 1e3 * tolerance)
