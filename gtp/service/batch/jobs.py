"""Batch jobs: accept, schedule, cache, cancel, time out, resume and drain.

The SQLite store is the single source of truth; the runner thread only moves items between
``pending`` -> ``running`` -> finished and keeps a bounded window of futures in the executor, so
cancelling a job really stops its queued work (it was never handed to the executor) and a restart
after kill -9 recomputes only what was not stored.

Results are keyed by a content hash of (canonical design, task, code version): an item whose key
is cached finishes without running, and identical items in flight share one execution.
"""

from __future__ import annotations

import json
import logging
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, cast

from gtp.core.content import canonical_json, content_key
from gtp.core.limits import UNLIMITED, DesignLimits
from gtp.core.loading import stored_design, validate_design
from gtp.errors import GtpError
from gtp.service.batch.executors import Reply, TaskExecutor, make_executor
from gtp.service.batch.store import (
    ItemState,
    JobRow,
    JobState,
    JobStore,
    NewItem,
    Outcome,
    ResultRow,
    StoreUnavailable,
    WorkItem,
)
from gtp.service.schemas.health import Readiness
from gtp.service.schemas.jobs import (
    JobPage,
    JobRequest,
    JobResult,
    JobStatus,
    JobSummary,
    Progress,
)
from gtp.service.settings import Settings

log = logging.getLogger("gtp.jobs")

# A worker crash is retried this many times before the item is failed (a poison design).
_MAX_CRASHES = 3
_POLL = 0.25


_MANIFEST = "plots.json"


@dataclass(frozen=True)
class Rendering:
    """A figure set or report of a job item: where it is, and the call that renders it there
    (``(function, *args)`` for a worker process) while it is not rendered yet."""

    path: Path
    call: tuple[Any, ...] | None


def render_plots(design: str, directory: Path) -> list[str]:
    """Write an analyze item's figures (the simulation helper's ``write_figures``) atomically."""
    from gtp.core.tasks.context import DesignContext
    from gtp.core.tasks.simulate import run_simulation
    from gtp.figures import paper as figures  # matplotlib only when figures are asked for
    from gtp.figures.analysis import PLOT_SEGMENTS

    ctx = DesignContext(stored_design(design))
    scratch = directory.with_name(f"{directory.name}.tmp-{uuid.uuid4().hex}")
    files = figures.write_figures(ctx, run_simulation(ctx, PLOT_SEGMENTS), scratch)
    (scratch / _MANIFEST).write_text(json.dumps(files))
    scratch.rename(directory)
    return files


def render_report(design: str, analyzed: dict[str, Any], path: Path) -> None:
    """Write an analyze item's HTML report (its stored spectrum and margins, re-simulated)."""
    from gtp.core.schemas.delay import DelayResponse
    from gtp.core.schemas.margins import MarginsResponse
    from gtp.core.schemas.spectrum import SpectrumResponse
    from gtp.core.tasks.context import DesignContext
    from gtp.core.tasks.simulate import run_simulation
    from gtp.figures import report

    ctx = DesignContext(stored_design(design))
    run = run_simulation(ctx, report.REPORT_SEGMENTS)
    scratch = path.with_name(f"{path.name}.tmp-{uuid.uuid4().hex}")
    # the stored results, read back into their result classes (the store holds JSON)
    spectrum = SpectrumResponse.model_validate(analyzed["spectrum"])
    margins = MarginsResponse.model_validate(analyzed["margins"])
    delay = (DelayResponse.model_validate(analyzed["delay"]) if analyzed.get("delay") is not None
             else None)
    scratch.write_text(report.build_report(ctx, run, spectrum, margins, delay,
                                           report.probabilistic_for(ctx)), encoding="utf-8")
    scratch.rename(path)


# Why the job service refused: the HTTP layer maps each kind to a status code.
RefusalKind = Literal["too_large", "unavailable", "not_found"]


class JobRefused(Exception):
    """A request the job service will not serve: ``kind`` says why (too large for this server,
    unavailable for now: retry after ``retry_after`` seconds, or nothing to serve)."""

    def __init__(self, kind: RefusalKind, message: str, retry_after: int | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.retry_after = retry_after


def canonical_design(content: Any, source: str, limits: DesignLimits = UNLIMITED) -> str:
    """Validate raw content (within ``limits``) and return its :func:`canonical_json`."""
    return canonical_json(validate_design(content, source, limits))


def _source(k: int, content: Any) -> str:
    """How an error names design ``k``: its index, and its ``name`` when it has one."""
    name = content.get("name") if isinstance(content, dict) else None
    return f"designs[{k}] ({name})" if isinstance(name, str) else f"designs[{k}]"


def _options_json(options: dict[str, Any]) -> str | None:
    """A task's options as canonical JSON for the store (None when there are none)."""
    return json.dumps(options, sort_keys=True, separators=(",", ":")) if options else None


def _at(epoch: float) -> datetime:
    return datetime.fromtimestamp(epoch, UTC)


def _summary(row: JobRow) -> JobSummary:
    return JobSummary(
        id=row.id, status=cast(JobState, row.status),
        progress=Progress(done=row.done - row.cancelled, cancelled=row.cancelled,
                          total=row.total), tasks=row.tasks,
        created=_at(row.created), started=_at(row.started) if row.started else None,
        finished=_at(row.finished) if row.finished else None, error=row.error,
    )


def _result(row: ResultRow) -> JobResult:
    return JobResult(design=row.k, label=row.label, task=row.task,
                     status=cast(ItemState, row.status), result=row.result, error=row.error)


@dataclass
class _Flight:
    """One execution in the executor and the items (same content key) waiting on it."""

    future: Future[Any]
    items: list[WorkItem]
    submitted: float = field(default_factory=time.monotonic)


class JobRunner:
    """The scheduling thread: claim pending items, submit them, store outcomes as they arrive."""

    def __init__(self, store: JobStore, executor_factory: Callable[[], TaskExecutor],
                 task_timeout: float) -> None:
        self.store = store
        self._factory = executor_factory
        self.executor = executor_factory()
        self._timeout = task_timeout
        self._flights: dict[str, _Flight] = {}
        self._crashes: dict[str, int] = {}
        self._mu = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="gtp-job-runner", daemon=True)

    @property
    def window(self) -> int:
        # Twice the capacity keeps every worker busy while the runner stores results.
        return 2 * self.executor.capacity

    def start(self) -> None:
        self._thread.start()

    def wake(self) -> None:
        self._wake.set()

    def alive(self) -> bool:
        return self._thread.is_alive()

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._wake.clear()
            try:
                with self._mu:
                    self._step()
            except Exception:  # keep scheduling; the store still holds every item
                log.exception("job runner step failed")
            self._wake.wait(_POLL)

    def _step(self) -> None:
        self._collect()
        for job_id in self.store.expire():
            self._discard(job_id)
        self._expire_tasks()
        self.store.finish_cached()
        free = self.window - len(self._flights)
        if free > 0 and self.executor.healthy():
            for item in self.store.claim(free):
                self._launch(item)

    def _launch(self, item: WorkItem) -> None:
        flight = self._flights.get(item.key)
        if flight is not None:
            flight.items.append(item)
            return
        try:
            future = self.executor.run(item.task, item.design, self._timeout, item.options)
        except (RuntimeError, BrokenProcessPool):
            self._recover([item])
            return
        future.add_done_callback(lambda _: self._wake.set())
        self._flights[item.key] = _Flight(future, [item])

    def _collect(self) -> None:
        outcomes: list[Outcome] = []
        crashed: list[WorkItem] = []
        for key, flight in list(self._flights.items()):
            if not flight.future.done():
                continue
            del self._flights[key]
            if flight.future.cancelled():
                continue
            try:
                value = flight.future.result()
            except BrokenProcessPool:
                crashed += flight.items
                continue
            except Exception as err:  # e.g. Dask KilledWorker: this item fails, not the job
                value = Reply(message=f"worker failed ({err.__class__.__name__}: {err})")
            outcomes += [_outcome(item, value) for item in flight.items]
        self.store.finish(outcomes)
        if crashed:
            self._recover(crashed)

    def _recover(self, items: list[WorkItem]) -> None:
        """A worker died: fail items that keep killing workers, re-queue the rest, new pool."""
        failed: list[WorkItem] = []
        retry: list[WorkItem] = []
        for item in items:
            self._crashes[item.key] = self._crashes.get(item.key, 0) + 1
            (failed if self._crashes[item.key] >= _MAX_CRASHES else retry).append(item)
        self.store.finish([
            _outcome(item, Reply(message="a worker process died while running this item"))
            for item in failed
        ])
        self.store.requeue(retry)
        if self._stop.is_set():  # draining: the items are back in the store, no new pool
            return
        log.warning("executor broken; re-queued %d item(s), restarting it", len(retry))
        for flight in self._flights.values():
            self.store.requeue(flight.items)
        self._flights.clear()
        self.executor.shutdown()
        self.executor = self._factory()

    def _expire_tasks(self) -> None:
        """Backstop for tasks the executor cannot stop (Dask threads)."""
        # Submission time, not start time: a task may first wait behind window/capacity others.
        limit = self._timeout * self.window / self.executor.capacity + 5.0
        now = time.monotonic()
        outcomes = []
        for key, flight in list(self._flights.items()):
            if now - flight.submitted > limit:
                del self._flights[key]
                flight.future.cancel()
                error = Reply(message=f"timed out after {self._timeout:g} s")
                outcomes += [_outcome(item, error) for item in flight.items]
        self.store.finish(outcomes)

    def _discard(self, job_id: str) -> None:
        for key, flight in list(self._flights.items()):
            flight.items = [it for it in flight.items if it.job_id != job_id]
            if not flight.items:
                del self._flights[key]
                flight.future.cancel()

    def discard(self, job_id: str) -> None:
        """Drop a cancelled job's in-flight items (queued executions are cancelled)."""
        with self._mu:
            self._discard(job_id)

    def stop(self, grace: float) -> None:
        """Drain: stop claiming, keep results finishing within ``grace``, re-queue the rest."""
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join()
        with self._mu:
            deadline = time.monotonic() + grace
            while self._flights and (left := deadline - time.monotonic()) > 0:
                wait([f.future for f in self._flights.values()], timeout=left,
                     return_when=FIRST_COMPLETED)
                self._collect()
            self._collect()
            leftover = [item for flight in self._flights.values() for item in flight.items]
            self.store.requeue(leftover)
            self._flights.clear()
            self.executor.shutdown()
        log.info("drained: %d running item(s) re-queued", len(leftover))


def _outcome(item: WorkItem, reply: Reply) -> Outcome:
    return Outcome(item.job_id, item.k, item.task, item.key, result=reply.result,
                   error=reply.error)


class JobService:
    """What the routes call. Starts lazily, so an app used without its lifespan still works."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._lock = threading.Lock()
        self._store: JobStore | None = None
        self._runner: JobRunner | None = None
        self.draining = False

    def start(self) -> None:
        """Open the store, re-queue items a crash left running, start executor and runner."""
        with self._lock:
            if self._runner is not None:
                return
            store = JobStore(self.settings.db)
            resumed = store.requeue_running()
            s = self.settings
            runner = JobRunner(store, lambda: make_executor(s.workers, s.dask), s.task_timeout)
            runner.start()
            self._store, self._runner = store, runner
            log.info("job runner started (%s executor, capacity %d); %d item(s) resumed",
                     runner.executor.name, runner.executor.capacity, resumed)

    def refuse_new(self) -> None:
        """From SIGTERM on, new jobs get 503 (the drain itself runs at shutdown)."""
        self.draining = True

    def stop(self) -> None:
        """Drain (SIGTERM): refuse new jobs, re-queue running items in the store, close."""
        self.draining = True
        with self._lock:
            if self._runner is not None and self._store is not None:
                self._runner.stop(self.settings.drain_grace)
                self._store.close()
            self._store, self._runner = None, None

    @property
    def store(self) -> JobStore:
        if self._store is None:
            if self.draining:
                raise JobRefused("unavailable", "the server is shutting down", retry_after=5)
            try:
                self.start()
            except StoreUnavailable as err:
                raise JobRefused("unavailable", str(err), retry_after=30) from None
        assert self._store is not None
        return self._store

    def submit(self, request: JobRequest, owner: str | None) -> JobSummary:
        """Validate each design on its own, store the job (before answering), wake the runner."""
        s = self.settings
        if self.draining:
            raise JobRefused("unavailable", "the server is shutting down; retry shortly",
                             retry_after=5)
        if len(request.designs) > s.max_designs:
            raise JobRefused("too_large", f"designs: {len(request.designs)} designs exceed the "
                                          f"limit of {s.max_designs} per job (GTP_MAX_DESIGNS)")
        store = self.store
        count = len(request.designs) * len(request.tasks)
        if store.pending_count() + count > s.max_queued:
            raise JobRefused("unavailable",
                             f"the job queue is full ({s.max_queued} items); retry later",
                             retry_after=30)
        limits = DesignLimits(s.max_agents, s.max_sim_steps)
        canonical, items = self._items(request, limits)
        job_id = uuid.uuid4().hex
        store.create_job(job_id, owner, request.tasks, canonical, items, s.job_wall_time)
        assert self._runner is not None
        self._runner.wake()
        row = store.get_job(job_id, owner)
        assert row is not None
        return _summary(row)

    @staticmethod
    def _items(request: JobRequest, limits: DesignLimits
               ) -> tuple[list[str | None], list[NewItem]]:
        canonical: list[str | None] = []
        items: list[NewItem] = []
        for k, content in enumerate(request.designs):
            try:
                design: str | None = canonical_design(content, _source(k, content), limits)
                error = None
            except GtpError as err:
                design, error = None, str(err)
            canonical.append(design)
            for task in request.tasks:
                options = _options_json(request.task_options(task))
                # Options change the answer: they are part of what the cache key identifies.
                what = task if options is None else f"{task} {options}"
                items.append(NewItem(k, task, content_key(design, what) if design else None,
                                     error, options))
        return canonical, items

    def status(self, job_id: str, owner: str | None, results: bool = True) -> JobStatus | None:
        row = self.store.get_job(job_id, owner)
        if row is None:
            return None
        found = self.store.results(job_id) if results else []
        return JobStatus(**_summary(row).model_dump(), results=[_result(r) for r in found])

    def page(self, owner: str | None, limit: int, offset: int) -> JobPage:
        rows, total = self.store.list_jobs(owner, limit, offset)
        more = offset + len(rows) < total
        return JobPage(jobs=[_summary(r) for r in rows], total=total, limit=limit, offset=offset,
                       next_offset=offset + len(rows) if more else None)

    def cancel(self, job_id: str, owner: str | None) -> JobSummary | None:
        row = self.store.cancel(job_id, owner)
        if row is None:
            return None
        assert self._runner is not None
        self._runner.discard(job_id)
        return _summary(row)

    def delete(self, job_id: str, owner: str | None) -> bool:
        """Stop the job's running items and remove the job with its results (False when it is
        not the caller's)."""
        if self.cancel(job_id, owner) is None:
            return False
        return self.store.delete(job_id, owner)

    def item(self, job_id: str, k: int, task: str, owner: str | None) -> ResultRow | None:
        """One stored item of the caller's job (None when the job or item does not exist)."""
        if self.store.get_job(job_id, owner) is None:
            return None
        return self.store.result(job_id, k, task)

    @property
    def plots_root(self) -> Path:
        return Path(self.settings.plots_dir or f"{self.settings.db}.plots")

    def _analyzed(self, job_id: str, k: int, owner: str | None, what: str
                  ) -> tuple[str, str] | None:
        """Content key and canonical design of design ``k``'s finished analyze item."""
        if self.store.get_job(job_id, owner) is None:
            return None
        found = self.store.done_item(job_id, k, "analyze")
        if found is None:
            raise JobRefused("not_found", f"design {k} of job {job_id!r} has no finished "
                                          f"'analyze' result; {what} come from the analyze task")
        return found

    def report(self, job_id: str, k: int, owner: str | None) -> Rendering | None:
        """Design ``k``'s HTML report: its path and, until it is on disk, the worker call that
        renders it from the stored analyze item (re-simulated once, then served from disk).
        Keyed by the item's content key, so each (job, item) is rendered once."""
        found = self._analyzed(job_id, k, owner, "reports")
        if found is None:
            return None
        key, design = found
        path = self.plots_root / f"{key}.report.html"
        if path.exists():
            return Rendering(path, None)
        item = self.store.result(job_id, k, "analyze")
        assert item is not None and item.result is not None
        path.parent.mkdir(parents=True, exist_ok=True)
        return Rendering(path, (render_report, design, item.result, path))

    def plots(self, job_id: str, k: int, owner: str | None) -> Rendering | None:
        """Design ``k``'s figures directory and, until they are on disk, the worker call that
        renders them (as :meth:`report`)."""
        found = self._analyzed(job_id, k, owner, "figures")
        if found is None:
            return None
        key, design = found
        directory = self.plots_root / key
        if (directory / _MANIFEST).exists():
            return Rendering(directory, None)
        directory.parent.mkdir(parents=True, exist_ok=True)
        return Rendering(directory, (render_plots, design, directory))

    @staticmethod
    def figure_files(directory: Path) -> list[str]:
        """The figures a rendered directory holds (its manifest)."""
        files: list[str] = json.loads((directory / _MANIFEST).read_text())
        return files

    @classmethod
    def plot_file(cls, directory: Path, k: int, name: str) -> Path:
        files = cls.figure_files(directory)
        if f"{name}.png" not in files:
            available = ", ".join(f.removesuffix(".png") for f in files)
            raise JobRefused("not_found",
                             f"no figure {name!r} for design {k}; available: {available}")
        return directory / f"{name}.png"

    def readiness(self) -> Readiness:
        """Store answering a write transaction, runner alive, executor accepting work."""
        try:
            store = self.store
        except JobRefused as err:
            return Readiness(ready=False, store=False, executor=False, detail=str(err),
                             draining=self.draining)
        runner = self._runner
        executor_ok = runner is not None and runner.alive() and runner.executor.healthy()
        store_ok = store.ping()
        return Readiness(
            ready=store_ok and executor_ok and not self.draining,
            store=store_ok,
            executor=executor_ok,
            executor_kind=runner.executor.name if runner else None,
            capacity=runner.executor.capacity if runner else 0,
            queued=store.pending_count() if store_ok else None,
            draining=self.draining,
        )

