"""A-posteriori check: re-integrate every solved segment, independently of the collocation.

Each segment is integrated from its solved start state (position, orientation,
moment, force) with the classical fourth-order Runge-Kutta method on its dense
sample points, and compared with the collocation polynomials there. The step is
halved until the integration error, estimated from the last two step sizes by
Richardson extrapolation, is below a thousandth of the deviation it measures (or
1e-11 of the robot length); the extrapolated states are compared. The largest
distance is the discretisation error of the solution as it stands, independent of
how well the NLP thinks it converged.

All segments with the same number of samples are integrated together, as the
columns of one mapped CasADi function of all the steps, so the check costs milliseconds (and no
scipy.integrate import, a quarter of a second at the command line).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from rodbot.formulation.extraction import NlpValues, dense_segment
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.model.rod import STATE_SIZE, rod_rhs

# the integration error accepted, relative to the deviation measured (and absolute, in robot lengths)
RELATIVE_ERROR = 1e-3
ABSOLUTE_ERROR = 1e-11
# substeps per sample interval: the first pair compared, and the most tried
FIRST_SUBSTEPS = 2
MAX_SUBSTEPS = 1024


@lru_cache(maxsize=None)
def _rk4_steps(steps: int, columns: int) -> ca.Function:
    """`steps` classical Runge-Kutta steps of `columns` segments at once, in one call.

    Per segment, inputs: the start state y0 (10), per step its tau and its step h
    (1, steps each), and per step the start force n0 (3) [N], the weight over the
    segment w (3) [N] (n(tau) = n0 - w tau), the length [m] and the compliances
    (3 each); segments side by side (``Function.map`` of ``Function.mapaccum``).
    Output: the state after every step, (10, steps) per segment.
    """
    y, n0, w = ca.SX.sym("y", STATE_SIZE), ca.SX.sym("n0", 3), ca.SX.sym("w", 3)
    tau, h, length = ca.SX.sym("tau"), ca.SX.sym("h"), ca.SX.sym("length")
    compliance_bt, compliance_se = ca.SX.sym("compliance_bt", 3), ca.SX.sym("compliance_se", 3)
    rhs = rod_rhs()

    def derivative(t: ca.SX, state: ca.SX) -> ca.SX:
        return rhs(state, n0 - w * t, length, compliance_bt, compliance_se)

    k1 = derivative(tau, y)
    k2 = derivative(tau + h / 2, y + h / 2 * k1)
    k3 = derivative(tau + h / 2, y + h / 2 * k2)
    k4 = derivative(tau + h, y + h * k3)
    step = ca.Function("rk4_step", [y, tau, h, n0, w, length, compliance_bt, compliance_se],
                       [y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    return step.mapaccum(steps).map(columns)


def integrate_segments(tau: np.ndarray, start: np.ndarray, start_force: np.ndarray, weight: np.ndarray,
                       length: np.ndarray, compliance_bt: np.ndarray, compliance_se: np.ndarray,
                       substeps: int) -> np.ndarray:
    """States of segments integrated by RK4 with `substeps` equal steps per sample interval.

    Parameters
    ----------
    tau : numpy.ndarray
        Increasing sample points of every segment in [0, 1], shape (samples, segments).
    start : numpy.ndarray
        States [p, q, m] at ``tau[0]``, shape (10, segments).
    start_force, weight : numpy.ndarray
        Internal force at tau = 0 [N] and the distributed load times the
        segment length [N] (n(tau) = start_force - weight tau), shape (3, segments).
    length : numpy.ndarray
        Segment lengths [m], shape (segments,).
    compliance_bt, compliance_se : numpy.ndarray
        Rod compliances (see :func:`rodbot.model.rod.rod_rhs`), shape (3, segments).
    substeps : int

    Returns
    -------
    numpy.ndarray
        States at every sample point, shape (10, samples, segments).
    """
    samples, columns = tau.shape
    steps = (samples - 1) * substeps
    h = np.repeat(np.diff(tau, axis=0) / substeps, substeps, axis=0)  # (steps, segments)
    t = np.repeat(tau[:-1], substeps, axis=0) + np.tile(np.arange(substeps), samples - 1)[:, None] * h

    def per_step(value: np.ndarray) -> np.ndarray:  # (rows, segments) -> (rows, steps * segments)
        return np.repeat(np.asarray(value, dtype=float).reshape(-1, columns), steps, axis=1)

    states = np.asarray(_rk4_steps(steps, columns)(
        start, t.T.reshape(1, -1), h.T.reshape(1, -1), per_step(start_force), per_step(weight), per_step(length),
        per_step(compliance_bt), per_step(compliance_se)))
    states = states.reshape(STATE_SIZE, columns, steps)[:, :, substeps - 1::substeps]
    return np.concatenate([np.asarray(start, dtype=float)[:, None, :], states.transpose(0, 2, 1)], axis=1)


def reintegration_deviation(nlp: StaticsNLP, values: NlpValues, samples_per_element: int) -> float:
    """Largest centreline distance between collocation and re-integration [m].

    NaN if no segment could be re-integrated (all carry tendons along their
    length, whose strains follow from the implicit composite law, not from
    :func:`~rodbot.model.rod.rod_rhs`); infinite if the integration does not
    settle within ``MAX_SUBSTEPS`` steps per sample interval or gives
    non-finite states.
    """
    groups: dict[int, list[tuple]] = {}
    for segment in values.segments:
        if nlp.carries_tendons(segment.rod, segment.segment):
            continue
        tau, states, _ = dense_segment(nlp, segment, samples_per_element, include_start=True)
        groups.setdefault(tau.size, []).append((segment, tau, states))
    if not groups:
        return float("nan")  # nothing re-integrated is not a zero deviation
    worst = 0.0
    for members in groups.values():
        rods = [nlp.topology.rods[segment.rod] for segment, _, _ in members]
        tau = np.column_stack([t for _, t, _ in members])
        collocated = np.stack([states for _, _, states in members], axis=2)
        arguments = (tau, collocated[:, 0, :], np.column_stack([s.start_force for s, _, _ in members]),
                     np.column_stack([s.weight_per_length * s.length for s, _, _ in members]),
                     np.array([s.length for s, _, _ in members]),
                     np.column_stack([rod.compliance_bt for rod in rods]),
                     np.column_stack([rod.compliance_se for rod in rods]))
        substeps = FIRST_SUBSTEPS
        coarse = integrate_segments(*arguments, substeps)
        while True:
            fine = integrate_segments(*arguments, 2 * substeps)
            if not (np.all(np.isfinite(fine)) and np.all(np.isfinite(coarse))):
                return float("inf")
            # RK4: the fine solution's error is about (fine - coarse) / 15, and the extrapolation's far less
            error = float(np.abs(fine[:3] - coarse[:3]).max()) / 15.0
            extrapolated = fine + (fine - coarse) / 15.0
            deviation = float(np.linalg.norm(extrapolated[:3] - collocated[:3], axis=0).max())
            if error <= max(RELATIVE_ERROR * deviation, ABSOLUTE_ERROR * nlp.scales.length):
                break
            substeps *= 2
            if substeps > MAX_SUBSTEPS:
                return float("inf")
            coarse = fine
        worst = max(worst, deviation)
    return worst
