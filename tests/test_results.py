"""Results: failures are reported as failures, JSON round trip, warm starts, the command line."""

from __future__ import annotations

import copy
import json
import pickle
from dataclasses import replace

import numpy as np
import pytest

from rodbot import DiskLoad, ForwardSolver, SolverOptions, StaticsResult
from rodbot.results.result import DENSE_FIELDS, RESULT_FORMAT_VERSION, pending_fields
from rodbot.cli import main
from tests.factories import PAPER_CONFIGURATIONS, PROBLEMS, configured, paper_problem, paper_solver, sleeve_jumps


def test_a_solve_that_did_not_converge_says_so() -> None:
    problem = configured(paper_problem(4), PAPER_CONFIGURATIONS["Conf2"], tip_mass=0.3)
    result = ForwardSolver(problem, SolverOptions(max_iterations=1, continuation=False, cold_newton=False)).solve()
    assert not result.success
    assert result.status == "iteration_limit"
    assert "Maximum_Iterations_Exceeded" in result.message
    assert result.max_residual > 1e-6
    assert "FAILED" in result.summary()


def test_continuation_is_reported_when_it_was_needed() -> None:
    problem = configured(paper_problem(4), PAPER_CONFIGURATIONS["Conf2"], tip_mass=0.3)
    # three Ipopt iterations cannot reach the tolerance from the constant-curvature guess, but can
    # from each small step of the ramp
    result = ForwardSolver(problem, SolverOptions(max_iterations=3, continuation_steps=16,
                                                  cold_newton=False)).solve()
    reference = paper_solver(4).solve(problem)
    assert result.success, result.message
    assert result.continuation_steps > 0
    assert "continuation" in result.message
    np.testing.assert_allclose(result.tip_position, reference.tip_position, atol=1e-9)


@pytest.mark.slow  # two paper-robot solves, 8 s; keeps the default run under its 5 minutes
def test_warm_start_reaches_the_same_equilibrium() -> None:
    solver = paper_solver(8)
    problem = configured(solver.problem, PAPER_CONFIGURATIONS["Conf1"], tip_mass=0.1)
    first = solver.solve(problem)
    heavier = configured(solver.problem, PAPER_CONFIGURATIONS["Conf1"], tip_mass=0.11)
    # cold by Ipopt (the frictionless default tries chord Newton first)
    cold = ForwardSolver(problem, SolverOptions(cold_newton=False)).solve(heavier)
    warm = solver.solve(heavier, warm_start=first)
    assert cold.success and warm.success
    assert warm.status == cold.status == "converged"
    assert "chord Newton" in warm.message and "Ipopt: Solve_Succeeded" in cold.message
    assert warm.max_residual <= solver.options.tolerance
    np.testing.assert_allclose(warm.disk_positions, cold.disk_positions, atol=1e-9)
    # and Ipopt from the same warm start agrees, in no more iterations than cold
    ipopt = ForwardSolver(problem, SolverOptions(warm_newton=False)).solve(heavier, warm_start=first)
    assert ipopt.status == "converged" and ipopt.iterations <= cold.iterations
    np.testing.assert_allclose(ipopt.disk_positions, warm.disk_positions, atol=1e-9)


def test_warm_start_falls_back_to_ipopt_when_newton_cannot_converge() -> None:
    solver = paper_solver(4)
    # warm start from the mirror image: both modules bent as far, each the other way. Chord Newton
    # cannot get through the straight state in between (its exact steps stop descending after a few
    # iterations), Ipopt from the same warm start can; measured band of such bends 0.15-0.35 rad
    # (larger ones need continuation, smaller ones Newton solves)
    start = solver.solve(configured(solver.problem, [0.25, 0.0, 0.25, np.pi], tip_mass=0.1))
    mirrored = configured(solver.problem, [0.25, np.pi, 0.25, 0.0], tip_mass=0.1)
    result = solver.solve(mirrored, warm_start=start)
    reference = solver.solve(mirrored)
    assert start.success and reference.success
    assert result.success, result.message
    assert "chord Newton" in result.message and "did not converge" in result.message, result.message
    assert "Ipopt from the warm start: Ipopt: Solve_Succeeded" in result.message, result.message
    assert result.status == "converged" and result.continuation_steps == 0, result.message
    assert "continuation" not in result.message
    np.testing.assert_allclose(result.disk_positions, reference.disk_positions, atol=1e-9, rtol=0)
    assert result.max_residual <= solver.options.tolerance


def test_json_round_trip_keeps_every_field(tmp_path) -> None:
    solver = paper_solver(4)
    result = solver.solve(configured(solver.problem, PAPER_CONFIGURATIONS["Conf3"]))
    path = tmp_path / "result.json"
    result.write_json(path)
    data = json.loads(path.read_text())
    assert data["format_version"] == RESULT_FORMAT_VERSION
    assert {rod["name"] for rod in data["rods"]} >= {"backbone", "rod_1_1", "rod_2_3"}
    again = StaticsResult.read_json(path)
    np.testing.assert_array_equal(again.tip_position, result.tip_position)
    np.testing.assert_array_equal(again.rod("rod_2_1").force, result.rod("rod_2_1").force)
    assert again.rod("rod_2_1").contact == result.rod("rod_2_1").contact
    assert again.success == result.success and again.status == result.status


def test_reactions_at_crossings_are_perpendicular_to_sliding_rods() -> None:
    """Frictionless holes take no axial reaction beyond the sleeve's configurational force.

    A frictionless hole exerts no tangential traction, so along the rod it pushes by the
    configurational force [[W]] alone (the energy-consistent crossing: the resultant of the
    sideways contact where the rod's curvature jumps; zero with the plain crossing), and it
    does not twist the rod. [[W]] is computed here from the solved samples and reactions.
    """
    solver = paper_solver(4)
    problem = configured(solver.problem, PAPER_CONFIGURATIONS["Conf5"], tip_mass=0.15)
    result = solver.solve(problem)
    assert problem.sliding_crossing == "energy_consistent"
    largest = 0.0
    for rod in result.actuation_rods:
        jumps = sleeve_jumps(problem, result, rod)
        for k in range(1, len(rod.disks) - 1):
            normal = result.disk_rotations[:, 2, rod.disks[k]]
            assert abs(normal @ rod.reaction_force[:, k] - jumps[k]) < 1e-9
            assert abs(normal @ rod.reaction_moment[:, k]) < 1e-10
        largest = max(largest, np.abs(jumps).max())
    assert largest > 1e-4  # the configurational force is there to be checked (N)


def test_command_line_solve_writes_json_and_figure(tmp_path, capsys) -> None:
    out_json, out_png = tmp_path / "r.json", tmp_path / "r.png"
    code = main(["solve", str(PROBLEMS / "single_module.toml"), "--json", str(out_json), "--plot", str(out_png)])
    printed = capsys.readouterr().out
    assert code == 0
    assert "tip position [mm]" in printed and "converged" in printed
    assert StaticsResult.read_json(out_json).success
    assert out_png.stat().st_size > 10_000


def test_solver_refuses_a_problem_of_another_robot() -> None:
    with pytest.raises(ValueError, match="another model \\(robot, "):
        paper_solver(4).solve(paper_problem(8))


def test_dense_samples_wait_for_their_first_access() -> None:
    # without the re-integration check (the IK's default), nothing needs the rods until they are read
    solver = ForwardSolver(paper_problem(4), SolverOptions(verify=False))
    problem = configured(solver.problem, PAPER_CONFIGURATIONS["Conf3"])
    result = solver.solve(problem)
    assert result.success
    # the rods wait for their first access, and then their dense samples for theirs
    assert pending_fields(result) == ("rods",)
    assert all(pending_fields(rod) == DENSE_FIELDS for rod in result.rods)
    assert pending_fields(result) == ()
    backbone = result.rod("backbone")
    position = backbone.position
    assert pending_fields(backbone) == () and pending_fields(result.rod("rod_1_1")) == DENSE_FIELDS
    fresh = pickle.loads(pickle.dumps(result))  # pickling computes them: nothing of the solver travels
    assert all(pending_fields(rod) == () for rod in fresh.rods)
    # the backbone's centreline passes through every disk centre it is fixed to (the disks' own unknowns)
    for disk, arc in zip(backbone.disks, backbone.crossing_arc_lengths):
        sample = int(np.argmin(np.abs(backbone.arc_length - arc)))
        assert abs(backbone.arc_length[sample] - arc) < 1e-12
        assert np.linalg.norm(position[:, sample] - result.disk_positions[:, disk]) < 1e-9
    for rod, copied in zip(result.rods, fresh.rods):
        n = rod.arc_length.size
        assert rod.position.shape == (3, n) and rod.rotation.shape == (3, 3, n)
        assert rod.force.shape == (3, n) and rod.moment.shape == (3, n)
        # the eager fields, computed without the samples: the base force and its component along the rod
        np.testing.assert_array_equal(rod.force[:, 0], rod.base_force)
        assert abs(rod.base_force @ rod.rotation[:, 2, 0] - rod.base_axial_force) <= 1e-12 * abs(rod.base_axial_force)
        assert abs(rod.arc_length[-1] - rod.crossing_arc_lengths[-1]) < 1e-12
        frames = np.einsum("jin,jkn->ikn", rod.rotation, rod.rotation)
        assert np.abs(frames - np.eye(3)[:, :, None]).max() < 1e-12
        for name in ("arc_length", "position", "rotation", "force", "moment"):
            np.testing.assert_array_equal(getattr(copied, name), getattr(rod, name))
        assert rod.sticking.shape == (len(rod.disks),) and not rod.sticking.any()  # frictionless: nothing sticks
    assert copy.deepcopy(result).to_dict() == result.to_dict()
    # the same solve with the re-integration check builds everything at once: the same rods
    checked = paper_solver(4).solve(problem, warm_start=result)
    assert np.isfinite(checked.verification_deviation)
    assert pending_fields(checked) == () and pending_fields(checked.rods[0]) == DENSE_FIELDS
    for rod, eager in zip(result.rods, checked.rods):
        assert np.abs(rod.position - eager.position).max() < 1e-9
        assert abs(rod.base_axial_force - eager.base_axial_force) < 1e-6
