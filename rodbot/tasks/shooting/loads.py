"""Actuation and loads of a problem, ramped from the straight robot for continuation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodbot.description.problem import Problem


@dataclass(frozen=True)
class Loads:
    """What one shooting solve is driven by.

    Attributes
    ----------
    rod_lengths : numpy.ndarray
        Actuation rod lengths [m], shape (actuated rods,).
    gravity : numpy.ndarray
        Gravitational acceleration [m/s^2], shape (3,).
    wrenches : numpy.ndarray
        External force [N] (rows 0-2) and moment [N m] (rows 3-5) on every
        disk, disk weights included, shape (6, disks + 1).
    """

    rod_lengths: np.ndarray
    gravity: np.ndarray
    wrenches: np.ndarray


def ramped_loads(problem: Problem, fraction: float) -> Loads:
    """`problem`'s actuation, gravity and disk loads at `fraction` (0: straight and unloaded, 1: full)."""
    ramped = problem.ramped(fraction)
    robot = problem.robot
    masses = np.array([0.0] + [robot.modules[robot.module_of_disk(d)].disk_mass
                               for d in range(1, robot.disk_count)])
    wrenches = ramped.disk_wrenches()
    wrenches[:3] += masses[None, :] * ramped.gravity[:, None]  # disk weights at the disk centres
    return Loads(ramped.rod_lengths, ramped.gravity, wrenches)
