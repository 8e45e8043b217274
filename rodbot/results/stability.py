"""The stability verdict of a solved equilibrium."""

from __future__ import annotations

from dataclasses import dataclass

from rodbot.results.serialisation import JsonResult


@dataclass(frozen=True)
class StabilityReport(JsonResult):
    """Whether a solved equilibrium is stable.

    Attributes
    ----------
    stable : bool
        True if the flexibility has no negative eigenvalue (a strict energy
        minimum on the constraint manifold).
    unstable_modes : int
        Number of negative eigenvalues (the Morse index; 2 for a round rod
        buckled in both planes).
    critical : bool
        The Jacobian of the equilibrium equations is singular: a bifurcation
        or fold point (neither stable nor unstable can be claimed).
    smallest_eigenvalue, largest_eigenvalue : float
        Extreme eigenvalues of the dimensionless symmetric flexibility ``G``
        (compliance per probe load, scaled by F and L). Negative means
        unstable; ``1 / largest_eigenvalue`` estimates the softest stiffness.
    asymmetry : float
        ``|G - G^T| / |G|`` (Frobenius): small for a conservative system.
    probes : int
        Number of probe loads (columns of ``G``).
    message : str
        One line for humans.
    """

    stable: bool
    unstable_modes: int
    critical: bool
    smallest_eigenvalue: float
    largest_eigenvalue: float
    asymmetry: float
    probes: int
    message: str

    def summary(self) -> str:
        """One line for the terminal."""
        return f"stability: {self.message}"
