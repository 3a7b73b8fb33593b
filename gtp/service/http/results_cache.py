"""Synchronous analyses answered from memory when the same design was analysed before.

Keyed like batch results, by the content hash of (canonical design, task, code version), so a
design spelt differently but meaning the same hits the same entry. Per process, bounded (least
recently used entries are dropped); calls with options (e.g. ``series``) are not cached. Opt-in
(``GTP_SYNC_CACHE=N``): the default server recomputes every request. Entries are the response's
JSON text, serialised once.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

from gtp.core.content import canonical_json, content_key
from gtp.core.schemas.design import DesignDocument


class ResultCache:
    def __init__(self, size: int) -> None:
        self.size = size
        self._entries: OrderedDict[str, str] = OrderedDict()
        self._lock = threading.Lock()

    def resize(self, size: int) -> None:
        with self._lock:
            self.size = size
            while len(self._entries) > size:
                self._entries.popitem(last=False)

    def key(self, kind: str, design: DesignDocument, options: dict[str, Any]) -> str | None:
        """The entry's key, or None when this call is not cached (cache off, options given)."""
        if self.size == 0 or any(v is not None for v in options.values()):
            return None
        return content_key(canonical_json(design), kind)

    def get(self, key: str | None) -> str | None:
        if key is None:
            return None
        with self._lock:
            hit = self._entries.get(key)
            if hit is not None:
                self._entries.move_to_end(key)
            return hit

    def put(self, key: str | None, text: str) -> None:
        if key is None:
            return
        with self._lock:
            self._entries[key] = text
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)


# Off unless Settings.sync_cache (GTP_SYNC_CACHE) asks for it; create_app sizes it.
SYNC_RESULTS = ResultCache(0)
