"""Reading design documents (JSON or YAML) from files into validated schemas."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from gtp.analysis.errors import InvalidDesign
from gtp.service.errors import describe_validation_error
from gtp.service.schemas.design import DesignDocument


def parse_text(text: str, source: str) -> Any:
    """JSON first (fast path for large matrices), YAML otherwise."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as json_err:
        import yaml  # imported lazily: most designs are JSON

        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as yaml_err:
            raise InvalidDesign(
                source, f"is neither valid JSON ({json_err}) nor valid YAML ({yaml_err})"
            ) from None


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


def validate_design(content: Any, source: str = "") -> DesignDocument:
    """A validated :class:`DesignDocument`, or :class:`InvalidDesign` naming the field."""
    if not isinstance(content, dict):
        raise InvalidDesign(source or "design", "must be a JSON/YAML object (a mapping)")
    try:
        return DesignDocument.model_validate(content)
    except ValidationError as exc:
        prefix = f"{source}: " if source else ""
        raise InvalidDesign("", prefix + describe_validation_error(exc)) from None


def load_design(path: str) -> DesignDocument:
    return validate_design(read_document(path), "<stdin>" if path == "-" else path)
