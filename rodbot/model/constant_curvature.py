"""Constant-curvature arc shapes: the initial guess of a cold solve.

A module w bent by angle beta_w in the plane at angle phi_w is a circular arc
(the paper's Fig. 2 preprocessing); the mapping between configurations and rod
lengths is :mod:`rodbot.description.configuration`.
"""

from __future__ import annotations

import numpy as np

from rodbot.description.robot import Robot
# re-exported: the configuration <-> rod-length mapping is part of constant-curvature kinematics
from rodbot.description.configuration import configuration_to_rod_lengths, rod_lengths_to_configuration

__all__ = ["ConstantCurvatureShape", "configuration_to_rod_lengths", "rod_lengths_to_configuration"]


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
            position, rotation = self._local_poses(w, np.array([module.length]))
            self._base_poses.append((position[:, 0], rotation[:, :, 0]))

    def _local_poses(self, w: int, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Poses at arc lengths `sigma` [m], shape (n,), from the base of module `w`: (3, n) and (3, 3, n)."""
        base_p, base_r = self._base_poses[w]
        beta, phi = self.configuration[w]
        kappa = beta / self.robot.modules[w].length
        theta = kappa * sigma
        if abs(kappa) < 1e-12:
            radial, axial = np.zeros_like(sigma), sigma
        else:
            radial, axial = (1.0 - np.cos(theta)) / kappa, np.sin(theta) / kappa
        local_p = np.stack([radial * np.cos(phi), radial * np.sin(phi), axial])
        # Rz(phi) Ry(theta) Rz(-phi), entry by entry
        c, s, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
        local_r = np.array([
            [cp * cp * c + sp * sp, cp * sp * (c - 1.0), cp * s],
            [cp * sp * (c - 1.0), sp * sp * c + cp * cp, sp * s],
            [-cp * s, -sp * s, c],
        ])
        return base_p[:, None] + base_r @ local_p, np.einsum("ij,jkn->ikn", base_r, local_r)

    def _modules_at(self, s: np.ndarray) -> np.ndarray:
        """The module of every arc length `s` [m], shape (n,)."""
        modules = np.searchsorted(self._module_start, s, side="right") - 1
        return np.clip(modules, 0, len(self.robot.modules) - 1)

    def poses(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m], shape (3, n), and rotations, shape (3, 3, n), at backbone arc lengths `s` [m], shape (n,)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        modules = self._modules_at(s)
        positions, rotations = np.empty((3, s.size)), np.empty((3, 3, s.size))
        for w in np.unique(modules):
            here = modules == w
            positions[:, here], rotations[:, :, here] = self._local_poses(int(w), s[here] - self._module_start[w])
        return positions, rotations

    def curvatures(self, s: np.ndarray) -> np.ndarray:
        """Curvature vectors u in the body frame at arc lengths `s` [m], shape (n,) -> (3, n) [1/m]."""
        s = np.asarray(s, dtype=float).reshape(-1)
        modules = self._modules_at(s)
        beta, phi = self.configuration[modules].T
        kappa = beta / np.array([m.length for m in self.robot.modules])[modules]
        return kappa * np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)])

    def pose(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position [m], shape (3,), and rotation, shape (3, 3), at backbone arc length `s` [m]."""
        positions, rotations = self.poses(np.array([s]))
        return positions[:, 0], rotations[:, :, 0]

    def curvature(self, s: float) -> np.ndarray:
        """Curvature vector u in the body frame at arc length `s` [1/m], shape (3,)."""
        return self.curvatures(np.array([s]))[:, 0]
