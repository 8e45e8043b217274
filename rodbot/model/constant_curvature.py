"""Constant-curvature kinematics: configuration <-> rod lengths, and arc shapes.

A module w bent by angle beta_w in the plane at angle phi_w is a circular arc
(the paper's Fig. 2 preprocessing). A rod at hole angle psi and radius r that
crosses module v is then shorter there by ``r beta_v cos(psi - phi_v)``.
This serves two uses: mapping a configuration to rod lengths, and the initial
guess of a cold solve.
"""

from __future__ import annotations

import numpy as np

from rodbot.description.errors import ProblemError
from rodbot.description.robot import Robot


def _rod_hole_polar(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Radius [m] and angle [rad] of every actuation rod's hole (mean of base and end)."""
    radii, angles = [], []
    for module in robot.modules:
        holes = 0.5 * (module.rods.holes_base + module.rods.holes_end)
        radii += list(np.hypot(holes[0], holes[1]))
        angles += list(np.arctan2(holes[1], holes[0]))
    return np.array(radii), np.array(angles)


def _length_change_matrix(robot: Robot) -> np.ndarray:
    """A with  delta_L = A @ [beta_v cos phi_v, beta_v sin phi_v]_v,  shape (rod_count, 2 W)."""
    radii, angles = _rod_hole_polar(robot)
    modules = robot.rod_modules()
    a = np.zeros((robot.rod_count, 2 * len(robot.modules)))
    for i, (radius, angle, w) in enumerate(zip(radii, angles, modules)):
        for v in range(w + 1):
            a[i, 2 * v] = -radius * np.cos(angle)
            a[i, 2 * v + 1] = -radius * np.sin(angle)
    return a


def configuration_to_rod_lengths(robot: Robot, configuration: np.ndarray) -> np.ndarray:
    """Rod lengths of a constant-curvature configuration.

    Parameters
    ----------
    robot : Robot
        The robot.
    configuration : numpy.ndarray
        ``[[beta_1, phi_1], [beta_2, phi_2], ...]``: bending angle and
        bending-plane angle of every module [rad], shape (W, 2).

    Returns
    -------
    numpy.ndarray
        Rod lengths from base hole to end disk, shape (rod_count,) [m].
    """
    configuration = np.asarray(configuration, dtype=float)
    if configuration.shape != (len(robot.modules), 2):
        raise ProblemError("actuation.configuration",
                           f"needs one [beta, phi] pair per module ({len(robot.modules)}), "
                           f"got shape {configuration.shape}")
    beta, phi = configuration[:, 0], configuration[:, 1]
    planar = np.column_stack([beta * np.cos(phi), beta * np.sin(phi)]).ravel()
    return robot.reference_rod_lengths() + _length_change_matrix(robot) @ planar


def rod_lengths_to_configuration(robot: Robot, rod_lengths: np.ndarray) -> np.ndarray:
    """Least-squares constant-curvature configuration of rod lengths, shape (W, 2) [rad].

    With three or more rods per module at distinct angles the fit is exact for
    lengths made by :func:`configuration_to_rod_lengths`.
    """
    change = np.asarray(rod_lengths, dtype=float) - robot.reference_rod_lengths()
    planar, *_ = np.linalg.lstsq(_length_change_matrix(robot), change, rcond=None)
    planar = planar.reshape(-1, 2)
    beta = np.hypot(planar[:, 0], planar[:, 1])
    phi = np.arctan2(planar[:, 1], planar[:, 0])
    return np.column_stack([beta, phi])


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


class ConstantCurvatureShape:
    """The backbone of a constant-curvature configuration.

    Parameters
    ----------
    robot : Robot
        The robot.
    configuration : numpy.ndarray
        ``[[beta_w, phi_w], ...]`` [rad], shape (W, 2).
    """

    def __init__(self, robot: Robot, configuration: np.ndarray) -> None:
        self.robot = robot
        self.configuration = np.asarray(configuration, dtype=float)
        self._module_start = np.concatenate([[0.0], np.cumsum([m.length for m in robot.modules])])
        self._base_poses = [(np.zeros(3), np.eye(3))]
        for w, module in enumerate(robot.modules):
            self._base_poses.append(self._local_pose(w, module.length))

    def _local_pose(self, w: int, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        base_p, base_r = self._base_poses[w]
        beta, phi = self.configuration[w]
        kappa = beta / self.robot.modules[w].length
        theta = kappa * sigma
        if abs(kappa) < 1e-12:
            radial, axial = 0.0, sigma
        else:
            radial, axial = (1.0 - np.cos(theta)) / kappa, np.sin(theta) / kappa
        local_p = np.array([radial * np.cos(phi), radial * np.sin(phi), axial])
        local_r = _rotation_z(phi) @ _rotation_y(theta) @ _rotation_z(-phi)
        return base_p + base_r @ local_p, base_r @ local_r

    def _module_at(self, s: float) -> int:
        return int(np.clip(np.searchsorted(self._module_start, s, side="right") - 1, 0, len(self.robot.modules) - 1))

    def pose(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position [m], shape (3,), and rotation, shape (3, 3), at backbone arc length `s` [m]."""
        w = self._module_at(s)
        return self._local_pose(w, s - self._module_start[w])

    def curvature(self, s: float) -> np.ndarray:
        """Curvature vector u in the body frame at arc length `s` [1/m], shape (3,)."""
        w = self._module_at(s)
        beta, phi = self.configuration[w]
        kappa = beta / self.robot.modules[w].length
        return kappa * np.array([-np.sin(phi), np.cos(phi), 0.0])


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0, shape (4,)."""
    r = np.asarray(rotation, dtype=float)
    trace = np.trace(r)
    # Shepperd's method: branch on the largest diagonal term for accuracy
    if trace > max(r[0, 0], r[1, 1], r[2, 2]):
        w = 0.5 * np.sqrt(1.0 + trace)
        q = np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        v = np.zeros(3)
        v[i] = 0.5 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        w = (r[k, j] - r[j, k]) / (4 * v[i])
        v[j] = (r[j, i] + r[i, j]) / (4 * v[i])
        v[k] = (r[k, i] + r[i, k]) / (4 * v[i])
        q = np.concatenate([[w], v])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q
