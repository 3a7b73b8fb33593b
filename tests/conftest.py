"""Shared fixtures: the paper's design (section 4) as a Laplacian and a document."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from analysis.rotation import unit_axis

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
