"""Shared fixtures (nothing imports this module: shared code lives in tests/helpers.py)."""

from __future__ import annotations

import contextlib
import io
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


def _cli_json(*argv: str) -> dict[str, Any]:
    from gtp.service.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(list(argv)) == 0
    doc: dict[str, Any] = json.loads(out.getvalue())
    return doc


@pytest.fixture(scope="session")
def paper_margins() -> dict[str, Any]:
    """`gtp margins examples/paper.json` (the paper's section 4 numbers), solved once per run:
    the tests that read it do not solve it again."""
    return _cli_json("margins", str(PAPER_JSON))


@pytest.fixture(scope="session")
def paper_margins_mirror() -> dict[str, Any]:
    """`gtp margins examples/paper.json --bound 0.02 --pair 1` (the mirror pair), once per run."""
    return _cli_json("margins", str(PAPER_JSON), "--bound", "0.02", "--pair", "1")
