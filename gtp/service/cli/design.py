"""Writing a design document from the command line (``gtp design --out NEW.json``,
``gtp check --suggest``): on its own, ready for `gtp check` or `gtp analyze`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gtp.errors import InvalidDesign


def write_document(path: str, document: dict[str, Any]) -> None:
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    except OSError as err:
        raise InvalidDesign("--out", f"cannot write {path} ({err.strerror or err})") from None
