"""Stability of solved equilibria: Euler's column against its closed form, and the paper's robot."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import ellipk

from rodbot import ForwardSolver, SolverOptions
from rodbot.tasks.stability import stability
from tests.factories import PAPER_CONFIGURATIONS, cantilever, configured, paper_solver, with_tip_wrench


@pytest.fixture(scope="module")
def column():
    """A clamped-free steel column and its Euler load pi^2 EI / (4 L^2) [N]."""
    problem = cantilever()
    ei = problem.robot.backbone.bending_stiffness[0]
    return ForwardSolver(problem), np.pi**2 * ei / (4 * problem.robot.length**2)


@pytest.mark.parametrize("load, modes", [(0.5, 0), (0.97, 0), (1.03, 2), (3.0, 2), (10.0, 4)])
def test_straight_column_loses_stability_at_the_euler_loads(column, load, modes) -> None:
    """The straight state solves the equations at any axial load (by symmetry); it is stable
    below P_cr and has two unstable modes (a round rod buckles in two planes) per Euler load
    (2k - 1)^2 P_cr passed: 9 P_cr is the second."""
    solver, critical = column
    problem = with_tip_wrench(solver.problem, force=(0.0, 0.0, -load * critical))
    result = solver.solve(problem)
    assert result.success
    assert np.linalg.norm(result.tip_position[:2]) < 1e-12  # still straight
    report = stability(solver, result, problem)
    assert report.unstable_modes == modes
    assert report.stable == (modes == 0)
    assert not report.critical


def test_buckled_column_is_stable_and_is_the_elastica(column) -> None:
    """Past P_cr, continuation with a small lateral force reaches the buckled branch: stable
    with the imperfection, and without it the elastica's tip deflection 2 k / sqrt(P / EI)
    (K(k) = sqrt(P / EI) L). Without the imperfection the buckled shape may turn freely about
    the load axis: a neutral mode, reported as critical, with no negative mode."""
    solver, critical = column
    lateral = 0.02 * critical
    result = None
    for load in np.arange(0.8, 1.201, 0.05):
        problem = with_tip_wrench(solver.problem, force=(lateral, 0.0, -load * critical))
        result = solver.solve(problem, warm_start=result)
        assert result.success
    report = stability(solver, result, problem)
    assert report.stable, report.message
    straight = with_tip_wrench(solver.problem, force=(lateral, 0.0, -1.2 * critical))
    assert not stability(solver, solver.solve(straight), straight).stable  # the near-straight state

    perfect = with_tip_wrench(solver.problem, force=(0.0, 0.0, -1.2 * critical))
    buckled = solver.solve(perfect, warm_start=result)
    assert buckled.success
    ei = solver.problem.robot.backbone.bending_stiffness[0]
    wavenumber = np.sqrt(1.2 * critical / ei)
    k = brentq(lambda k: ellipk(k**2) - wavenumber * solver.problem.robot.length, 1e-6, 0.999)
    assert buckled.tip_position[0] == pytest.approx(2 * k / wavenumber, rel=1e-5)
    neutral = stability(solver, buckled, perfect)
    assert neutral.unstable_modes == 0 and neutral.critical and not neutral.stable, neutral.message
    # the same state by chord steps instead of Broyden steps (within the tolerance of it): the neutral
    # mode's flexibility changes sign between the two (about +2e11 against -4e12), and is neutral either way
    chord = ForwardSolver(solver.problem, SolverOptions(broyden=not solver.options.broyden))
    again = chord.solve(perfect, warm_start=result)
    assert again.success and np.abs(again.tip_position - buckled.tip_position).max() < 1e-9  # 1.5e-10 m measured
    neutral = stability(chord, again, perfect)
    assert neutral.unstable_modes == 0 and neutral.critical and not neutral.stable, neutral.message


# two configurations by default (the paper file's Conf1, and Conf2 bending its modules opposite ways),
# all six under slow
@pytest.mark.parametrize("name", [name if name in ("Conf1", "Conf2") else pytest.param(name, marks=pytest.mark.slow)
                                  for name in sorted(PAPER_CONFIGURATIONS)])
def test_paper_configurations_are_stable(name) -> None:
    solver = paper_solver(4)
    problem = configured(solver.problem, PAPER_CONFIGURATIONS[name], tip_mass=0.1)
    result = solver.solve(problem)
    assert result.success
    report = stability(solver, result, problem)
    assert report.stable, report.message


def test_rods_pushed_past_their_buckling_load_are_flagged() -> None:
    """Module 1's rods pushed together on the straight, weightless robot: the robot stays
    straight by symmetry, the rods' compression grows, and each 60 mm segment between disks
    buckles between the hinged (pi^2 EI / l^2) and clamped (4 pi^2 EI / l^2) Euler loads."""
    solver = paper_solver(4)
    base = replace(solver.problem, gravity=np.zeros(3), loads=())
    reference = base.robot.reference_rod_lengths()
    rod = base.robot.modules[0].rods.section
    segment = base.robot.modules[0].length / base.robot.modules[0].disks
    hinged = np.pi**2 * rod.bending_stiffness[0] / segment**2
    for push, stable in [(60e-6, True), (400e-6, False)]:
        change = np.zeros_like(reference)
        change[:3] = push
        problem = base.with_rod_lengths(reference + change)
        result = solver.solve(problem)
        assert result.success
        compression = -result.actuation_rods[0].base_axial_force
        report = stability(solver, result, problem)
        if stable:
            assert compression < 0.9 * hinged
            assert report.stable, report.message
        else:
            assert compression > 1.1 * 4 * hinged
            # every segment of the three rods, in two planes
            assert report.unstable_modes >= 2 * 3 * base.robot.modules[0].disks, report.message


def test_solve_command_flags_an_unstable_equilibrium(capsys) -> None:
    from rodbot.cli import main
    from tests.factories import PROBLEMS

    # 3 N of compression on the 0.5 m steel cantilever: twice its Euler load
    assert main(["solve", str(PROBLEMS / "cantilever.toml"), "--set", "loads[0].force=[0.0, 0.0, -3.0]"]) == 0
    assert "stability: UNSTABLE: 2 unstable modes" in capsys.readouterr().out


def test_threaded_flexibility_matches_a_dense_inverse(column) -> None:
    """The flexibility from SuperLU's triangular solves split between two threads is the one from a
    dense inverse of the equilibrium Jacobian (numpy's LAPACK, no SuperLU): every entry of G and the
    reported eigenvalues and asymmetry to 1e-10 relative, on a buckling column with unstable modes."""
    from rodbot.tasks import stability as module

    solver, critical = column
    problem = with_tip_wrench(solver.problem, force=(0.0, 0.0, -3.0 * critical))
    result = solver.solve(problem)
    assert result.success
    nlp, x, params = solver.nlp, result.solution, solver.parameter_values(problem)
    jacobian = np.asarray(solver.constraint_jacobian()(x, params)[1].full())
    probes = module._probes(nlp)
    count = probes.equation_rows.size
    rhs = np.zeros((nlp.variable_count, count + 6 * (nlp.topology.disk_count - 1)))
    rhs[probes.equation_rows, np.arange(count)] = probes.equation_weights
    columns = nlp.parameter_slices()["disk_wrenches"].start + 6 + np.arange(6 * (nlp.topology.disk_count - 1))
    scale = np.tile(np.r_[np.full(3, nlp.scales.force), np.full(3, nlp.scales.moment)], nlp.topology.disk_count - 1)
    rhs[:, count:] = nlp.parameter_derivative(x, params, columns) * scale
    dense = module._conjugate_displacements(nlp, probes, x, (-np.linalg.inv(jacobian) @ rhs)[module._displacement_rows(probes)])

    threaded = module.flexibility(solver, result, problem)
    assert rhs.shape[1] >= 64  # the threaded path
    np.testing.assert_allclose(threaded, dense, rtol=0, atol=1e-10 * np.abs(dense).max())
    report = stability(solver, result, problem)
    eigenvalues = np.linalg.eigvalsh(0.5 * (dense + dense.T))
    assert report.unstable_modes == 2
    assert abs(report.smallest_eigenvalue - eigenvalues[0]) <= 1e-10 * abs(eigenvalues).max()
    assert abs(report.largest_eigenvalue - eigenvalues[-1]) <= 1e-10 * abs(eigenvalues[-1])
    asymmetry = np.linalg.norm(0.5 * (dense - dense.T)) / np.linalg.norm(0.5 * (dense + dense.T))
    assert abs(report.asymmetry - asymmetry) <= 1e-8 * asymmetry + 1e-14
