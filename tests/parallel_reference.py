"""An independent test oracle: the continuum Stewart-Gough robot by shooting.

The model is the one of J. Till's "Inverse Kinematics of a Continuum
Stewart-Gough Robot" (ContinuumRobotExamples, chapter 01_Statics/02; after
Bryson & Rucker, "Toward Parallel Continuum Manipulators", ICRA 2014), written
here from its equations, sharing nothing with rodbot's collocation:

- six Cosserat rods (shear and extension, K_se = diag(GA, GA, EA),
  K_bt = diag(EI, EI, GJ)), each leaving its base hole along +z with the base
  frame's orientation and no axial moment (m_z(0) = 0: the rod may turn about
  its axis in the base), loaded by its own weight rho A g;
- the unknowns per rod are its base force n(0) (3), its base bending moment
  (m_x, m_y)(0) (2) and its length L (1): 36 in all;
- the residuals per rod are the position of its end minus its attachment point
  p_E + R_E r_i (3) and the x, y components of its end tangent in the platform
  frame (2, the rod meets the platform perpendicularly; its twist there is
  free); then the platform's force and moment balance (6) about p_E, with the
  platform weight at p_E.

Each rod is integrated with classical fixed-step Runge-Kutta (RK4) on
(p, R, n, m), all rods at once, and the 36 equations are solved by Newton's
method (least-squares steps) with a Jacobian from central differences (each unknown moves one rod
only). The integration error falls at fourth order: with the default 200
steps per rod the rod lengths are within 2e-11 m of those with 800 steps
(5e-9 m with 50 steps, 3e-10 m with 100), far below the tolerance the tests use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class StewartGoughRobot:
    """Parameters of the continuum Stewart-Gough robot (SI units).

    Attributes
    ----------
    youngs_modulus, shear_modulus : float
        [Pa]
    rod_radius : float
        [m]
    density : float
        [kg/m^3]
    gravity : float
        Gravitational acceleration along -z [m/s^2].
    platform_mass : float
        [kg], its weight acts at the platform centre.
    pattern_radius : float
        Radius of the hole circles in the base and the platform [m].
    major_angle : float
        Major angle of the hole pattern [rad]; the minor angle is 2 pi / 3 minus it.
    """

    youngs_modulus: float = 200e9
    shear_modulus: float = 80e9
    rod_radius: float = 1e-3
    density: float = 8000.0
    gravity: float = 9.81
    platform_mass: float = 0.1
    pattern_radius: float = 0.087
    major_angle: float = np.deg2rad(100.0)

    def holes(self) -> tuple[np.ndarray, np.ndarray]:
        """Base holes (base frame) and platform attachment points (platform frame), each shape (3, 6) [m].

        Rods come in three pairs, 120 degrees apart; in the base the two rods of a
        pair are the minor angle apart, in the platform the major angle apart:
        rod 2k + j (j = 0, 1) at 120 k -+ minor / 2 in the base and 120 k -+ major / 2
        in the platform.
        """
        minor = 2.0 * np.pi / 3.0 - self.major_angle
        centres = np.repeat(2.0 * np.pi / 3.0 * np.arange(3), 2)
        signs = np.tile([-1.0, 1.0], 3)

        def circle(angles: np.ndarray) -> np.ndarray:
            return self.pattern_radius * np.vstack([np.cos(angles), np.sin(angles), np.zeros(6)])

        return circle(centres + signs * minor / 2.0), circle(centres + signs * self.major_angle / 2.0)


def _hat(v: np.ndarray) -> np.ndarray:
    """Skew matrices of vectors `v`, shape (k, 3) -> (k, 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


class StewartGoughShooting:
    """Shooting solution of the continuum Stewart-Gough robot's inverse kinematics.

    Parameters
    ----------
    robot : StewartGoughRobot
    steps : int
        RK4 steps per rod.
    """

    def __init__(self, robot: StewartGoughRobot, steps: int = 200) -> None:
        self.robot = robot
        self.steps = steps
        area = np.pi * robot.rod_radius ** 2
        inertia = np.pi * robot.rod_radius ** 4 / 4.0
        self.compliance_se = 1.0 / np.array([robot.shear_modulus * area, robot.shear_modulus * area,
                                             robot.youngs_modulus * area])
        self.compliance_bt = 1.0 / np.array([robot.youngs_modulus * inertia, robot.youngs_modulus * inertia,
                                             robot.shear_modulus * 2.0 * inertia])
        self.gravity = np.array([0.0, 0.0, -robot.gravity])
        self.weight_per_length = robot.density * area * self.gravity
        self.base_holes, self.platform_holes = robot.holes()

    def _rates(self, p: np.ndarray, R: np.ndarray, n: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, ...]:
        """d/ds of (p, R, n, m) for k rods: shapes (k, 3), (k, 3, 3), (k, 3), (k, 3)."""
        v = self.compliance_se * np.einsum("kji,kj->ki", R, n) + E3
        u = self.compliance_bt * np.einsum("kji,kj->ki", R, m)
        p_s = np.einsum("kij,kj->ki", R, v)
        return p_s, R @ _hat(u), np.broadcast_to(-self.weight_per_length, n.shape), -np.cross(p_s, n)

    def integrate(self, base: np.ndarray, n0: np.ndarray, m0: np.ndarray,
                  lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """End states of k rods from their base states (R(0) = I).

        Parameters
        ----------
        base, n0, m0 : numpy.ndarray
            Base positions, forces and moments, shape (k, 3) [m, N, N m].
        lengths : numpy.ndarray
            Rod lengths, shape (k,) [m].

        Returns
        -------
        tuple of numpy.ndarray
            p(L) (k, 3), R(L) (k, 3, 3), n(L) (k, 3), m(L) (k, 3).
        """
        state = [base.astype(float), np.broadcast_to(np.eye(3), (len(lengths), 3, 3)).copy(), n0.astype(float),
                 m0.astype(float)]
        h = lengths / self.steps
        scale = [h[:, None], h[:, None, None], h[:, None], h[:, None]]
        for _ in range(self.steps):
            k1 = self._rates(*state)
            k2 = self._rates(*[y + 0.5 * c * k for y, c, k in zip(state, scale, k1)])
            k3 = self._rates(*[y + 0.5 * c * k for y, c, k in zip(state, scale, k2)])
            k4 = self._rates(*[y + c * k for y, c, k in zip(state, scale, k3)])
            state = [y + c / 6.0 * (a + 2.0 * b + 2.0 * d + e)
                     for y, c, a, b, d, e in zip(state, scale, k1, k2, k3, k4)]
        return tuple(state)

    def _rod_residuals(self, unknowns: np.ndarray, rods: np.ndarray, position: np.ndarray,
                       rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geometric residuals (k, 5) and the platform's force (k, 3) and moment (k, 3) from k rods.

        `unknowns` has shape (k, 6): n0 (3), m0_x, m0_y, L; `rods` (k,) says which rod each row is.
        """
        m0 = np.column_stack([unknowns[:, 3:5], np.zeros(len(rods))])
        p, R, n, m = self.integrate(self.base_holes.T[rods], unknowns[:, :3], m0, unknowns[:, 5])
        arm = (rotation @ self.platform_holes[:, rods]).T
        tangent = np.einsum("ji,kj->ki", rotation, R[:, :, 2])
        geometric = np.column_stack([p - position - arm, tangent[:, :2]])
        return geometric, -n, -(m + np.cross(arm, n))

    def residual(self, unknowns: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """The 36 shooting residuals of `unknowns` (rod-major: n0, m0_x, m0_y, L per rod)."""
        geometric, force, moment = self._rod_residuals(unknowns.reshape(6, 6), np.arange(6), position, rotation)
        weight = self.robot.platform_mass * self.gravity
        return np.concatenate([geometric.ravel(), weight + force.sum(axis=0), moment.sum(axis=0)])

    def _jacobian(self, unknowns: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Central-difference Jacobian of :meth:`residual`, every rod's 6 columns in one batch."""
        steps = np.array([1e-4, 1e-4, 1e-4, 1e-6, 1e-6, 1e-7])
        base = unknowns.reshape(6, 6)
        rods = np.repeat(np.arange(6), 12)
        trial = np.repeat(base, 12, axis=0)
        column = np.tile(np.repeat(np.arange(6), 2), 6)
        sign = np.tile([1.0, -1.0], 36)
        trial[np.arange(72), column] += sign * steps[column]
        geometric, force, moment = self._rod_residuals(trial, rods, position, rotation)
        rows = np.column_stack([geometric, force, moment]).reshape(36, 2, 11)
        derivative = (rows[:, 0] - rows[:, 1]) / (2.0 * steps[np.tile(np.arange(6), 6)])[:, None]
        jacobian = np.zeros((36, 36))
        for rod in range(6):
            block = derivative[6 * rod:6 * rod + 6].T  # (11, 6)
            cols = slice(6 * rod, 6 * rod + 6)
            jacobian[5 * rod:5 * rod + 5, cols] = block[:5]
            jacobian[30:36, cols] = block[5:]
        return jacobian

    def solve(self, position: np.ndarray, rotation: np.ndarray, initial_length: float | None = None,
              tolerance: float = 1e-11, max_iterations: int = 40) -> tuple[np.ndarray, np.ndarray]:
        """Rod lengths and base forces placing the platform centre at `position` with orientation `rotation`.

        Returns
        -------
        lengths : numpy.ndarray
            Shape (6,) [m].
        base_forces : numpy.ndarray
            Internal force n(0) of each rod at its base, world frame, shape (3, 6) [N].

        Starts from straight rods of length `initial_length` (default: the
        platform height) without loads, like the published example; raises
        RuntimeError if Newton's method does not converge (this is a test oracle).
        """
        position = np.asarray(position, dtype=float)
        unknowns = np.zeros((6, 6))
        unknowns[:, 5] = position[2] if initial_length is None else initial_length
        unknowns = unknowns.ravel()
        residual = self.residual(unknowns, position, rotation)
        for _ in range(max_iterations):
            if np.abs(residual).max() < tolerance:
                rods = unknowns.reshape(6, 6)
                return rods[:, 5].copy(), rods[:, :3].T.copy()
            # least squares: at the straight start the axial forces are indeterminate to first order
            step = np.linalg.lstsq(self._jacobian(unknowns, position, rotation), residual, rcond=1e-10)[0]
            fraction = 1.0
            while True:
                trial = unknowns - fraction * step
                trial_residual = self.residual(trial, position, rotation)
                if np.linalg.norm(trial_residual) < np.linalg.norm(residual) or fraction < 1e-3:
                    break
                fraction /= 2.0
            unknowns, residual = trial, trial_residual
        raise RuntimeError(f"shooting did not converge: max residual {np.abs(residual).max():.2e}")
