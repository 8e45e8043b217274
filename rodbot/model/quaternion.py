"""Unit quaternions (w, x, y, z): the one place for their algebra and their rotation matrices.

The symbolic functions take CasADi expressions (the rod equations and the NLP);
:func:`rotations` and :func:`matrix_to_quaternion` are their numeric
counterparts for results and initial guesses.
"""

from __future__ import annotations

import math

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
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0, shape (4,).

    :func:`matrices_to_quaternions` of one matrix, written for one (a tenth of its time; the same
    operations in the same order, so the same numbers to the last bit).
    """
    t = np.asarray(rotation, dtype=float).tolist()
    diagonal = (t[0][0], t[1][1], t[2][2])
    if diagonal[0] + diagonal[1] + diagonal[2] > max(diagonal):
        w = 0.5 * math.sqrt(1.0 + t[0][0] + t[1][1] + t[2][2])
        q = [w, (t[2][1] - t[1][2]) / (4 * w), (t[0][2] - t[2][0]) / (4 * w), (t[1][0] - t[0][1]) / (4 * w)]
    else:
        i = diagonal.index(max(diagonal))
        j, k = (i + 1) % 3, (i + 2) % 3
        v = 0.5 * math.sqrt(1.0 + t[i][i] - t[j][j] - t[k][k])
        q = [(t[k][j] - t[j][k]) / (4 * v), 0.0, 0.0, 0.0]
        q[1 + i] = v
        q[1 + j] = (t[j][i] + t[i][j]) / (4 * v)
        q[1 + k] = (t[k][i] + t[i][k]) / (4 * v)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    out = np.array(q) / norm
    return out if out[0] >= 0 else -out


def matrices_to_quaternions(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z), w >= 0, of rotation matrices, (3, 3, n) -> (4, n)."""
    r = np.asarray(rotations, dtype=float)
    diagonal = np.stack([r[0, 0], r[1, 1], r[2, 2]])
    trace = diagonal.sum(axis=0)
    q = np.empty((4, r.shape[2]))
    # Shepperd's method: branch on the largest of the trace and the diagonal terms for accuracy
    by_trace = trace > diagonal.max(axis=0)
    t = r[:, :, by_trace]
    w = 0.5 * np.sqrt(1.0 + t[0, 0] + t[1, 1] + t[2, 2])
    q[:, by_trace] = [w, (t[2, 1] - t[1, 2]) / (4 * w), (t[0, 2] - t[2, 0]) / (4 * w), (t[1, 0] - t[0, 1]) / (4 * w)]
    largest = np.argmax(diagonal, axis=0)
    for i in range(3):
        here = ~by_trace & (largest == i)
        j, k = (i + 1) % 3, (i + 2) % 3
        t = r[:, :, here]
        v = 0.5 * np.sqrt(1.0 + t[i, i] - t[j, j] - t[k, k])
        q[0, here] = (t[k, j] - t[j, k]) / (4 * v)
        q[1 + i, here] = v
        q[1 + j, here] = (t[j, i] + t[i, j]) / (4 * v)
        q[1 + k, here] = (t[k, i] + t[i, k]) / (4 * v)
    q /= np.linalg.norm(q, axis=0)
    return np.where(q[0] >= 0, q, -q)
