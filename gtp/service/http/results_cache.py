"""Synchronous analyses answered from memory when the same design was analysed before.

Keyed like batch results, by the content hash of (canonical design, task, code version), so a
design spelt differently but meaning the same hits the same entry. Per process, bounded (least
recently used entries are dropped); calls with options (e.g. ``series``) are not cached. Opt-in
(``GTP_SYNC_CACHE=N``): the default server recomputes every request.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from pydantic import BaseModel

from gtp.service.content import canonical_json, content_key
from gtp.service.schemas.design import DesignDocument

Runner = Callable[..., BaseModel]


class ResultCache:
    def __init__(self, size: int) -> None:
        self.size = size
        self._entries: OrderedDict[str, BaseModel] = OrderedDict()
        self._lock = threading.Lock()

    def resize(self, size: int) -> None:
        with self._lock:
            self.size = size
            while len(self._entries) > size:
                self._entries.popitem(last=False)

    def run(self, run_task: Runner, kind: str, design: DesignDocument,
            **options: Any) -> BaseModel:
        """``run_task(kind, design, **options)``, from memory when already computed."""
        if self.size == 0 or any(v is not None for v in options.values()):
            return run_task(kind, design, **options)
        key = content_key(canonical_json(design), kind)
        with self._lock:
            hit = self._entries.get(key)
            if hit is not None:
                self._entries.move_to_end(key)
                return hit
        result = run_task(kind, design)
        with self._lock:
            self._entries[key] = result
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)
        return result


# Off unless Settings.sync_cache (GTP_SYNC_CACHE) asks for it; create_app sizes it.
SYNC_RESULTS = ResultCache(0)
