"""Design-size caps of the server (agents per design, simulation steps), checked by the design
schema's validators before any work starts, so a refusal is a 422 naming the field.

The HTTP middleware in :mod:`gtp.service.http.limits` publishes the server's caps in a context
variable for the duration of each request; outside a request (the CLI, batch workers) there is no
cap. This module stays free of web-framework imports because every CLI command imports the design
schema.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any

from gtp.analysis.errors import InvalidDesign


@dataclass(frozen=True)
class DesignLimits:
    max_agents: int | None = None
    max_sim_steps: int | None = None


_ACTIVE: ContextVar[DesignLimits | None] = ContextVar("gtp_design_limits", default=None)
_UNLIMITED = DesignLimits()


def active_limits() -> DesignLimits:
    return _ACTIVE.get() or _UNLIMITED


@contextmanager
def design_limits(limits: DesignLimits) -> Iterator[None]:
    """Apply ``limits`` to every design validated inside the block."""
    token = _ACTIVE.set(limits)
    try:
        yield
    finally:
        _ACTIVE.reset(token)


def declared_agents(graph: Any) -> int | None:
    """Number of agents a raw ``graph`` mapping declares (rows or ``n``), without building it."""
    if not isinstance(graph, Mapping):
        return None
    for key in ("laplacian", "adjacency"):
        if isinstance(graph.get(key), list):
            return len(graph[key])
    n = graph.get("n")
    return n if isinstance(n, int) and not isinstance(n, bool) else None


def check_agents(graph: Any) -> None:
    """InvalidDesign naming ``graph`` when it declares more agents than the server accepts."""
    cap = active_limits().max_agents
    n = declared_agents(graph)
    if cap is not None and n is not None and n > cap:
        raise InvalidDesign(
            "graph", f"{n} agents exceed this server's limit of {cap} (GTP_MAX_AGENTS)"
        )


def check_steps(t_sim: float, dt: float) -> None:
    """InvalidDesign naming ``simulation`` when t_sim/dt exceeds the server's step cap."""
    cap = active_limits().max_sim_steps
    steps = t_sim / dt
    if cap is not None and steps > cap:
        raise InvalidDesign(
            "simulation",
            f"t_sim/dt = {steps:.4g} steps exceed this server's limit of {cap} "
            "(GTP_MAX_SIM_STEPS): shorten t_sim or enlarge dt",
        )
