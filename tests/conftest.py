"""Shared fixtures (nothing imports this module: shared code lives in tests/helpers.py)."""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.helpers import PAPER_JSON, PAPER_L, build_image_wheels


@pytest.fixture
def paper_laplacian() -> np.ndarray:
    return PAPER_L.copy()


@pytest.fixture
def paper_document() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(PAPER_JSON.read_text())
    return doc


@pytest.fixture(scope="session")
def image_wheels() -> Iterator[Path]:
    """gtp's wheel built once per run as the Dockerfile's first stage builds it (no deps). Shared
    by the tests: one that runs a command deleting its wheelhouse (the image's install step
    does) must run it on a copy."""
    with tempfile.TemporaryDirectory(prefix="gtp-image-") as tmp:
        yield build_image_wheels(Path(tmp))
