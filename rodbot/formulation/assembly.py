"""From a solved NLP vector to a :class:`~rodbot.results.result.StaticsResult`.

The solution is unpacked into dense rod trajectories (collocation polynomials
sampled between their nodes), crossing reactions, friction states, and the
residuals that say how far to trust it, in physical units.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np

from rodbot.description.problem import Problem
from rodbot.formulation.extraction import NlpValues, SegmentSolution, dense_segment, element_sampling, evaluate
from rodbot.formulation.problem_values import friction_coefficients
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.formulation.verification import reintegration_deviation
from rodbot.model.quaternion import rotations
from rodbot.results.result import Residuals, RodResult, SolveOutcome, StaticsResult, TendonResult

# A crossing whose friction is within 1 % of its bound counts as slipping: with the relaxed law
# its slip has then exceeded about 100 times the regularisation length.
STICK_LIMIT = 0.99


def residuals(nlp: StaticsNLP, residual: np.ndarray) -> Residuals:
    """Largest scaled residual, and the largest disk force [N] and moment [N m] imbalances."""
    residual = np.abs(np.asarray(residual, dtype=float).ravel())
    force = residual[nlp.equation_rows("force_balance")]
    moment = residual[nlp.equation_rows("moment_balance")]
    return Residuals(float(residual.max(initial=0.0)), float(force.max(initial=0.0)) * nlp.scales.force,
                     float(moment.max(initial=0.0)) * nlp.scales.moment)


def assemble_result(nlp: StaticsNLP, problem: Problem, x: np.ndarray, lam: np.ndarray, params: np.ndarray,
                    residual: np.ndarray, outcome: SolveOutcome, build_time: float,
                    verify: bool) -> StaticsResult:
    """The statics result of the scaled solution `x` of `nlp` at parameters `params`.

    Parameters
    ----------
    nlp : StaticsNLP
    problem : Problem
        The problem solved (for its gravity, rod lengths and sampling).
    x, lam : numpy.ndarray
        Scaled solution and constraint multipliers, shape (nlp.variable_count,).
    params : numpy.ndarray
        The NLP parameters of the solve.
    residual : numpy.ndarray
        The scaled equations at `x`, shape (nlp.variable_count,).
    outcome : SolveOutcome
    build_time : float
        Time the solver took to build [s].
    verify : bool
        Re-integrate every segment (``verification_deviation``; :mod:`rodbot.formulation.verification`).
    """
    physical = x * nlp.x_scale
    disks = range(1, nlp.topology.disk_count)
    disk_positions = np.column_stack([np.zeros(3)] + [physical[nlp.variables.index(("disk_position", d))]
                                                      for d in disks])
    disk_rotations = rotations(np.column_stack([np.array([1.0, 0, 0, 0])] + [
        physical[nlp.variables.index(("disk_quaternion", d))] for d in disks]))
    verified = verify and bool(np.all(np.isfinite(x)))
    if not verified and not nlp.topology.tendons:
        # nothing else needs the NLP's outputs: they and the rods wait for the first access of ``rods``
        return StaticsResult.of_shape(outcome, "collocation", build_time, disk_positions, disk_rotations,
                                      partial(_deferred_rods, nlp, x.copy(), np.array(params, dtype=float), problem),
                                      problem.rod_lengths, residuals(nlp, residual), x, lam)
    values = evaluate(nlp, x, params, problem.gravity)
    deviation = float("nan")
    if verified:
        deviation = reintegration_deviation(nlp, values, problem.discretization.samples_per_element)
    rods = _rod_results(nlp, values, problem, params)
    result = StaticsResult.of_shape(outcome, "collocation", build_time, disk_positions, disk_rotations, rods,
                                    problem.rod_lengths, residuals(nlp, residual), x, lam, deviation)
    if not nlp.topology.tendons:
        return result
    return replace(result, tendon_tensions=values.tendons[0].copy(), tendon_path_lengths=values.tendons[1].copy(),
                   tendons=_tendon_results(nlp, values, params))


def _deferred_rods(nlp: StaticsNLP, x: np.ndarray, params: np.ndarray, problem: Problem) -> tuple[RodResult, ...]:
    """The rods of the solution `x` at parameters `params`, from the NLP's outputs evaluated now."""
    return _rod_results(nlp, evaluate(nlp, x, params, problem.gravity), problem, params)


def _tendon_results(nlp: StaticsNLP, values: NlpValues, params: np.ndarray) -> tuple[TendonResult, ...]:
    """Every tendon segment by segment, with the friction state of each hole it passes."""
    contacts = _friction_contacts(nlp, values, params, tendons=True)
    out, first = [], 0
    for i, tendon in enumerate(nlp.topology.tendons):
        segments = len(tendon.disks) - 1
        tensions, lengths = values.tendon_segments[:, first:first + segments]
        first += segments
        out.append(TendonResult(tendon.name, tendon.disks, tensions.copy(), lengths.copy(), **contacts.get(i, {})))
    return tuple(out)


def _rod_results(nlp: StaticsNLP, values: NlpValues, problem: Problem, params: np.ndarray) -> tuple[RodResult, ...]:
    """Every rod's result; its dense samples (:func:`_dense_samples`) are left to their first access."""
    samples = problem.discretization.samples_per_element
    crossings_by_rod: dict[int, list[int]] = {}
    for crossing in nlp.crossings:
        crossings_by_rod.setdefault(crossing.rod, []).append(crossing.index)
    contacts = _friction_contacts(nlp, values, params)
    _, basis = element_sampling(nlp.scheme.degree, samples)
    by_rod = [sorted((s for s in values.segments if s.rod == r), key=lambda s: s.segment)
              for r in range(len(nlp.topology.rods))]
    # every rod's first sample (the start of its first element), as its dense samples have it: the base tangents
    tangents = rotations(np.column_stack([(segments[0].nodes[0] @ basis)[3:7, 0] for segments in by_rod]))[:, 2]
    rods = []
    for r, (rod, segments) in enumerate(zip(nlp.topology.rods, by_rod)):
        lengths = np.array([s.length for s in segments])
        base_force = segments[0].start_force
        base_tangent = tangents[:, r]
        index = crossings_by_rod[r]
        rods.append(RodResult.deferred(
            partial(_dense_samples, nlp, segments, samples),
            name=rod.name, kind=rod.kind, disks=rod.disks,
            segment_lengths=lengths, crossing_arc_lengths=np.concatenate([[0.0], np.cumsum(lengths)]),
            reaction_force=values.crossing_force[:, index], reaction_moment=values.crossing_moment[:, index],
            base_force=base_force.copy(), base_axial_force=float(base_force @ base_tangent),
            **contacts.get(r, {})))
    return tuple(rods)


def _dense_samples(nlp: StaticsNLP, segments: list[SegmentSolution], samples: int) -> dict[str, np.ndarray]:
    """A rod's dense samples from its segments' collocation polynomials, `samples` per element.

    Returns the :data:`~rodbot.results.result.DENSE_FIELDS` of its
    :class:`~rodbot.results.result.RodResult`: arc length (n,) [m], position
    (3, n) [m], rotation (3, 3, n), force and moment (3, n) [N], [N m].
    """
    arc, states, forces = [], [], []
    offset = 0.0
    for k, segment in enumerate(segments):
        tau, state, force = dense_segment(nlp, segment, samples, include_start=(k == 0))
        arc.append(offset + segment.length * tau)
        states.append(state)
        forces.append(force)
        offset += segment.length
    state = np.hstack(states)
    return dict(arc_length=np.concatenate(arc), position=state[:3], rotation=rotations(state[3:7]),
                force=np.hstack(forces), moment=state[7:])


def _friction_contacts(nlp: StaticsNLP, values: NlpValues, params: np.ndarray,
                       tendons: bool = False) -> dict[int, dict]:
    """Per rod (or tendon) with friction crossings: friction and normal force, slip and contact state at every disk."""
    out: dict[int, dict] = {}
    coefficients = friction_coefficients(nlp, params)
    for c, crossing in enumerate(nlp.friction_crossings):
        if (crossing.tendon >= 0) != tendons:
            continue
        owner = crossing.tendon if tendons else crossing.rod
        if owner not in out:
            count = len(nlp.topology.tendons[owner].disks if tendons else nlp.topology.rods[owner].disks)
            out[owner] = dict(friction_force=np.zeros(count), normal_force=np.zeros(count),
                              slip=np.zeros(count), contact=["start"] + ["free"] * (count - 2) + ["clamped"])
        entry, k = out[owner], crossing.crossing
        friction, normal, slip, sign = values.friction[:, c]
        entry["friction_force"][k], entry["normal_force"][k], entry["slip"][k] = friction, normal, slip
        if coefficients[c] * normal > 0:
            # the relaxed law gives |sign| < 1 always; near the bound it is slipping
            entry["contact"][k] = ("stick" if abs(sign) < STICK_LIMIT
                                   else "slip_distal" if sign > 0 else "slip_proximal")
    return out
