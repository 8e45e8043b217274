"""The sliding crossing's axial balance: the energy-consistent law against closed forms, symmetry and shooting.

With ``sliding_crossing = "energy_consistent"`` a rod sliding through a disk conserves its
Hamiltonian density ``n_b . e3 + W`` there (docs/model.md), so its axial force jumps by minus the
jump of the strain energy density W: the configurational force of a frictionless sleeve (Bigoni
et al. 2015). These tests check that law against physics derived without the code: the
Eshelby-like force M^2 / (2 EI) on a rod leaving a straight sleeve, the Maxwell-Betti symmetry of
the flexibility of a conservative structure, and the shooting solver's independent integration.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rodbot import DiskLoad, Discretization, ForwardSolver, load_problem
from rodbot.description.errors import ProblemError
from rodbot.model.topology import build_topology
from rodbot.tasks.sensitivity import tip_sensitivity
from rodbot.tasks.shooting import ShootingOptions, ShootingSolver
from tests.factories import PAPER_CONFIGURATIONS, PROBLEMS, configured, paper_problem
from tests.test_shooting import unknowns_of

CURVATURE = 4.0  # 1/m of module 2's backbone in the sleeve test (bends it by 0.96 rad)


def _sleeve_problem(strain: str, law: str):
    """The paper's robot, weightless, 2 disks per module: module 1 straight (a sleeve for module 2's
    rods), module 2 a circular arc of backbone curvature CURVATURE under a tip moment, in pure bending.

    Exact solution (derived here, not by the code): in module 2 every rod is the parallel circle of
    the backbone at its hole offset x_h (curvature kappa / (1 - kappa x_h)), moment EI kappa_h, no
    force. In module 1 everything is straight; module 2's rods carry a tension T there, balanced
    with the backbone unstressed by module 1's rods, which carry the tip moment as a couple of axial
    forces. The rod lengths are the arcs' lengths plus the material length of the straight part,
    L1 / (1 + T / EA) (Cosserat; inextensible Kirchhoff rods: L1). Returns the problem and the
    expected base axial forces [N] (tension positive), module 1's rods first.
    """
    overrides = ["modules[0].disks=2", "modules[1].disks=2", "friction={enabled=false}",
                 "gravity.vector=[0, 0, 0]", "loads=[]", f"model.strain={strain}"]
    problem = load_problem(PROBLEMS / "paper_robot.toml", overrides)
    robot = problem.robot
    topology = build_topology(robot, problem.discretization, strain)
    rods = [rod for rod in topology.rods if rod.kind == "actuation"]
    first, second = robot.modules
    theta = CURVATURE * second.length
    section = second.rods.section
    ei, ea = section.bending_stiffness[0], section.shear_stiffness[2]
    offsets = np.array([rod.holes[0, -1] for rod in rods])  # along x, the bending direction
    curvatures = CURVATURE / (1.0 - CURVATURE * offsets)
    moment = robot.backbone.bending_stiffness[0] * CURVATURE + ei * np.sum(curvatures[3:])  # about +y
    # module 2's rods leave the sleeve: Hamiltonian continuity T + T^2 / (2 EA) = (EI kappa_h)^2 / (2 EI)
    sleeve = 0.5 * ei * curvatures[3:] ** 2
    tension = sleeve if strain == "kirchhoff" else ea * (np.sqrt(1.0 + 2.0 * sleeve / ea) - 1.0)
    if law == "plain":
        tension = np.zeros(3)
    # module 1's rods: no net axial force in module 1, and the couple of all rods' forces is the tip moment
    holes = np.array([rod.holes[:2, 0] for rod in rods]).T  # (2, 6)
    # moment of a tension T at hole (x, y) about the centre, (y T, -x T, 0): -x T about +y, y T about +x
    matrix = np.vstack([np.ones(3), -holes[0, :3], holes[1, :3]])
    rhs = np.array([-tension.sum(), moment + holes[0, 3:] @ tension, -holes[1, 3:] @ tension])
    forces = np.concatenate([np.linalg.solve(matrix, rhs), tension])
    stretch = np.ones(6) if strain == "kirchhoff" else 1.0 + forces / ea
    lengths = first.length / stretch
    lengths[3:] += second.length - offsets[3:] * theta
    tip = robot.disk_count - 1
    problem = replace(problem.with_rod_lengths(lengths), sliding_crossing=law,
                      loads=(DiskLoad(tip, np.zeros(3), np.array([0.0, moment, 0.0])),))
    return problem, forces, theta


@pytest.mark.parametrize("strain, law", [pytest.param("kirchhoff", "energy_consistent", marks=pytest.mark.slow),
                                         ("cosserat", "energy_consistent"),
                                         pytest.param("kirchhoff", "plain", marks=pytest.mark.slow),
                                         pytest.param("cosserat", "plain", marks=pytest.mark.slow)])
def test_rod_leaving_a_straight_sleeve_feels_the_eshelby_force(strain: str, law: str) -> None:
    """Module 2's rods leave straight module 1 bent by M = EI kappa_h: with the energy-consistent law
    they carry M^2 / (2 EI) in module 1 (less T^2 / (2 EA), 3e-7 of it, for extensible rods), none
    in module 2; the plain law gives them none. Module 1's rods carry the rest of the balance."""
    problem, expected, theta = _sleeve_problem(strain, law)
    result = ForwardSolver(problem).solve()
    assert result.success, result.message
    length = problem.robot.length
    radius, straight = 1.0 / CURVATURE, problem.robot.modules[0].length
    tip = np.array([radius * (1.0 - np.cos(theta)), 0.0, straight + radius * np.sin(theta)])
    np.testing.assert_allclose(result.tip_position, tip, atol=1e-9 * length)
    forces = np.array([rod.base_axial_force for rod in result.actuation_rods])
    # tolerance 2e-9 N on module 2's rods: a tenth of their T^2 / (2 EA) (Cosserat)
    np.testing.assert_allclose(forces, expected, rtol=1e-8, atol=1e-10 * np.abs(expected).max())
    if law == "energy_consistent":
        assert expected[3:].min() > 0.05  # N: the Eshelby force, far above the tolerance


def _compliance_asymmetry(solver: ForwardSolver, problem) -> float:
    """Relative asymmetry ||C - C^T||_2 / ||C||_2 of the tip compliance, made dimensionless with L."""
    result = solver.solve(problem)
    assert result.success, result.message
    compliance = tip_sensitivity(solver, result, problem).compliance
    scale = np.diag([1.0 / problem.robot.length] * 3 + [1.0] * 3)
    c = scale @ compliance @ scale
    return float(np.linalg.norm(c - c.T, 2) / np.linalg.norm(c, 2))


def _refined(law: str) -> ForwardSolver:
    """The paper's robot, 4 disks per module, frictionless, 2 elements per segment."""
    return ForwardSolver(replace(paper_problem(4), discretization=Discretization(4, 32), sliding_crossing=law))


# both slow (9 s each): the default run keeps the shooting comparison of the same crossing law
@pytest.mark.parametrize("name", [pytest.param("Conf1", marks=pytest.mark.slow),
                                  pytest.param("Conf2", marks=pytest.mark.slow)])
def test_flexibility_is_symmetric_with_the_energy_consistent_crossing(name: str) -> None:
    """Maxwell-Betti: the tip compliance of a conservative structure under dead forces (gravity and a
    100 g weight) is symmetric. With the energy-consistent crossing it is, to 1e-9 (measured 2e-11
    and 1.5e-10, the discretisation's share; 4e-9 and 3e-8 with half as many elements)."""
    solver = _refined("energy_consistent")
    assert _compliance_asymmetry(solver, configured(solver.problem, PAPER_CONFIGURATIONS[name])) < 1e-9


@pytest.mark.slow
def test_flexibility_is_asymmetric_with_the_plain_crossing() -> None:
    """The plain crossing is not conservative: its tip compliance is asymmetric by 1e-3 on Conf1,
    whatever the mesh (docs/model.md)."""
    solver = _refined("plain")
    assert _compliance_asymmetry(solver, configured(solver.problem, PAPER_CONFIGURATIONS["Conf1"])) > 1e-4


def _loaded_module(law: str):
    """The bundled single module with 3 disks, gravity along +x and a 100 g tip weight, fine collocation."""
    problem = load_problem(PROBLEMS / "single_module.toml", ["modules[0].disks=3"])
    gravity = np.array([9.80665, 0.0, 0.0])
    return replace(problem, gravity=gravity, loads=(DiskLoad(3, 0.1 * gravity),), sliding_crossing=law,
                   discretization=Discretization(6, 16))


@pytest.mark.slow  # 6-8 s: the default run must stay within its 5 minutes on 2 cores
def test_shooting_follows_the_energy_consistent_crossing() -> None:
    """Shooting (reset at every disk) and collocation agree to 1e-9 L with the energy-consistent law
    (the two laws differ by 6e-5 L on this loaded module: test below)."""
    problem = _loaded_module("energy_consistent")
    collocation = ForwardSolver(problem).solve()
    shooting = ShootingSolver(problem).solve()
    assert collocation.success, collocation.message
    assert shooting.success, shooting.message
    assert np.abs(shooting.disk_positions - collocation.disk_positions).max() < 1e-9 * problem.robot.length
    forces = [rod.base_axial_force for rod in shooting.actuation_rods]
    np.testing.assert_allclose(forces, [rod.base_axial_force for rod in collocation.actuation_rods], atol=1e-6)


@pytest.mark.slow
def test_single_shooting_equations_hold_for_their_own_crossing_law() -> None:
    """The paper's single-shooting equations hold at the collocation solution of their own law only,
    and the two laws' shapes differ by more than 2e-5 L."""
    solutions = {law: ForwardSolver(_loaded_module(law)).solve() for law in ("energy_consistent", "plain")}
    assert all(result.success for result in solutions.values())
    difference = np.abs(solutions["plain"].disk_positions - solutions["energy_consistent"].disk_positions).max()
    assert difference > 2e-5 * _loaded_module("plain").robot.length
    for law, other in (("energy_consistent", "plain"), ("plain", "energy_consistent")):
        single = ShootingSolver(_loaded_module(law), ShootingOptions(variant="single"))
        assert np.abs(single.residual(unknowns_of(single, solutions[law]))).max() < 1e-8
        assert np.abs(single.residual(unknowns_of(single, solutions[other]))).max() > 1e-6


def test_unknown_crossing_law_is_refused() -> None:
    with pytest.raises(ProblemError) as error:
        load_problem(PROBLEMS / "single_module.toml", ["model.sliding_crossing=eshelby"])
    assert error.value.field == "model.sliding_crossing"
    assert "'plain'" in error.value.reason and "'energy_consistent'" in error.value.reason
    with pytest.raises(ProblemError) as error:
        replace(load_problem(PROBLEMS / "single_module.toml"), sliding_crossing="eshelby")
    assert error.value.field == "model.sliding_crossing"


def test_a_solver_refuses_the_other_crossing_law() -> None:
    problem = load_problem(PROBLEMS / "cantilever.toml")
    solver = ForwardSolver(problem)
    other = "plain" if problem.sliding_crossing == "energy_consistent" else "energy_consistent"
    with pytest.raises(ProblemError, match="sliding_crossing"):
        solver.solve(replace(problem, sliding_crossing=other))
