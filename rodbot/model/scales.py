"""Characteristic scales of a robot: what the NLP and the shooting solver measure residuals in.

Positions are scaled by the robot length ``L``, forces by ``F = EI / L^2`` of
the stiffest rod and moments by ``F L``, so that unknowns and equations are of
order one whatever the robot's size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodbot.model.topology import Topology


@dataclass(frozen=True)
class Scales:
    """Characteristic length [m], force [N] and moment [N m] of a robot."""

    length: float
    force: float

    @property
    def moment(self) -> float:
        return self.force * self.length

    @classmethod
    def of(cls, topology: Topology) -> "Scales":
        length = topology.robot.length
        stiffness = max(rod.section.bending_stiffness[0] for rod in topology.rods)
        return cls(length, stiffness / length**2)

    def state(self) -> np.ndarray:
        """Scale of every entry of a rod state [p, q, m], shape (10,)."""
        return np.concatenate([np.full(3, self.length), np.ones(4), np.full(3, self.moment)])
