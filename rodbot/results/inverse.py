"""The result of an inverse-kinematics solve."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

from rodbot.results.optimisation import ActiveLimit
from rodbot.results.result import StaticsResult
from rodbot.results.serialisation import JsonResult
from rodbot.results.stability import StabilityReport

IKMethod = Literal["nlp", "reduced_space", "square"]

# trust region of the reduced-space IK's first rod-length step [m] (max norm), and the largest one carried along
INITIAL_TRUST_RADIUS = 5e-3


@dataclass(frozen=True, eq=False)
class IKResult(JsonResult):
    """Outcome of an inverse-kinematics solve.

    Attributes
    ----------
    reached : bool
        The tip is within the solver's tolerances of the target.
    success : bool
        Every forward solve converged and the search stopped regularly (at the
        target, or where no step within the bounds reduces the error).
    message : str
    position_error : float
        Remaining tip position error [m].
    orientation_error : float
        Remaining tip orientation error [rad] (0 for a position-only target).
    rod_lengths : numpy.ndarray
        Rod lengths found, shape (rod_count,) [m].
    active_bounds : tuple of str
        Limits the solution sits on, e.g. ``"rod_1_2.length.upper"`` or ``"rod_2_1.force.lower"``.
    statics : StaticsResult
        The equilibrium at those rod lengths.
    iterations : int
        SQP iterations (reduced space) or Ipopt iterations (in the NLP).
    solve_time : float
        [s]
    parameters : numpy.ndarray
        NLP parameter vector of `statics` (rod lengths, loads, gravity), so that
        a warm start from this result with an unchanged problem skips its re-solve.
    trust_radius : float
        Trust region of the rod-length step at the end [m] (reduced space); a warm start from
        this result starts from it (at most ``INITIAL_TRUST_RADIUS``).
    method : {"nlp", "reduced_space", "square"}
        IK inside the statics NLP (Ipopt, exact Hessian), reduced-space Gauss-Newton, or chord Newton on
        the square system of the statics and the pose error (:mod:`rodbot.tasks.square_ik`).
    limits : tuple of ActiveLimit
        With ``method = "nlp"``: the active limits with where they act and their multipliers.
    limit_violation : float
        Largest violation of a limit relative to its scale (NaN if not measured).
    stability : StabilityReport or None
        Stability of the final equilibrium, if checked.
    warm : numpy.ndarray
        With ``method = "nlp"``: the optimisation's unknowns and multipliers, for warm starts.
    tendon_actuation : numpy.ndarray
        Tendon tensions [N] (or retractions [m]) found, shape (tendon_count,) (``"nlp"`` method).
    """

    json_exclude: ClassVar[tuple[str, ...]] = ("parameters", "warm")  # for warm starts only

    reached: bool
    success: bool
    message: str
    position_error: float
    orientation_error: float
    rod_lengths: np.ndarray
    active_bounds: tuple[str, ...]
    statics: StaticsResult
    iterations: int
    solve_time: float
    parameters: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    trust_radius: float = INITIAL_TRUST_RADIUS
    method: IKMethod = "reduced_space"
    limits: tuple[ActiveLimit, ...] = ()
    limit_violation: float = float("nan")
    stability: StabilityReport | None = None
    warm: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    tendon_actuation: np.ndarray = field(default_factory=lambda: np.zeros(0))
