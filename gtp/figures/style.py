"""One style per system for every figure (matplotlib in gtp.figures.plot and gtp.figures.paper,
plotly in gtp.figures.report): colour, label, dash and width.

The controllers' styles are their registry entries' (:data:`gtp.analysis.controllers.REGISTRY`),
so a registered controller is drawn like the others. Distinct in colour and in dash, so
overlapping lines and greyscale prints stay apart. Colours are hex strings, which both libraries
read (matplotlib's tab10 colours)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

from gtp.analysis.controllers import REGISTRY, LineStyle, names

REFERENCE = LineStyle("#000000", (0, (4, 2)), "dash", 0.9, 1.0, -1)


@dataclass(frozen=True)
class SystemStyle(LineStyle):
    """A system's line style with its label in legends and tables."""

    label: str


def style(system: str) -> SystemStyle:
    """The reference's or a registered controller's style."""
    label, line = ("reference", REFERENCE) if system == "reference" else (
        REGISTRY[system].label, REGISTRY[system].style)
    return SystemStyle(**asdict(line), label=label)


def systems() -> tuple[str, ...]:
    """The reference, then every registered controller."""
    return ("reference", *names())


def draw_order(drawn: Iterable[str]) -> list[str]:
    """Wider lines are drawn first, so a series lying on another still shows at its edges."""
    return sorted(drawn, key=lambda s: style(s).order)


def system_color(system: str) -> str:
    return style(system).color


def system_label(system: str) -> str:
    return style(system).label


def matplotlib_style(system: str) -> dict[str, Any]:
    """``color``, ``linestyle`` and ``label`` keyword arguments of ``Axes.plot``."""
    s = style(system)
    return {"color": s.color, "linestyle": s.linestyle, "label": s.label}
