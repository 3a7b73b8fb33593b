"""Reading design documents (JSON or YAML) from files into validated schemas.

A document nested deeper than :data:`MAX_NESTING` levels is refused before it is parsed (JSON) or
while it is composed (YAML): both parsers recurse per level, and a design is only a few levels
deep. Every refusal is one line naming the source.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import ValidationError

from gtp.core.limits import UNLIMITED, DesignLimits, validation_context
from gtp.core.schemas.design import DesignDocument
from gtp.core.validation import describe_validation_error
from gtp.errors import InvalidDesign

if TYPE_CHECKING:
    import yaml

MAX_NESTING = 64  # a design is at most 5 levels deep (graph.edges[k].from)
_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')  # unrolled: the fastest form
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")
_TOO_DEEP = f"is nested deeper than {MAX_NESTING} levels"


def json_nesting(text: str) -> int:
    """Deepest ``[``/``{`` nesting of JSON text, counted without parsing (strings skipped)."""
    brackets = np.frombuffer(_NOT_BRACKET.sub("", _JSON_STRING.sub("", text)).encode(), np.uint8)
    opening = (brackets == ord("[")) | (brackets == ord("{"))
    return int(np.cumsum(np.where(opening, 1, -1)).max(initial=0))


def _yaml_message(err: yaml.YAMLError) -> str:
    """A PyYAML error (several lines with a source excerpt) as one line with line/column."""
    import yaml

    if isinstance(err, yaml.MarkedYAMLError) and err.problem:
        mark = err.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        context = f"{err.context}: " if err.context else ""
        return f"{context}{err.problem}{where}"
    return " ".join(str(err).split())


def _load_yaml(text: str) -> Any:
    import yaml

    class Loader(yaml.SafeLoader):
        """SafeLoader that refuses documents nested deeper than MAX_NESTING while composing
        (the composer recurses once per level; the scanner and parser do not)."""

        depth = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            self.depth += 1
            try:
                if self.depth > MAX_NESTING:
                    raise yaml.YAMLError(_TOO_DEEP)
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

    return yaml.load(text, Loader=Loader)  # safe: a SafeLoader subclass


def _problem(err: ValueError) -> str:
    """One line: a decoder's message, or the cause of a ValueError (an integer literal over
    Python's digit limit) without its advice to call sys.set_int_max_str_digits."""
    return str(err) if isinstance(err, json.JSONDecodeError) else str(err).split(":")[0]


def parse_text(text: str, source: str) -> Any:
    """JSON first (fast path for large matrices), YAML otherwise."""
    stripped = text.lstrip()
    # Few brackets cannot nest deeply: most designs skip the scan.
    brackets = stripped.count("[") + stripped.count("{")
    if stripped[:1] in ("[", "{") and brackets > MAX_NESTING and \
            json_nesting(stripped) > MAX_NESTING:
        raise InvalidDesign(source, _TOO_DEEP)
    try:
        return json.loads(text)
    except ValueError as json_err:  # JSONDecodeError, or an integer over Python's digit limit
        return _parse_yaml(text, source, _problem(json_err))


def _parse_yaml(text: str, source: str, json_problem: str) -> Any:
    import yaml  # imported lazily: most designs are JSON

    try:
        return _load_yaml(text)
    except yaml.YAMLError as yaml_err:
        if str(yaml_err) == _TOO_DEEP:
            raise InvalidDesign(source, _TOO_DEEP) from None
        yaml_problem = _yaml_message(yaml_err)
    except ValueError as yaml_err:
        yaml_problem = _problem(yaml_err)
    raise InvalidDesign(
        source, f"is neither valid JSON ({json_problem}) nor valid YAML ({yaml_problem})"
    )


def read_document(path: str) -> Any:
    """Parsed content of ``path`` ('-' for standard input)."""
    if path == "-":
        return parse_text(sys.stdin.read(), "<stdin>")
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidDesign(path, "no such file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as err:
        raise InvalidDesign(path, f"cannot be read ({err.__class__.__name__})") from None
    return parse_text(text, path)


def validate_design(content: Any, source: str = "", limits: DesignLimits = UNLIMITED
                    ) -> DesignDocument:
    """A validated :class:`DesignDocument` (within a server's ``limits``), or
    :class:`InvalidDesign` naming the field."""
    if not isinstance(content, dict):
        raise InvalidDesign(source or "design", "must be a JSON/YAML object (a mapping)")
    try:
        return DesignDocument.model_validate(content, context=validation_context(limits))
    except ValidationError as exc:
        prefix = f"{source}: " if source else ""
        raise InvalidDesign("", prefix + describe_validation_error(exc)) from None


def stored_design(text: str) -> DesignDocument:
    """A design this service validated and stored (its canonical JSON: a job's design), read
    back in a worker: validated once in this process, because the text crossed a process and a
    store (a synchronous request hands its validated document to the worker instead). The
    spanning-tree check is not worth skipping: parsing and validating the matrix is most of the
    cost (bench/results/validate_once.md)."""
    return validate_design(json.loads(text))


def load_design(path: str) -> DesignDocument:
    return validate_design(read_document(path), "<stdin>" if path == "-" else path)
