"""Where the maths layer's parameters sit in a design document.

The maths and solver layers name their parameters (``k_p``, ``dt``, ``x0``, ``eps``); a user of
the CLI or the REST API needs the document's field (``simulation.k_p``, ``initial_positions``,
``uncertainty.bound``). The service renames an error's field on its way out with
:func:`document_fields`; the rest of the field (an index, a sub-field) is kept.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import fields

from gtp.analysis.scenario import SimulationParameters
from gtp.errors import GtpError

# The graph builders' parameters (gtp.analysis.graph) in the document.
GRAPH_FIELDS = {"laplacian": "graph.laplacian", "adjacency": "graph.adjacency",
                "edges": "graph.edges", "n": "graph.n"}
# The simulated comparison's parameters (gtp.analysis.scenario) in the document.
SIMULATION_FIELDS = {f.name: f"simulation.{f.name}" for f in fields(SimulationParameters)} | {
    "x0": "initial_positions", "tolerance": "uncertainty.tolerance",
}

_HEAD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def document_field(parameter: str, fields: Mapping[str, str]) -> str:
    """``"k_p[3]"`` -> ``"simulation.k_p[3]"`` when ``fields`` maps ``k_p``; else unchanged."""
    head = _HEAD.match(parameter)
    if head is None or head.group() not in fields:
        return parameter
    return fields[head.group()] + parameter[head.end():]


@contextmanager
def document_fields(fields: Mapping[str, str]) -> Iterator[None]:
    """Re-raise a GtpError with its parameter renamed to the document field (same class)."""
    try:
        yield
    except GtpError as err:
        field = document_field(err.field, fields)
        if field == err.field:
            raise
        raise type(err)(field, err.message) from None
