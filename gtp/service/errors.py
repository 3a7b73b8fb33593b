"""Turning validation and domain errors into one readable message naming the field."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import ValidationError

# Locations FastAPI adds in front of the document's own fields.
_TRANSPORT_LOCS = {"body", "query", "path"}
MAX_SHOWN = 5  # problems named in one message


def field_path(loc: Sequence[int | str]) -> str:
    """('graph', 'laplacian', 2, 3) -> 'graph.laplacian[2][3]'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part not in _TRANSPORT_LOCS or out:
            out += f".{part}" if out else str(part)
    return out


def describe_errors(errors: Sequence[Mapping[str, Any]]) -> str:
    """One line per problem: ``field: message``; domain errors already carry their field."""
    lines = []
    for err in errors:
        msg = str(err.get("msg", "invalid"))
        if err.get("type") == "invalid_design":
            lines.append(msg)
            continue
        msg = msg.removeprefix("Value error, ")
        path = field_path(err.get("loc", ()))
        lines.append(f"{path}: {msg}" if path else msg)
    distinct = list(dict.fromkeys(lines))
    # A matrix of strings has one error per entry: name a few, count the rest.
    more = f"; and {len(distinct) - MAX_SHOWN} more" if len(distinct) > MAX_SHOWN else ""
    return "; ".join(distinct[:MAX_SHOWN]) + more


def describe_validation_error(exc: ValidationError) -> str:
    return describe_errors(exc.errors(include_url=False))
