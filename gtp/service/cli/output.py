"""Printing results as JSON on stdout."""

from __future__ import annotations

import json
import sys
from typing import Any

from pydantic import BaseModel


def emit_json(result: BaseModel | dict[str, Any]) -> None:
    data = result.model_dump(mode="json") if isinstance(result, BaseModel) else result
    # Indented for people; compact (and several times faster to encode) when piped.
    sys.stdout.write(json.dumps(data, indent=2 if sys.stdout.isatty() else None) + "\n")
