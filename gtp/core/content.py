"""Content identity of an analysis: the key under which a result is cached.

A result is keyed by a hash of (canonical design, task, code version), so a design spelt
differently but meaning the same (key order, defaults written out or left out) has the same key.
Shared by the batch jobs (``gtp.service.batch``) and the HTTP results cache
(``gtp.service.http``): the cache needs the key, not the job machinery.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from gtp.core.schemas.design import DesignDocument

# gtp's own package root (never a same-named folder elsewhere on sys.path).
_ROOT = Path(__file__).resolve().parents[1]
# Source trees whose change can change a task's result; the routes and CLI cannot.
_RESULT_CODE = ("analysis", "solvers", "core", "errors.py")


@lru_cache(maxsize=1)
def code_version() -> str:
    """Package version plus a hash of every source file that can influence a result."""
    digest = hashlib.sha256()
    for tree in _RESULT_CODE:
        files = [_ROOT / tree] if tree.endswith(".py") else sorted((_ROOT / tree).rglob("*.py"))
        for path in files:
            digest.update(str(path.relative_to(_ROOT)).encode())
            digest.update(path.read_bytes())
    try:
        package = version("gtp")
    except PackageNotFoundError:
        package = "unknown"
    return f"{package}+{digest.hexdigest()[:16]}"


def canonical_json(doc: DesignDocument) -> str:
    """A validated design as sorted, compact JSON (defaults filled in): the cache identity."""
    data = doc.model_dump(mode="json", by_alias=True, exclude_none=True)
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def content_key(design: str, task: str) -> str:
    """The cache key of ``task`` on the :func:`canonical_json` text ``design``."""
    return hashlib.sha256(f"{code_version()}\0{task}\0{design}".encode()).hexdigest()
