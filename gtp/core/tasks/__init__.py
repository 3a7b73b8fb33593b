"""The task registry: every analysis task once, for the CLI, the REST routes, the jobs, analyze
and the Python API.

:data:`TASKS` maps a task's name to its :class:`Task` entry. From the entries alone the CLI
builds ``gtp NAME FILE [options]``, the HTTP service builds ``POST /v1/NAME`` (options as query
parameters, the result class as the OpenAPI response), the batch jobs accept ``NAME`` in
``"tasks"`` (options in ``"options"``), ``analyze`` runs the tasks marked ``in_analyze`` and the
Python API (``gtp.api``) runs the same runners, so every front end gives the same answer.
Runners and result classes are named by ``"module:attribute"`` and imported on first use:
building the CLI parser imports no solver. The registry names nothing above the core.

How to add a task (e.g. ``design``): four files, nothing else to register.

1. Its maths in ``gtp/analysis/`` or ``gtp/solvers/`` (numpy in, frozen dataclasses out; a task
   built from existing maths needs none).
2. Its module ``gtp/core/tasks/<name>.py`` (or a schema in ``gtp/core/schemas/``, as the paper's
   tasks have): its result, a :class:`gtp.core.results.Result` (pydantic) whose fields carry a
   ``description`` each (they are the OpenAPI document) and Python types (``ComplexNumber``,
   ``FloatArray``... of :mod:`gtp.core.schemas.common`), and its runner
   ``run(ctx: DesignContext, **options) -> Result`` (the maths' dataclasses into the result; no
   maths there).
3. One entry in :data:`TASKS` (this file)::

       "design": Task(
           "design", "synthesise edge weights that maximise the robustness margin",
           runner="gtp.core.tasks.design:run",
           response="gtp.core.schemas.synthesis:DesignResponse",
       ),

   That gives ``gtp design FILE``, ``POST /v1/design`` and the job task ``design``.
4. Its Python function in ``gtp/api.py`` (``return _run(DesignResult, "design", design, ...)``,
   see that module's docstring) and its names in ``_EXPORTS``/``__all__`` of
   ``gtp/__init__.py``.

What is the CLI's alone stays in ``gtp/service/cli/``: a text rendering (``--format table``) is
a function in ``gtp/service/cli/tables.py`` listed in its ``TABLES``; options about local files
(``gtp design --out``, ``gtp analyze --plots/--html``) are in ``gtp/service/cli/tasks.py``.
``plot()`` of a result is a function in ``gtp/figures/plot.py`` listed in its ``register()``.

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
``http=False`` keeps an option on the command line and in Python only (the document already
carries it).
"""

from __future__ import annotations

import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from importlib import import_module
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import AfterValidator, Field, TypeAdapter, ValidationError

from gtp.analysis.probabilistic import MAX_SAMPLES
from gtp.errors import InvalidDesign

if TYPE_CHECKING:  # the registry is read at every start-up (`gtp --help`): no schema imported
    from gtp.core.results import Result
    from gtp.core.schemas.design import DesignDocument
    from gtp.core.tasks.context import DesignContext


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
    runner: str  # "module:function", run(ctx: DesignContext, **options) -> its Result
    response: str  # "module:Class", the task's Result class (OpenAPI, the Python API)
    options: tuple[Option, ...] = ()
    progress: bool = False  # the runner takes progress=(done, total) -> None
    in_analyze: bool = False  # a part of `analyze` (run on the same DesignContext)
    inline_agents: int = 0  # REST: designs this small are answered on the event loop

    def run(self, ctx: DesignContext, **options: Any) -> Result:
        result: Result = resolve(self.runner)(ctx, **options)
        return result

    @property
    def result(self) -> type[Result]:
        """The result class (imported on first use)."""
        cls: type[Result] = resolve(self.response)
        return cls

    @property
    def exclude_none(self) -> bool:
        """The JSON drops null keys (optional sections): the result class says."""
        return self.result.exclude_none

    @property
    def http_options(self) -> tuple[Option, ...]:
        return tuple(o for o in self.options if o.http)

    def runner_options(self, given: dict[str, Any]) -> dict[str, Any]:
        """The options this task's runner takes, from ``given`` (which may hold others)."""
        runner = {o.name for o in self.options}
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
        in_analyze=True, inline_agents=32,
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
        in_analyze=True,
    ),
    "delay": Task(
        "delay", "growth, delay margin h*, per-edge worst case and delay-aware gains under "
                 "communication delay",
        runner="gtp.core.tasks.delay:run",
        response="gtp.core.schemas.delay:DelayResponse",
        options=(
            Option("bound", "--bound", "uniform delay H (s) of the reported growth "
                                       "(overrides delay.bound)",
                   annotation=Positive, value=float, metavar="H", http=False,
                   expects="a finite number > 0 (s)"),
            Option("pair", "--pair", "index of the feasible pair (overrides pair)",
                   annotation=int, value=int, metavar="K", http=False),
            Option("sweep", "--sweep",
                   "H_MIN H_MAX [K]: the growth at K log-spaced delays (s, K = 9 by default)",
                   annotation=Annotated[list[Positive], Field(min_length=2, max_length=3)],
                   value=float, nargs="+", metavar="H",
                   expects="H_MIN H_MAX [K]: finite numbers > 0 (s, K a count)"),
        ),
        in_analyze=True,
    ),
    "simulate": Task(
        "simulate", "simulate DOB, ISC, MRAC and fixed gains against the reference; metrics",
        runner="gtp.core.tasks.simulate:run",
        response="gtp.core.schemas.simulation:SimulateResponse",
        options=(SERIES,), progress=True,
    ),
    "probabilistic": Task(
        "probabilistic", "loss probability under random gain errors, degradation curve, eps_q",
        runner="gtp.core.tasks.probabilistic:run",
        response="gtp.core.schemas.probabilistic:ProbabilisticResponse",
        options=(
            Option("samples", "--samples", "number of samples N (overrides "
                   "probabilistic.samples; default: the Chernoff count for its accuracy)",
                   annotation=Annotated[int, Field(ge=1, le=MAX_SAMPLES)], value=int,
                   metavar="N"),
            Option("confidence", "--confidence", "confidence C of the Clopper-Pearson "
                   "intervals, in (0, 1) (overrides probabilistic.confidence)",
                   annotation=Annotated[float, Field(gt=0, lt=1)], value=float, metavar="C"),
            Option("risk", "--risk", "risk Q: eps_q is the largest eps whose upper bound is "
                   "<= Q, in (0, 1) (overrides probabilistic.risk)",
                   annotation=Annotated[float, Field(gt=0, lt=1)], value=float, metavar="Q"),
        ),
    ),
    "analyze": Task(
        "analyze", "spectrum + margins + simulation in one document",
        runner="gtp.core.tasks.analyze:run",
        response="gtp.core.schemas.simulation:AnalyzeResponse",
        options=(SERIES,), progress=True,
    ),
    "design": Task(
        "design", "edge weights that make the pattern most robust at the same time scale",
        runner="gtp.core.tasks.design:run",
        response="gtp.core.schemas.synthesis:DesignResponse",
    ),
}


# Called as observer(kind, seconds, error or None) after each task run in this process; the HTTP
# app registers its metrics here (gtp.service.http.observability), the CLI registers nothing.
TASK_OBSERVERS: list[Callable[[str, float, BaseException | None], None]] = []


def run_task(task: str | Task, design: DesignDocument | DesignContext, **options: Any) -> Result:
    """Run a task (its name, or its entry) on a design (or a shared context) with the runner's
    ``options``."""
    from gtp.core.tasks.context import DesignContext

    entry = TASKS[task] if isinstance(task, str) else task
    ctx = design if isinstance(design, DesignContext) else DesignContext(design)
    start, error = time.perf_counter(), None
    try:
        return entry.run(ctx, **options)
    except BaseException as exc:
        error = exc
        raise
    finally:
        for observe in TASK_OBSERVERS:
            observe(entry.name, time.perf_counter() - start, error)
