"""`gtp TASK FILE [options]` for every task of the registry (:data:`gtp.core.tasks.TASKS`).

Options come from the task's entry; ``--format json|table`` when the task has a text rendering
(:data:`gtp.service.cli.tables.TABLES`); the options about local files, which only the command
line has, are in :data:`LOCAL` here.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from gtp.core.loading import load_design
from gtp.core.results import Result
from gtp.core.schemas.design import DesignDocument
from gtp.core.tasks import Option, Task, run_task
from gtp.core.tasks.context import DesignContext
from gtp.service.cli.design import write_document
from gtp.service.cli.output import emit_json, progress_bar, write_stdout
from gtp.service.cli.tables import TABLES


@dataclass(frozen=True)
class Local:
    """What the command line adds to a task: options about local files, the run that writes
    them (instead of the plain task, when one of them is given) and a step after printing."""

    options: tuple[Option, ...]
    run: Callable[[DesignDocument, dict[str, Any], dict[str, Any]], Result] | None = None
    finish: Callable[[Result, dict[str, Any]], None] | None = None


def _analyze_with_files(design: DesignDocument, options: dict[str, Any],
                        local: dict[str, Any]) -> Result:
    from gtp.figures.analysis import analyze_with_files  # the figure modules: only when asked

    return analyze_with_files(DesignContext(design), **options, plots=local["plots"],
                              html=local["html"])


def _write_out(result: Result, local: dict[str, Any]) -> None:
    from gtp.core.schemas.synthesis import DesignResponse  # `gtp design` alone needs it

    assert isinstance(result, DesignResponse)
    write_document(local["out"], result.design)


LOCAL: dict[str, Local] = {
    "analyze": Local((Option("plots", "--plots", "write the paper's figures as PNG files into DIR",
                             metavar="DIR"),
                      Option("html", "--html", "also write the interactive, self-contained HTML "
                                               "report to PATH", metavar="PATH")),
                     run=_analyze_with_files),
    "design": Local((Option("out", "--out", "also write the design document with the new "
                                            "weights to NEW.json", metavar="NEW.json"),),
                    finish=_write_out),
}
_NOTHING = Local(())


def configure(parser: argparse.ArgumentParser, task: Task) -> None:
    parser.add_argument("file", help="design document (JSON or YAML, '-' for stdin)")
    for option in (*LOCAL.get(task.name, _NOTHING).options, *task.options):
        parser.add_argument(option.flag, dest=option.name, type=option.value, nargs=option.nargs,
                            metavar=option.metavar, default=None, help=option.help)
    if task.name in TABLES:
        parser.add_argument("--format", choices=["json", "table"], default="json")
    parser.set_defaults(handler=partial(main, task))


def main(task: Task, args: argparse.Namespace) -> int:
    local_task = LOCAL.get(task.name, _NOTHING)
    local = {o.name: o.validate(getattr(args, o.name), o.flag) for o in local_task.options}
    options: dict[str, Any] = {o.name: o.validate(getattr(args, o.name), o.flag)
                               for o in task.options}
    design = load_design(args.file)
    if design.name is None and args.file != "-":  # the report's title
        design = design.model_copy(update={"name": Path(args.file).name})
        # ... not a key the user wrote: `gtp design --out` writes back only what was given.
        design.model_fields_set.discard("name")
    if task.progress:
        options["progress"] = progress_bar(task.name)
    if local_task.run is not None and any(v is not None for v in local.values()):
        result = local_task.run(design, options, local)
    else:
        result = run_task(task.name, design, **options)
    if task.name in TABLES and args.format == "table":
        write_stdout(TABLES[task.name](result) + "\n")
    else:
        emit_json(result.to_dict())
    if local_task.finish is not None and any(v is not None for v in local.values()):
        local_task.finish(result, local)
    return 0
