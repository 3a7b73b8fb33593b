"""Imported once, by the workers' forkserver (``set_forkserver_preload``), never elsewhere.

- The forkserver is a direct child of ``gtp serve``, started from whichever thread first needs a
  worker, so a parent-death signal (bound to that thread) could fire while the server lives: it
  watches its parent's pid instead and exits when re-parented, and its workers, each with a
  parent-death signal bound to the forkserver, die with it. The watch starts before the heavy
  imports (seconds): a kill -9 during them left the forkserver and the resource tracker alive
  until they were over.
- Every task module is imported here, before any call: workers are forked warm and never import
  while running a call (see :mod:`gtp.service.workers` for why that matters).
"""

from __future__ import annotations

from gtp.service.workers import watch_parent

watch_parent()  # first: the imports below take seconds, kill -9 may come during them

from contextlib import suppress  # noqa: E402
from importlib import import_module  # noqa: E402

from gtp.core.tasks import TASKS  # noqa: E402

import_module("gtp.service.batch.executors")  # the calls' module (run_item, run_body)
for _task in TASKS.values():
    for _reference in (_task.runner, _task.response):
        import_module(_reference.partition(":")[0])
import_module("gtp.core.loading")
# Job figures and reports render in the synchronous workers: warm, like the tasks.
for _module in ("gtp.figures.paper", "gtp.figures.report"):
    with suppress(ImportError):  # an install without the plots/report extras: the routes say so
        import_module(_module)
