"""`analyze` with its figures and HTML report: the task's result plus the files drawn from the
same simulation run (``gtp analyze --plots DIR --html PATH``, ``gtp.analyze(plots=, html=)``).

The core's task computes; drawing is this layer's: paths are checked before anything is
computed, the run is sampled finely enough for the figures, and the result names the files.
"""

from __future__ import annotations

from pathlib import Path

from gtp.core.schemas.simulation import AnalyzeResponse
from gtp.core.tasks.analyze import analysis
from gtp.core.tasks.context import DesignContext
from gtp.figures import report
from gtp.solvers.comparison import DEFAULT_SEGMENTS, Progress

PLOT_SEGMENTS = 2000  # samples of the figures' time axes when no --series is given


def analyze_with_files(ctx: DesignContext, series: int | None = None,
                       progress: Progress | None = None, *, plots: str | None = None,
                       html: str | None = None) -> AnalyzeResponse:
    """The analysis; ``plots``: also the paper's figures as PNG files in that directory,
    ``html``: also the report at that path (:mod:`gtp.figures.report`)."""
    if plots is not None:
        from gtp.figures import paper  # matplotlib only when figures are asked for

        paper.prepare_directory(Path(plots))
    if html is not None:
        report.prepare_path(Path(html))
    samples = max(PLOT_SEGMENTS if plots else DEFAULT_SEGMENTS,
                  report.REPORT_SEGMENTS if html else DEFAULT_SEGMENTS)
    result, run = analysis(ctx, series, progress, samples)
    files = None if plots is None else paper.write_figures(ctx, run, Path(plots))
    if html is not None:
        report.write_report(Path(html), report.build_report(
            ctx, run, result.spectrum, result.margins, result.delay,
            report.probabilistic_for(ctx)))
    return result.model_copy(update={"plots": files, "report": html})
