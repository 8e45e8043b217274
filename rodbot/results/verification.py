"""A-posteriori check: re-integrate every solved segment with scipy.

Each segment is integrated from its solved start state (position, orientation,
moment, force) with an adaptive high-order Runge-Kutta method at tight
tolerance, and compared with the collocation polynomials at the dense sample
points. The largest distance is the discretisation error of the solution as
it stands, independent of how well the NLP thinks it converged.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from rodbot.formulation.extraction import NlpValues, dense_segment
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.model.rod import rod_rhs


def reintegration_deviation(nlp: StaticsNLP, values: NlpValues, samples_per_element: int) -> float:
    """Largest centreline distance between collocation and re-integration [m]."""
    rhs = rod_rhs()
    worst = 0.0
    for segment in values.segments:
        rod = nlp.topology.rods[segment.rod]
        tau, states, _ = dense_segment(nlp, segment, samples_per_element, include_start=True)
        compliance_bt, compliance_se = rod.compliance_bt, rod.compliance_se

        def derivative(t: float, x: np.ndarray) -> np.ndarray:
            force = segment.force(np.array([t]))[:, 0]
            return np.asarray(rhs(x, force, segment.length, compliance_bt, compliance_se)).ravel()

        solution = solve_ivp(derivative, (0.0, 1.0), states[:, 0], method="DOP853", t_eval=tau,
                             rtol=1e-12, atol=1e-13)
        if not solution.success:
            return float("inf")
        worst = max(worst, float(np.max(np.linalg.norm(solution.y[:3] - states[:3], axis=0))))
    return worst
