"""Tip Jacobian and compliance by the implicit function theorem, against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from rodbot import DiskLoad, ForwardSolver
from rodbot.tasks.sensitivity import tip_sensitivity
from tests.factories import PAPER_CONFIGURATIONS, cantilever, configured, paper_solver


def _tip_twist_difference(plus, minus, reference, step: float) -> np.ndarray:
    dp = (plus.tip_position - minus.tip_position) / (2 * step)
    skew = (plus.tip_rotation - minus.tip_rotation) / (2 * step) @ reference.tip_rotation.T
    dtheta = 0.5 * np.array([skew[2, 1] - skew[1, 2], skew[0, 2] - skew[2, 0], skew[1, 0] - skew[0, 1]])
    return np.concatenate([dp, dtheta])


@pytest.fixture(scope="module")
def solved():
    solver = paper_solver(4)
    problem = configured(solver.problem, PAPER_CONFIGURATIONS["Conf2"], tip_mass=0.1)
    result = solver.solve(problem)
    assert result.success
    return solver, problem, result, tip_sensitivity(solver, result, problem)


def test_tip_jacobian_matches_central_differences(solved) -> None:
    solver, problem, result, sensitivity = solved
    step = 1e-6  # m of rod length: small against the micrometre force sensitivity, large against round-off
    for j in range(problem.robot.rod_count):
        change = np.zeros(problem.robot.rod_count)
        change[j] = step
        plus = solver.solve(problem.with_rod_lengths(problem.rod_lengths + change), warm_start=result)
        minus = solver.solve(problem.with_rod_lengths(problem.rod_lengths - change), warm_start=result)
        difference = _tip_twist_difference(plus, minus, result, step)
        scale = np.abs(sensitivity.jacobian).max()
        np.testing.assert_allclose(sensitivity.jacobian[:, j], difference, atol=1e-5 * scale)


def test_tip_compliance_matches_central_differences(solved) -> None:
    solver, problem, result, sensitivity = solved
    tip = problem.robot.disk_count - 1
    for j, step in enumerate([1e-3] * 3 + [1e-4] * 3):  # N, N m
        wrench = np.zeros(6)
        wrench[j] = step

        def solve(sign: float):
            extra = DiskLoad(tip, sign * wrench[:3], sign * wrench[3:])
            return solver.solve(problem.with_loads(problem.loads + (extra,)), warm_start=result)

        difference = _tip_twist_difference(solve(1.0), solve(-1.0), result, step)
        np.testing.assert_allclose(sensitivity.compliance[:, j], difference,
                                   atol=1e-5 * np.abs(sensitivity.compliance[:, j]).max())


def test_cantilever_compliance_is_the_beam_formula() -> None:
    """Straight, unloaded cantilever: C = [[L^3/3EI, L^2/2EI], [L^2/2EI, L/EI]] in bending,
    L/EA axially and L/GJ in torsion (shear adds L/GA laterally in the Cosserat model)."""
    problem = cantilever()
    solver = ForwardSolver(problem)
    result = solver.solve()
    compliance = tip_sensitivity(solver, result).compliance
    section = problem.robot.backbone
    ei, _, gj = section.bending_stiffness
    ga, _, ea = section.shear_stiffness
    length = problem.robot.length
    assert compliance[0, 0] == pytest.approx(length**3 / (3 * ei) + length / ga, rel=1e-8)
    assert compliance[0, 4] == pytest.approx(length**2 / (2 * ei), rel=1e-8)
    assert compliance[4, 0] == pytest.approx(length**2 / (2 * ei), rel=1e-8)
    assert compliance[4, 4] == pytest.approx(length / ei, rel=1e-8)
    assert compliance[1, 3] == pytest.approx(-length**2 / (2 * ei), rel=1e-8)
    assert compliance[2, 2] == pytest.approx(length / ea, rel=1e-8)
    assert compliance[5, 5] == pytest.approx(length / gj, rel=1e-8)
    # unloaded: the compliance of a conservative structure is symmetric
    np.testing.assert_allclose(compliance, compliance.T, atol=1e-12 * np.abs(compliance).max())
