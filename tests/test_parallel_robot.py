"""Inverse kinematics of the continuum Stewart-Gough robot against an independent shooting solution.

problems/parallel_robot.toml is J. Till's example robot (ContinuumRobotExamples,
01_Statics/02_CSG_Inverse_Kinematics); tests/parallel_reference.py solves the
same published model by RK4 shooting, sharing no code with rodbot. The example
publishes no numbers, so its model is the reference (docs/parallel_robot.md).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rodbot import load_problem
from rodbot.tasks.inverse import IKTarget, InverseSolver
from tests.factories import PROBLEMS
from tests.parallel_reference import StewartGoughRobot, StewartGoughShooting

# IK to 1 nm and 1e-8 rad; measured agreement: rod lengths 6e-11 and 3e-10 m, base forces 2e-8 and
# 7e-8 N (the rods carry up to 15 N). Leaving out the rods' weight moves the lengths by 3e-6 m,
# clamping the rods' twist at the base by 5e-6 m (published) and 1e-3 m (general).
LENGTH_TOLERANCE = 1e-8  # m
FORCE_TOLERANCE = 1e-6  # N

TARGETS = {
    # the published example: platform 0.4 m above the base, tilted by 10 degrees about y
    "published": (np.array([0.0, 0.0, 0.4]), Rotation.from_euler("y", 10.0, degrees=True).as_matrix()),
    # off every symmetry plane: shifted, raised and turned about all three axes
    "general": (np.array([0.03, -0.02, 0.43]), Rotation.from_rotvec([0.08, -0.12, 0.15]).as_matrix()),
}


@pytest.fixture(scope="module")
def parallel_ik() -> InverseSolver:
    # the tests here use the reduced space: building the NLP method's optimiser (its exact Hessian)
    # took 30 s of the default suite for nothing
    return InverseSolver(load_problem(PROBLEMS / "parallel_robot.toml"), position_tolerance=1e-9,
                         orientation_tolerance=1e-8, method="reduced_space")


@pytest.fixture(scope="module")
def reference() -> StewartGoughShooting:
    return StewartGoughShooting(StewartGoughRobot())


def test_problem_file_is_the_reference_robot(parallel_ik: InverseSolver, reference: StewartGoughShooting) -> None:
    module = parallel_ik.problem.robot.modules[0]
    assert np.allclose(module.rods.holes_base, reference.base_holes[:2], atol=1e-10, rtol=0)
    assert np.allclose(module.rods.holes_end, reference.platform_holes[:2], atol=1e-10, rtol=0)


@pytest.mark.parametrize("name", [pytest.param("general", marks=pytest.mark.slow), "published"])
def test_ik_matches_independent_shooting(parallel_ik: InverseSolver, reference: StewartGoughShooting,
                                         name: str) -> None:
    position, rotation = TARGETS[name]
    lengths, base_forces = reference.solve(position, rotation)
    # the reduced-space method meets the 1e-9 m tolerance this comparison needs; the NLP method stops
    # at Ipopt's tolerance (about 2e-9 m here) and is compared with it in test_optimisation.py
    result = parallel_ik.solve(IKTarget(position, rotation), method="reduced_space")
    assert result.reached and result.success, result.message
    assert np.abs(result.rod_lengths - lengths).max() < LENGTH_TOLERANCE
    forces = np.column_stack([rod.base_force for rod in result.statics.actuation_rods])
    assert np.abs(forces - base_forces).max() < FORCE_TOLERANCE
