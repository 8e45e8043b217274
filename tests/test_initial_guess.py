"""The constant-curvature guess, evaluated for all its points at once, against the kinematics of an arc.

The shape's poses must satisfy the Cosserat kinematics of an inextensible, unshearable backbone,
dp/ds = R e3 and dR/ds = R [u]x with the shape's own curvature u (checked by central differences
across both modules), the quaternions must give back the rotations they came from on every branch
of Shepperd's method, and the guess must place every rod at its holes: the rods' matching equations
at the disks nearly hold at the guess (to the collocation's extrapolation error), which any row
written to the wrong unknown would break.
"""

from __future__ import annotations

import numpy as np
import pytest

from rodbot.formulation.initial_guess import constant_curvature_guess
from rodbot.model.constant_curvature import ConstantCurvatureShape, rod_lengths_to_configuration
from rodbot.model.quaternion import matrices_to_quaternions, matrix_to_quaternion, rotations
from tests.factories import configured, paper_problem, paper_solver


def _skew(u: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])


@pytest.mark.parametrize("configuration", [[[0.5, np.pi], [0.5, np.pi]], [[1.1, 0.3], [-0.7, 2.0]],
                                           [[0.0, 0.0], [0.9, -1.2]]])
def test_arc_poses_follow_the_kinematics_of_a_bent_backbone(configuration) -> None:
    robot = paper_problem(4).robot
    shape = ConstantCurvatureShape(robot, np.array(configuration))
    h = 1e-6
    s = np.linspace(0.013, 0.47, 23)  # both modules (0.24 m each), away from their joint
    positions, rotations_ = shape.poses(s)
    ahead, rotations_ahead = shape.poses(s + h)
    back, rotations_back = shape.poses(s - h)
    tangent = (ahead - back) / (2 * h)
    np.testing.assert_allclose(tangent, rotations_[:, 2, :], atol=1e-8)  # dp/ds = R e3
    curvatures = shape.curvatures(s)
    for n in range(s.size):
        derivative = (rotations_ahead[:, :, n] - rotations_back[:, :, n]) / (2 * h)
        np.testing.assert_allclose(derivative, rotations_[:, :, n] @ _skew(curvatures[:, n]), atol=1e-7)
        np.testing.assert_allclose(rotations_[:, :, n].T @ rotations_[:, :, n], np.eye(3), atol=1e-14)
    # the scalar forms are the vector forms at one point, and the base starts at the origin, along z
    position, rotation = shape.pose(float(s[4]))
    np.testing.assert_array_equal(position, positions[:, 4])
    np.testing.assert_array_equal(rotation, rotations_[:, :, 4])
    start, start_rotation = shape.pose(0.0)
    np.testing.assert_allclose(start, 0.0, atol=1e-16)
    np.testing.assert_allclose(start_rotation, np.eye(3), atol=1e-16)


def test_quaternions_of_rotations_on_every_branch() -> None:
    generator = np.random.default_rng(3)
    # random quaternions (the trace branch, mostly), and turns near pi about x, y and z (the three others)
    quaternions = list(generator.normal(size=(40, 4)))
    for axis in range(3):
        for angle in (np.pi - 1e-3, np.pi, 2.5):
            q = np.zeros(4)
            q[0], q[1 + axis] = np.cos(angle / 2), np.sin(angle / 2)
            quaternions.append(q + 1e-3 * generator.normal(size=4))
    q = np.array(quaternions).T
    q /= np.linalg.norm(q, axis=0)
    q *= np.where(q[0] >= 0, 1.0, -1.0)  # the sign the conversion chooses
    matrices = rotations(q)
    recovered = matrices_to_quaternions(matrices)
    np.testing.assert_allclose(recovered, q, atol=1e-12)
    np.testing.assert_allclose(rotations(recovered), matrices, atol=1e-12)
    # the one-matrix version: every branch of Shepperd's method (the trace, and each axis near a half turn)
    # gives the batch's numbers to the last bit
    for n in range(matrices.shape[2]):
        np.testing.assert_array_equal(matrix_to_quaternion(matrices[:, :, n]), recovered[:, n])


@pytest.mark.parametrize("quadruple", [[np.pi / 6, np.pi, np.pi / 6, np.pi], [0.8, 0.4, 0.5, -2.0]])
def test_the_guess_puts_every_rod_at_its_holes(quadruple) -> None:
    solver = paper_solver(4)
    problem = configured(paper_problem(4), quadruple)
    nlp = solver.nlp
    x = constant_curvature_guess(nlp, problem.rod_lengths)
    g = solver._newton.residual(x, solver.parameter_values(problem))
    # matching of every rod's collocated end state to its hole, and the disks' unit quaternions
    matching = nlp.equation_rows("position", "orientation", "unit_quaternion", "continuity")
    assert np.abs(g[matching]).max() < 1e-6
    # against that, the equilibria do not hold at a guess with zero internal forces
    assert np.abs(g[nlp.equation_rows("force_balance")]).max() > 1e-3
    # the configuration of the guess is the one of the rod lengths
    np.testing.assert_allclose(rod_lengths_to_configuration(problem.robot, problem.rod_lengths)[:, 0],
                               np.abs(np.array(quadruple)[[0, 2]]), rtol=1e-9)
