"""Shared fixtures: the paper's design (section 4) as a Laplacian and a document."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gtp.analysis.rotation import unit_axis

ROOT = Path(__file__).resolve().parent.parent
PAPER_JSON = ROOT / "examples" / "paper.json"

PAPER_AXIS = unit_axis([1.0, 2.0, 3.0])
PAPER_X0 = np.array([[15, 4, 0], [5, 3, 0], [8, 5, 0], [13, 19, 0], [6, 3, 0]], dtype=float)

PAPER_L = np.array(
    [
        [1.5, -1.0, -0.5, 0.0, 0.0],
        [0.0, 1.5, -1.5, 0.0, 0.0],
        [0.0, 0.0, 1.5, -1.5, 0.0],
        [-1.0, -1.0, 0.0, 2.0, 0.0],
        [0.0, 0.0, 0.0, -2.0, 2.0],
    ]
)


@pytest.fixture
def paper_laplacian() -> np.ndarray:
    return PAPER_L.copy()


@pytest.fixture
def paper_document() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(PAPER_JSON.read_text())
    return doc


def modules_loaded_by(statements: str, modules: tuple[str, ...]) -> tuple[list[str], str]:
    """Run ``statements`` in a fresh interpreter: which of ``modules`` it imported, and what it
    printed on stdout (keeps the CLI's start-up light, import by import)."""
    code = (f"import sys\n{statements}\n"
            f"sys.stderr.write(repr([m for m in {modules!r} if m in sys.modules]))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded: list[str] = ast.literal_eval(run.stderr.strip().splitlines()[-1])
    return loaded, run.stdout


@pytest.fixture(scope="session")
def image_wheels() -> Iterator[Path]:
    """gtp's wheel built once per run as the Dockerfile's first stage builds it (no deps). Shared
    by the tests: one that runs a command deleting its wheelhouse (the image's install step
    does) must run it on a copy."""
    from tests.install import build_image_wheels

    with tempfile.TemporaryDirectory(prefix="gtp-image-") as tmp:
        yield build_image_wheels(Path(tmp))
