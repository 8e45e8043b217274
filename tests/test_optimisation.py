"""Optimisation on the statics NLP: IK with hard limits, first-order optimality, load capacity.

Every check compares with something the code under test does not compute:
a forward solve at known inputs, the reduced-space IK, finite differences of
forward solves (for the KKT conditions), stresses recomputed from the rods'
moments and forces, and closed forms.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import nnls

from rodbot import (ActuationRods, DiskLoad, Discretization, Material, Module, Problem, Robot, RodSection,
                    load_problem)
from rodbot.cli import main
from rodbot import configuration_to_rod_lengths
from rodbot.results.inverse import IKResult
from rodbot.results.optimisation import BestConfigurationResult, CapacityResult
from rodbot.tasks.best_configuration import BestConfigurationSolver
from rodbot.tasks.capacity import CapacityCriteria, CapacitySolver
from rodbot.tasks.forward import ForwardSolver
from rodbot.tasks.inverse import ActuationBounds, IKTarget, InverseSolver
from rodbot.tasks.optimise import Limits, Objective, StaticsOptimiser
from rodbot.tasks.sensitivity import compliance_along
from tests.factories import (MODULE_ALLOWABLE, PAPER_CONFIGURATIONS, PROBLEMS, cantilever, configured, limited_module,
                             paper_problem)

LIMIT_TOLERANCE = 1e-6  # of the limit's scale
ALLOWABLE = MODULE_ALLOWABLE  # [Pa]


@pytest.fixture(scope="module")
def module_ik() -> InverseSolver:
    return InverseSolver(limited_module())


def _pose_at(ik: InverseSolver, change_mm) -> np.ndarray:
    result = ik.forward.solve(ik.problem.with_rod_lengths(ik.problem.rod_lengths + 1e-3 * np.asarray(change_mm)))
    assert result.success
    return result


def _forces(result: IKResult) -> np.ndarray:
    return np.array([rod.base_axial_force for rod in result.statics.actuation_rods])


def _largest_stress(statics) -> float:
    """The largest |m_b| r / I + |N| / A over the samples of every rod, from the rods' own fields."""
    largest = 0.0
    for rod, section in zip(statics.rods, _sections(statics)):
        normal = rod.rotation[:, 2, :]
        axial = np.einsum("in,in->n", rod.force, normal)
        bending = rod.moment - np.einsum("in,in->n", rod.moment, normal) * normal
        stress = (np.linalg.norm(bending, axis=0) * section.diameter / 2 / section.second_moment
                  + np.abs(axial) / section.area)
        largest = max(largest, float(stress.max()))
    return largest


def _sections(statics):
    problem = load_problem(PROBLEMS / "single_module.toml")
    return [problem.robot.backbone] + [problem.robot.modules[0].rods.section] * len(statics.actuation_rods)


def _reduced_kkt_residual(ik: InverseSolver, result: IKResult, target: np.ndarray,
                          bounds: ActuationBounds) -> tuple[float, float]:
    """First-order optimality of an IK result in the space of rod lengths, by finite differences.

    The objective is the squared tip distance, phi(L) = |p_tip(L) - target|^2 / 2, with the
    equilibrium solved by forward solves; the active limits are the rod lengths on their
    strokes and the base forces on their limits. Returns the relative residual
    ``min_{mu >= 0} |grad phi + sum mu_i grad c_i| / |grad phi|`` (c_i written as c_i <= 0) and
    ``|grad phi|``.
    """
    lengths, h = result.rod_lengths, 1e-6
    grad_phi, grad_force = np.zeros(lengths.size), np.zeros((lengths.size, lengths.size))
    for j in range(lengths.size):
        values = []
        for sign in (+1, -1):
            step = lengths.copy()
            step[j] += sign * h
            solved = ik.forward.solve(ik.problem.with_rod_lengths(step), warm_start=result.statics)
            assert solved.success
            forces = np.array([rod.base_axial_force for rod in solved.actuation_rods])
            values.append((0.5 * np.sum((solved.tip_position - target) ** 2), forces))
        grad_phi[j] = (values[0][0] - values[1][0]) / (2 * h)
        grad_force[:, j] = (values[0][1] - values[1][1]) / (2 * h)
    forces = _forces(result)
    gradients = []  # of the active c_i <= 0
    for j in range(lengths.size):
        unit = np.eye(lengths.size)[j]
        if abs(lengths[j] - bounds.length_upper[j]) < 1e-9:
            gradients.append(unit)
        if abs(lengths[j] - bounds.length_lower[j]) < 1e-9:
            gradients.append(-unit)
        if bounds.force_upper is not None and abs(forces[j] - bounds.force_upper[j]) < 1e-6 * abs(bounds.force_upper[j]):
            gradients.append(grad_force[j])
        if bounds.force_lower is not None and abs(forces[j] - bounds.force_lower[j]) < 1e-6 * abs(bounds.force_lower[j]):
            gradients.append(-grad_force[j])
    if not gradients:
        return float(np.linalg.norm(grad_phi)), float(np.linalg.norm(grad_phi))
    _, residual = nnls(np.column_stack(gradients), -grad_phi)
    return residual / np.linalg.norm(grad_phi), float(np.linalg.norm(grad_phi))


def test_in_nlp_and_reduced_space_ik_agree_on_a_reachable_target(module_ik: InverseSolver) -> None:
    pose = _pose_at(module_ik, [2.0, -1.5, 0.5])
    target = IKTarget(pose.tip_position)
    nlp = module_ik.solve(target)
    reduced = module_ik.solve(target, method="reduced_space")
    assert nlp.method == "nlp" and reduced.method == "reduced_space"
    assert nlp.reached and nlp.success and reduced.reached, (nlp.message, reduced.message)
    assert np.linalg.norm(nlp.statics.tip_position - pose.tip_position) < 1e-6
    # three rods, three tip coordinates: both must find the actuation of the forward solve. The
    # common change of the three rods (a pretension) moves the tip least, so a tip within 1e-7 m
    # fixes it only to some 1e-8 m
    np.testing.assert_allclose(nlp.rod_lengths, pose.rod_lengths, atol=1e-7)
    np.testing.assert_allclose(nlp.rod_lengths, reduced.rod_lengths, atol=1e-7)
    assert not nlp.limits


def test_an_nlp_ik_that_just_misses_a_reachable_target_is_finished_in_the_reduced_space(
        module_ik: InverseSolver, monkeypatch) -> None:
    """A strong regulariser pulls the NLP's optimum microns off a reachable target; the finish reaches it."""
    import rodbot.tasks.inverse as inverse

    pose = _pose_at(module_ik, [2.0, -1.5, 0.5])
    target = IKTarget(pose.tip_position)
    monkeypatch.setattr(module_ik, "regularisation", 1e-3)
    monkeypatch.setattr(inverse, "POLISH_DISTANCE", 0.0)
    unfinished = module_ik.solve(target)
    assert unfinished.success and not unfinished.reached and unfinished.position_error > 1e-7
    monkeypatch.setattr(inverse, "POLISH_DISTANCE", 1e-4)
    finished = module_ik.solve(target)
    assert finished.reached and finished.success, finished.message
    # checked by a forward solve of the rod lengths found, not by the IK's own equilibrium
    check = module_ik.forward.solve(module_ik.problem.with_rod_lengths(finished.rod_lengths))
    assert check.success and np.linalg.norm(check.tip_position - pose.tip_position) < 1e-7


# the reduced space's limits are exact too: a start beyond the force limits (the file's actuation at
# half the unlimited peak), a far target with its strokes and 5 N, and the material limit's target
@pytest.mark.parametrize("case", ["force", pytest.param("far", marks=pytest.mark.slow), "material"])
def test_reduced_space_limits_hold_exactly_and_agree_with_the_nlp(module_ik: InverseSolver, case: str) -> None:
    if case == "force":
        pose = _pose_at(module_ik, [4.0, -3.0, -1.0])
        target = pose.tip_position
        limit = 0.5 * float(np.abs([rod.base_axial_force for rod in pose.actuation_rods]).max())
        bounds = ActuationBounds.stroke(module_ik.problem, 0.01, force_limit=limit)
    elif case == "far":
        target, limit = np.array([0.3, 0.0, 0.05]), 5.0
        bounds = ActuationBounds.stroke(module_ik.problem, 0.005, force_limit=limit)
    else:
        target, limit = _pose_at(module_ik, [-6.0, 3.0, 3.0]).tip_position, None
        bounds = module_ik.default_bounds()
    reduced = module_ik.solve(IKTarget(target), bounds=bounds, method="reduced_space")
    assert reduced.success and not reduced.reached, reduced.message
    assert np.all(reduced.rod_lengths >= bounds.length_lower) and np.all(reduced.rod_lengths <= bounds.length_upper)
    if limit is not None:
        assert np.all(np.abs(_forces(reduced)) <= limit * (1 + LIMIT_TOLERANCE))
        assert any(active.kind == "force" for active in reduced.limits)
        residual, _ = _reduced_kkt_residual(module_ik, reduced, target, bounds)
        assert residual < 1e-4
    else:
        assert any(active.kind == "stress" for active in reduced.limits)
        assert _largest_stress(reduced.statics) <= ALLOWABLE * (1 + 1e-3)
    # three rods, three coordinates: one closest pose, which the NLP finds too
    nlp = module_ik.solve(IKTarget(target), bounds=bounds)
    assert nlp.success, nlp.message
    np.testing.assert_allclose(reduced.rod_lengths, nlp.rod_lengths, atol=1e-6)
    assert abs(reduced.position_error - nlp.position_error) < 1e-6


@pytest.mark.slow  # a cold in-NLP IK, three warm ones and the finite-difference KKT check (about 10 s)
def test_trajectory_is_warm_in_the_reduced_space_and_holds_a_force_limit(module_ik: InverseSolver) -> None:
    # tips of forward solves along a line of rod lengths, under a force limit below every one of
    # their peaks: each point ends on the limit (a lower pretension reaches close to the target)
    poses = [_pose_at(module_ik, t * np.array([4.0, -3.0, -1.0])) for t in (0.5, 0.55, 0.6, 0.65)]
    limit = 0.5 * min(float(np.abs(_forces_of(pose)).max()) for pose in poses)
    bounds = ActuationBounds.stroke(module_ik.problem, 0.01, force_limit=limit)
    results = module_ik.trajectory([IKTarget(pose.tip_position) for pose in poses], bounds)
    assert [r.method for r in results] == ["nlp"] + ["reduced_space"] * 3
    for pose, result in zip(poses, results):
        assert result.success, result.message
        assert np.all(np.abs(_forces(result)) <= limit * (1 + LIMIT_TOLERANCE))
        if not result.reached:
            assert any(active.kind == "force" for active in result.limits), result.message
    assert not results[-1].reached
    residual, gradient = _reduced_kkt_residual(module_ik, results[-1], poses[-1].tip_position, bounds)
    assert gradient > 1e-6 and residual < 1e-4


def _forces_of(statics) -> np.ndarray:
    return np.array([rod.base_axial_force for rod in statics.actuation_rods])


def test_force_limits_hold_and_the_solution_is_first_order_optimal(module_ik: InverseSolver) -> None:
    pose = _pose_at(module_ik, [4.0, -3.0, -1.0])
    peak = float(np.abs([rod.base_axial_force for rod in pose.actuation_rods]).max())
    limit = 0.5 * peak
    bounds = ActuationBounds.stroke(module_ik.problem, 0.01, force_limit=limit)
    result = module_ik.solve(IKTarget(pose.tip_position), bounds=bounds)
    assert result.success and not result.reached, result.message
    assert np.all(np.abs(_forces(result)) <= limit * (1 + LIMIT_TOLERANCE))
    assert any(active.kind == "force" for active in result.limits)
    assert result.limit_violation <= LIMIT_TOLERANCE
    residual, gradient = _reduced_kkt_residual(module_ik, result, pose.tip_position, bounds)
    assert gradient > 1e-6  # the limits bind: the error alone is not stationary
    assert residual < 1e-4


def test_unreachable_target_ends_fast_at_the_closest_pose_within_every_limit(module_ik: InverseSolver) -> None:
    target = np.array([0.3, 0.0, 0.05])  # farther from the base than the module is long
    bounds = ActuationBounds.stroke(module_ik.problem, 0.005, force_limit=5.0)
    result = module_ik.solve(IKTarget(target), bounds=bounds)
    assert result.success and not result.reached, result.message
    assert result.position_error == pytest.approx(np.linalg.norm(result.statics.tip_position - target), rel=1e-12)
    assert np.all(result.rod_lengths >= bounds.length_lower) and np.all(result.rod_lengths <= bounds.length_upper)
    assert np.all(np.abs(_forces(result)) <= 5.0 * (1 + LIMIT_TOLERANCE))
    # 25 Ipopt iterations with the plain crossing, 146 with the energy-consistent one: the start lies
    # far outside the force limit (docs/model.md, section 8)
    assert result.iterations < 200
    residual, _ = _reduced_kkt_residual(module_ik, result, target, bounds)
    assert residual < 1e-4


def test_far_target_ends_at_a_first_order_optimal_closest_pose_from_the_constant_curvature_start(
        module_ik: InverseSolver) -> None:
    """A cold IK to an unreachable target starts at the closest constant-curvature configuration and
    searches with Newton's model (docs/optimisation.md): it ends unreached, with every limit holding
    and the closest pose first-order optimal by finite differences of forward solves.

    (Under the paper's strokes alone the closest pose stretches the whole backbone to its allowable
    stress, every node's row active at once, which the finite-difference check below cannot resolve.)
    """
    target = np.array([0.0, 0.25, 0.2])  # off every bending plane of the file's start, 0.32 m from the base
    bounds = ActuationBounds.stroke(module_ik.problem, 0.005, force_limit=5.0)
    result = module_ik.solve(IKTarget(target), bounds=bounds)
    assert result.success and not result.reached, result.message
    assert result.method == "reduced_space" and "constant-curvature" in result.message
    assert result.position_error == pytest.approx(np.linalg.norm(result.statics.tip_position - target), rel=1e-12)
    assert result.position_error > 0.1  # the module is 0.24 m long
    assert np.all(result.rod_lengths >= bounds.length_lower) and np.all(result.rod_lengths <= bounds.length_upper)
    assert np.all(np.abs(_forces(result)) <= 5.0 * (1 + LIMIT_TOLERANCE))
    assert _largest_stress(result.statics) <= ALLOWABLE * (1 + 1e-3)  # dense samples: interpolation error
    assert result.limit_violation <= 1e-7
    assert any(limit.kind == "force" for limit in result.limits)
    assert result.iterations <= 20
    residual, gradient = _reduced_kkt_residual(module_ik, result, target, bounds)
    assert gradient > 1e-6  # the limits bind: the error alone is not stationary
    assert residual < 1e-3


def test_reduced_curvature_is_the_hessian_of_the_reduced_objective(module_ik: InverseSolver) -> None:
    """The exact second-order term (from the NLP's Hessian of the Lagrangian and the adjoint) plus
    Gauss-Newton's J^T J equals central differences of the gradient -J^T e of forward solves."""
    from rodbot.tasks.closest_pose import ReducedCurvature
    from rodbot.tasks.sensitivity import state_derivative_at, tip_twist

    forward, reduced = module_ik.forward, module_ik.reduced
    problem = module_ik.problem
    target = IKTarget(np.array([0.1, 0.15, 0.2]))
    lengths = problem.rod_lengths + np.array([2e-3, -1e-3, 0.5e-3])
    start = forward.solve(problem.with_rod_lengths(lengths))
    assert start.success

    def gradient(at: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        params = forward.parameter_values(problem.with_rod_lengths(at))
        jacobian = tip_twist(forward.nlp, state, state_derivative_at(forward, state, params, reduced.columns))[:3]
        error = (target.position - reduced.tip_pose(state)[0]) / 1e-3
        return -jacobian.T @ error, jacobian, params  # of |e / 1 mm|^2 / 2 by L in mm

    _, jacobian, params = gradient(lengths, start.solution)
    curvature = ReducedCurvature(module_ik.optimiser)(problem, target, lengths, start.solution, params, jacobian)
    hessian = curvature + jacobian.T @ jacobian
    h = 1e-6
    differences = np.zeros((lengths.size, lengths.size))
    for j in range(lengths.size):
        sides = []
        for sign in (+1, -1):
            moved = lengths.copy()
            moved[j] += sign * h
            state, solved = forward.converge(problem.with_rod_lengths(moved), start.solution)
            assert solved
            sides.append(gradient(moved, state)[0])
        differences[:, j] = (sides[0] - sides[1]) / (2 * h / 1e-3)
    assert np.abs(curvature).max() > 1e-2 * np.abs(hessian).max()  # the second-order term matters here
    assert np.abs(hessian - differences).max() <= 1e-5 * np.abs(differences).max()


def test_material_limit_holds_along_every_rod(module_ik: InverseSolver) -> None:
    pose = _pose_at(module_ik, [-6.0, 3.0, 3.0])
    # the only actuation reaching this target (three rods, three coordinates) overloads the rods
    assert _largest_stress(pose) > 1.05 * ALLOWABLE
    limited = module_ik.solve(IKTarget(pose.tip_position))
    assert limited.success and not limited.reached, limited.message
    stress = [active for active in limited.limits if active.kind == "stress"]
    assert stress and all(active.value <= ALLOWABLE * (1 + LIMIT_TOLERANCE) for active in stress)
    assert all(0.0 <= active.arc_length <= 0.3 for active in stress)
    # between the nodes the limit is not imposed: the rods' samples may exceed it by the interpolation error
    assert _largest_stress(limited.statics) <= ALLOWABLE * (1 + 1e-3)


# ---------------------------------------------------------------------------- load capacity
def test_cantilever_capacity_under_a_stress_limit_is_the_beam_value() -> None:
    length, diameter, allowable = 0.5, 2e-3, 2e6  # m, m, Pa: a small deflection (about 1 mm)
    steel = Material.from_poisson_ratio("steel", 200e9, 0.3, 0.0, allowable_stress=allowable)
    empty = ActuationRods(None, np.zeros((2, 0)), np.zeros((2, 0)))
    robot = Robot((Module(length, 1, 0.0, 0.01, empty),), RodSection(diameter, steel), "cantilever")
    problem = Problem(robot, np.zeros(0), discretization=Discretization(4, 16))
    direction = np.array([1.0, 0.0, 0.0])
    result = CapacitySolver(problem, direction=direction).solve(CapacityCriteria(stress=True))
    assert result.success, result.message
    assert result.criterion == "stress" and result.rod == "backbone"
    assert result.arc_length == pytest.approx(0.0, abs=1e-9)  # the clamp carries the largest moment
    second_moment = np.pi * diameter**4 / 64
    # the clamp moment of a transverse tip force P is P times the tip's height z_tip (statics of the
    # whole rod); the stress there is that moment's bending stress (no axial force at the clamp)
    z_tip = result.statics.tip_position[2]
    assert allowable * second_moment / (diameter / 2 * z_tip) == pytest.approx(result.capacity, rel=1e-6)
    # and for this small deflection, Euler-Bernoulli's sigma = P L r / I to the deflection's order
    assert allowable * second_moment / (diameter / 2 * length) == pytest.approx(result.capacity, rel=1e-4)


@pytest.mark.slow  # the paper's robot: the optimisation NLP with its exact Hessian takes about a minute to build
def test_capacity_under_a_deflection_limit_is_the_load_of_that_deflection() -> None:
    problem = configured(paper_problem(4), PAPER_CONFIGURATIONS["Conf4"], tip_mass=0.0)
    result = deflection_limited_capacity(problem, 0.8)
    assert result.capacity_mass == pytest.approx(0.8 / 9.80665, rel=1e-6)


def deflection_limited_capacity(problem: Problem, load: float) -> CapacityResult:
    """The capacity under the deflection that a hanging tip load `load` [N] gives; checked to be `load`."""
    solver = CapacitySolver(problem)  # a hanging mass at the tip, along gravity
    unloaded = solver.forward.solve(problem)
    loaded = solver.forward.solve(solver.load.applied(problem, load))
    deflection = float(np.linalg.norm(loaded.tip_position - unloaded.tip_position))
    result = solver.solve(CapacityCriteria(deflection=deflection, stress=False, stability=False))
    assert result.success and result.criterion == "deflection", result.message
    assert result.capacity == pytest.approx(load, rel=1e-6)
    assert result.deflection == pytest.approx(deflection, rel=1e-6)
    return result


# ---------------------------------------------------------------------------- command line
def test_capacity_command_writes_the_capacity_and_its_criterion(tmp_path) -> None:
    out = tmp_path / "capacity.json"
    # the file's 1 N tip load stays; the added load is along +x, the stress criterion at 2 GPa
    code = main(["capacity", str(PROBLEMS / "cantilever.toml"), "--set", "materials.steel.allowable_stress=2e9",
                 "--direction", "1,0,0", "--criteria", "stress", "--json", str(out)])
    assert code == 0
    result = CapacityResult.read_json(out)
    assert result.success and result.criterion == "stress" and result.rod == "backbone"
    # at the capacity the clamp's stress is the allowable: M = (1 N + capacity) * z_tip at the clamp
    diameter = 2e-3
    second_moment = np.pi * diameter**4 / 64
    moment = (1.0 + result.capacity) * result.statics.tip_position[2]
    assert moment * (diameter / 2) / second_moment == pytest.approx(2e9, rel=1e-6)
    assert main(["capacity", str(PROBLEMS / "cantilever.toml"), "--criteria", "deflection"]) == 2


@pytest.mark.slow  # the paper's robot with friction: builds the optimisation NLP, then several solves
@pytest.mark.parametrize("options", [["--stroke", "0.005", "--force-limit", "30"], ["--force-limit", "0"],
                                     ["--stroke", "0.005", "--force-limit", "30", "--method", "reduced_space"]])
def test_quoted_ik_cases_end_unreached_with_every_limit_holding(tmp_path, options) -> None:
    out = tmp_path / "ik.json"
    code = main(["ik", str(PROBLEMS / "paper_robot.toml"), "--target=0.5,0,0.1", *options, "--no-stability",
                 "--json", str(out)])
    result = IKResult.read_json(out)
    assert code == 0 and result.success and not result.reached, result.message
    limit = float(options[options.index("--force-limit") + 1])
    forces = np.array([rod.base_axial_force for rod in result.statics.actuation_rods])
    scale = max(limit, 1.0)  # newtons: a zero limit is measured in newtons
    assert np.all(np.abs(forces) <= limit + 1e-6 * scale)
    if "--stroke" in options:
        reference = load_problem(PROBLEMS / "paper_robot.toml").robot.reference_rod_lengths()
        assert np.all(np.abs(result.rod_lengths - reference) <= 0.005 + 1e-9)
    assert result.statics.max_residual < 1e-7


# ---------------------------------------------------------------------------- configurations as unknowns
def _coarse_module() -> Problem:
    """One module, coarse (3 disks, 3 elements per length, degree 2): a quick build."""
    return load_problem(PROBLEMS / "single_module.toml", ["modules[0].disks=3",
                                                          "discretization={degree=2, elements_per_length=3}"])


def test_configuration_unknowns_recover_the_configuration_of_a_forward_solve() -> None:
    problem = _coarse_module()
    optimiser = StaticsOptimiser(problem, rod_lengths=False, configuration=True)
    wanted = np.array([[0.5, 0.4]])  # beta, phi [rad]; the file's start is [pi/4, 0]
    pose = optimiser.forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, wanted)))
    assert pose.success
    result = optimiser.solve(Objective(pose=1.0), Limits(material=False), target=IKTarget(pose.tip_position))
    assert result.success, result.message
    # two configuration parameters, three tip coordinates reached: the configuration is unique
    np.testing.assert_allclose(result.configuration, wanted, atol=1e-7)
    np.testing.assert_allclose(result.rod_lengths, pose.rod_lengths, atol=1e-10)
    assert np.linalg.norm(result.statics.tip_position - pose.tip_position) < 1e-9
    # strokes of 2 mm as rows of the configuration: the far target is not reached, the strokes hold
    bounds = ActuationBounds.stroke(problem, 0.002)
    limited = optimiser.solve(Objective(pose=1.0), Limits(bounds, material=False),
                              target=IKTarget(pose.tip_position))
    assert limited.success, limited.message
    reference = problem.robot.reference_rod_lengths()
    assert np.all(np.abs(limited.rod_lengths - reference) <= 0.002 * (1 + LIMIT_TOLERANCE))
    assert any(active.kind == "stroke" for active in limited.active_limits)
    # a fixed bending angle (equal bounds): only phi moves; the tip is the closest on that cone
    fixed = optimiser.solve(Objective(pose=1.0), Limits(material=False, unknowns={
        "configuration": (np.array([0.3, -np.inf]), np.array([0.3, np.inf]))}), target=IKTarget(pose.tip_position))
    assert fixed.success and fixed.configuration[0, 0] == pytest.approx(0.3, abs=1e-12)
    assert fixed.configuration[0, 1] == pytest.approx(0.4, abs=1e-3)  # in the target's bending plane


def test_tip_compliance_along_a_direction_is_the_beam_value() -> None:
    problem = cantilever()
    solver = ForwardSolver(problem)
    result = solver.solve(problem)
    assert result.success
    section = problem.robot.backbone
    length = problem.robot.length
    ei = section.material.youngs_modulus * section.second_moment
    ea = section.material.youngs_modulus * section.area
    ga = section.material.shear_modulus * section.area
    direction = np.array([1.0, 0.0, 1.0])  # half bending (x), half axial (z): no coupling of the two
    expected = 0.5 * (length**3 / (3 * ei) + length / ga + length / ea)
    assert compliance_along(solver, result, direction, problem) == pytest.approx(expected, rel=1e-8)


def test_compliance_objective_of_the_nlp_is_the_beam_value() -> None:
    """The tangent carried in the NLP gives the cantilever's tip compliance of the closed form."""
    problem = cantilever(elements=8)
    optimiser = StaticsOptimiser(problem, rod_lengths=False, compliance=True)
    direction = (1.0, 0.0, 1.0)  # half bending (x), half axial (z)
    result = optimiser.solve(Objective(compliance=1.0, compliance_direction=direction), Limits(material=False))
    assert result.success, result.message
    section, length = problem.robot.backbone, problem.robot.length
    ei = section.material.youngs_modulus * section.second_moment
    ea = section.material.youngs_modulus * section.area
    ga = section.material.shear_modulus * section.area
    assert result.compliance == pytest.approx(0.5 * (length**3 / (3 * ei) + length / ga + length / ea), rel=1e-8)


COARSE_PAPER_ROBOT = ["modules[0].disks=2", "modules[1].disks=2", "friction.enabled=false",
                      "discretization={degree=2, elements_per_length=4}"]


def _coarse_paper_robot() -> Problem:
    """The paper's robot, frictionless and coarse (2 disks per module, degree 2): quick optimisation builds."""
    return load_problem(PROBLEMS / "paper_robot.toml", COARSE_PAPER_ROBOT)


def _off_plane_family() -> tuple[Problem, BestConfigurationSolver, np.ndarray]:
    """The coarse paper robot, its best-configuration solver along (1, 1, 0)/sqrt(2), and a tip target
    [m] (3,) off every plane of symmetry (the tip of [[0.5, 0.4], [0.3, -0.6]] rad)."""
    problem = _coarse_paper_robot()
    solver = BestConfigurationSolver(problem, direction=np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0))
    off_plane = np.array([[0.5, 0.4], [0.3, -0.6]])
    lengths = configuration_to_rod_lengths(problem.robot, off_plane)
    return problem, solver, solver.forward.solve(problem.with_rod_lengths(lengths)).tip_position


def assert_holds_the_deflection_limit(forward: ForwardSolver, problem: Problem, configuration: np.ndarray,
                                      target: np.ndarray, tip_force: np.ndarray, deflection: float) -> Problem:
    """Forward solves at `configuration` (2, 2) [rad]: unloaded, the tip is on `target` [m]; under the
    added `tip_force` [N] (3,), the tip moves by exactly `deflection` [m]. Returns the configured problem."""
    winner = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, configuration))
    unloaded = forward.solve(winner)
    assert np.linalg.norm(unloaded.tip_position - target) < 1e-6
    loaded = forward.solve(winner.with_loads(winner.loads + (DiskLoad(problem.robot.disk_count - 1, tip_force),)))
    assert np.linalg.norm(loaded.tip_position - unloaded.tip_position) == pytest.approx(deflection, rel=1e-6)
    return winner


@pytest.mark.slow  # the compliance NLP of the paper's robot (coarse; about three times a usual build) and a family
def test_least_compliant_configuration_in_the_nlp_is_the_minimum_along_the_traced_family() -> None:
    problem, solver, target = _off_plane_family()
    direction, forward = solver.direction, solver.forward
    # the family's first IK starts near its least compliant part (found by an earlier trace: about
    # [0.54, 0.08, 0.36, 1.76] rad), so that the traced part holds the minimum; this test is about
    # the optimum, not about a first IK from the file's far C shape. Rated by compliance alone.
    near = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, np.array([[0.55, 0.1], [0.35, 1.8]])))
    family = solver.family(target, None, step=0.15, members=21, problem=near)
    compliances = np.array([member.compliance for member in family])
    best = int(np.argmin(compliances))
    assert 0 < best < len(family) - 1, "the family's least compliant member should be inside the traced part"
    optimum = solver.least_compliant(target, family[best].statics)
    assert optimum.success, optimum.message
    # independently of the NLP's tangent: a forward solve at its configuration, and the compliance there
    lengths = configuration_to_rod_lengths(problem.robot, optimum.configuration)
    pose = forward.solve(problem.with_rod_lengths(lengths))
    assert np.linalg.norm(pose.tip_position - target) < 1e-7
    along = compliance_along(forward, pose, direction, problem.with_rod_lengths(lengths))
    assert optimum.compliance == pytest.approx(along, rel=1e-8)
    # below every sample of the family, and at the vertex of the parabola through the best three
    assert optimum.compliance <= compliances.min() * (1 + 1e-9)
    arcs = np.array([member.arc for member in family])[best - 1:best + 2]
    a, b, c = np.polyfit(arcs, compliances[best - 1:best + 2], 2)
    assert a > 0 and optimum.compliance == pytest.approx(c - b * b / (4 * a), rel=2e-4)
    # the region variant: the tip anywhere in a 5 mm box can only do better, and stays in the box
    region = solver.least_compliant(target, optimum.statics, within=0.005)
    assert region.success, region.message
    assert region.compliance <= optimum.compliance * (1 + 1e-9)
    lengths = configuration_to_rod_lengths(problem.robot, region.configuration)
    offset = forward.solve(problem.with_rod_lengths(lengths)).tip_position - target
    assert np.all(np.abs(offset) <= 0.005 * (1 + LIMIT_TOLERANCE))


@pytest.mark.slow  # the configuration NLP of the paper's robot (coarse) and a few members
def test_family_from_the_file_far_c_shape_finds_its_first_member_for_an_off_plane_target() -> None:
    """From the paper file's C shape the first IK to an off-plane target can fail; the family then
    starts from the constant-curvature configuration closest to the target: every member found,
    forward-solved independently at its configuration, puts the tip on the target."""
    problem, solver, target = _off_plane_family()
    forward = solver.forward
    family = solver.family(target, None, step=0.15, members=3)
    assert family, "no first member"
    for member in family:
        pose = forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(
            problem.robot, member.configuration.reshape(2, 2))))
        assert np.linalg.norm(pose.tip_position - target) < 1e-6


@pytest.mark.slow  # two optimisation NLPs of the paper's robot (coarse), then a family of IK and capacity solves
def test_best_configuration_command_rates_a_family_that_reaches_the_target(tmp_path) -> None:
    out = tmp_path / "best.json"
    problem = _coarse_paper_robot()
    forward = ForwardSolver(problem)
    c1 = np.array([[0.4, 0.0], [0.4, 0.0]])  # a C1 shape: the target is its tip under the file's loads
    target = forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, c1))).tip_position
    settings = [item for override in COARSE_PAPER_ROBOT for item in ("--set", override)]
    code = main(["capacity", str(PROBLEMS / "paper_robot.toml"), *settings, "--best-at", ",".join(repr(float(v)) for v in target),
                 "--criteria", "deflection", "--deflection-limit", "0.01", "--members", "5", "--step", "0.15",
                 "--json", str(out)])
    result = BestConfigurationResult.read_json(out)
    assert code == 0 and result.success, result.message
    assert len(result.arc) == 5
    for configuration in result.configurations:  # every member reaches the target: forward solves, independently
        lengths = configuration_to_rod_lengths(problem.robot, configuration.reshape(2, 2))
        pose = forward.solve(problem.with_rod_lengths(lengths))
        assert np.linalg.norm(pose.tip_position - target) < 1e-6
    # and they are different configurations, one step apart: a one-parameter family
    steps = np.linalg.norm(np.diff(result.configurations, axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.15, rtol=0.05)
    assert result.capacities[result.best] == pytest.approx(np.nanmax(result.capacities), rel=1e-12)
    # the winner (refined between its neighbours) holds at least the best sample's load, and its
    # capacity is the load of a 10 mm deflection there (a forward solve at that load)
    assert result.capacity is not None and result.capacity.capacity >= result.capacities[result.best]
    assert_holds_the_deflection_limit(forward, problem, result.configuration, target,
                                      result.capacity.capacity * result.direction, 0.01)


@pytest.mark.slow  # the command's two optimisation NLPs (coarse paper robot), a short family and a short search
def test_best_capacity_command_within_a_region_writes_the_region_winner(tmp_path) -> None:
    """`rodbot capacity --best-at ... --within M --trials N`: the JSON holds the region's winner, whose
    tip (an independent forward solve at its configuration) is the one reported, in the box, and
    whose capacity is at least the family's best; the message and `region_converged` agree."""
    out = tmp_path / "region.json"
    problem = _coarse_paper_robot()
    forward = ForwardSolver(problem)
    c1 = np.array([[0.4, 0.0], [0.4, 0.0]])
    target = forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, c1))).tip_position
    settings = [item for override in COARSE_PAPER_ROBOT for item in ("--set", override)]
    code = main(["capacity", str(PROBLEMS / "paper_robot.toml"), *settings, "--best-at",
                 ",".join(repr(float(v)) for v in target), "--criteria", "deflection", "--deflection-limit", "0.01",
                 "--members", "3", "--step", "0.15", "--within", "0.005", "--trials", "12", "--quiet",
                 "--json", str(out)])
    result = BestConfigurationResult.read_json(out)
    assert code == 0 and result.success, result.message
    assert result.region_configuration is not None and result.region_tip is not None and result.capacity is not None
    np.testing.assert_array_equal(result.configuration.ravel(), result.region_configuration)
    pose = forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, result.configuration)))
    np.testing.assert_allclose(pose.tip_position, result.region_tip, atol=1e-9)
    assert np.abs(pose.tip_position - target).max() <= 0.005 * (1 + 1e-9)
    assert result.capacity.capacity >= max(np.nanmax(result.capacities), np.nan_to_num(result.refined_load, nan=0.0))
    assert result.region_converged == ("budget ran out" not in result.message)


@pytest.mark.slow  # builds an optimisation NLP (coarse module), a few seconds on an idle machine
def test_any_parameter_block_can_be_promoted_gravity_found_from_a_tip() -> None:
    import casadi as ca
    from dataclasses import replace
    from rodbot.formulation.optimisation import Promotion

    problem = replace(_coarse_module(), gravity=np.array([9.81, 0.0, 0.0]))
    forward = ForwardSolver(problem)
    heavier = forward.solve(replace(problem, gravity=np.array([2.5 * 9.81, 0.0, 0.0])))
    assert heavier.success
    # gravity as g0 * k, k a new unknown (the rod lengths stay parameters): the tip under 2.5 g0 fixes k
    k = ca.SX.sym("k")
    promotion = Promotion("gravity_scale", k, np.array([1.0]), {"gravity": ca.DM(problem.gravity) * k},
                          lambda p: np.array([np.linalg.norm(p.gravity) / 9.81]),
                          lambda p, value: replace(p, gravity=problem.gravity * value[0]))
    optimiser = StaticsOptimiser(problem, rod_lengths=False, forward=forward, promotions=[promotion])
    result = optimiser.solve(Objective(pose=1.0), Limits(material=False, unknowns={
        "gravity_scale": (np.array([0.0]), np.array([10.0]))}), target=IKTarget(heavier.tip_position))
    assert result.success, result.message
    k_found = result.solution[optimiser.opt.unknown_slices["gravity_scale"]][0]
    assert k_found == pytest.approx(2.5, rel=1e-7)
    assert np.linalg.norm(result.statics.tip_position - heavier.tip_position) < 1e-9
    # the equilibrium is assembled with the promoted value: the rods' internal forces along them (which
    # carry the rods' own weight) are the heavier robot's
    for found, expected in zip(result.statics.rods, heavier.rods):
        np.testing.assert_allclose(found.force, expected.force, atol=1e-6 * np.abs(expected.force).max())
    with pytest.raises(ValueError, match="promoted twice"):
        StaticsOptimiser(problem, rod_lengths=True, forward=forward, promotions=[
            Promotion("lengths", ca.SX.sym("z", 3), np.ones(3), {"rod_lengths": ca.SX.sym("z", 3)})])


def test_best_configuration_command_checks_its_input_before_any_build(capsys) -> None:
    # one module: no one-parameter family; a bad step or member count: exit 2 with the field named
    assert main(["capacity", str(PROBLEMS / "single_module.toml"), "--best-at", "0,0,0.2"]) == 2
    assert "--best-at" in capsys.readouterr().err
    # --no-refine without --best-at, or with the compliance objective: exit 2 with the option named
    assert main(["capacity", str(PROBLEMS / "paper_robot.toml"), "--no-refine"]) == 2
    assert "--no-refine" in capsys.readouterr().err
    assert main(["capacity", str(PROBLEMS / "paper_robot.toml"), "--best-at", "0.1,0,0.4", "--objective",
                 "compliance", "--no-refine"]) == 2
    assert "--no-refine" in capsys.readouterr().err
    paper = str(PROBLEMS / "paper_robot.toml")
    assert main(["capacity", paper, "--best-at", "0.1,0,0.4", "--step", "-0.1"]) == 2
    assert "--step" in capsys.readouterr().err
    assert main(["capacity", paper, "--best-at", "0.1,0,0.4", "--members", "0"]) == 2
    assert "--members" in capsys.readouterr().err
    assert main(["capacity", paper, "--best-at", "0.1,0"]) == 2
    assert "--best-at" in capsys.readouterr().err


def test_constant_curvature_tip_and_the_closest_configuration_are_arcs() -> None:
    """Two modules bent alike in one plane form one arc of twice the length and bend (closed form
    ``(L / beta) (1 - cos beta, sin beta)``); the closest configuration to a point on the workspace
    is that point's, and to a far point straight above the base, the straight robot."""
    from rodbot.description.configuration import closest_constant_curvature, constant_curvature_tip

    robot = paper_problem().robot
    length, beta, phi = robot.length, 0.7, 0.4
    planar = np.tile([beta / 2 * np.cos(phi), beta / 2 * np.sin(phi)], 2)
    radius = length / beta
    arc = np.array([radius * (1 - np.cos(beta)) * np.cos(phi), radius * (1 - np.cos(beta)) * np.sin(phi),
                    radius * np.sin(beta)])
    assert np.allclose(constant_curvature_tip(robot, planar), arc, atol=1e-14)
    reference = robot.reference_rod_lengths()
    wide = np.full(reference.size, 0.1)
    lengths = configuration_to_rod_lengths(robot, np.array([[0.5, 1.0], [0.3, -2.0]]))
    target = constant_curvature_tip(robot, np.array([0.5 * np.cos(1.0), 0.5 * np.sin(1.0),
                                                     0.3 * np.cos(-2.0), 0.3 * np.sin(-2.0)]))
    _, distance = closest_constant_curvature(robot, target, reference - wide, reference + wide)
    assert distance < 1e-7
    assert np.all(np.abs(lengths - reference) < wide)
    planar, distance = closest_constant_curvature(robot, np.array([0.0, 0.0, 1.5 * length]),
                                                  reference - wide, reference + wide)
    assert distance == pytest.approx(0.5 * length, rel=1e-8)
    assert np.abs(planar).max() < 1e-4


@pytest.mark.slow  # the configuration NLP of the paper's robot (coarse), a family of IK and capacity solves
def test_refined_best_capacity_is_a_local_maximum_along_the_family_between_the_traced_members() -> None:
    """The capacity's winner refined between its traced neighbours: on the family (a forward solve at
    its configuration puts the tip on the target), at least the best sample's capacity, the load of
    exactly the deflection limit there (a forward solve under it), and no member found independently
    a little either way along the family holds more."""
    problem, solver, target = _off_plane_family()
    direction, forward = solver.direction, solver.forward
    criteria = CapacityCriteria(deflection=0.01, stress=False, stability=False)
    near = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, np.array([[0.55, 0.1], [0.35, 1.8]])))
    family = solver.family(target, criteria, step=0.3, members=7, problem=near)
    capacities = np.array([m.capacity.capacity if m.capacity.success else -np.inf for m in family])
    best = int(np.argmax(capacities))
    assert 0 < best < len(family) - 1, "the family's best member should be inside the traced part"
    refined, computed = solver.refine_capacity(family, best, target, criteria, near)
    assert computed >= 1 and refined.capacity is not None and refined.capacity.success
    assert min(family[best - 1].arc, family[best + 1].arc) < refined.arc < max(family[best - 1].arc, family[best + 1].arc)
    assert refined.capacity.capacity >= capacities[best]
    winner = assert_holds_the_deflection_limit(forward, near, refined.configuration.reshape(2, 2), target,
                                               refined.capacity.capacity * solver.direction, 0.01)
    # independently: trace from the refined member a short way each way; its capacity is the largest
    around = solver.family(target, criteria, step=0.03, members=3, problem=winner)
    assert len(around) == 3
    assert max(m.capacity.capacity for m in around) <= refined.capacity.capacity * (1 + 1e-4)


@pytest.mark.slow  # the configuration NLP of the paper's robot (coarse), a short family and its refinement
def test_refined_best_capacity_on_a_planar_target_is_the_planar_configuration() -> None:
    """The family reaching a C1 tip (both modules bent in one plane) is mirror-symmetric about the planar
    member (phi_1 and phi_2 change sign), so its capacity along the family is even about it: the
    refinement, traced from a start turned off the plane and with coarse steps, must land on the
    planar C1 configuration itself."""
    problem = _coarse_paper_robot()
    solver = BestConfigurationSolver(problem, direction=np.array([1.0, 0.0, 0.0]))
    c1 = np.array([[np.pi / 8, 0.0], [np.pi / 8, 0.0]])
    target = solver.forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, c1))).tip_position
    criteria = CapacityCriteria(deflection=0.01, stress=False, stability=False)
    start = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, np.array([[0.3, 0.1], [0.3, -0.1]])))
    result = solver.solve(target, criteria, "capacity", step=0.3, members=5, problem=start)
    assert result.success and result.refined_configuration is not None, result.message
    assert not np.allclose(result.configurations[result.best], c1.ravel(), atol=1e-2)  # the sample is off the plane
    np.testing.assert_allclose(result.configuration, c1, atol=2e-3)
    assert result.capacity is not None and result.capacity.capacity >= np.nanmax(result.capacities)


@pytest.mark.slow  # the configuration NLP of the paper's robot (coarse), a short family and a pattern search
def test_best_capacity_within_a_region_holds_more_with_the_tip_in_the_box() -> None:
    """With the tip free to end anywhere in a 10 mm box around a C1 tip, the search finds a configuration
    that holds clearly more than the family's winner at the target. Independently of the search: a
    forward solve at it puts the tip in the box (on a face: the box is what limits it), its capacity
    is the load of exactly the deflection limit, and configurations a little away from it, along
    random directions, either leave the box or hold no more."""
    problem = _coarse_paper_robot()
    solver = BestConfigurationSolver(problem, direction=np.array([1.0, 0.0, 0.0]))
    direction, forward = solver.direction, solver.forward
    c1 = np.array([[np.pi / 8, 0.0], [np.pi / 8, 0.0]])
    target = forward.solve(problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, c1))).tip_position
    criteria = CapacityCriteria(deflection=0.01, stress=False, stability=False)
    within = 0.01
    # the family's first IK from a start near the target (as in the planar refinement's test): from the
    # file's far C shape it is not the subject here, and one CI run's first IK did not converge from it
    start = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, np.array([[0.3, 0.1], [0.3, -0.1]])))
    result = solver.solve(target, criteria, "capacity", step=0.3, members=3, problem=start, within=within,
                          trials=300)
    assert result.success and result.region_configuration is not None and result.capacity is not None, result.message
    assert result.region_converged and "budget ran out" not in result.message, result.message
    family_best = max(np.nanmax(result.capacities), np.nan_to_num(result.refined_load, nan=-np.inf))
    capacity = result.capacity.capacity
    assert capacity > 1.01 * family_best
    configured = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, result.configuration))
    unloaded = forward.solve(configured)
    offset = np.abs(unloaded.tip_position - target)
    assert offset.max() <= within * (1 + 1e-9)
    # on a face of the box, or within a few of the search's last steps of it (a step of the tolerance,
    # within / L / 16 rad, moves the tip about within / 16)
    assert offset.max() >= within * (1 - 4 / 16)
    np.testing.assert_allclose(unloaded.tip_position, result.region_tip, atol=1e-9)
    loaded = forward.solve(configured.with_loads(configured.loads + (DiskLoad(problem.robot.disk_count - 1,
                                                                              capacity * direction),)))
    assert np.linalg.norm(loaded.tip_position - unloaded.tip_position) == pytest.approx(0.01, rel=1e-6)
    # a local maximum: 2 tolerances away along random directions (not the search's own)
    tolerance = min(0.05, within / problem.robot.length) / 16
    generator = np.random.default_rng(7)
    for _ in range(6):
        move = generator.normal(size=4)
        trial = result.configuration.ravel() + 2 * tolerance * move / np.linalg.norm(move)
        near = problem.with_rod_lengths(configuration_to_rod_lengths(problem.robot, trial.reshape(2, 2)))
        if np.abs(forward.solve(near).tip_position - target).max() > within:
            continue
        other = solver.capacity.solve(criteria, near)
        assert other.success and other.capacity <= capacity * (1 + 1e-3)
