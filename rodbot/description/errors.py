"""The one error type for bad input: it names the field and the reason."""

from __future__ import annotations


class ProblemError(ValueError):
    """Invalid robot or problem description.

    Parameters
    ----------
    field : str
        Dotted path of the offending field, as in the problem file
        (for example ``modules[1].rods.pitch_radius``).
    reason : str
        What is wrong with it.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")

    def within(self, prefix: str) -> "ProblemError":
        """The same error with its field path placed under `prefix`."""
        return ProblemError(f"{prefix}.{self.field}" if self.field else prefix, self.reason)
