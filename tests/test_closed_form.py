"""Closed-form rod solutions: the tip-loaded elastica, a pure-moment arc, axial rod forces."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import ellipe, ellipeinc, ellipk, ellipkinc

from rodbot import ForwardSolver
from tests.factories import cantilever, with_tip_wrench


def elastica_tip(load_parameter: float) -> tuple[float, float]:
    """Tip of a cantilever under a dead transverse tip load, as fractions of its length.

    The load P acts along x, perpendicular to the undeformed axis z; with
    alpha^2 = P L^2 / (E I), 1 + sin(theta) = 2 k^2 sin^2(phi) and sin(phi_0) = 1 / (k sqrt 2):
    alpha = K(k) - F(phi_0, k), x/L = 1 - 2 (E(k) - E(phi_0, k)) / alpha, z/L = sqrt(2 (2 k^2 - 1)) / alpha.
    """
    alpha = np.sqrt(load_parameter)

    def mismatch(m: float) -> float:
        phi0 = np.arcsin(1.0 / np.sqrt(2.0 * m))
        return ellipk(m) - ellipkinc(phi0, m) - alpha

    m = brentq(mismatch, 0.5 + 1e-15, 1.0 - 1e-15, xtol=1e-15, rtol=1e-15)
    phi0 = np.arcsin(1.0 / np.sqrt(2.0 * m))
    x = 1.0 - 2.0 * (ellipe(m) - ellipeinc(phi0, m)) / alpha
    z = np.sqrt(2.0 * (2.0 * m - 1.0)) / alpha
    return x, z


@pytest.fixture(scope="module")
def kirchhoff_cantilever() -> ForwardSolver:
    return ForwardSolver(cantilever(strain_model="kirchhoff"))


@pytest.mark.parametrize("load_parameter", [0.1, 0.5, 1.0, 2.0, 5.0, 10.0])
def test_tip_loaded_cantilever_matches_elastica(kirchhoff_cantilever: ForwardSolver, load_parameter: float) -> None:
    problem = kirchhoff_cantilever.problem
    length = problem.robot.length
    stiffness = problem.robot.backbone.bending_stiffness[0]
    force = load_parameter * stiffness / length**2
    result = kirchhoff_cantilever.solve(with_tip_wrench(problem, force=(force, 0.0, 0.0)))
    assert result.success, result.message
    x, z = elastica_tip(load_parameter)
    assert abs(result.tip_position[0] / length - x) < 1e-4
    assert abs(result.tip_position[2] / length - z) < 1e-4
    assert abs(result.tip_position[1]) < 1e-12


def test_elastica_reference_against_small_deflection_beam() -> None:
    # guards the closed form itself: for small loads it tends to P L^3 / (3 E I)
    x, z = elastica_tip(1e-4)
    assert x == pytest.approx(1e-4 / 3.0, rel=1e-3)
    assert z == pytest.approx(1.0, abs=1e-8)


@pytest.mark.parametrize("bend", [0.5, np.pi / 2, np.pi, 1.5 * np.pi])
def test_pure_tip_moment_gives_circular_arc(bend: float) -> None:
    problem = cantilever()
    length = problem.robot.length
    stiffness = problem.robot.backbone.bending_stiffness[0]
    moment = bend * stiffness / length  # kappa L = bend
    solver = ForwardSolver(with_tip_wrench(problem, moment=(0.0, moment, 0.0)))
    result = solver.solve()
    assert result.success, result.message
    radius = length / bend
    backbone = result.rod("backbone")
    # every centreline point lies on the circle of radius EI/M centred at (radius, 0, 0)
    distance = np.hypot(backbone.position[0] - radius, backbone.position[2])
    assert np.max(np.abs(distance - radius)) < 1e-8 * length
    expected_tip = np.array([radius * (1 - np.cos(bend)), 0.0, radius * np.sin(bend)])
    assert np.linalg.norm(result.tip_position - expected_tip) < 1e-8 * length
    # a pure moment leaves no internal force, hence no extension or shear
    assert np.max(np.abs(backbone.force)) < 1e-9


def test_equal_lengthening_of_a_module_compresses_rods_axially() -> None:
    """Single module, rods lengthened equally: straight, with the closed-form axial forces.

    Rods (3, area A_r) pushed by delta against the backbone (area A_b):
    compatibility L (1 + T / (E A_b)) = (L + delta)(1 - N / (E A_r)) with T = 3 N.
    """
    from tests.factories import PROBLEMS
    from rodbot import load_problem

    delta = 2e-5
    problem = load_problem(PROBLEMS / "single_module.toml",
                           [f"actuation.length_changes=[{delta}, {delta}, {delta}]"])
    result = ForwardSolver(problem).solve()
    assert result.success, result.message
    length = problem.robot.length
    assert np.max(np.abs(result.disk_positions[:2])) < 1e-10 * length
    rod_stiffness = problem.robot.modules[0].rods.section.shear_stiffness[2]
    backbone_stiffness = problem.robot.backbone.shear_stiffness[2]
    compression = brentq(lambda n: length * (1 + 3 * n / backbone_stiffness)
                         - (length + delta) * (1 - n / rod_stiffness), 0.0, 1e4, xtol=1e-12)
    for rod in result.actuation_rods:
        assert rod.base_axial_force == pytest.approx(-compression, rel=1e-6)
    assert result.tip_position[2] == pytest.approx(length * (1 + 3 * compression / backbone_stiffness), abs=1e-12)
