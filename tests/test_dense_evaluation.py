"""Block-wise parameter derivatives and dense evaluation agree with CasADi's own full evaluation."""

from __future__ import annotations

import casadi as ca
import numpy as np

from rodbot import ForwardSolver, SolverOptions, load_problem
from rodbot.formulation.dense_evaluation import DenseEvaluator
from tests.factories import PROBLEMS, cantilever, with_tip_wrench


def test_block_derivatives_and_dense_outputs_match_the_full_evaluation() -> None:
    problem = with_tip_wrench(cantilever(elements=4), force=(0.3, -0.2, -0.1), moment=(0.01, 0.02, 0.0))
    solver = ForwardSolver(problem, SolverOptions(verify=False, cache=False))
    result = solver.solve()
    assert result.success
    nlp, params = solver.nlp, solver.parameter_values(problem)
    full = np.asarray(ca.densify(nlp.parameter_jacobian(result.solution, params)))
    assert np.abs(full).max() > 0
    everything = np.arange(params.size)
    assert np.array_equal(nlp.parameter_derivative(result.solution, params, everything), full)
    # any subset, in any order, repeated columns too
    picked = np.array([params.size - 1, 0, 3, 3])
    assert np.array_equal(nlp.parameter_derivative(result.solution, params, picked), full[:, picked])
    # every output of the NLP's outputs function, dense, as CasADi evaluates it
    reference = nlp.outputs(result.solution, params)
    for value, expected in zip(DenseEvaluator(nlp.outputs)(result.solution, params), reference):
        assert np.array_equal(value, np.asarray(ca.densify(expected)))


def test_actuation_force_values_match_the_casadi_function() -> None:
    problem = load_problem(PROBLEMS / "single_module.toml", ["modules[0].disks=4", "discretization.elements_per_length=4"])
    problem = with_tip_wrench(problem.with_rod_lengths(problem.rod_lengths + 2e-3 * np.array([1.0, -1.0, 0.0])),
                              force=(0.3, 0.0, 0.0))
    solver = ForwardSolver(problem, SolverOptions(verify=False, cache=False))
    result = solver.solve()
    assert result.success
    nlp, params = solver.nlp, solver.parameter_values(problem)
    values = nlp.actuation_force_values(result.solution, params)
    for value, expected in zip(values, nlp.actuation_force_jacobians(result.solution, params)):
        assert np.array_equal(value, np.asarray(ca.densify(expected)))
    # the forces are the rods' axial base forces of the assembled result
    assert np.allclose(values[0].ravel(), [rod.base_axial_force for rod in result.actuation_rods], rtol=0, atol=1e-12)
