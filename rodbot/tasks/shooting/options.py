"""Settings of the shooting solver, checked when they are set."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from rodbot.description.errors import ProblemError

Variant = Literal["single", "reset"]
RootMethod = Literal["newton", "hybr", "lm"]
Integrator = Literal["RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"]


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
    integrator : {"RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"}
        ``solve_ivp`` method.
    variant : {"single", "reset"}
        ``"single"``: the paper's single shooting (every rod is integrated
        from the base to its end disk, its pose carried through the
        crossings). ``"reset"``: shooting reset at every intermediate
        crossing: a rod restarts at its hole, perpendicular to the disk, with
        unknown twist, force and moment, and the crossing equations become
        continuity of pose and of the axial force and moment (see
        :mod:`rodbot.tasks.shooting`).
    root_method : {"newton", "hybr", "lm"}
        ``"newton"``: damped Newton with the exact Jacobian at every iterate;
        or a :func:`scipy.optimize.root` method: ``"hybr"`` (MINPACK's Powell
        hybrid method: exact Jacobian at the start, Broyden updates after) or
        ``"lm"`` (Levenberg-Marquardt, exact Jacobian every iteration).
    max_evaluations : int
        Limit on Newton iterations (``"newton"``) or residual evaluations
        (scipy methods) of the direct solve.
    continuation_tolerance, continuation_iterations, continuation_rtol : float, int, float
        Scaled residual to which intermediate continuation steps are solved, the
        iteration limit of each step, and the ``solve_ivp`` rtol of those steps
        (the final step uses ``tolerance`` and ``rtol``).
    max_time : float, optional
        Wall-clock limit [s] of the continuation; it stops (and the solve
        fails) once it is exceeded. None: no limit.
    verbose : bool
        Print the continuation steps.
    max_rhs_calls : int
        Right-hand side evaluations allowed per segment integration; a wild
        iterate that exceeds them counts as a failed evaluation.
    max_halvings : int
        Consecutive failed (halved) continuation steps allowed before giving up.
    continuation : bool
        Ramp actuation and loads from the straight state if a cold solve fails
        (as the collocation solver does).
    continuation_steps : int
        Initial number of equal ramp steps.

    Raises
    ------
    ProblemError
        If a setting is not one of its valid values (named in the message).
    """

    tolerance: float = 1e-9
    rtol: float = 1e-10
    atol: float = 1e-12
    integrator: Integrator = "DOP853"
    variant: Variant = "reset"
    root_method: RootMethod = "newton"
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

    def __post_init__(self) -> None:
        for name, kind in (("variant", Variant), ("root_method", RootMethod), ("integrator", Integrator)):
            valid = get_args(kind)
            if getattr(self, name) not in valid:
                raise ProblemError(f"options.{name}", f"{getattr(self, name)!r} is not one of "
                                   + ", ".join(repr(v) for v in valid))
        for name in ("tolerance", "rtol", "atol", "continuation_tolerance", "continuation_rtol"):
            if not getattr(self, name) > 0:
                raise ProblemError(f"options.{name}", f"must be positive, got {getattr(self, name)!r}")
        for name, least in (("max_evaluations", 0), ("continuation_iterations", 0), ("max_rhs_calls", 1),
                            ("max_halvings", 0), ("continuation_steps", 1)):
            if getattr(self, name) < least:
                raise ProblemError(f"options.{name}", f"must be at least {least}, got {getattr(self, name)!r}")
        if self.max_time is not None and self.max_time < 0:
            raise ProblemError("options.max_time", f"must be None or non-negative, got {self.max_time!r}")
