"""Domain exceptions shared by every layer.

Each error names the input field it is about, so the CLI and the HTTP layer can tell the user
exactly what to fix without a traceback.
"""

from __future__ import annotations


class GtpError(ValueError):
    """Base class: something about the request prevents an answer."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.message = message


class InvalidDesign(GtpError):
    """The design document is malformed or physically meaningless."""


class InfeasibleRequest(GtpError):
    """The design is valid but the requested analysis has no answer (e.g. no feasible pair)."""


class NotApplicable(GtpError):
    """A method does not apply to this design (e.g. MRAC with a non-Hurwitz reference model)."""


class SolverFailure(GtpError):
    """A numerical solver failed to produce a trustworthy answer."""
