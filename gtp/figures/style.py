"""One style per system for every figure (matplotlib in gtp.figures.plot and gtp.figures.paper,
plotly in gtp.figures.report): colour, label, dash and width.

Distinct in colour and in dash, so overlapping lines and greyscale prints stay apart. Colours are
hex strings, which both libraries read (they are matplotlib's tab10 colours)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class SystemStyle:
    """``linestyle`` for matplotlib (a name or an (offset, on-off) pattern), ``dash`` the
    matching plotly name; ``width`` the matplotlib line width, ``error_width`` plotly's in the
    report's distance panel."""

    label: str
    color: str
    linestyle: str | tuple[float, tuple[float, ...]]
    dash: str
    width: float
    error_width: float


SYSTEMS = ("reference", "dob", "isc", "mrac", "fixed")
STYLES: dict[str, SystemStyle] = {
    "reference": SystemStyle("reference", "#000000", (0, (4, 2)), "dash", 0.9, 1.0),
    # DOB and ISC often coincide: DOB's wide line lies beneath ISC's dots in the paper figures,
    # ISC is drawn wide beneath DOB in the report, so both stay visible.
    "dob": SystemStyle("DOB", "#1f77b4", "-", "solid", 2.6, 1.5),
    "isc": SystemStyle("ISC", "#ff7f0e", (0, (1, 1.5)), "dot", 1.4, 4.5),
    "mrac": SystemStyle("MRAC", "#2ca02c", "-.", "dashdot", 1.4, 1.5),
    "fixed": SystemStyle("fixed gains", "#d62728", (0, (6, 2, 1, 2)), "longdash", 1.0, 1.5),
}
UNKNOWN = "#333333"  # a system without a style (none today)
# Wider lines are drawn first, so a series lying on another still shows at its edges.
DRAW_ORDER = ("fixed", "mrac", "dob", "isc")


def system_color(system: str) -> str:
    return STYLES[system].color if system in STYLES else UNKNOWN


def system_label(system: str) -> str:
    return STYLES[system].label if system in STYLES else system


def matplotlib_style(system: str) -> dict[str, Any]:
    """``color``, ``linestyle`` and ``label`` keyword arguments of ``Axes.plot``."""
    style = STYLES[system]
    return {"color": style.color, "linestyle": style.linestyle, "label": style.label}
