"""`gtp TASK FILE [options]` for every task of the registry (:data:`gtp.core.tasks.TASKS`).

Options come from the task's entry; ``--format json|table`` when it has a table rendering.
"""

from __future__ import annotations

import argparse
from functools import partial
from pathlib import Path
from typing import Any

from gtp.core.loading import load_design
from gtp.core.tasks import Task, resolve, run_task
from gtp.service.cli.output import emit_json, progress_bar, write_stdout


def configure(parser: argparse.ArgumentParser, task: Task) -> None:
    parser.add_argument("file", help="design document (JSON or YAML, '-' for stdin)")
    for option in task.options:
        parser.add_argument(option.flag, dest=option.name, type=option.value, nargs=option.nargs,
                            metavar=option.metavar, default=None, help=option.help)
    if task.table is not None:
        parser.add_argument("--format", choices=["json", "table"], default="json")
    parser.set_defaults(handler=partial(main, task))


def main(task: Task, args: argparse.Namespace) -> int:
    options: dict[str, Any] = {o.name: o.validate(getattr(args, o.name), o.flag)
                               for o in task.options}
    design = load_design(args.file)
    if design.name is None and args.file != "-":  # the report's title
        design = design.model_copy(update={"name": Path(args.file).name})
    extra = {"progress": progress_bar(task.name)} if task.progress else {}
    result = run_task(task.name, design, **task.runner_options(options), **extra)
    if task.table is not None and args.format == "table":
        write_stdout(resolve(task.table)(result) + "\n")
    else:
        emit_json(result.model_dump(mode="json", exclude_none=task.exclude_none))
    if task.cli_finish is not None:
        resolve(task.cli_finish)(result, options)
    return 0
