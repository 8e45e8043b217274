"""A shooting solution as a :class:`~rodbot.results.result.StaticsResult`, like the collocation solver's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from rodbot.description.problem import Problem
from rodbot.model.quaternion import rotations
from rodbot.model.scales import Scales
from rodbot.model.topology import Topology
from rodbot.results.result import Residuals, RodResult, SolveOutcome, SolveStatus, StaticsResult
from rodbot.tasks.shooting.residual import Evaluation, ShapeRecord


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
                    tolerance: float, outcome: SolveOutcome, build_time: float) -> StaticsResult:
    """The result of unknowns `z` from their recorded evaluation; converged only if the residual meets `tolerance`.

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
    tolerance : float
        Required largest scaled residual.
    outcome : SolveOutcome
        Status, message, cost and time of the solve.
    build_time : float
        [s]

    Returns
    -------
    StaticsResult
    """
    assert evaluation.shape is not None, "the result needs a recorded evaluation"
    residual = evaluation.residual
    worst = float(np.max(np.abs(residual), initial=0.0))
    if outcome.status.converged and not (np.all(np.isfinite(residual)) and worst <= tolerance):
        # the recorded evaluation (with sensitivities) is the one reported: it must meet the tolerance too
        outcome = replace(outcome, status=SolveStatus.RESIDUAL_TOO_LARGE,
                          message=f"{outcome.message}; but the recomputed residual is {worst:.2e}")
    tip = residual[-6:]  # the tip disk's force and moment balance
    rods = _rod_results(topology, evaluation.shape)
    # disk poses are the backbone's at the disks: its samples at segment ends
    backbone, crossing_arcs = rods[0], np.asarray(evaluation.shape.crossing_arcs[0], dtype=float)
    ends = np.searchsorted(backbone.arc_length, crossing_arcs - 1e-12 * scales.length)
    ends = np.clip(ends, 0, backbone.arc_length.size - 1)
    errors = Residuals(worst, float(np.max(np.abs(tip[:3])) * scales.force),
                       float(np.max(np.abs(tip[3:])) * scales.moment))
    return StaticsResult.of_shape(outcome, "shooting", build_time, backbone.position[:, ends].copy(),
                                  backbone.rotation[:, :, ends].copy(), tuple(rods), problem.rod_lengths, errors, z)
