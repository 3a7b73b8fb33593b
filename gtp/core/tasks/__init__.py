"""The task registry: every analysis task once, for the CLI, the REST routes, the jobs and analyze.

:data:`TASKS` maps a task's name to its :class:`Task` entry. From the entries alone
``gtp.service.cli.main`` builds ``gtp NAME FILE [options]``, ``gtp.service.http.routes.analysis``
builds ``POST /v1/NAME`` (options as query parameters), the batch jobs accept ``NAME`` in
``"tasks"`` (options in ``"options"``), ``analyze`` runs the tasks marked ``in_analyze`` and the
Python API (``gtp.api``) runs the same runners, so every front end gives the same answer.
Runners, response models and table formatters are named by ``"module:attribute"`` and imported
on first use: building the CLI parser imports no solver.

How to add a task (e.g. ``design``): three pieces, nothing else to register.

1. Its maths in ``gtp/analysis/`` or ``gtp/solvers/`` (numpy in, frozen dataclasses out).
2. Its response model (pydantic) in ``gtp/service/schemas/<name>.py`` and its runner
   ``run(ctx: DesignContext, **options) -> model`` in ``gtp/core/tasks/<name>.py`` (the runner
   turns the maths' dataclasses into the model; no maths there).
3. One entry in :data:`TASKS`::

       "design": Task(
           "design", "synthesise edge weights that maximise the robustness margin",
           runner="gtp.core.tasks.design:run",
           response="gtp.core.schemas.synthesis:DesignResponse",
           options=(Option("out", "--out", "also write the new design document to NEW.json",
                           metavar="NEW.json", http=False, runner=False),),
           cli_finish="gtp.service.cli.design:write_out",
       ),

   That gives ``gtp design FILE [--out NEW.json]``, ``POST /v1/design`` and the job task
   ``design``. The Python function ``gtp.design`` is a wrapper in ``gtp/api.py`` (see its module
   docstring) with its result class in ``gtp/results.py``, exported in ``gtp/__init__.py``.

How to add an option (e.g. ``--sweep EPS_MIN EPS_MAX [K]`` to margins): one :class:`Option` in
the task's ``options`` and the keyword in its runner::

    Option("sweep", "--sweep", "alpha, beta and alpha_upper at K log-spaced bounds",
           annotation=Annotated[list[float], Field(min_length=2, max_length=3)],
           value=float, nargs="+", metavar="EPS")

``annotation`` validates the value from every front end (CLI: ``error: --sweep: ...``, exit 2;
REST: 422 naming the query parameter; Python: InvalidDesign from ``gtp.margins(..., sweep=...)``
once the keyword is added to that function in ``gtp/api.py``).
Batch jobs take the same REST options per task (``"options": {"simulate": {"series": 100}}``
in ``POST /v1/jobs``, checked the same way, part of the result's cache key).

``http=False`` keeps an option on the command line only (the document already carries it, or
it is about local files); ``runner=False`` keeps it out of the runner's keywords
(``cli_finish`` receives every option). A text rendering is ``table=`` (``"module:function"``
taking the response model, returning a string): it adds ``--format json|table`` to the command
(e.g. ``table="gtp.service.cli.tables:margins"`` for margins).
"""

from __future__ import annotations

import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from importlib import import_module
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, Field, TypeAdapter, ValidationError

from gtp.core.schemas.design import DesignDocument
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign


def resolve(reference: str) -> Any:
    """``"package.module:attribute"`` -> the attribute (imported on first use)."""
    module, _, attribute = reference.partition(":")
    return getattr(import_module(module), attribute)


@dataclass(frozen=True)
class Option:
    """One task option: a CLI flag, a REST query parameter and a runner keyword, all ``name``.

    ``annotation`` (a pydantic type, constraints included) validates a given value on every front
    end; not given is always None (the runner's default, usually the document's field).
    ``value``, ``nargs`` and ``metavar`` tell argparse how to read it from the command line.
    """

    name: str
    flag: str
    help: str
    annotation: Any = str
    value: Callable[[str], Any] = str
    nargs: int | str | None = None
    metavar: str | None = None
    http: bool = True
    runner: bool = True
    expects: str | None = None  # the whole rule in words, for one-line messages (unions)

    @property
    def adapter(self) -> TypeAdapter[Any]:
        return _adapter(self.annotation)

    def validate(self, value: Any, where: str) -> Any:
        """``value`` checked against ``annotation`` (strictly: a JSON number is never a string
        or a bool), or InvalidDesign naming ``where`` in one line (``expects`` when set)."""
        if value is None:
            return None
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            value = int(value)  # numpy integers from Python callers are integers
        try:
            return self.adapter.validate_python(value, strict=True)
        except ValidationError as err:
            from gtp.core.validation import clip, describe_validation_error

            if self.expects is not None:
                given = " ".join(map(str, value)) if isinstance(value, list) else str(value)
                raise InvalidDesign(where, f"must be {self.expects}, got {clip(given)}"
                                    ) from None
            raise InvalidDesign(where, describe_validation_error(err)) from None


@cache
def _adapter(annotation: Any) -> TypeAdapter[Any]:
    return TypeAdapter(annotation)


@dataclass(frozen=True)
class Task:
    """One analysis task and everything each front end needs to offer it."""

    name: str
    summary: str
    runner: str  # "module:function", run(ctx: DesignContext, **options) -> response model
    response: str  # "module:Model", the pydantic response model (for OpenAPI and the API)
    options: tuple[Option, ...] = ()
    exclude_none: bool = False  # drop null keys from the JSON (optional sections)
    progress: bool = False  # the runner takes progress=(done, total) -> None
    in_analyze: bool = False  # a part of `analyze` (run on the same DesignContext)
    table: str | None = None  # "module:function" rendering the model as text (--format table)
    cli_finish: str | None = None  # "module:function"(model, options) after printing, CLI only
    inline_agents: int = 0  # REST: designs this small are answered on the event loop

    def run(self, ctx: DesignContext, **options: Any) -> BaseModel:
        result: BaseModel = resolve(self.runner)(ctx, **options)
        return result

    @property
    def http_options(self) -> tuple[Option, ...]:
        return tuple(o for o in self.options if o.http)

    def runner_options(self, given: dict[str, Any]) -> dict[str, Any]:
        runner = {o.name for o in self.options if o.runner}
        return {k: v for k, v in given.items() if k in runner}


# A number option: a finite JSON number > 0 (an integer is a number; a string or a bool is not).
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]


def _one_as_scalar(bound: float | list[float]) -> float | list[float]:
    """``--bound 0.02`` reads as a list of one: it means the scalar bound for every agent."""
    return bound[0] if isinstance(bound, list) and len(bound) == 1 else bound


SERIES = Option(
    "series", "--series",
    "also output every agent's position at K+1 equally spaced times (K >= 1)",
    annotation=Annotated[int, Field(ge=1, le=100_000)], value=int, metavar="K",
)

TASKS: dict[str, Task] = {
    "spectrum": Task(
        "spectrum", "eigenvalues of -L, feasible pairs, critical gains and patterns",
        runner="gtp.core.tasks.spectrum:run",
        response="gtp.core.schemas.spectrum:SpectrumResponse",
        in_analyze=True, table="gtp.service.cli.tables:spectrum", inline_agents=32,
    ),
    "margins": Task(
        "margins", "worst-case drift, certified bound, robustness margin and sensitivities",
        runner="gtp.core.tasks.margins:run",
        response="gtp.core.schemas.margins:MarginsResponse",
        options=(
            Option("bound", "--bound",
                   "|dtheta_i| <= EPS (rad): one value or one per agent "
                   "(overrides uncertainty.bound)",
                   annotation=Annotated[Positive | list[Positive],
                                        AfterValidator(_one_as_scalar)], value=float,
                   nargs="+", metavar="EPS", http=False,
                   expects="a finite number > 0 (rad), or one per agent"),
            Option("pair", "--pair", "index of the feasible pair (overrides pair)",
                   annotation=int, value=int, metavar="K", http=False),
            Option("sweep", "--sweep",
                   "EPS_MIN EPS_MAX [K]: alpha, beta and alpha_upper at K log-spaced bounds "
                   "(rad, K = 9 by default)",
                   annotation=Annotated[list[Positive], Field(min_length=2, max_length=3)],
                   value=float, nargs="+", metavar="EPS",
                   expects="EPS_MIN EPS_MAX [K]: finite numbers > 0 (rad, K a count)"),
        ),
        in_analyze=True, table="gtp.service.cli.tables:margins",
    ),
    "simulate": Task(
        "simulate", "simulate DOB, ISC, MRAC and fixed gains against the reference; metrics",
        runner="gtp.core.tasks.simulate:run",
        response="gtp.core.schemas.simulation:SimulateResponse",
        options=(SERIES,), exclude_none=True, progress=True,
        table="gtp.service.cli.tables:simulate",
    ),
    "analyze": Task(
        "analyze", "spectrum + margins + simulation in one document",
        runner="gtp.core.tasks.analyze:run",
        response="gtp.core.schemas.simulation:AnalyzeResponse",
        options=(
            Option("plots", "--plots", "write the paper's figures as PNG files into DIR",
                   metavar="DIR", http=False),
            Option("html", "--html", "also write the interactive, self-contained HTML report "
                                     "to PATH", metavar="PATH", http=False),
            SERIES,
        ),
        exclude_none=True, progress=True,
    ),
    "design": Task(
        "design", "edge weights that make the pattern most robust at the same time scale",
        runner="gtp.core.tasks.design:run",
        response="gtp.core.schemas.synthesis:DesignResponse",
        options=(Option("out", "--out", "also write the design document with the new weights "
                                        "to NEW.json", metavar="NEW.json", http=False,
                        runner=False),),
        cli_finish="gtp.service.cli.design:write_out",
    ),
}


# Called as observer(kind, seconds, error or None) after each task run in this process; the HTTP
# app registers its metrics here (gtp.service.http.observability), the CLI registers nothing.
TASK_OBSERVERS: list[Callable[[str, float, BaseException | None], None]] = []


def run_task(kind: str, design: DesignDocument | DesignContext, **options: Any) -> BaseModel:
    """Run task ``kind`` on a design (or a shared context) with the runner's ``options``."""
    ctx = design if isinstance(design, DesignContext) else DesignContext(design)
    start, error = time.perf_counter(), None
    try:
        return TASKS[kind].run(ctx, **options)
    except BaseException as exc:
        error = exc
        raise
    finally:
        for observe in TASK_OBSERVERS:
            observe(kind, time.perf_counter() - start, error)
