"""Tendon tensions as the actuation of IK, sensitivities and load capacity."""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from rodbot import Discretization, ForwardSolver, IKResult, Problem
from rodbot.cli import main
from rodbot.results.optimisation import CapacityResult
from rodbot.tasks.capacity import CapacityCriteria, CapacitySolver
from rodbot.tasks.inverse import InverseSolver
from rodbot.tasks.sensitivity import tip_sensitivity
from rodbot.tasks.targets import IKTarget
from tests.factories import PROBLEMS
from tests.test_optimisation import deflection_limited_capacity
from tests.test_tendons import OFFSET, tendon_robot

ANGLES = np.radians([90.0, -30.0, 210.0])
KNOWN = np.array([1.2, 0.0, 0.3, 0.0, 0.6, 0.2])  # N, tendons of module 1 then module 2


@lru_cache(maxsize=None)
def tdcr() -> Problem:
    """Two modules of 4 disks, three tendons on a pitch circle in each (ending at its module's end)."""
    holes = OFFSET * np.vstack([np.cos(ANGLES), np.sin(ANGLES)])
    return Problem(tendon_robot(4, holes, modules=2, disk_mass=1e-4), np.zeros(0),
                   gravity=np.array([0.0, 0.0, -9.80665]), tendon_actuation=np.zeros(6),
                   discretization=Discretization(4, 8))


@lru_cache(maxsize=None)
def inverse(limit: float) -> InverseSolver:
    return InverseSolver(tdcr(), tension_limit=limit)


def test_ik_in_tensions_recovers_the_tip_of_a_forward_solve_within_the_tension_bounds() -> None:
    solver = inverse(1.5)
    target = solver.forward.solve(tdcr().with_tendon_actuation(KNOWN))
    assert target.success
    result = solver.solve(IKTarget(target.tip_position))
    assert result.reached and result.success, result.message
    tensions = result.tendon_actuation
    # the tensions found, solved afresh by the forward statics, put the tip on the target
    again = ForwardSolver(tdcr()).solve(tdcr().with_tendon_actuation(tensions))
    assert np.linalg.norm(again.tip_position - target.tip_position) < 1e-6
    # hard bounds: a tendon cannot push, and no tension above the limit
    assert np.all(tensions >= 0.0) and np.all(tensions <= 1.5)
    # a target the bounds do not let it reach: the closest pose, on a bound
    far = solver.solve(IKTarget(target.tip_position + np.array([0.0, 0.08, 0.0])))
    assert far.success and not far.reached, far.message
    assert np.all(far.tendon_actuation >= 0.0) and np.all(far.tendon_actuation <= 1.5)
    assert any(limit.kind == "tension" for limit in far.limits), far.limits
    on_bounds = np.isclose(far.tendon_actuation, 0.0, atol=1e-9) | np.isclose(far.tendon_actuation, 1.5, atol=1e-9)
    assert on_bounds.any()


def test_tip_sensitivity_to_tensions_agrees_with_finite_differences() -> None:
    solver = ForwardSolver(tdcr())
    tensions = np.array([1.0, 0.3, 0.2, 0.5, 0.2, 0.1])
    problem = tdcr().with_tendon_actuation(tensions)
    result = solver.solve(problem)
    assert result.success
    jacobian = tip_sensitivity(solver, result, problem).tendon_jacobian
    assert jacobian.shape == (6, 6)
    step = 1e-4  # N
    for i in range(6):
        shifted = [solver.solve(problem.with_tendon_actuation(tensions + sign * step * np.eye(6)[i]),
                                warm_start=result).tip_position for sign in (1, -1)]
        difference = (shifted[0] - shifted[1]) / (2 * step)
        np.testing.assert_allclose(jacobian[:3, i], difference, rtol=1e-5, atol=1e-9)


def test_capacity_of_a_tendon_robot_is_the_load_of_its_deflection_limit() -> None:
    # a hanging mass at the tip, along gravity; the tensions are held
    result = deflection_limited_capacity(tdcr().with_tendon_actuation(KNOWN), 0.05)
    np.testing.assert_allclose(result.statics.tendon_tensions, KNOWN, atol=0)


@pytest.mark.slow  # the two-segment TDCR file: two optimisation NLPs built
def test_ik_and_capacity_commands_on_the_two_segment_tdcr(tmp_path) -> None:
    problem = str(PROBLEMS / "tdcr_two_segment.toml")
    out = tmp_path / "ik.json"
    assert main(["ik", problem, "--target=0.05,0.05,0.38", "--tension-limit", "5", "--no-stability",
                 "--json", str(out)]) == 0
    result = IKResult.read_json(out)
    assert result.reached and np.all(result.tendon_actuation >= 0) and np.all(result.tendon_actuation <= 5)
    np.testing.assert_allclose(result.statics.tendon_tensions, result.tendon_actuation, atol=1e-12)
    out = tmp_path / "capacity.json"
    assert main(["capacity", problem, "--direction", "1,0,0", "--deflection-limit", "0.01", "--json", str(out)]) == 0
    capacity = CapacityResult.read_json(out)
    assert capacity.success and capacity.criterion == "deflection"
    # tensions are an input error where there are none
    assert main(["ik", str(PROBLEMS / "single_module.toml"), "--target=0.05,0,0.23", "--tension-limit", "5"]) == 2


# ---------------------------------------------------------------------------- displacement control
PAID_OUT = -3e-3  # m: antagonists paid out so that they stay slack while the robot bends toward +y


@lru_cache(maxsize=None)
def displaced() -> Problem:
    """The tdcr() robot with its tendons under displacement control (retractions given, tensions unknown)."""
    return replace(tdcr(), tendon_control="displacement", tendon_actuation=np.zeros(6))


def retractions(first: float, fourth: float) -> np.ndarray:
    """Tendons 1 and 4 (both at 90 degrees) pulled in, the others paid out [m]."""
    return np.array([first, PAID_OUT, PAID_OUT, fourth, PAID_OUT, PAID_OUT])


def test_ik_holds_displacement_controlled_tensions_within_their_limit() -> None:
    limit = 1.0  # N
    solver = InverseSolver(displaced(), tension_limit=limit)
    # a tip that tendon 1 reaches at 1.46 N (tendon 4, shortened less than tendon 1 shortens its path, is slack)
    target = solver.forward.solve(displaced().with_tendon_actuation(retractions(4e-4, 2e-4)))
    assert target.success and 1.3 * limit < target.tendon_tensions[0] < 2 * limit, target.tendon_tensions
    result = solver.solve(IKTarget(target.tip_position))
    assert result.success and not result.reached, result.message
    tensions = result.statics.tendon_tensions
    # hard limits on an output of the statics: never negative, never above the limit
    assert np.all(tensions >= 0.0) and np.all(tensions <= limit * (1 + 1e-9)), tensions
    bound = [a for a in result.limits if a.kind == "tendon_tension" and a.side == "upper"]
    assert bound and all(a.value == pytest.approx(limit, rel=1e-8) for a in bound), result.limits
    # the forward statics at the retractions found give the same tensions: the limit holds at the equilibrium
    again = ForwardSolver(displaced()).solve(displaced().with_tendon_actuation(result.tendon_actuation))
    assert again.success
    np.testing.assert_allclose(again.tendon_tensions, tensions, rtol=0, atol=1e-7)


def test_capacity_holds_displacement_controlled_tensions_below_the_force_limit() -> None:
    problem = displaced().with_tendon_actuation(retractions(5e-4, PAID_OUT))
    # a sideways tip load against the bend: tendon 1, its length held, pulls harder as the load grows
    solver = CapacitySolver(problem, direction=np.array([0.0, -1.0, 0.0]))
    unloaded = solver.forward.solve(problem)
    assert unloaded.success and unloaded.tendon_tensions[0] > 0.1
    limit = 1.5 * unloaded.tendon_tensions[0]
    result = solver.solve(CapacityCriteria(force_limit=limit, stress=False, stability=False))
    assert result.success and result.criterion == "force" and result.rod == "tendon_1_1", result.message
    assert result.statics.tendon_tensions[0] == pytest.approx(limit, rel=1e-7)
    # independently: the forward statics under the capacity load put tendon 1 at the limit
    loaded = solver.forward.solve(solver.load.applied(problem, result.capacity), warm_start=result.statics)
    assert loaded.success and loaded.tendon_tensions[0] == pytest.approx(limit, rel=1e-6)
