"""Friction at the rod crossings (docs/friction.md): closed forms, limits and the dissipation law."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
from scipy.optimize import brentq

from tests.factories import PROBLEMS, paper_problem, paper_solver, sleeve_jumps
from rodbot import ForwardSolver, ProblemError, load_problem
from rodbot.description.problem import Friction
from rodbot.model.constant_curvature import configuration_to_rod_lengths
from rodbot.tasks.path import solve_path, waypoint_problems

MU, TENSION = 0.3, 1.0  # straight-module checks: rope clamping 2 T sin(pi/2) = 2 N


@lru_cache(maxsize=None)
def _straight_solver() -> ForwardSolver:
    problem = load_problem(PROBLEMS / "single_module.toml", ["actuation={length_changes=[0, 0, 0]}"])
    return ForwardSolver(problem.with_friction(Friction(MU, TENSION, regularisation=1e-10)))


def _axial_friction(problem, result, rod) -> np.ndarray:
    """Friction force of every crossed disk on `rod` from the solved reactions (not the law's unknowns).

    The disk's axial reaction on a sliding rod is the sleeve's configurational force [[W]] (under
    the energy-consistent crossing; a frictionless hole exerts it too, so it is no friction: it
    is the derivative of the stored energy in the crossing's arc length) plus the friction force.
    """
    normals = result.disk_rotations[:, 2, list(rod.disks)]
    axial = np.einsum("ik,ik->k", rod.reaction_force, normals)
    return axial - sleeve_jumps(problem, result, rod) if problem.sliding_crossing == "energy_consistent" else axial


@pytest.mark.slow  # two builds of the paper's robot (with and without the friction law), 8-9 s
def test_zero_coefficient_reproduces_the_frictionless_solution() -> None:
    frictionless = paper_problem(4)
    problem = frictionless.with_friction(Friction(0.0, spring_tension=2.0))
    reference = paper_solver(4).solve(frictionless)
    result = ForwardSolver(problem).solve()
    assert reference.success and result.success
    length = frictionless.robot.length
    assert np.abs(result.disk_positions - reference.disk_positions).max() < 1e-10 * length
    for rod, ref in zip(result.actuation_rods, reference.actuation_rods):
        assert rod.base_axial_force == pytest.approx(ref.base_axial_force, abs=1e-6)
        assert np.abs(rod.friction_force).max() < 1e-8  # the residual of the axial balance
        assert set(rod.contact[1:-1]) == {"free"}


@pytest.mark.parametrize("direction", [pytest.param(+1.0, marks=pytest.mark.slow), -1.0])
def test_straight_module_pushed_or_pulled_against_the_rope(direction: float) -> None:
    """Three rods pushed (or pulled) alike keep the module straight; friction sums in closed form.

    Every intermediate crossing slips the same way with friction mu * N_rope
    against it. With the plain crossing the rod's axial force N (tension +) rises by
    that much at each disk, N_j = N_0 + sign * j mu N; with the energy-consistent one
    it is N + [[W]] that does, W = N^2 / (2 EA) in the straight rod, so
    H(N_j) = H(N_0) + sign * j mu N with H(N) = N + N^2 / (2 EA). The backbone carries
    3 C_j = -3 N_j in tension, and the rods' material length fixes C_0 (one scalar
    equation, solved here exactly).
    """
    solver = _straight_solver()
    problem = solver.problem
    delta = direction * 5e-5  # m, every rod
    result = solver.solve(problem.with_rod_lengths(problem.rod_lengths + delta))
    assert result.success
    module = problem.robot.modules[0]
    crossings = module.disks - 1
    rope = 2 * TENSION * math.sin(math.pi / 2)
    pitch = module.length / module.disks
    ea_rod = problem.robot.modules[0].rods.section.material.youngs_modulus * module.rods.section.area
    ea_backbone = problem.robot.backbone.material.youngs_modulus * problem.robot.backbone.area
    sign = np.sign(delta)  # pushed rods slide toward the tip: the backbone stretches, the rods shorten

    energy_consistent = problem.sliding_crossing == "energy_consistent"

    def hamiltonian(tension: np.ndarray | float) -> np.ndarray | float:
        return tension + tension ** 2 / (2 * ea_rod) if energy_consistent else tension

    def compressions(c0: float) -> np.ndarray:
        h = hamiltonian(-c0) + sign * MU * rope * np.arange(crossings + 1)
        return -h if not energy_consistent else ea_rod * (1 - np.sqrt(1 + 2 * h / ea_rod))

    def material_length(c0: float) -> float:
        c = compressions(c0)
        return float(np.sum(pitch * (1 + 3 * c / ea_backbone) / (1 - c / ea_rod)))

    c0 = brentq(lambda c: material_length(c) - (module.length + delta), -200.0, 200.0)
    tip = float(np.sum(pitch * (1 + 3 * compressions(c0) / ea_backbone)))
    assert np.abs(result.tip_position - [0, 0, tip]).max() < 1e-10
    for rod in result.actuation_rods:
        friction = _axial_friction(problem, result, rod)[1:-1]
        expected_state = "slip_distal" if sign > 0 else "slip_proximal"
        assert set(rod.contact[1:-1]) == {expected_state}
        assert np.all(np.sign(rod.slip[1:-1]) == sign)
        # the relaxed law falls short of the bound by about regularisation / slip (here < 1e-4) ...
        np.testing.assert_allclose(friction, -sign * MU * rope, rtol=1e-4)
        # ... exactly: slip (1 - s^2) = 2 delta s gives the sign variable s of each crossing's slip
        slip, delta = rod.slip[1:-1], problem.friction.regularisation
        relaxed = -MU * rope * (np.sqrt(delta ** 2 + slip ** 2) - delta) / slip
        np.testing.assert_allclose(friction, relaxed, rtol=1e-7)  # [[W]] / mu N is 1e-4 here
        end_force = rod.force[:, -1] @ result.disk_rotations[:, 2, -1]
        # H of the base minus H of the end axial force (tension +) is the sum of the friction forces
        assert hamiltonian(rod.base_axial_force) - hamiltonian(end_force) == pytest.approx(relaxed.sum(), rel=1e-7)
        assert -rod.base_axial_force == pytest.approx(c0, rel=1e-4)


def _cycle(problem, beta: float, steps: int):
    """Module 1 bent to beta in the x-z plane and back (constant-curvature rod lengths), module 2 straight."""
    reference = problem.rod_lengths
    bent = configuration_to_rod_lengths(problem.robot, np.array([[beta, 0.0], [0.0, 0.0]])) - reference
    return waypoint_problems(problem, np.vstack([bent, np.zeros_like(bent)]), steps)


@lru_cache(maxsize=None)
def _cycles():
    """A bend-and-return path of the paper's robot (4 disks per module), with and without friction."""
    straight = paper_problem(4, friction=True)
    straight = straight.with_rod_lengths(straight.robot.reference_rod_lengths())
    solver = ForwardSolver(straight)
    out = {}
    for name, friction in (("friction", straight.friction), ("frictionless", Friction(0.0))):
        problem = straight.with_friction(friction)
        start = solver.solve(problem)
        path = solve_path(solver, _cycle(problem, 0.4, 4), start)
        out[name] = (start, path)
    return out


@pytest.mark.slow  # about 9 s: a whole path with and without friction
def test_push_pull_cycle_shows_hysteresis_that_vanishes_without_friction() -> None:
    for name, (start, path) in _cycles().items():
        assert start.success and path.success, path.message
        tips = path.tip_positions
        # the same actuation on the way out (step 1) and back (step 5): beta = 0.2
        gap_same_actuation = np.linalg.norm(tips[:, 1] - tips[:, 5])
        gap_closed = np.linalg.norm(tips[:, -1] - start.tip_position)
        if name == "frictionless":
            assert gap_same_actuation < 1e-9 and gap_closed < 1e-9
        else:
            assert gap_same_actuation > 1e-4 and gap_closed > 1e-5  # 0.1 mm, 10 um


@pytest.mark.slow  # a path of friction solves on the paper's robot, 8-9 s
def test_friction_never_does_positive_work_along_a_path() -> None:
    start, path = _cycles()["friction"]
    problem = paper_problem(4, friction=True)
    friction_model = problem.friction
    mu, relaxation = friction_model.coefficient, friction_model.regularisation
    previous = start
    checked = slipping = 0
    for step in path.steps:
        for rod, before in zip(step.actuation_rods, previous.actuation_rods):
            arc, arc_before = rod.crossing_arc_lengths, before.crossing_arc_lengths
            # slip from the solved arc lengths: more rod between disk and rod end means it slid distally
            slip = (arc[-1] - arc) - (arc_before[-1] - arc_before)
            friction = _axial_friction(problem, step, rod)
            for k in range(1, len(rod.disks) - 1):
                bound = mu * rod.normal_force[k]
                assert abs(friction[k]) <= bound * (1 + 1e-6) + 1e-9
                assert friction[k] * slip[k] <= 1e-12  # [N m]: never along the slip
                if abs(slip[k]) > 100 * relaxation:
                    slipping += 1
                    # on the bound, up to the relaxed law's shortfall of about relaxation / slip, and to
                    # the solver's tolerance in newtons as above (a zero bound: -1.7e-12 N measured)
                    shortfall = 2 * relaxation / abs(slip[k]) + 1e-6
                    assert friction[k] == pytest.approx(-np.sign(slip[k]) * bound, rel=shortfall, abs=1e-9)
                checked += 1
        previous = step
    assert slipping > 0 and checked > slipping  # the path has both regimes


def test_paper_file_turns_friction_on_and_other_files_must_say() -> None:
    problem = load_problem(PROBLEMS / "paper_robot.toml")
    assert problem.friction is not None and problem.friction.coefficient == 1.5
    with pytest.raises(ProblemError, match="friction"):
        load_problem(PROBLEMS / "single_module.toml", ["friction={}"])  # no coefficient
    with pytest.raises(ProblemError, match="friction.coefficient"):
        load_problem(PROBLEMS / "paper_robot.toml", ["friction.coefficient=-1"])
    with pytest.raises(ProblemError, match="friction.rope_wrap_angle"):
        load_problem(PROBLEMS / "paper_robot.toml", ["friction.rope_wrap_angle=7"])
    with pytest.raises(ProblemError, match="friction.spring_tension"):
        load_problem(PROBLEMS / "paper_robot.toml", ["friction.spring_stiffness=100"])


def test_a_solver_refuses_a_problem_with_other_friction_structure() -> None:
    with pytest.raises(ValueError, match="friction"):
        paper_solver(4).solve(paper_problem(4, friction=True))


@pytest.mark.slow  # a friction path through the command line (about 6 s)
def test_command_line_path_runs_waypoints_and_rejects_bad_columns(tmp_path, capsys) -> None:
    from rodbot.cli import main

    waypoints = tmp_path / "w.csv"
    waypoints.write_text("# bend and back\nrod_1_1,rod_1_2,rod_1_3\n-0.002,0.001,0.001\n0,0,0\n")
    settings = ["--set", "modules[0].disks=4", "--set", "friction={coefficient=0.3, spring_tension=0.5}"]
    out_csv = tmp_path / "path.csv"
    code = main(["path", str(PROBLEMS / "single_module.toml"), "--waypoints", str(waypoints), "--substeps", "2",
                 "--csv", str(out_csv), *settings])
    printed = capsys.readouterr().out
    assert code == 0, printed
    rows = np.loadtxt(out_csv, delimiter=",", skiprows=1)
    assert rows.shape[0] == 5  # the start and two steps to each of two waypoints
    # the path ends where the file's actuation is: the rod lengths are back, the tip is not (friction)
    np.testing.assert_allclose(rows[-1, 4:7], rows[0, 4:7], atol=1e-12)
    assert "stick/slip" in printed and "converged" in printed

    waypoints.write_text("rod_1_1,rod_9_9\n0,0\n")
    code = main(["path", str(PROBLEMS / "single_module.toml"), "--waypoints", str(waypoints), *settings])
    assert code == 2
    assert "rod_9_9" in capsys.readouterr().err
