"""Module configurations and the rod lengths that realise them (constant-curvature kinematics).

A module w bent by angle beta_w in the plane at angle phi_w is a circular arc
(the paper's Fig. 2 preprocessing). A rod at hole angle psi and radius r that
crosses module v is then shorter there by ``r beta_v cos(psi - phi_v)``.
Problem files give actuation either as rod lengths or as configurations;
this maps between the two. It is pure geometry of the description (no rod
physics), so the problem-file reader can use it.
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


def length_change_matrix(robot: Robot) -> np.ndarray:
    """A with  delta_L = A @ [beta_v cos phi_v, beta_v sin phi_v]_v [m/rad],  shape (rod_count, 2 W)."""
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
    return robot.reference_rod_lengths() + length_change_matrix(robot) @ planar


def rod_lengths_to_configuration(robot: Robot, rod_lengths: np.ndarray) -> np.ndarray:
    """Least-squares constant-curvature configuration of rod lengths, shape (W, 2) [rad].

    With three or more rods per module at distinct angles the fit is exact for
    lengths made by :func:`configuration_to_rod_lengths`.
    """
    change = np.asarray(rod_lengths, dtype=float) - robot.reference_rod_lengths()
    planar, *_ = np.linalg.lstsq(length_change_matrix(robot), change, rcond=None)
    planar = planar.reshape(-1, 2)
    beta = np.hypot(planar[:, 0], planar[:, 1])
    phi = np.arctan2(planar[:, 1], planar[:, 0])
    return np.column_stack([beta, phi])


def _arc_factors(beta: float) -> tuple[float, float]:
    """(1 - cos beta) / beta and sin beta / beta, smooth through beta = 0."""
    if abs(beta) < 1e-4:
        return beta / 2 - beta**3 / 24, 1 - beta**2 / 6
    return (1 - np.cos(beta)) / beta, np.sin(beta) / beta


def constant_curvature_tip(robot: Robot, planar: np.ndarray) -> np.ndarray:
    """Tip position of the unloaded constant-curvature robot (pure kinematics) [m], shape (3,).

    Each module w is a circular arc of its length, bent by ``beta_w`` towards the
    direction ``phi_w`` of its base frame (the convention of :func:`configuration_to_rod_lengths`:
    the rods on that side are the shorter ones), the next module continuing from its end.

    Parameters
    ----------
    robot : Robot
    planar : numpy.ndarray
        ``[beta_w cos phi_w, beta_w sin phi_w]`` per module [rad], shape (2 W,).
    """
    planar = np.asarray(planar, dtype=float).reshape(-1, 2)
    position, frame = np.zeros(3), np.eye(3)
    for module, (kx, ky) in zip(robot.modules, planar):
        beta = float(np.hypot(kx, ky))
        c, s = (kx / beta, ky / beta) if beta > 0 else (1.0, 0.0)
        bend, rise = _arc_factors(beta)
        position = position + frame @ (module.length * np.array([bend * c, bend * s, rise]))
        cb, sb = np.cos(beta), np.sin(beta)
        # rotation by beta about the axis (-sin phi, cos phi, 0) of the module's base frame
        turn = np.array([[cb + s * s * (1 - cb), -c * s * (1 - cb), c * sb],
                         [-c * s * (1 - cb), cb + c * c * (1 - cb), s * sb],
                         [-c * sb, -s * sb, cb]])
        frame = frame @ turn
    return position


def closest_constant_curvature(robot: Robot, target: np.ndarray, length_lower: np.ndarray,
                               length_upper: np.ndarray) -> tuple[np.ndarray, float]:
    """The constant-curvature configuration whose tip comes closest to `target`, within rod length bounds.

    Pure kinematics (no statics), solved by SLSQP from a few starts in the target's
    bending plane; the rod lengths ``L_ref + A planar`` (:func:`length_change_matrix`)
    must lie within the bounds (linear rows).

    Parameters
    ----------
    robot : Robot
    target : numpy.ndarray
        Tip position [m], shape (3,).
    length_lower, length_upper : numpy.ndarray
        Rod length bounds [m], shape (rod_count,).

    Returns
    -------
    planar : numpy.ndarray
        ``[beta_w cos phi_w, beta_w sin phi_w]`` per module [rad], shape (2 W,).
    distance : float
        Its tip's distance from the target [m].
    """
    from scipy.optimize import minimize  # here: the problem-file reader imports this module

    target = np.asarray(target, dtype=float)
    a = length_change_matrix(robot)
    reference = robot.reference_rod_lengths()
    count = 2 * len(robot.modules)
    scale = robot.length

    def objective(k: np.ndarray) -> float:
        return 0.5 * float(np.sum((constant_curvature_tip(robot, k) - target) ** 2)) / scale**2

    rows = np.vstack([a, -a])
    room = np.concatenate([length_upper - reference, reference - length_lower])
    constraints = {"type": "ineq", "fun": lambda k: room - rows @ k, "jac": lambda k: -rows}
    phi = float(np.arctan2(target[1], target[0]))
    tilt = float(np.arctan2(np.hypot(target[0], target[1]), target[2]))
    guesses = [np.tile([b * np.cos(phi), b * np.sin(phi)], len(robot.modules))
               for b in (tilt / len(robot.modules), 0.5 * tilt / len(robot.modules), np.pi / 4)]
    best, value = np.zeros(count), np.inf
    for guess in guesses:
        guess = np.asarray(guess, dtype=float)
        solution = minimize(objective, guess, method="SLSQP", constraints=[constraints],
                            options={"ftol": 1e-14, "maxiter": 200})
        k = solution.x if np.all(rows @ solution.x <= room + 1e-12) else guess
        if objective(k) < value:
            best, value = np.array(k, dtype=float), objective(k)
    return best, float(np.linalg.norm(constant_curvature_tip(robot, best) - target))

