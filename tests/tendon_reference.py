"""An independent test oracle: tendon-driven robots by shooting, in the two published models.

Written here from the papers' equations, sharing nothing with rodbot's collocation:

- the *subsegment* (per-disk) model of Rao, Peyron, Lilge and Burgner-Kahrs,
  "How to model tendon-driven continuum robots and benchmark modelling
  performance" (Frontiers in Robotics and AI, 2021): between two consecutive
  disks the backbone is an unloaded Cosserat rod; each disk is a massless,
  infinitely thin frame of the backbone, pulled by every tendon at its hole
  with the unit vectors toward the neighbouring holes (straight tendon
  segments), and a tendon ends at its end disk with a pull along its last
  segment. The benchmark suite's implementation of that paper removes, at a
  disk a tendon passes (not at its end disk), the component of the tendon's
  pull along the disk normal ("no friction"); ``disk_plane=True`` does that.
- the *continuous* model of Rucker and Webster, "Statics and dynamics of
  continuum robots with general tendon routing and external loading" (IEEE
  T-RO 2011), for straight routing (constant body-frame offsets r_i): the
  strains (v, u) obey the 6 x 6 linear system of that paper,

      [K_se + A, G; G^T, K_bt + H] [v'; u'] = [d; c],

  with A_i = -T_i hat(q_i)^2 / |q_i|^3, q_i = u x r_i + v, G_i = -A_i hat(r_i),
  H_i = -hat(r_i) A_i hat(r_i), a_i = A_i (u x q_i), b_i = r_i x a_i,
  d = -u x K_se (v - e3) - R^T f - sum a_i, c = -u x K_bt u - v x K_se (v - e3) - sum b_i;
  where a tendon ends, the backbone takes the point force -T_i R q_i / |q_i| at
  the backbone and its moment (R r_i) x F.

Both use K_se = diag(GA, GA, EA), K_bt = diag(EI, EI, GJ), J = 2 I, the base at
the origin with the identity orientation, and tip loads in the world frame at
the tip's centre.

The subsegment model's unknowns are the backbone's internal force and moment
(world frame) at the start of every subsegment, 6 per disk; each subsegment is
integrated with classical fixed-step RK4 on (p, R, n, m) (n constant in the
world frame, m' = -p' x n), all finite-difference perturbations at once, and
the disk balances are solved by Newton's method from a load ramp. The
continuous model is shot from the base force and moment with scipy's DOP853 at
rtol 1e-12. With the default 40 RK4 steps per subsegment the two-segment
robot's tip moves by 5.7e-10 m from 20 steps: 40 steps are within about 4e-11 m (fourth order).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

E3 = np.array([0.0, 0.0, 1.0])


def hat(x: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of a 3-vector: hat(x) y = x x y."""
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


@dataclass(frozen=True)
class TendonRobot:
    """A tendon robot (SI units).

    ``segments`` are the segment lengths [m] and ``disks`` their disk counts
    (equally spaced, the last at the segment's end); tendon i runs at the body
    offset ``routing[:, i]`` [m] and ends at the end of segment ``ends[i]``
    (0-based); ``tensions`` [N]; ``gravity`` [m/s^2] acts on the backbone
    (density ``density``) only; ``tip_force``, ``tip_moment`` world frame.
    """

    segments: tuple[float, ...]
    disks: tuple[int, ...]
    youngs_modulus: float
    shear_modulus: float
    radius: float
    routing: np.ndarray
    ends: tuple[int, ...]
    tensions: np.ndarray
    density: float = 0.0
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def area(self) -> float:
        return np.pi * self.radius ** 2

    @property
    def kse(self) -> np.ndarray:
        g, e = self.shear_modulus * self.area, self.youngs_modulus * self.area
        return np.diag([g, g, e])

    @property
    def kbt(self) -> np.ndarray:
        i = np.pi * self.radius ** 4 / 4.0
        return np.diag([self.youngs_modulus * i, self.youngs_modulus * i, self.shear_modulus * 2.0 * i])


# ---------------------------------------------------------------- subsegment (per-disk) model
def _rod_rhs(y: np.ndarray, cse: np.ndarray, cbt: np.ndarray) -> np.ndarray:
    """d/ds of a batch of unloaded rod states y (batch, 24) = [p, R (row-major), n, m], world frame."""
    rot = y[:, 3:12].reshape(-1, 3, 3)
    n, m = y[:, 12:15], y[:, 15:18]
    v = E3 + np.einsum("bji,bj->bi", rot, n) * cse
    u = np.einsum("bji,bj->bi", rot, m) * cbt
    p_s = np.einsum("bij,bj->bi", rot, v)
    # R' = R hat(u)
    uh = np.zeros((len(y), 3, 3))
    uh[:, 0, 1], uh[:, 0, 2], uh[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
    uh[:, 1, 0], uh[:, 2, 0], uh[:, 2, 1] = u[:, 2], -u[:, 1], u[:, 0]
    r_s = rot @ uh
    out = np.zeros_like(y)
    out[:, :3], out[:, 3:12] = p_s, r_s.reshape(-1, 9)
    out[:, 15:18] = -np.cross(p_s, n)
    return out


def _integrate(y: np.ndarray, length: float, steps: int, cse: np.ndarray, cbt: np.ndarray) -> np.ndarray:
    h = length / steps
    for _ in range(steps):
        k1 = _rod_rhs(y, cse, cbt)
        k2 = _rod_rhs(y + 0.5 * h * k1, cse, cbt)
        k3 = _rod_rhs(y + 0.5 * h * k2, cse, cbt)
        k4 = _rod_rhs(y + h * k3, cse, cbt)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


class SubsegmentModel:
    """The per-disk model of a :class:`TendonRobot`, solved by multiple shooting."""

    def __init__(self, robot: TendonRobot, disk_plane: bool = False, steps: int = 40) -> None:
        self.robot, self.disk_plane, self.steps = robot, disk_plane, steps
        self.spacing = np.concatenate([[length / count] * count for length, count in zip(robot.segments,
                                                                                          robot.disks)])
        ends = np.cumsum(robot.disks)
        self.end_disk = np.array([ends[segment] for segment in robot.ends])  # global disk index, base = 0
        self.count = len(self.spacing)
        self.cse, self.cbt = 1.0 / np.diag(robot.kse), 1.0 / np.diag(robot.kbt)

    def poses(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Disk positions (batch, N+1, 3), rotations (batch, N+1, 3, 3) and the backbone's (n, m) before each disk.

        ``x`` (batch, 6 N): [n, m] at the start of every subsegment.
        """
        batch = len(x)
        positions = np.zeros((batch, self.count + 1, 3))
        rotations = np.zeros((batch, self.count + 1, 3, 3))
        rotations[:, 0] = np.eye(3)
        before = np.zeros((batch, self.count, 6))
        for j in range(self.count):
            y = np.concatenate([positions[:, j], rotations[:, j].reshape(batch, 9), x[:, 6 * j:6 * j + 6]], axis=1)
            y = _integrate(y, self.spacing[j], self.steps, self.cse, self.cbt)
            positions[:, j + 1], rotations[:, j + 1] = y[:, :3], y[:, 3:12].reshape(batch, 3, 3)
            before[:, j] = y[:, 12:18]
        return positions, rotations, before

    def residual(self, x: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Force and moment balance of every disk (batch, 6 N), at tensions and tip load times `scale`."""
        robot = self.robot
        positions, rotations, before = self.poses(x)
        holes = positions[:, :, None, :] + np.einsum("bdij,jt->bdti", rotations, robot.routing)
        out = np.zeros_like(x)
        for d in range(1, self.count + 1):
            after = x[:, 6 * d:6 * d + 6] if d < self.count else np.zeros((len(x), 6))
            force = after[:, :3] - before[:, d - 1, :3]
            moment = after[:, 3:] - before[:, d - 1, 3:]
            for i, tension in enumerate(robot.tensions * scale):
                if d > self.end_disk[i]:
                    continue
                back = holes[:, d - 1, i] - holes[:, d, i]
                pull = tension * back / np.linalg.norm(back, axis=1, keepdims=True)
                if d < self.end_disk[i]:
                    ahead = holes[:, d + 1, i] - holes[:, d, i]
                    pull = pull + tension * ahead / np.linalg.norm(ahead, axis=1, keepdims=True)
                    if self.disk_plane:
                        normal = rotations[:, d, :, 2]
                        pull = pull - np.sum(pull * normal, axis=1, keepdims=True) * normal
                force = force + pull
                moment = moment + np.cross(holes[:, d, i] - positions[:, d], pull)
            if d == self.count:
                force = force + robot.tip_force * scale
                moment = moment + robot.tip_moment * scale
            out[:, 6 * d - 6:6 * d - 3], out[:, 6 * d - 3:6 * d] = force, moment
        return out

    def solve(self, ramp: int = 8, tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (3) and rotation (3, 3); damped Newton, central-difference Jacobians, along a load ramp."""
        size = 6 * self.count
        weights = np.tile([1.0, 1.0, 1.0, 100.0, 100.0, 100.0], self.count)  # N and 10 mm N
        x = np.zeros(size)
        step = 1e-7
        for scale in np.linspace(1.0 / ramp, 1.0, ramp):
            x = _newton(lambda y: self.residual(y[None], scale)[0],
                        lambda y: self._jacobian(y, scale, step), x, weights, tolerance)
        positions, rotations, _ = self.poses(x[None])
        return positions[0, -1], rotations[0, -1]

    def _jacobian(self, x: np.ndarray, scale: float, step: float) -> np.ndarray:
        size = x.size
        f = self.residual(np.vstack([x + step * np.eye(size), x - step * np.eye(size)]), scale)
        return (f[:size] - f[size:]).T / (2 * step)


def _newton(residual, jacobian, x: np.ndarray, weights: np.ndarray, tolerance: float) -> np.ndarray:
    """Newton's method with step halving on the weighted residual norm; stops when the step is below `tolerance`."""
    f = residual(x)
    for _ in range(60):
        dx = np.linalg.solve(jacobian(x), -f)
        length = 1.0
        while True:
            trial = x + length * dx
            g = residual(trial)
            if np.all(np.isfinite(g)) and (np.linalg.norm(weights * g) < np.linalg.norm(weights * f)
                                           or length < 1e-3 or np.max(np.abs(dx)) < 1e3 * tolerance):
                break
            length /= 2
        x, f = trial, g
        if np.max(np.abs(length * dx)) < tolerance:
            return x
    raise RuntimeError("tendon reference: Newton did not converge")


# ---------------------------------------------------------------- continuous (Rucker-Webster) model
class ContinuousModel:
    """The Rucker-Webster model of a :class:`TendonRobot` with straight routing, by simple shooting.

    ``stiffness_per_tendon=True`` puts (1 + tendons) K_se in the top-left block
    instead of K_se + sum A_i, as the MATLAB version of Till's example does
    (its C++ version follows the paper); only to measure what that changes.
    """

    def __init__(self, robot: TendonRobot, stiffness_per_tendon: bool = False) -> None:
        self.robot = robot
        self.stiffness_per_tendon = stiffness_per_tendon
        self.kse, self.kbt = robot.kse, robot.kbt
        self.weight = robot.density * robot.area * robot.gravity
        self.scale = 1.0  # of the tensions and tip loads, along the solver's load ramp

    def _rhs(self, y: np.ndarray, carried: list[int]) -> np.ndarray:
        robot = self.robot
        rot, v, u = y[3:12].reshape(3, 3), y[12:15], y[15:18]
        big_a, big_g, big_h = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
        a, b = np.zeros(3), np.zeros(3)
        for i in carried:
            r = robot.routing[:, i]
            q = np.cross(u, r) + v
            a_i = -self.scale * robot.tensions[i] * hat(q) @ hat(q) / np.linalg.norm(q) ** 3
            big_a += a_i
            big_g += -a_i @ hat(r)
            big_h += -hat(r) @ a_i @ hat(r)
            a_vec = a_i @ np.cross(u, q)
            a += a_vec
            b += np.cross(r, a_vec)
        nb, mb = self.kse @ (v - E3), self.kbt @ u
        if self.stiffness_per_tendon:
            big_a = len(carried) * self.kse
        matrix = np.block([[self.kse + big_a, big_g], [big_g.T, self.kbt + big_h]])
        rhs = np.concatenate([-np.cross(u, nb) - rot.T @ self.weight - a,
                              -np.cross(u, mb) - np.cross(v, nb) - b])
        rates = np.linalg.solve(matrix, rhs)
        return np.concatenate([rot @ v, (rot @ hat(u)).reshape(9), rates])

    def _point_load(self, y: np.ndarray, tendons: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """World force on the backbone and its moment about the backbone of tendons ending at state y."""
        robot = self.robot
        rot, v, u = y[3:12].reshape(3, 3), y[12:15], y[15:18]
        force, moment = np.zeros(3), np.zeros(3)
        for i in tendons:
            r = robot.routing[:, i]
            q = rot @ (np.cross(u, r) + v)
            pull = -self.scale * robot.tensions[i] * q / np.linalg.norm(q)
            force += pull
            moment += np.cross(rot @ r, pull)
        return force, moment

    def shoot(self, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip balance residual (6) and tip state (18) from the base force and moment `guess` (world frame)."""
        robot = self.robot
        y = np.concatenate([np.zeros(3), np.eye(3).reshape(9), E3 + np.linalg.solve(self.kse, guess[:3]),
                            np.linalg.solve(self.kbt, guess[3:])])
        tendons = list(range(robot.tensions.size))
        for k, length in enumerate(robot.segments):
            carried = [i for i in tendons if robot.ends[i] >= k]
            y = solve_ivp(lambda s, z: self._rhs(z, carried), (0.0, length), y, method="DOP853",
                          rtol=1e-12, atol=1e-14).y[:, -1]
            ending = [i for i in carried if robot.ends[i] == k]
            force, moment = self._point_load(y, ending)
            rot = y[3:12].reshape(3, 3)
            n, m = rot @ self.kse @ (y[12:15] - E3), rot @ self.kbt @ y[15:18]
            if k < len(robot.segments) - 1:
                n, m = n - force, m - moment
                y = np.concatenate([y[:12], E3 + np.linalg.solve(self.kse, rot.T @ n),
                                    np.linalg.solve(self.kbt, rot.T @ m)])
            else:
                residual = np.concatenate([n - force - self.scale * robot.tip_force,
                                           m - moment - self.scale * robot.tip_moment])
        return residual, y

    def solve(self, ramp: int = 8, tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (3) and rotation (3, 3); damped Newton on the base wrench (central differences), load ramp."""
        x = np.zeros(6)
        scales = np.array([1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-2])

        def jacobian(y: np.ndarray) -> np.ndarray:
            return np.column_stack([(self.shoot(y + 1e-6 * s * e)[0] - self.shoot(y - 1e-6 * s * e)[0]) / (2e-6 * s)
                                    for e, s in zip(np.eye(6), scales)])

        for self.scale in np.linspace(1.0 / ramp, 1.0, ramp):
            x = _newton(lambda y: self.shoot(y)[0], jacobian, x, 1.0 / scales, tolerance)
        y = self.shoot(x)[1]
        return y[:3], y[3:12].reshape(3, 3)


# ---------------------------------------------------------------- the reference cases
def _circle(radius: float, degrees: list[float]) -> np.ndarray:
    angles = np.radians(degrees)
    return np.vstack([radius * np.cos(angles), radius * np.sin(angles), np.zeros(len(angles))])


def benchmark_suite_robot(tip_force: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> TendonRobot:
    """The benchmark suite's two-segment robot (its main program's inputs).

    0.2 + 0.2 m, 10 + 10 disks, E = 54 GPa, G = E / 2.6 (Poisson 0.3), backbone
    radius 0.7 mm, tendons 10 mm off the axis at 90, -30, 210 degrees in each
    segment, tendons 1-3 ending at disk 10 and 4-6 at disk 20, tensions
    [4, 0, 0, 0, 2, 0] N, no gravity, no disk mass.
    """
    return TendonRobot((0.2, 0.2), (10, 10), 54e9, 54e9 / 2.6, 0.7e-3, _circle(0.01, [90, -30, 210] * 2),
                       (0, 0, 0, 1, 1, 1), np.array([4.0, 0.0, 0.0, 0.0, 2.0, 0.0]),
                       tip_force=np.array(tip_force))


def till_robot() -> TendonRobot:
    """J. Till's tendon robot statics example: 0.5 m steel, 4 tendons at 15.06 mm, 15 N on the first, gravity +x."""
    return TendonRobot((0.5,), (1,), 200e9, 80e9, 1e-3, _circle(0.01506, [0, 90, 180, 270]), (0, 0, 0, 0),
                       np.array([15.0, 0.0, 0.0, 0.0]), density=8000.0, gravity=np.array([9.81, 0.0, 0.0]))


# tip force of the loaded benchmark case [N], world frame: the per-disk model, bent past 90 degrees.
# (The continuous model's simple shooting from the base did not converge within 15 minutes under
# a tip load of 0.11 N; its loaded case is Till's robot under its own weight.)
SUITE_TIP_FORCE = (1.0, -0.5, 0.0)

# name: (how to solve it, the rodbot problem file, its --set overrides)
CASES = {
    "suite_per_disk": (lambda: SubsegmentModel(benchmark_suite_robot(), disk_plane=True).solve(),
                       "tdcr_two_segment.toml", []),
    "suite_per_disk_resultant": (lambda: SubsegmentModel(benchmark_suite_robot()).solve(),
                                 "tdcr_two_segment.toml", ["model.tendon_disk_force=resultant"]),
    "suite_continuous": (lambda: ContinuousModel(benchmark_suite_robot()).solve(),
                         "tdcr_two_segment.toml", ["model.tendons=continuous"]),
    "suite_per_disk_tip_force": (
        lambda: SubsegmentModel(benchmark_suite_robot(SUITE_TIP_FORCE), disk_plane=True).solve(),
        "tdcr_two_segment.toml", ["loads=[{disk='tip', force=[1.0, -0.5, 0.0]}]"]),
    "till": (lambda: ContinuousModel(till_robot()).solve(), "tendon_robot_till.toml", []),
}


def main(names: list[str], path: str) -> None:
    """Write the tip position [m] and rotation of the cases `names` (default all) into the JSON file `path`."""
    import json

    target = Path(path)
    out = json.loads(target.read_text()) if target.exists() else {}
    for name in names or list(CASES):
        position, rotation = CASES[name][0]()
        out[name] = {"tip_position": position.tolist(), "tip_rotation": rotation.tolist()}
        print(name, position)
    target.write_text(json.dumps({name: out[name] for name in CASES if name in out}, indent=1) + "\n")


if __name__ == "__main__":  # python -m tests.tendon_reference [CASE ...]
    import sys

    main(sys.argv[1:], str(Path(__file__).resolve().parent / "golden" / "tendon_reference.json"))
