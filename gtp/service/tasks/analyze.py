"""The `analyze` task: every task marked ``in_analyze`` (spectrum, margins) + the simulation
(+ figures), on one DesignContext so the spectrum and pairs are computed once."""

from __future__ import annotations

from pathlib import Path

from gtp.service.schemas.simulation import AnalyzeResponse
from gtp.service.tasks import TASKS, run_task
from gtp.service.tasks.context import DesignContext
from gtp.service.tasks.simulate import DEFAULT_SEGMENTS, Progress, response, run_simulation

PLOT_SEGMENTS = 2000  # samples of the figures' time axes when no --series is given


def run(ctx: DesignContext, plots: str | None = None, series: int | None = None,
        progress: Progress | None = None) -> AnalyzeResponse:
    parts = {name: run_task(name, ctx).model_dump(mode="json")
             for name, task in TASKS.items() if task.in_analyze}
    k = series if series is not None else ctx.design.simulation.series
    segments = k or (PLOT_SEGMENTS if plots else DEFAULT_SEGMENTS)
    if plots is not None:
        from gtp.service import plots as figures  # matplotlib only when figures are asked for

        figures.prepare_directory(Path(plots))
    sim_run = run_simulation(ctx, segments, progress)
    files = None if plots is None else figures.write_figures(ctx, sim_run, Path(plots))
    return AnalyzeResponse(**parts, simulate=response(ctx, sim_run, with_series=k is not None),
                           plots=files)
