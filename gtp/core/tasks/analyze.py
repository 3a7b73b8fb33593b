"""The `analyze` task: every task marked ``in_analyze`` (spectrum, margins) + the simulation
(+ figures, + the HTML report), on one DesignContext so the spectrum and pairs are computed once."""

from __future__ import annotations

from pathlib import Path

from gtp.core.schemas.simulation import AnalyzeResponse
from gtp.core.tasks import TASKS, run_task
from gtp.core.tasks.context import DesignContext
from gtp.core.tasks.simulate import response, run_simulation
from gtp.figures import report  # light: plotly is imported only when a report is drawn
from gtp.figures.report import REPORT_SEGMENTS
from gtp.solvers.comparison import DEFAULT_SEGMENTS, Progress

PLOT_SEGMENTS = 2000  # samples of the figures' time axes when no --series is given


def run(ctx: DesignContext, plots: str | None = None, series: int | None = None,
        progress: Progress | None = None, html: str | None = None) -> AnalyzeResponse:
    """``html``: also write the report (:mod:`gtp.figures.report`) to that path."""
    parts = {name: run_task(name, ctx).model_dump(mode="json")
             for name, task in TASKS.items() if task.in_analyze}
    k = series if series is not None else ctx.design.simulation.series
    segments = k or max(PLOT_SEGMENTS if plots else DEFAULT_SEGMENTS,
                        REPORT_SEGMENTS if html else DEFAULT_SEGMENTS)
    if plots is not None:
        from gtp.figures import paper as figures  # matplotlib only when figures are asked for

        figures.prepare_directory(Path(plots))
    if html is not None:
        report.prepare_path(Path(html))
    sim_run = run_simulation(ctx, segments, progress)
    files = None if plots is None else figures.write_figures(ctx, sim_run, Path(plots))
    if html is not None:
        report.write_report(Path(html), report.build_report(ctx, sim_run, parts["spectrum"],
                                                            parts["margins"]))
    return AnalyzeResponse(**parts, simulate=response(ctx, sim_run, with_series=k is not None),
                           plots=files, report=html)
