"""Turning validation and domain errors into one readable message naming the field."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from difflib import get_close_matches
from typing import Any, get_args

from pydantic import BaseModel, ValidationError

# Locations FastAPI adds in front of the document's own fields.
_TRANSPORT_LOCS = {"body", "query", "path"}
MAX_SHOWN = 5  # problems named in one message


def clip(text: str, limit: int = 80) -> str:
    """User text as echoed in a message: control characters escaped (``\\x07``), at most
    ``limit`` characters, marked when cut (an unknown key of 2 MB must not become a 2 MB line)."""
    from gtp.core.schemas.common import CONTROL_CHARACTER

    shown = text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"
    return CONTROL_CHARACTER.sub(lambda m: repr(m.group())[1:-1], shown)


def field_path(loc: Sequence[int | str]) -> str:
    """('graph', 'laplacian', 2, 3) -> 'graph.laplacian[2][3]'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part not in _TRANSPORT_LOCS or out:
            out += f".{clip(part)}" if out else clip(str(part))
    return out


def _model_of(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model inside an annotation (``X | None``, ``list[X]``, ``Annotated``)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    return next((m for arg in get_args(annotation) if (m := _model_of(arg)) is not None), None)


# Documents whose keys "did you mean" suggests from; an adapter adds its own request models
# (the job request) so that the core never imports them.
KEY_ROOTS: list[type[BaseModel]] = []


def register_key_root(model: type[BaseModel]) -> None:
    """Let unknown-key messages suggest the keys of ``model`` (a request document) too."""
    if model not in KEY_ROOTS:
        KEY_ROOTS.append(model)


def _keys_at(loc: Sequence[int | str]) -> list[list[str]]:
    """The keys accepted where ``loc`` points (its parent model's fields), walking from the design
    document and from each registered request model: one list per root the path exists in."""
    from gtp.core.schemas.design import DesignDocument

    parts = [p for p in loc[:-1] if isinstance(p, str) and p not in _TRANSPORT_LOCS]
    found = []
    roots: list[type[BaseModel]] = [DesignDocument, *KEY_ROOTS]
    for root in roots:
        model: type[BaseModel] | None = root
        for part in parts:
            assert model is not None
            fields = {f.alias or name: f for name, f in model.model_fields.items()}
            model = _model_of(fields[part].annotation) if part in fields else None
            if model is None:
                break
        if model is not None:
            found.append([f.alias or name for name, f in model.model_fields.items()])
    return found


def _unknown_key(loc: Sequence[int | str]) -> str:
    """``unknown key; did you mean 'simulation'?`` (difflib), or the keys accepted there."""
    candidates = _keys_at(loc)
    for keys in candidates:
        # A key longer than any field name cannot be close to one (and difflib is quadratic).
        close = get_close_matches(str(loc[-1]), keys, n=1, cutoff=0.6) \
            if len(str(loc[-1])) <= 80 else []
        if close:
            return f"unknown key; did you mean {close[0]!r}?"
    if not candidates:
        return "unknown key"
    return "unknown key; expected one of: " + ", ".join(candidates[0])


def describe_errors(errors: Sequence[Mapping[str, Any]]) -> str:
    """One line per problem: ``field: message``; domain errors already carry their field."""
    lines = []
    for err in errors:
        msg = str(err.get("msg", "invalid"))
        kind = err.get("type")
        if kind == "invalid_design":
            lines.append(msg)
            continue
        if kind == "json_invalid":  # FastAPI's location is the character position, not a field
            position = next((p for p in err.get("loc", ()) if isinstance(p, int)), 0)
            problem = (err.get("ctx") or {}).get("error", msg)
            lines.append(f"body: not valid JSON ({problem} at character {position})")
            continue
        if kind == "extra_forbidden":
            msg = _unknown_key(err.get("loc", ()))
        msg = msg.removeprefix("Value error, ")
        path = field_path(err.get("loc", ()))
        lines.append(f"{path}: {msg}" if path else msg)
    distinct = list(dict.fromkeys(lines))
    # A matrix of strings has one error per entry: name a few, count the rest.
    more = f"; and {len(distinct) - MAX_SHOWN} more" if len(distinct) > MAX_SHOWN else ""
    return "; ".join(distinct[:MAX_SHOWN]) + more


def describe_validation_error(exc: ValidationError) -> str:
    return describe_errors(exc.errors(include_url=False))
