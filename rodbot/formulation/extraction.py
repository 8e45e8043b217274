"""Unpack a solved NLP vector into dense, named rod and disk trajectories."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from rodbot.formulation.collocation import gauss_legendre
from rodbot.formulation.dense_evaluation import DenseEvaluator
from rodbot.formulation.statics_nlp import StaticsNLP


@dataclass(frozen=True)
class SegmentSolution:
    """One solved segment: its element node values and what the force law needs.

    Attributes
    ----------
    rod, segment : int
        Indices in the topology.
    nodes : list of numpy.ndarray
        Per element, the state at its d + 1 nodes, shape (10, d + 1) each.
    start_force : numpy.ndarray
        Internal force at the segment start, shape (3,) [N].
    length : float
        Segment arc length [m].
    weight_per_length : numpy.ndarray
        Distributed load f = rho A g, shape (3,) [N/m].
    """

    rod: int
    segment: int
    nodes: list[np.ndarray]
    start_force: np.ndarray
    length: float
    weight_per_length: np.ndarray

    def force(self, tau: np.ndarray) -> np.ndarray:
        """Internal force at normalised arc length `tau`, shape (3, len(tau)) [N]."""
        return self.start_force[:, None] - np.outer(self.weight_per_length, self.length * np.asarray(tau))


@dataclass(frozen=True)
class NlpValues:
    """Numerical values of the NLP outputs at a solution."""

    segments: list[SegmentSolution]
    crossing_force: np.ndarray
    crossing_moment: np.ndarray
    friction: np.ndarray  # (4, friction crossings): friction force, normal force, slip, sign
    tendons: np.ndarray  # (2, tendons): tension at the base [N], path length [m]
    tendon_segments: np.ndarray  # (2, segments of every tendon, in tendon order): tension [N], length [m]


def evaluate(nlp: StaticsNLP, x: np.ndarray, p: np.ndarray, gravity: np.ndarray) -> NlpValues:
    """Evaluate the NLP outputs at scaled solution `x` and parameters `p`."""
    evaluator = nlp.__dict__.get("_outputs_evaluator")
    if evaluator is None:  # kept on the NLP (not pickled: see StaticsNLP._BUILD_ONLY)
        evaluator = nlp.__dict__["_outputs_evaluator"] = DenseEvaluator(nlp.outputs)
    out = dict(zip(nlp.outputs.name_out(), evaluator(x, p)))
    nodes = out["nodes"]
    forces = out["segment_force"]
    lengths = out["segment_length"].ravel()
    width = nlp.scheme.degree + 1
    per_segment: dict[tuple[int, int], list[np.ndarray]] = {}
    for i, element in enumerate(nlp.elements):
        per_segment.setdefault((element.rod, element.segment), []).append(nodes[:, i * width:(i + 1) * width])
    segments = []
    for (r, k), element_nodes in per_segment.items():
        slot = nlp.segment_slot(r, k)
        rod = nlp.topology.rods[r]
        segments.append(SegmentSolution(r, k, element_nodes, forces[:, slot], float(lengths[slot]),
                                        rod.section.mass_per_length * np.asarray(gravity, dtype=float)))
    return NlpValues(segments, out["crossing_force"], out["crossing_moment"], out["friction"].reshape(4, -1),
                     out["tendons"].reshape(2, -1), out["tendon_segments"].reshape(2, -1))


@lru_cache(maxsize=None)
def element_sampling(degree: int, samples_per_element: int) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of an element in [0, 1] and the Lagrange basis there (read-only, computed once).

    Parameters
    ----------
    degree : int
        Collocation degree d.
    samples_per_element : int
        Intervals between samples in an element.

    Returns
    -------
    local : numpy.ndarray
        Sample points, shape (samples_per_element + 1,).
    basis : numpy.ndarray
        The element's d + 1 Lagrange polynomials at them, shape (d + 1, samples_per_element + 1).
    """
    local = np.linspace(0.0, 1.0, samples_per_element + 1)
    basis = gauss_legendre(degree).basis(local)
    local.setflags(write=False)
    basis.setflags(write=False)
    return local, basis


def dense_segment(nlp: StaticsNLP, segment: SegmentSolution, samples_per_element: int,
                  include_start: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dense samples of one segment from its collocation polynomials.

    Returns
    -------
    tau : numpy.ndarray
        Normalised arc lengths in [0, 1], shape (n,).
    states : numpy.ndarray
        Interpolated states [p, q, m], shape (10, n).
    forces : numpy.ndarray
        Internal forces, shape (3, n) [N].
    """
    elements = len(segment.nodes)
    local, basis = element_sampling(nlp.scheme.degree, samples_per_element)
    tau, states = [], []
    for e, nodes in enumerate(segment.nodes):
        first = 0 if (e == 0 and include_start) else 1
        tau.append((e + local[first:]) / elements)
        states.append((nodes @ basis)[:, first:])
    tau_all = np.concatenate(tau)
    return tau_all, np.hstack(states), segment.force(tau_all)
