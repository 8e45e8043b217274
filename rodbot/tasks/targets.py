"""What an optimisation aims at and what it must respect: tip targets and actuation limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodbot.description.errors import ProblemError
from rodbot.description.problem import Problem


@dataclass(frozen=True)
class IKTarget:
    """A tip target.

    Parameters
    ----------
    position : numpy.ndarray
        Target tip position, world frame, shape (3,) [m].
    rotation : numpy.ndarray or None
        Target tip orientation, shape (3, 3); None for a position-only target.
    orientation_weight : float
        Metres of position error worth one radian of orientation error [m/rad].
    """

    position: np.ndarray
    rotation: np.ndarray | None = None
    orientation_weight: float = 0.1

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ProblemError("target.position", f"must be 3 finite numbers, got {self.position!r}")
        object.__setattr__(self, "position", position)
        if self.rotation is not None:
            rotation = np.asarray(self.rotation, dtype=float)
            if rotation.shape != (3, 3) or np.abs(rotation.T @ rotation - np.eye(3)).max() > 1e-6:
                raise ProblemError("target.rotation", "must be a 3 x 3 rotation matrix")
            object.__setattr__(self, "rotation", rotation)
        if not self.orientation_weight > 0:
            raise ProblemError("target.orientation_weight", "must be positive")


@dataclass(frozen=True)
class ActuationBounds:
    """Limits of the actuation, per rod (in ``Problem.rod_lengths`` order).

    Parameters
    ----------
    length_lower, length_upper : numpy.ndarray
        Rod length limits, shape (rod_count,) [m].
    force_lower, force_upper : numpy.ndarray or None
        Limits of each rod's axial base force, tension positive, shape (rod_count,) [N];
        None for no limit.
    tendon_lower, tendon_upper : numpy.ndarray or None
        Limits of each tendon's tension [N] (tension control) or retraction [m]
        (displacement control), shape (tendon_count,); None for no limit. A
        tension is never below zero whatever the lower limit.
    tension_upper : numpy.ndarray or None
        Displacement control: the largest tension of each tendon [N], shape
        (tendon_count,), a hard limit on an output of the statics (tension
        control bounds the tensions by ``tendon_upper``); None for no limit.
        A tension is never negative either way (the slack law holds it so).
    """

    length_lower: np.ndarray
    length_upper: np.ndarray
    force_lower: np.ndarray | None = None
    force_upper: np.ndarray | None = None
    tendon_lower: np.ndarray | None = None
    tendon_upper: np.ndarray | None = None
    tension_upper: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("length_lower", "length_upper", "force_lower", "force_upper", "tendon_lower", "tendon_upper",
                     "tension_upper"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, np.asarray(value, dtype=float).reshape(-1))
        if np.any(self.length_lower > self.length_upper):
            raise ProblemError("bounds.length", "lower limits must not exceed upper limits")
        if (self.force_lower is not None and self.force_upper is not None
                and np.any(self.force_lower > self.force_upper)):
            raise ProblemError("bounds.force", "lower limits must not exceed upper limits")
        if (self.tendon_lower is not None and self.tendon_upper is not None
                and np.any(self.tendon_lower > self.tendon_upper)):
            raise ProblemError("bounds.tendon", "lower limits must not exceed upper limits")
        if self.tension_upper is not None and np.any(~(self.tension_upper >= 0)):
            raise ProblemError("bounds.tension_upper", "tension limits must be at least zero")

    @classmethod
    def stroke(cls, problem: Problem, stroke: float, force_limit: float | None = None) -> "ActuationBounds":
        """Each rod within +-`stroke` [m] of its straight length, and |force| <= `force_limit` [N]."""
        reference = problem.robot.reference_rod_lengths()
        if force_limit is None:
            return cls(reference - stroke, reference + stroke)
        limit = np.full(reference.size, float(force_limit))
        return cls(reference - stroke, reference + stroke, -limit, limit)
