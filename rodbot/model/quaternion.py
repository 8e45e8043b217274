"""Unit quaternions (w, x, y, z): the one place for their algebra and their rotation matrices.

The symbolic functions take CasADi expressions (the rod equations and the NLP);
:func:`rotations` and :func:`matrix_to_quaternion` are their numeric
counterparts for results and initial guesses.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def quaternion_product(a: ca.SX, b: ca.SX) -> ca.SX:
    """Hamilton product a * b of quaternions (w, x, y, z)."""
    aw, av = a[0], a[1:4]
    bw, bv = b[0], b[1:4]
    return ca.vertcat(aw * bw - ca.dot(av, bv), aw * bv + bw * av + ca.cross(av, bv))


def quaternion_conjugate(q: ca.SX) -> ca.SX:
    """Conjugate (inverse for unit q) of the quaternion q."""
    return ca.vertcat(q[0], -q[1:4])


def quaternion_to_matrix(q: ca.SX) -> ca.SX:
    """Rotation matrix of the unit quaternion q, shape (3, 3)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quaternion_axis(q: ca.SX, axis: int) -> ca.SX:
    """Column `axis` of the rotation matrix of q (a body axis in the world frame)."""
    return quaternion_to_matrix(q)[:, axis]


def twist_quaternion(angle: ca.SX) -> ca.SX:
    """Quaternion of a rotation by `angle` [rad] about the body z axis."""
    return ca.vertcat(ca.cos(angle / 2), 0, 0, ca.sin(angle / 2))


def rotations(quaternions: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions (normalised first), (4, n) -> (3, 3, n); (4,) -> (3, 3, 1)."""
    q = np.asarray(quaternions, dtype=float).reshape(4, -1)
    w, x, y, z = q / np.linalg.norm(q, axis=0)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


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
