"""A shooting solution as a :class:`~rodbot.results.result.StaticsResult`, like the collocation solver's."""

from __future__ import annotations

import numpy as np

from rodbot.description.problem import Problem
from rodbot.model.quaternion import rotations
from rodbot.model.scales import Scales
from rodbot.model.topology import Topology
from rodbot.results.result import RodResult, StaticsResult
from rodbot.tasks.shooting.residual import Evaluation, ShapeRecord


class SolveReport:
    """How a solve went, for the result: status, message, Jacobian evaluations, times [s], continuation steps."""

    def __init__(self, status: str, message: str, iterations: int, build_time: float, solve_time: float,
                 continuation_steps: int) -> None:
        self.status, self.message, self.iterations = status, message, int(iterations)
        self.build_time, self.solve_time, self.continuation_steps = build_time, solve_time, continuation_steps


def _rod_results(topology: Topology, shape: ShapeRecord) -> list[RodResult]:
    rods = []
    for r, rod in enumerate(topology.rods):
        samples = shape.samples[r]
        # segments after the first start where the previous one ended: drop the repeated point
        arc_length = np.concatenate([s.arc_length[0 if s.first else 1:] for s in samples])
        state = np.hstack([s.states[:, 0 if s.first else 1:] for s in samples])
        force = np.hstack([s.forces[:, 0 if s.first else 1:] for s in samples])
        rotation = rotations(state[3:7])
        # the disk applies minus the jump of the rod's force and moment across it
        reaction_force = np.column_stack([-jump[0] for jump in shape.jumps[r]])
        reaction_moment = np.column_stack([-jump[1] for jump in shape.jumps[r]])
        crossing_arcs = np.asarray(shape.crossing_arcs[r], dtype=float)
        base_force = samples[0].forces[:, 0].copy()
        rods.append(RodResult(
            name=rod.name, kind=rod.kind, disks=rod.disks, arc_length=arc_length, position=state[:3],
            rotation=rotation, force=force, moment=state[7:], segment_lengths=np.diff(crossing_arcs),
            crossing_arc_lengths=crossing_arcs, reaction_force=reaction_force, reaction_moment=reaction_moment,
            base_force=base_force, base_axial_force=float(base_force @ rotation[:, 2, 0])))
    return rods


def shooting_result(problem: Problem, topology: Topology, scales: Scales, evaluation: Evaluation, z: np.ndarray,
                    success: bool, tolerance: float, report: SolveReport) -> StaticsResult:
    """The result of unknowns `z` from their recorded evaluation; ``success`` only if the residual meets `tolerance`.

    Parameters
    ----------
    problem : Problem
        The solved problem.
    topology : Topology
        Its rods; rod 0 is the backbone.
    scales : Scales
        Scales of the residual.
    evaluation : Evaluation
        The residual at `z`, with its recorded shape.
    z : numpy.ndarray
        Scaled unknowns, shape (unknowns,).
    success : bool
        Whether the root finding succeeded.
    tolerance : float
        Required largest scaled residual.
    report : SolveReport
        Status, message, cost and times.

    Returns
    -------
    StaticsResult
    """
    assert evaluation.shape is not None, "the result needs a recorded evaluation"
    residual = evaluation.residual
    if not np.all(np.isfinite(residual)) or np.max(np.abs(residual)) > tolerance:
        success = False
    tip = residual[-6:]  # the tip disk's force and moment balance
    rods = _rod_results(topology, evaluation.shape)
    # disk poses are the backbone's at the disks: its samples at segment ends
    backbone, crossing_arcs = rods[0], np.asarray(evaluation.shape.crossing_arcs[0], dtype=float)
    ends = np.searchsorted(backbone.arc_length, crossing_arcs - 1e-12 * scales.length)
    ends = np.clip(ends, 0, backbone.arc_length.size - 1)
    disk_p = backbone.position[:, ends].copy()
    disk_r = backbone.rotation[:, :, ends].copy()
    return StaticsResult(
        success=bool(success), status=report.status, message=report.message, iterations=report.iterations,
        build_time=report.build_time, solve_time=report.solve_time, method="shooting",
        continuation_steps=report.continuation_steps, tip_position=disk_p[:, -1].copy(),
        tip_rotation=disk_r[:, :, -1].copy(), disk_positions=disk_p, disk_rotations=disk_r, rods=tuple(rods),
        rod_lengths=problem.rod_lengths.copy(), max_residual=float(np.max(np.abs(residual), initial=0.0)),
        force_residual=float(np.max(np.abs(tip[:3])) * scales.force),
        moment_residual=float(np.max(np.abs(tip[3:])) * scales.moment),
        verification_deviation=float("nan"), solution=z.copy(), multipliers=np.zeros(0))


def failed_result(problem: Problem, disk_count: int, z: np.ndarray, report: SolveReport) -> StaticsResult:
    """A failed result whose shape could not even be integrated: NaN poses, infinite residuals."""
    return StaticsResult(
        success=False, status="integration failed", message=report.message, iterations=report.iterations,
        build_time=report.build_time, solve_time=report.solve_time, method="shooting",
        continuation_steps=report.continuation_steps, tip_position=np.full(3, np.nan),
        tip_rotation=np.full((3, 3), np.nan), disk_positions=np.full((3, disk_count), np.nan),
        disk_rotations=np.full((3, 3, disk_count), np.nan), rods=(), rod_lengths=problem.rod_lengths.copy(),
        max_residual=float("inf"), force_residual=float("inf"), moment_residual=float("inf"),
        solution=z.copy(), multipliers=np.zeros(0))
