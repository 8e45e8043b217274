"""The re-integration check: its Runge-Kutta integrator against a closed form and against scipy's DOP853."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from rodbot import ForwardSolver, SolverOptions
from rodbot.formulation.extraction import dense_segment, evaluate
from rodbot.formulation.verification import integrate_segments, reintegration_deviation
from rodbot.model.rod import rod_rhs
from tests.factories import cantilever, with_tip_wrench


def test_a_rod_under_a_constant_moment_is_integrated_onto_its_circle() -> None:
    # no force, a constant world moment M about x on a rod starting along z: curvature kappa = M / EI
    # about the body x axis, so p(s) = (0, (cos(kappa s) - 1) / kappa, sin(kappa s) / kappa)
    length, stiffness = 0.3, np.array([2.0, 2.0, 1.5])  # EI, EI, GJ [N m^2]
    moments = np.array([1.0, 4.0, 10.0])  # N m: a quarter turn and more over the segment
    columns = moments.size
    tau = np.repeat(np.linspace(0.0, 1.0, 9)[:, None], columns, axis=1)
    start = np.zeros((10, columns))
    start[3] = 1.0
    start[7] = moments
    states = integrate_segments(tau, start, np.zeros((3, columns)), np.zeros((3, columns)), np.full(columns, length),
                                np.repeat((1.0 / stiffness)[:, None], columns, axis=1), np.zeros((3, columns)),
                                substeps=64)
    kappa = moments / stiffness[0]
    s = tau * length
    expected_y, expected_z = (np.cos(kappa * s) - 1.0) / kappa, np.sin(kappa * s) / kappa
    assert np.abs(states[0]).max() < 1e-15
    assert np.abs(states[1] - expected_y).max() < 1e-11 * length
    assert np.abs(states[2] - expected_z).max() < 1e-11 * length
    # the moment stays constant and the quaternion a unit one
    assert np.abs(states[7:] - start[7:, None, :]).max() < 1e-13
    assert np.abs(np.linalg.norm(states[3:7], axis=0) - 1.0).max() < 1e-12


def test_the_deviation_agrees_with_scipys_dop853() -> None:
    problem = with_tip_wrench(cantilever(elements=4), force=(0.4, 0.0, -0.3), moment=(0.0, 0.05, 0.0))
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    result = solver.solve()
    assert result.success
    nlp, samples = solver.nlp, problem.discretization.samples_per_element
    values = evaluate(nlp, result.solution, solver.parameter_values(problem), problem.gravity)
    deviation = reintegration_deviation(nlp, values, samples)
    # the same comparison with scipy's adaptive 8th-order method at tight tolerances
    rhs = rod_rhs()
    reference = 0.0
    for segment in values.segments:
        rod = nlp.topology.rods[segment.rod]
        tau, states, _ = dense_segment(nlp, segment, samples, include_start=True)
        weight = segment.weight_per_length * segment.length

        def derivative(t: float, x: np.ndarray) -> np.ndarray:
            return np.asarray(rhs(x, segment.start_force - weight * t, segment.length, rod.compliance_bt,
                                  rod.compliance_se)).ravel()

        solution = solve_ivp(derivative, (0.0, 1.0), states[:, 0], method="DOP853", t_eval=tau, rtol=1e-13,
                             atol=1e-14)
        assert solution.success
        reference = max(reference, float(np.linalg.norm(solution.y[:3] - states[:3], axis=0).max()))
    assert deviation > 0.0
    assert abs(deviation - reference) <= max(2e-3 * reference, 2e-11 * problem.robot.length)
