"""The cold-start guess: the paper's constant-curvature preprocessing (its Fig. 2).

The rod lengths are fitted by a constant-curvature configuration; every disk,
backbone node and rod node is placed on that shape (a rod at its hole, parallel
to the backbone), the moments are the bending moments of the arcs, and the
internal forces start at zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodbot.formulation.statics_nlp import SLIP_SCALE, StaticsNLP
from rodbot.model.constant_curvature import ConstantCurvatureShape, rod_lengths_to_configuration
from rodbot.model.quaternion import matrices_to_quaternions


def constant_curvature_guess(nlp: StaticsNLP, rod_lengths: np.ndarray,
                             tendon_tensions: np.ndarray | None = None) -> np.ndarray:
    """Scaled initial guess of `nlp` for the given rod lengths, shape (n_x,).

    With given ``tendon_tensions`` [N] (tension control), every tendon-driven
    module starts on the arc that its tendons bend it into without gravity or
    loads (:func:`tendon_configuration`), and with friction along tendons every
    segment of tendon i starts at ``tendon_tensions[i]``.
    """
    topology = nlp.topology
    robot = topology.robot
    configuration = rod_lengths_to_configuration(robot, rod_lengths)
    if tendon_tensions is not None:
        configuration = tendon_configuration(nlp, tendon_tensions, configuration)
    shape = ConstantCurvatureShape(robot, configuration)
    arc = robot.disk_arc_lengths()
    x = np.zeros(nlp.variable_count)

    def put(key: tuple, value: np.ndarray | float) -> None:
        where = nlp.variables.get(key)
        if where is not None:  # e.g. an element's start node exists for e >= 1 only
            x[where] = np.ravel(value)

    disks = np.arange(1, topology.disk_count)
    positions, rotations = shape.poses(arc[disks])
    quaternions = matrices_to_quaternions(rotations)
    for i, d in enumerate(disks):
        put(("disk_position", d), positions[:, i])
        put(("disk_quaternion", d), quaternions[:, i])

    if tendon_tensions is not None:
        for i, tendon in enumerate(topology.tendons):
            for k in range(1, len(tendon.disks) - 1):
                put(("tendon_segment_tension", i, k), tendon_tensions[i])

    # every rod sample point (a node, or a segment's start for its crossing moment), on the shape at once
    samples = _RodSamples.of(nlp)
    carried = np.zeros((3, len(samples.segments)))
    if tendon_tensions is not None and topology.tendon_model == "continuous":
        # in the continuous tendon model a backbone's state holds the composite moment, its own
        # less the moments of the tendons it carries (body frame, their pull along the tangent)
        for n, (r, k) in enumerate(samples.segments):
            rod = topology.rods[r]
            if rod.kind == "backbone":
                for i, start, end in topology.tendons_over(rod.disks[k], rod.disks[k + 1]):
                    carried[:, n] += tendon_tensions[i] * np.cross(0.5 * (start + end), [0.0, 0.0, 1.0])
    samples.write(shape, carried, x)

    for r, rod in enumerate(topology.rods):
        if rod.sliding:
            # a rod offset by h from an arc of curvature vector u is shorter by the factor 1 - (u x e3) . h
            middles = 0.5 * (arc[list(rod.disks[:-1])] + arc[list(rod.disks[1:])])
            holes = 0.5 * (rod.holes[:, :-1] + rod.holes[:, 1:])
            bent = np.cross(shape.curvatures(middles), [0.0, 0.0, 1.0], axis=0)
            lengths = np.asarray(rod.reference_lengths) * (1.0 - np.einsum("in,in->n", bent, holes))
            assert rod.actuation_index is not None
            lengths *= rod_lengths[rod.actuation_index] / lengths.sum()
            for k, value in enumerate(np.cumsum(lengths)[:-1]):
                put(("crossing_arc", r, k + 1), value)
    return x / nlp.x_scale


@dataclass(frozen=True)
class _RodSamples:
    """Where the rod states of the constant-curvature guess go: every node, and every segment's start.

    Attributes
    ----------
    rows : numpy.ndarray
        Rows of x of each point's state (position, quaternion, moment), shape
        (10, n); -1 where the state's entry is not an unknown (a segment's
        start gives only its crossing moment).
    arc : numpy.ndarray
        Backbone arc length of each point [m], shape (n,).
    holes : numpy.ndarray
        The rod's hole in the body frame at each point [m], shape (3, n).
    stiffness : numpy.ndarray
        The rod's bending and torsional stiffness at each point [N m^2], shape (3, n).
    segment : numpy.ndarray
        Index into ``segments`` of each point, shape (n,).
    segments : list of (rod, segment)
        Every rod segment.
    strain_rows, strain_arc : numpy.ndarray
        Rows of x of the strains [u, v] (continuous tendon model), shape
        (6, m), and their arc lengths [m], shape (m,).
    """

    rows: np.ndarray
    arc: np.ndarray
    holes: np.ndarray
    stiffness: np.ndarray
    segment: np.ndarray
    segments: list[tuple[int, int]]
    strain_rows: np.ndarray
    strain_arc: np.ndarray

    @staticmethod
    def of(nlp: StaticsNLP) -> "_RodSamples":
        """The sample points of every rod of `nlp` (they depend on the NLP only, not on the configuration)."""
        topology = nlp.topology
        arc = topology.robot.disk_arc_lengths()
        variables = nlp.variables
        starts: list[int] = []
        points: list[tuple[float, np.ndarray, np.ndarray, int]] = []  # arc, hole, stiffness, segment
        strain_starts: list[int] = []
        strain_arc: list[float] = []
        segments: list[tuple[int, int]] = []
        moment_only: list[int] = []
        nodes = np.asarray(nlp.scheme.nodes, dtype=float)
        for r, rod in enumerate(topology.rods):
            stiffness = np.broadcast_to(np.asarray(rod.section.bending_stiffness, dtype=float), (3,))
            for k in range(rod.segment_count):
                segment = len(segments)
                segments.append((r, k))
                start, end = arc[rod.disks[k]], arc[rod.disks[k + 1]]
                hole_start, hole_end = rod.holes[:, k], rod.holes[:, k + 1]
                where = variables.get(("crossing_moment", r, k))
                if where is not None:  # the moment only: its state's rows start 7 before it
                    starts.append(where.start - 7)
                    moment_only.append(len(points))
                    points.append((start, hole_start, stiffness, segment))
                elements = rod.elements[k]
                for e in range(elements):
                    for j, node in enumerate(nodes):
                        tau = (e + node) / elements
                        s = start + tau * (end - start)
                        where = variables.get(("node", r, k, e, j))
                        if where is not None:  # an element's start node exists for e >= 1 only
                            starts.append(where.start)
                            points.append((s, (1 - tau) * hole_start + tau * hole_end, stiffness, segment))
                        where = variables.get(("tendon_strain", r, k, e, j))
                        if where is not None:
                            strain_starts.append(where.start)
                            strain_arc.append(s)
        rows = np.array(starts, dtype=int)[None, :] + np.arange(10)[:, None]
        rows[:7, moment_only] = -1
        return _RodSamples(rows, np.array([p[0] for p in points]), np.array([p[1] for p in points]).T.reshape(3, -1),
                           np.array([p[2] for p in points]).T.reshape(3, -1), np.array([p[3] for p in points], dtype=int),
                           segments, np.array(strain_starts, dtype=int)[None, :] + np.arange(6)[:, None],
                           np.array(strain_arc))

    def write(self, shape: ConstantCurvatureShape, carried: np.ndarray, x: np.ndarray) -> None:
        """Put the states of `shape` at every point into `x`; `carried` [N m], shape (3, segments), is the
        body-frame moment of the tendons a segment carries (continuous tendon model), taken off its own."""
        if self.arc.size:
            positions, rotations = shape.poses(self.arc)
            bending = self.stiffness * shape.curvatures(self.arc) - carried[:, self.segment]
            states = np.concatenate([positions + np.einsum("ijn,jn->in", rotations, self.holes),
                                     matrices_to_quaternions(rotations),
                                     np.einsum("ijn,jn->in", rotations, bending)])
            unknown = self.rows >= 0
            x[self.rows[unknown]] = states[unknown]
        if self.strain_arc.size:
            strains = np.concatenate([shape.curvatures(self.strain_arc), np.tile([[0.0], [0.0], [1.0]],
                                                                                  self.strain_arc.size)])
            x[self.strain_rows] = strains

def tendon_configuration(nlp: StaticsNLP, tendon_tensions: np.ndarray, configuration: np.ndarray) -> np.ndarray:
    """`configuration` (W, 2) [rad] with each tendon-driven module on the arc of its tendons' pull.

    Without gravity or loads the composite section of backbone and tendons
    carries nothing, so the backbone carries the moment of every tendon that
    runs through the module: curvature ``u = sum_i T_i (e3 x r_i) / EI``
    (body frame, r_i the tendon's hole at the module's middle), that is
    ``beta = |sum_i T_i r_i| L_w / EI`` toward ``phi = atan2(sum T r_y, sum T r_x)``.
    """
    topology = nlp.topology
    robot = topology.robot
    if robot.backbone is None:
        return configuration
    out = np.array(configuration, dtype=float)
    stiffness = float(robot.backbone.bending_stiffness[0])
    first = 0
    for w, module in enumerate(robot.modules):
        last = robot.end_disk(w)
        middle = (first + last) // 2
        pull = np.zeros(2)
        for i, tendon in enumerate(topology.tendons):
            if tendon.end_disk > first:
                k = min(middle, tendon.end_disk)
                pull += tendon_tensions[i] * tendon.holes[:2, k]
        if module.rods.count == 0 and np.any(pull):
            out[w] = [np.hypot(*pull) * module.length / stiffness, np.arctan2(pull[1], pull[0])]
        first = last
    return out


def friction_start(nlp: StaticsNLP, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """`x` with the friction unknowns of every crossing made a valid point of the relaxed law.

    Where `x` already satisfies a crossing's complementarity equations at the
    relaxation of `p` (it is a solution, as at the start of a path step) the
    unknowns are kept: a rod that was slipping is then predicted to go on
    slipping by as much as in the last step, one that stuck to go on
    sticking, which is where Newton converges fastest. Elsewhere (a cold
    guess, or a solution at another relaxation) the sign s and the slips
    ahead and back are set to the values that solve the slip and
    complementarity equations exactly for the slip at `x`. Starting them at
    zero instead puts Newton where the law's Jacobian is singular.
    Returns a copy; without friction, `x` itself.
    """
    if not nlp.friction_crossings:
        return x
    x = np.array(x, dtype=float)
    relaxation = float(p[nlp.parameters.index("relaxation")][0]) / SLIP_SCALE  # = eps^2, scaled
    where_sign, where_ahead, where_back = nlp.friction_unknowns
    sign, ahead, back = x[where_sign], x[where_ahead], x[where_back]
    valid = (np.isclose(ahead * (1 - sign), relaxation, rtol=1e-3)
             & np.isclose(back * (1 + sign), relaxation, rtol=1e-3) & (np.abs(sign) < 1))
    slip = np.asarray(nlp.slips(x, p)).ravel() / SLIP_SCALE
    # ahead - back = slip with ahead (1 - s) = back (1 + s) = eps^2 gives slip (1 - s^2) = 2 eps^2 s
    consistent = slip / (relaxation + np.sqrt(relaxation**2 + slip**2))
    sign = np.where(valid, sign, consistent)
    x[where_sign] = sign
    x[where_ahead] = np.where(valid, ahead, relaxation / (1.0 - sign))
    x[where_back] = np.where(valid, back, relaxation / (1.0 + sign))
    return x
