"""The NLP's parameter registry: named blocks, packing, and promoting inputs to decision variables.

Promotion is checked by solving inverse problems inside the NLP: with the rod
lengths (or a load scale) promoted to bounded unknowns and the tip pinned to
the pose of a forward solve at known inputs, Ipopt must recover those inputs.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from rodbot import DiskLoad, ForwardSolver, load_problem
from rodbot.formulation.problem_values import parameter_values
from tests.factories import PROBLEMS


@pytest.fixture(scope="module")
def module_solver() -> ForwardSolver:
    return ForwardSolver(load_problem(PROBLEMS / "single_module.toml", ["modules[0].disks=4"]))


def test_pack_and_unpack_are_inverse_and_named(module_solver) -> None:
    nlp, problem = module_solver.nlp, module_solver.problem
    loaded = problem.with_loads((DiskLoad(2, np.array([0.1, -0.2, 0.3]), np.array([0.01, 0.0, -0.02])),))
    values = nlp.parameters.unpack(parameter_values(nlp, loaded))
    np.testing.assert_array_equal(values["rod_lengths"].ravel(), loaded.rod_lengths)
    np.testing.assert_array_equal(values["disk_wrenches"], loaded.disk_wrenches())
    assert values["disk_wrenches"].shape == (6, nlp.topology.disk_count)
    np.testing.assert_array_equal(nlp.parameters.pack(values), parameter_values(nlp, loaded))
    with pytest.raises(KeyError, match="gravity"):
        nlp.parameters.pack({k: v for k, v in values.items() if k != "gravity"})
    with pytest.raises(ValueError, match="rod_lengths"):
        nlp.parameters.pack({**values, "rod_lengths": np.zeros(2)})


def _tip(nlp) -> ca.SX:
    where = nlp.variables.index(("disk_position", nlp.topology.disk_count - 1))
    return nlp.x[where] * ca.DM(nlp.x_scale[where])


@pytest.mark.slow  # 6-8 s: the default run must stay within its 5 minutes on 2 cores
def test_rod_lengths_promoted_to_unknowns_recover_the_actuation_of_a_tip_position(module_solver) -> None:
    """Rod lengths as bounded unknowns, the tip pinned: Ipopt recovers the rod lengths of a forward solve.

    The truth bends the module further (a change of the rods' common length would also load them
    with a common pretension, tens of newtons per tenth of a millimetre). The target is
    approached in three steps along the forward path, each solve warm from the last: a single
    solve 30 mm away starts with a Newton step that Ipopt rejects and leaves its iteration count
    to the restoration phase (docs/model.md, section 8).
    """
    nlp, problem = module_solver.nlp, module_solver.problem
    change = np.array([0.003, -0.001, -0.002])  # m, no common part
    truth = problem.rod_lengths + change
    start = module_solver.solve(problem)
    scale = nlp.scales.length
    z = ca.SX.sym("z", problem.robot.rod_count)  # rod lengths in robot lengths
    target = ca.SX.sym("target", 3)
    g = nlp.parameters.substitute(nlp.g, {"rod_lengths": scale * z})
    rest = [name for name in nlp.parameters.blocks if name != "rod_lengths"]
    tip_error = (_tip(nlp) - target) / scale
    parameters = ca.vertcat(nlp.parameters.vector_of(rest), target)
    solver = ca.nlpsol("ik", "ipopt", {"x": ca.vertcat(nlp.x, z), "p": parameters,
                                       "f": 1e-8 * ca.sumsqr(z - problem.rod_lengths / scale),
                                       "g": ca.vertcat(g, tip_error)},
                       {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12}, "print_time": False})
    p = nlp.parameters.pack(nlp.parameters.unpack(parameter_values(nlp, problem)), rest)
    stroke = 0.01 / scale
    reference = problem.robot.reference_rod_lengths() / scale
    lbx = np.concatenate([np.full(nlp.variable_count, -np.inf), reference - stroke])
    ubx = np.concatenate([np.full(nlp.variable_count, np.inf), reference + stroke])
    x, multipliers = np.concatenate([start.solution, problem.rod_lengths / scale]), {}
    for fraction in (1 / 3, 2 / 3, 1.0):
        tip = module_solver.solve(problem.with_rod_lengths(problem.rod_lengths + fraction * change)).tip_position
        solution = solver(x0=x, p=np.concatenate([p, tip]), lbg=0, ubg=0, lbx=lbx, ubx=ubx, **multipliers)
        assert solver.stats()["success"], solver.stats()["return_status"]
        x = np.asarray(solution["x"]).ravel()
        multipliers = {"lam_g0": solution["lam_g"], "lam_x0": solution["lam_x"]}
    found = x[nlp.variable_count:] * scale
    # three rods, three tip coordinates: the inputs are determined (up to the tiny regulariser)
    np.testing.assert_allclose(found, truth, atol=1e-8)


@pytest.mark.slow  # 6 s: the default run must stay within its 5 minutes on 2 cores
def test_a_load_scale_promoted_to_an_unknown_recovers_the_load_of_a_deflection(module_solver) -> None:
    nlp, problem = module_solver.nlp, module_solver.problem
    tip = problem.robot.disk_count - 1
    direction = np.array([0.0, 1.0, 0.0])
    true_scale = 0.37  # N
    loaded = module_solver.solve(problem.with_loads((DiskLoad(tip, true_scale * direction),)))
    unloaded = module_solver.solve(problem)
    deflection = float(direction @ (loaded.tip_position - unloaded.tip_position))
    s = ca.SX.sym("s")
    unit = np.zeros((6, nlp.topology.disk_count))
    unit[:3, tip] = direction
    g = nlp.parameters.substitute(nlp.g, {"disk_wrenches": s * ca.DM(unit)})
    rest = [name for name in nlp.parameters.blocks if name != "disk_wrenches"]
    unloaded_tip = ca.DM(unloaded.tip_position)
    condition = (ca.dot(ca.DM(direction), _tip(nlp) - unloaded_tip) - deflection) / nlp.scales.length
    solver = ca.nlpsol("capacity", "ipopt", {"x": ca.vertcat(nlp.x, s), "p": nlp.parameters.vector_of(rest),
                                             "f": -s, "g": ca.vertcat(g, condition)},
                       # Ipopt relaxes bounds by 1e-8 relative by default: a hard limit must not move
                       {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12, "bound_relax_factor": 0.0},
                        "print_time": False})
    p = nlp.parameters.pack(nlp.parameters.unpack(parameter_values(nlp, problem)), rest)
    # the deflection is an inequality (at most the loaded one): the largest load meeting it is the true one
    n = nlp.variable_count
    solution = solver(x0=np.concatenate([unloaded.solution, [0.0]]), p=p,
                      lbg=np.concatenate([np.zeros(n), [-np.inf]]), ubg=0,
                      lbx=np.concatenate([np.full(n, -np.inf), [0.0]]), ubx=np.concatenate([np.full(n, np.inf), [10.0]]))
    assert solver.stats()["success"], solver.stats()["return_status"]
    assert float(solution["x"][-1]) == pytest.approx(true_scale, rel=1e-7)


def test_substitution_checks_the_block_shape(module_solver) -> None:
    nlp = module_solver.nlp
    with pytest.raises(ValueError, match="disk_wrenches"):
        nlp.parameters.substitute(nlp.g, {"disk_wrenches": ca.SX.sym("w", 6)})
