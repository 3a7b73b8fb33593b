"""Design-size caps of a server (agents per design, simulation steps), passed explicitly to the
design schema's validators through pydantic's validation context, so a refusal is a 422 naming
the field and comes before any work.

The HTTP layer and the job service validate with ``context=validation_context(limits)``; the CLI
and batch workers (whose designs were capped when the job was accepted) pass none, so only the
schema's fixed input ranges apply. This module stays free of web-framework imports because every
CLI command imports the design schema.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from gtp.errors import InvalidDesign

_KEY = "gtp_design_limits"


@dataclass(frozen=True)
class DesignLimits:
    max_agents: int | None = None
    max_sim_steps: int | None = None


UNLIMITED = DesignLimits()


def validation_context(limits: DesignLimits) -> dict[str, Any]:
    """The ``context=`` argument that applies ``limits`` to a design's validation."""
    return {_KEY: limits}


def limits_in(context: Any) -> DesignLimits:
    """The limits a validation context carries (none: :data:`UNLIMITED`)."""
    found = context.get(_KEY) if isinstance(context, Mapping) else None
    return found if isinstance(found, DesignLimits) else UNLIMITED


def check_agents(n: int, limits: DesignLimits, field: str) -> None:
    """InvalidDesign naming ``field`` when ``n`` agents exceed the server's cap."""
    cap = limits.max_agents
    if cap is not None and n > cap:
        raise InvalidDesign(
            field, f"{n} agents exceed this server's limit of {cap} (GTP_MAX_AGENTS)"
        )


def check_steps(steps: float, limits: DesignLimits) -> None:
    """InvalidDesign naming ``simulation.dt`` when ``steps`` (t_sim/dt) exceed the server's cap."""
    cap = limits.max_sim_steps
    if cap is not None and steps > cap:
        raise InvalidDesign(
            "simulation.dt",
            f"t_sim/dt = {steps:.4g} steps exceed this server's limit of {cap} "
            "(GTP_MAX_SIM_STEPS): shorten t_sim or enlarge dt",
        )
