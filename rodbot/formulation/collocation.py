"""Gauss-Legendre collocation on one element: nodes, derivative and end weights.

An element of a rod segment carries the state at its start (node 0) and at the
``d`` Gauss-Legendre points tau_1..tau_d in (0, 1). The state is the degree-d
polynomial through these d + 1 values. Gauss-Legendre collocation is the
d-stage Gauss Runge-Kutta method: order 2 d at the element end, A-stable, and
it preserves quadratic invariants exactly, so the unit norm of the orientation
quaternion holds at every node without a constraint.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class CollocationScheme:
    """Collocation coefficients of degree `degree` on [0, 1].

    Attributes
    ----------
    degree : int
        Number of collocation points d.
    nodes : numpy.ndarray
        [0, tau_1, ..., tau_d], shape (d + 1,).
    derivative : numpy.ndarray
        ``derivative[j, r]`` is the derivative at tau_j (j = 1..d, row j - 1)
        of the r-th Lagrange basis polynomial, shape (d, d + 1).
    end_weights : numpy.ndarray
        Values of the basis polynomials at tau = 1, shape (d + 1,).
    weights : numpy.ndarray
        Gauss-Legendre quadrature weights of tau_1..tau_d on [0, 1] (they sum
        to 1; exact for polynomials of degree 2 d - 1), shape (d,).
    """

    degree: int
    nodes: np.ndarray
    derivative: np.ndarray
    end_weights: np.ndarray
    weights: np.ndarray

    def basis(self, tau: np.ndarray) -> np.ndarray:
        """Lagrange basis polynomials at `tau` in [0, 1], shape (d + 1, len(tau))."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        values = np.ones((self.degree + 1, tau.size))
        for k, node_k in enumerate(self.nodes):  # every basis polynomial at once, factor by factor
            denominator = self.nodes[:, None] - node_k
            denominator[k] = 1.0
            factor = (tau[None, :] - node_k) / denominator
            factor[k] = 1.0
            values *= factor
        return values


@lru_cache(maxsize=None)
def gauss_legendre(degree: int) -> CollocationScheme:
    """The Gauss-Legendre collocation scheme with `degree` points."""
    points, weights = np.polynomial.legendre.leggauss(degree)
    nodes = np.concatenate([[0.0], (points + 1.0) / 2.0])
    derivative = np.zeros((degree, degree + 1))
    end_weights = np.zeros(degree + 1)
    for r in range(degree + 1):
        others = np.delete(nodes, r)
        poly = np.poly1d(others, r=True) / np.prod(nodes[r] - others)
        end_weights[r] = poly(1.0)
        derivative[:, r] = poly.deriv()(nodes[1:])
    return CollocationScheme(degree, nodes, derivative, end_weights, weights / 2.0)
