"""Durable job store on SQLite: one file, WAL journal, every state change one transaction.

All SQL of the service lives here. The store is the source of truth for the job runner: a job is
committed before it is acknowledged, each result is committed as it completes, and after a crash
(kill -9) items left ``running`` are put back to ``pending`` so only missing results are recomputed.
One row per (job, design, task) makes a duplicated result impossible.

Results are kept once per content hash in ``cache`` (design, task, code version), and items point
at them, so repeated designs cost neither compute nor space.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

from gtp.errors import GtpError

# The one definition of the job and item states (the API's documents use these types).
JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]
ItemState = Literal["pending", "running", "done", "error", "cancelled"]
QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED = get_args(JobState)
PENDING, _, DONE, ERROR, _ = get_args(ItemState)  # running and cancelled: the jobs' words
FINISHED = (DONE, ERROR, CANCELLED)  # an item's result in cache, its message, or neither
TERMINAL_JOBS = (SUCCEEDED, FAILED, CANCELLED)
ACTIVE_JOBS = (QUEUED, RUNNING)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    owner TEXT,
    status TEXT NOT NULL,
    tasks TEXT NOT NULL,
    total INTEGER NOT NULL,
    done INTEGER NOT NULL DEFAULT 0,
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    wall_time REAL,
    error TEXT
);
CREATE INDEX IF NOT EXISTS jobs_owner ON jobs (owner, created);
CREATE TABLE IF NOT EXISTS designs (
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    k INTEGER NOT NULL,
    content TEXT,
    PRIMARY KEY (job_id, k)
);
CREATE TABLE IF NOT EXISTS items (
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    k INTEGER NOT NULL,
    task TEXT NOT NULL,
    pos INTEGER NOT NULL,
    key TEXT,
    status TEXT NOT NULL,
    error TEXT,
    options TEXT,
    PRIMARY KEY (job_id, k, task)
);
CREATE INDEX IF NOT EXISTS items_status ON items (status, job_id);
CREATE TABLE IF NOT EXISTS cache (
    key TEXT PRIMARY KEY,
    result TEXT NOT NULL
);
"""


class StoreUnavailable(GtpError):
    """The database file cannot be opened or written."""


@dataclass(frozen=True)
class NewItem:
    """One (design, task) of a job being created: a cache key, or the design's validation error."""

    k: int
    task: str
    key: str | None
    error: str | None = None
    options: str | None = None  # the task's options as JSON


@dataclass(frozen=True)
class WorkItem:
    """A claimed item, with the canonical design JSON the worker needs."""

    job_id: str
    k: int
    task: str
    key: str
    design: str
    options: str | None = None


@dataclass(frozen=True)
class Outcome:
    """A finished item: a JSON result text, or an error message."""

    job_id: str
    k: int
    task: str
    key: str
    result: str | None = None
    error: str | None = None


@dataclass(frozen=True)
class JobRow:
    id: str
    owner: str | None
    status: str
    tasks: list[str]
    total: int
    done: int  # finished items, cancelled ones included
    created: float
    started: float | None
    finished: float | None
    error: str | None
    cancelled: int = 0


@dataclass(frozen=True)
class ResultRow:
    k: int
    task: str
    status: str
    result: Any | None
    error: str | None
    label: str | None = None  # the design's name


# Items with their cached result and their design's name (valid designs only).
_RESULT_COLUMNS = ("items.k, items.task, items.status, items.error, cache.result,"
                   " json_extract(designs.content, '$.name') AS label")
_RESULT_JOIN = ("items LEFT JOIN cache ON items.status = 'done' AND cache.key = items.key"
                " LEFT JOIN designs ON designs.job_id = items.job_id AND designs.k = items.k")


def _result_row(r: sqlite3.Row) -> ResultRow:
    return ResultRow(k=r["k"], task=r["task"], status=r["status"], error=r["error"],
                     result=json.loads(r["result"]) if r["result"] is not None else None,
                     label=r["label"])


# done counts every finished item (done, error, cancelled: a job succeeds when done = total);
# cancelled is counted apart, so progress can tell what ran from what was dropped.
_JOB_COLUMNS = ("id, owner, status, tasks, total, done, created, started, finished, error,"
                " (SELECT count(*) FROM items WHERE items.job_id = jobs.id"
                f" AND items.status = '{CANCELLED}') AS cancelled")


def _job(row: sqlite3.Row) -> JobRow:
    return JobRow(
        id=row["id"], owner=row["owner"], status=row["status"], tasks=json.loads(row["tasks"]),
        total=row["total"], done=row["done"], created=row["created"], started=row["started"],
        finished=row["finished"], error=row["error"], cancelled=row["cancelled"],
    )


def _owner_clause(owner: str | None) -> tuple[str, tuple[Any, ...]]:
    # `IS` compares NULL with NULL as equal: with auth off every job has owner NULL.
    return "owner IS ?", (owner,)


class JobStore:
    """Thread-safe access to one SQLite file (one connection, serialised by a lock)."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        self._lock = threading.RLock()
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.row_factory = sqlite3.Row
            self._db.execute("PRAGMA journal_mode=WAL")
            # FULL: a job acknowledged with 202 survives a power cut, not just kill -9.
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.execute("PRAGMA busy_timeout=5000")
            self._db.executescript(_SCHEMA)
            self._add_missing_columns()
        except sqlite3.Error as err:
            message = f"cannot open the job store {self.path!r}: {err}"
            raise StoreUnavailable("db", message) from None

    def _add_missing_columns(self) -> None:
        """A store written by an older version lacks ``items.options``: add it (NULL: none)."""
        columns = {row["name"] for row in self._db.execute("PRAGMA table_info(items)")}
        if "options" not in columns:
            self._db.execute("ALTER TABLE items ADD COLUMN options TEXT")

    def close(self) -> None:
        with self._lock:
            self._db.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def ping(self) -> bool:
        """True when the database answers and accepts a write transaction."""
        try:
            with self._tx() as db:
                db.execute("SELECT count(*) FROM jobs").fetchone()
            return True
        except sqlite3.Error:
            return False

    # --- creating and reading jobs -------------------------------------------------------

    def create_job(
        self, job_id: str, owner: str | None, tasks: Sequence[str], designs: Sequence[str | None],
        items: Sequence[NewItem], wall_time: float | None,
    ) -> None:
        """Insert a job, its designs (canonical JSON, None when invalid) and its items."""
        now = time.time()
        failed = sum(1 for it in items if it.error is not None)
        status = SUCCEEDED if failed == len(items) else QUEUED
        with self._tx() as db:
            db.execute(
                "INSERT INTO jobs (id, owner, status, tasks, total, done, created, wall_time,"
                " finished) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (job_id, owner, status, json.dumps(list(tasks)), len(items), failed, now,
                 wall_time, now if status == SUCCEEDED else None),
            )
            db.executemany(
                "INSERT INTO designs (job_id, k, content) VALUES (?, ?, ?)",
                [(job_id, k, content) for k, content in enumerate(designs)],
            )
            db.executemany(
                "INSERT INTO items (job_id, k, task, pos, key, status, error, options)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                [(job_id, it.k, it.task, pos, it.key, PENDING if it.error is None else ERROR,
                  it.error, it.options) for pos, it in enumerate(items)],
            )

    def get_job(self, job_id: str, owner: str | None) -> JobRow | None:
        clause, args = _owner_clause(owner)
        with self._lock:
            row = self._db.execute(
                f"SELECT {_JOB_COLUMNS} FROM jobs WHERE id = ? AND {clause}", (job_id, *args)
            ).fetchone()
        return _job(row) if row else None

    def list_jobs(self, owner: str | None, limit: int, offset: int) -> tuple[list[JobRow], int]:
        """One page of the caller's jobs, newest first, and the caller's total job count."""
        clause, args = _owner_clause(owner)
        with self._lock:
            rows = self._db.execute(
                f"SELECT {_JOB_COLUMNS} FROM jobs WHERE {clause}"
                " ORDER BY created DESC, id LIMIT ? OFFSET ?", (*args, limit, offset),
            ).fetchall()
            total = self._db.execute(f"SELECT count(*) FROM jobs WHERE {clause}", args).fetchone()
        return [_job(r) for r in rows], int(total[0])

    def results(self, job_id: str) -> list[ResultRow]:
        """Every item of a job in submission order, with its result when done."""
        with self._lock:
            rows = self._db.execute(
                f"SELECT {_RESULT_COLUMNS} FROM {_RESULT_JOIN}"
                " WHERE items.job_id = ? ORDER BY items.pos", (job_id,),
            ).fetchall()
        return [
            _result_row(r) for r in rows
        ]

    def result(self, job_id: str, k: int, task: str) -> ResultRow | None:
        with self._lock:
            r = self._db.execute(
                f"SELECT {_RESULT_COLUMNS} FROM {_RESULT_JOIN}"
                " WHERE items.job_id = ? AND items.k = ? AND items.task = ?", (job_id, k, task),
            ).fetchone()
        return None if r is None else _result_row(r)

    def done_item(self, job_id: str, k: int, task: str) -> tuple[str, str] | None:
        """(content key, canonical design) of a finished item, or None when not done."""
        with self._lock:
            row = self._db.execute(
                "SELECT items.key, designs.content FROM items JOIN designs"
                " ON designs.job_id = items.job_id AND designs.k = items.k"
                " WHERE items.job_id = ? AND items.k = ? AND items.task = ? AND items.status = ?",
                (job_id, k, task, DONE),
            ).fetchone()
        return (row["key"], row["content"]) if row else None

    def pending_count(self) -> int:
        """Items waiting or running over all jobs (the queue depth)."""
        with self._lock:
            row = self._db.execute(
                "SELECT count(*) FROM items WHERE status IN (?, ?)", (PENDING, RUNNING)
            ).fetchone()
        return int(row[0])

    # --- the runner's side ---------------------------------------------------------------

    def cached(self, key: str) -> bool:
        with self._lock:
            row = self._db.execute("SELECT 1 FROM cache WHERE key = ?", (key,)).fetchone()
        return row is not None

    def claim(self, limit: int) -> list[WorkItem]:
        """Mark up to ``limit`` pending items of active jobs running (oldest job first)."""
        if limit <= 0:
            return []
        now = time.time()
        with self._tx() as db:
            rows = db.execute(
                "SELECT items.job_id, items.k, items.task, items.key, items.options,"
                " designs.content"
                " FROM items JOIN jobs ON jobs.id = items.job_id"
                " JOIN designs ON designs.job_id = items.job_id AND designs.k = items.k"
                " WHERE items.status = ? AND jobs.status IN (?, ?)"
                " ORDER BY jobs.created, jobs.id, items.pos LIMIT ?",
                (PENDING, *ACTIVE_JOBS, limit),
            ).fetchall()
            db.executemany(
                "UPDATE items SET status = ? WHERE job_id = ? AND k = ? AND task = ?",
                [(RUNNING, r["job_id"], r["k"], r["task"]) for r in rows],
            )
            db.executemany(
                "UPDATE jobs SET status = ?, started = coalesce(started, ?)"
                " WHERE id = ? AND status = ?",
                [(RUNNING, now, job_id, QUEUED) for job_id in {r["job_id"] for r in rows}],
            )
        return [WorkItem(r["job_id"], r["k"], r["task"], r["key"], r["content"], r["options"])
                for r in rows]

    def finish(self, outcomes: Sequence[Outcome]) -> int:
        """Record finished items in one transaction; returns how many were newly recorded.

        An item already finished (cancelled job, expired job, duplicate delivery) is left alone,
        so a late or repeated result never counts twice.
        """
        if not outcomes:
            return 0
        now = time.time()
        recorded = 0
        jobs: set[str] = set()
        with self._tx() as db:
            for out in outcomes:
                if out.result is not None:
                    db.execute("INSERT OR IGNORE INTO cache (key, result) VALUES (?, ?)",
                               (out.key, out.result))
                cur = db.execute(
                    "UPDATE items SET status = ?, error = ?"
                    " WHERE job_id = ? AND k = ? AND task = ? AND status IN (?, ?)",
                    (DONE if out.result is not None else ERROR, out.error,
                     out.job_id, out.k, out.task, PENDING, RUNNING),
                )
                if cur.rowcount:
                    recorded += 1
                    jobs.add(out.job_id)
            for job_id in jobs:
                self._refresh(db, job_id, now)
        return recorded

    @staticmethod
    def _refresh(db: sqlite3.Connection, job_id: str, now: float) -> None:
        """Recount a job's finished items; an active job with all items finished succeeds."""
        db.execute(
            "UPDATE jobs SET done = (SELECT count(*) FROM items WHERE job_id = ? AND status IN"
            " (?, ?, ?)) WHERE id = ?", (job_id, *FINISHED, job_id),
        )
        db.execute(
            "UPDATE jobs SET status = ?, finished = ? WHERE id = ? AND status IN (?, ?)"
            " AND done = total", (SUCCEEDED, now, job_id, *ACTIVE_JOBS),
        )

    def requeue_running(self) -> int:
        """Put items left running (crash, drain) back to pending; returns how many."""
        with self._tx() as db:
            cur = db.execute("UPDATE items SET status = ? WHERE status = ?", (PENDING, RUNNING))
            return cur.rowcount

    def requeue(self, items: Sequence[WorkItem]) -> None:
        """Put specific claimed items back to pending (drain of in-flight work)."""
        with self._tx() as db:
            db.executemany(
                "UPDATE items SET status = ? WHERE job_id = ? AND k = ? AND task = ?"
                " AND status = ?",
                [(PENDING, it.job_id, it.k, it.task, RUNNING) for it in items],
            )

    def cancel(self, job_id: str, owner: str | None) -> JobRow | None:
        """Cancel an active job: its unfinished items become cancelled. Finished jobs unchanged."""
        now = time.time()
        clause, args = _owner_clause(owner)
        with self._tx() as db:
            row = db.execute(
                f"SELECT status FROM jobs WHERE id = ? AND {clause}", (job_id, *args)
            ).fetchone()
            if row is None:
                return None
            if row["status"] in ACTIVE_JOBS:
                db.execute(
                    "UPDATE items SET status = ? WHERE job_id = ? AND status IN (?, ?)",
                    (CANCELLED, job_id, PENDING, RUNNING),
                )
                self._refresh(db, job_id, now)
                db.execute("UPDATE jobs SET status = ?, finished = ? WHERE id = ?",
                           (CANCELLED, now, job_id))
        return self.get_job(job_id, owner)

    def delete(self, job_id: str, owner: str | None) -> bool:
        """Remove a job, its designs and its items (False when it is not the caller's). The
        result cache is content-addressed and shared between jobs: it stays."""
        clause, args = _owner_clause(owner)
        with self._tx() as db:
            found = db.execute(f"SELECT 1 FROM jobs WHERE id = ? AND {clause}",
                               (job_id, *args)).fetchone()
            if found is None:
                return False
            for table in ("items", "designs"):
                db.execute(f"DELETE FROM {table} WHERE job_id = ?", (job_id,))
            db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
        return True

    def expire(self, now: float | None = None) -> list[str]:
        """Fail running jobs past their wall-time cap; their unfinished items get an error."""
        now = time.time() if now is None else now
        with self._tx() as db:
            rows = db.execute(
                "SELECT id, wall_time FROM jobs WHERE status = ? AND wall_time IS NOT NULL"
                " AND started IS NOT NULL AND started + wall_time < ?", (RUNNING, now),
            ).fetchall()
            for r in rows:
                message = f"job exceeded its wall-time cap of {r['wall_time']:g} s"
                db.execute(
                    "UPDATE items SET status = ?, error = ? WHERE job_id = ? AND status IN (?, ?)",
                    (ERROR, message, r["id"], PENDING, RUNNING),
                )
                self._refresh(db, r["id"], now)
                db.execute("UPDATE jobs SET status = ?, error = ?, finished = ? WHERE id = ?",
                           (FAILED, message, now, r["id"]))
        return [r["id"] for r in rows]

    def finish_cached(self) -> int:
        """Complete pending items whose result is already cached, without running them."""
        with self._tx() as db:
            rows = db.execute(
                "SELECT DISTINCT items.job_id FROM items JOIN cache ON cache.key = items.key"
                " JOIN jobs ON jobs.id = items.job_id"
                " WHERE items.status = ? AND jobs.status IN (?, ?)",
                (PENDING, *ACTIVE_JOBS),
            ).fetchall()
            cur = db.execute(
                "UPDATE items SET status = ? WHERE status = ? AND key IN (SELECT key FROM cache)"
                " AND job_id IN (SELECT id FROM jobs WHERE status IN (?, ?))",
                (DONE, PENDING, *ACTIVE_JOBS),
            )
            now = time.time()
            for r in rows:
                db.execute("UPDATE jobs SET started = coalesce(started, ?) WHERE id = ?",
                           (now, r["job_id"]))
                self._refresh(db, r["job_id"], now)
            return cur.rowcount
