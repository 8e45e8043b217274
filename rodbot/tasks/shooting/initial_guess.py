"""The first guess of the unknowns: the paper's constant-curvature preprocessing (its Fig. 2)."""

from __future__ import annotations

import numpy as np

from rodbot.description.robot import Robot
from rodbot.model.constant_curvature import ConstantCurvatureShape, rod_lengths_to_configuration
from rodbot.model.scales import Scales
from rodbot.model.topology import Topology
from rodbot.tasks.shooting.layout import ShootingLayout
from rodbot.tasks.shooting.loads import Loads

_ACROSS = 1e-9  # [m]: arc length either side of a disk at which the curvature of its two modules is read


def _rod_tensions(shape: ConstantCurvatureShape, robot: Robot, topology: Topology, layout: ShootingLayout,
                  loads: Loads, poses: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Axial force [N] of every actuation rod: the smallest that balance the moments at mid-module sections.

    At the middle of every module the rods' axial forces must supply the
    bending moments of all rods crossing it plus the moment of the loads and
    disk weights beyond; least squares over all modules.
    """
    rods, arc = topology.rods, robot.disk_arc_lengths()
    last = topology.disk_count - 1
    module_start = np.concatenate([[0.0], np.cumsum([m.length for m in robot.modules])])
    actuation = [lay.rod for lay in layout.rods]
    rows, rhs = [], []
    for v in range(len(robot.modules)):
        s_mid = 0.5 * (module_start[v] + module_start[v + 1])
        p_mid, r_mid = shape.pose(s_mid)
        u = shape.curvature(s_mid)
        required = np.zeros(3)  # moment the rods' axial forces must supply, world frame
        for rod in rods:
            if arc[rod.disks[-1]] > s_mid:
                required -= r_mid @ (rod.section.bending_stiffness * u)
        for disk in range(1, last + 1):
            if arc[disk] > s_mid:
                required += np.cross(poses[disk][0] - p_mid, loads.wrenches[:3, disk]) + loads.wrenches[3:, disk]
        row = np.zeros((2, len(actuation)))
        for i, r in enumerate(actuation):
            rod = rods[r]
            if arc[rod.disks[-1]] > s_mid:
                lever = r_mid @ rod.holes[:, 0]
                row[:, i] = (r_mid.T @ np.cross(lever, r_mid[:, 2]))[:2]
        rows.append(row)
        rhs.append((r_mid.T @ required)[:2])
    tension = np.zeros(len(actuation))
    if actuation:
        tension, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return tension


def constant_curvature_guess(robot: Robot, topology: Topology, layout: ShootingLayout, scales: Scales,
                             loads: Loads) -> np.ndarray:
    """Scaled unknowns from the constant-curvature shape of the rod lengths (the paper's Fig. 2).

    The configuration is the least-squares constant-curvature fit of the rod
    lengths. On that shape every rod's bending moment is ``K_bt u``; the rods'
    axial forces T balance the moments at mid-module sections
    (:func:`_rod_tensions`); the backbone carries the rest of the force. A rod
    under tension T runs nearly straight between disks, so its force is T
    along the chord and each disk turns it from one chord to the next; the
    moment jumps follow the change of curvature between modules; the crossing
    arc lengths follow the offset of each rod from the backbone.

    Parameters
    ----------
    robot : Robot
        The robot.
    topology : Topology
        Its rods; rod 0 is the backbone.
    layout : ShootingLayout
        Where the unknowns live (and the variant, which sets the crossing unknowns).
    scales : Scales
        Scales of the unknowns.
    loads : Loads
        Rod lengths, gravity and disk loads.

    Returns
    -------
    numpy.ndarray
        Scaled unknowns, shape (layout.size,).
    """
    rods = topology.rods
    shape = ConstantCurvatureShape(robot, rod_lengths_to_configuration(robot, loads.rod_lengths))
    arc = robot.disk_arc_lengths()
    last = topology.disk_count - 1
    z = np.zeros(layout.size)
    poses = [shape.pose(s) for s in arc]
    tension = _rod_tensions(shape, robot, topology, layout, loads, poses)

    total_force = loads.wrenches[:3, 1:].sum(axis=1)
    total_moment = sum(np.cross(poses[d][0], loads.wrenches[:3, d]) + loads.wrenches[3:, d]
                       for d in range(1, last + 1))
    for rod in rods:
        total_force = total_force + rod.section.mass_per_length * loads.gravity * \
            (loads.rod_lengths[rod.actuation_index] if rod.actuation_index is not None
             else rod.reference_lengths.sum())
    base_force_sum, base_moment_sum = np.zeros(3), np.zeros(3)
    for i, lay in enumerate(layout.rods):
        rod = rods[lay.rod]
        points = np.column_stack([poses[d][0] + poses[d][1] @ rod.holes[:, k] for k, d in enumerate(rod.disks)])
        chords = np.diff(points, axis=1)
        chords /= np.linalg.norm(chords, axis=0)
        force = tension[i] * chords[:, 0]
        moment = rod.section.bending_stiffness * shape.curvature(0.0)
        z[lay.force] = force / scales.force
        z[lay.moment] = (moment[:2] if lay.twist is not None else moment) / scales.moment
        base_force_sum += force
        base_moment_sum += moment + np.cross(rod.holes[:, 0], force)
        # a rod offset by h from an arc of curvature u is shorter by the factor 1 - (u x e3).h
        segments = []
        for k in range(rod.segment_count):
            mid = 0.5 * (arc[rod.disks[k]] + arc[rod.disks[k + 1]])
            hole = 0.5 * (rod.holes[:, k] + rod.holes[:, k + 1])
            segments.append(rod.reference_lengths[k] * (1.0 - np.cross(shape.curvature(mid), [0, 0, 1.0]) @ hole))
        lengths = np.array(segments) * loads.rod_lengths[rod.actuation_index] / np.sum(segments)
        cumulative = np.cumsum(lengths)
        for k in range(1, rod.segment_count):
            z[lay.arcs[k - 1]] = cumulative[k - 1] / scales.length
            s_disk = arc[rod.disks[k]]
            rotation = poses[rod.disks[k]][1]
            if layout.variant == "reset":  # the state after the crossing: untwisted, force along the next chord
                moment_after = rotation @ (rod.section.bending_stiffness * shape.curvature(s_disk + _ACROSS))
                z[lay.crossings[k - 1]] = np.concatenate([[0.0], tension[i] * chords[:, k] / scales.force,
                                                          moment_after / scales.moment])
            else:  # the disk turns the force from one chord to the next, the moment from one curvature to the next
                jump_n = rotation.T @ (tension[i] * (chords[:, k] - chords[:, k - 1]))
                jump_m = rod.section.bending_stiffness * (shape.curvature(s_disk + _ACROSS)
                                                          - shape.curvature(s_disk - _ACROSS))
                z[lay.crossings[k - 1]] = np.concatenate([jump_n[:2] / scales.force, jump_m[:2] / scales.moment])
    # the backbone carries at the base what the rods do not
    z[layout.backbone_force] = (total_force - base_force_sum) / scales.force
    z[layout.backbone_moment] = (total_moment - base_moment_sum) / scales.moment
    return z
