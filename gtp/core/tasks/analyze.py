"""The `analyze` task: every task marked ``in_analyze`` (spectrum, margins) + the simulation, on
one DesignContext so the spectrum and pairs are computed once.

Figures and the HTML report are drawn above the core, from the same run
(:func:`gtp.figures.analysis.analyze_with_files`, which the CLI's ``--plots``/``--html`` and
``gtp.analyze(plots=..., html=...)`` use): :func:`analysis` hands back the simulation run they
draw.
"""

from __future__ import annotations

from typing import Any

from gtp.core.schemas.simulation import AnalyzeResponse
from gtp.core.tasks import TASKS, run_task
from gtp.core.tasks.context import DesignContext
from gtp.core.tasks.simulate import response, run_simulation
from gtp.solvers.comparison import DEFAULT_SEGMENTS, Progress, SimulationRun


def analysis(ctx: DesignContext, series: int | None = None, progress: Progress | None = None,
             samples: int = DEFAULT_SEGMENTS) -> tuple[AnalyzeResponse, SimulationRun]:
    """The analysis and its simulation run; without ``series`` (K, or ``simulation.series``)
    the run has ``samples`` output segments (figures ask for more than the metrics need)."""
    parts: dict[str, Any] = {name: run_task(name, ctx) for name, task in TASKS.items()
                             if task.in_analyze}
    k = series if series is not None else ctx.design.simulation.series
    sim_run = run_simulation(ctx, k or samples, progress)
    result = AnalyzeResponse(**parts, simulate=response(ctx, sim_run, with_series=k is not None))
    return result, sim_run


def run(ctx: DesignContext, series: int | None = None, progress: Progress | None = None
        ) -> AnalyzeResponse:
    return analysis(ctx, series, progress)[0]
