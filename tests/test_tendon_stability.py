"""Stability of tendon robots against physics: tendon loads follow the backbone, dead loads buckle it.

A straight backbone with four tendons at equal tension T, 90 degrees apart, is
compressed by 4 T, but it does not buckle however large T is: bending by a
curvature kappa shortens the tendon on the inside by as much as it lengthens
the one outside (|p_i'| = 1 - kappa r_i to first order in the strains, exactly
linear in kappa), so the tendons' potential 4 T l does not change at second
order and the energy is the backbone's bending energy, positive. (With the
per-disk model's straight chords the tendons gain -T L kappa^2 h^2 / 12 of
potential per pair, h the disk spacing: a loss of stability only above
T = 6 EI / h^2, here 570 N.) The same backbone under a dead compressive tip
force buckles at Euler's load pi^2 EI / (4 L^2).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from rodbot import Discretization, ForwardSolver, Problem
from tests.factories import with_tip_wrench
from rodbot.tasks.stability import stability
from tests.test_tendons import LENGTH, OFFSET, tendon_robot

ANGLES = np.radians([0.0, 90.0, 180.0, 270.0])


@lru_cache(maxsize=None)
def solver(model: str) -> ForwardSolver:
    """A 200 mm, 1.4 mm steel backbone with 10 massless disks and four tendons 10 mm off its axis."""
    holes = OFFSET * np.vstack([np.cos(ANGLES), np.sin(ANGLES)])
    problem = Problem(tendon_robot(10, holes), np.zeros(0), tendon_model=model, tendon_actuation=np.zeros(4),
                      discretization=Discretization(4, 16))
    return ForwardSolver(problem)


def euler_load(problem: Problem) -> float:
    """pi^2 EI / (4 L^2) [N] of the clamped-free backbone."""
    return float(np.pi**2 * problem.robot.backbone.bending_stiffness[0] / (4 * LENGTH**2))


@pytest.mark.parametrize("model", ["per_disk", "continuous"])
def test_tendons_far_above_the_euler_load_leave_the_straight_robot_stable(model: str) -> None:
    ours = solver(model)
    critical = euler_load(ours.problem)
    tension = 2.5 * critical  # each: the backbone carries 4 T = 10 Euler loads
    problem = ours.problem.with_tendon_actuation(np.full(4, tension))
    result = ours.solve(problem)
    assert result.success, result.message
    assert np.linalg.norm(result.tip_position[:2]) < 1e-12  # straight, compressed
    axial = ours.problem.robot.backbone.shear_stiffness[2]
    assert result.tip_position[2] == pytest.approx(LENGTH * (1 - 4 * tension / axial), rel=1e-9)
    report = stability(ours, result, problem)
    assert report.stable and report.unstable_modes == 0 and not report.critical, report.message


def unstable(ours: ForwardSolver, fraction: float) -> bool:
    """Whether the straight robot under a dead compressive tip force of `fraction` Euler loads is unstable."""
    problem = with_tip_wrench(ours.problem, force=(0.0, 0.0, -fraction * euler_load(ours.problem)))
    result = ours.solve(problem)
    # straight (round-off grows as 1 / (P_cr - P) near the crossing: nanometres there)
    assert result.success and np.linalg.norm(result.tip_position[:2]) < 1e-6 * LENGTH, result.message
    report = stability(ours, result, problem)
    assert report.unstable_modes in (0, 2), report.message  # a round rod buckles in two planes at once
    return not report.stable


@pytest.mark.parametrize("model", ["per_disk", "continuous"])
def test_the_same_backbone_under_a_dead_tip_load_buckles_at_the_euler_load(model: str) -> None:
    ours = solver(model)
    assert not unstable(ours, 0.995) and unstable(ours, 1.005)


@pytest.mark.slow  # a bisection: a dozen solves and stability checks
@pytest.mark.parametrize("model", ["per_disk", "continuous"])
def test_the_dead_load_crossing_is_the_euler_load_to_a_tenth_of_a_permille(model: str) -> None:
    ours = solver(model)
    low, high = 0.99, 1.01
    assert not unstable(ours, low) and unstable(ours, high)
    while high - low > 2e-5:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if unstable(ours, middle) else (middle, high)
    # shear and extension shift the Cosserat rod's crossing by P / GA, about 1e-5 here
    assert 0.5 * (low + high) == pytest.approx(1.0, abs=1e-4)
