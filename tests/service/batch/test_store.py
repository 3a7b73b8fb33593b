"""The SQLite job store: durability settings, claiming, idempotent results, resume, cancel,
wall-time expiry, caching and owner isolation."""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path

import pytest

from gtp.service.batch.store import JobStore, NewItem, Outcome, StoreUnavailable


@pytest.fixture
def store(tmp_path: Path) -> JobStore:
    return JobStore(tmp_path / "jobs.sqlite3")


def _job(store: JobStore, job_id: str = "j1", n: int = 3, owner: str | None = None,
         wall_time: float | None = None, errors: tuple[int, ...] = ()) -> None:
    designs = [None if k in errors else json.dumps({"k": k}) for k in range(n)]
    items = [NewItem(k, "spectrum", None if k in errors else f"key{k}",
                     "bad design" if k in errors else None) for k in range(n)]
    store.create_job(job_id, owner, ["spectrum"], designs, items, wall_time)


def _ok(item: object, text: str = '{"x": 1}') -> Outcome:
    return Outcome(item.job_id, item.k, item.task, item.key, result=text)  # type: ignore[attr-defined]


def test_items_keep_their_task_options(store: JobStore) -> None:
    store.create_job("j1", None, ["simulate"], ['{"k": 0}'],
                     [NewItem(0, "simulate", "key0", options='{"series":2}')], None)
    (item,) = store.claim(5)
    assert item.options == '{"series":2}'


def test_a_store_from_before_task_options_is_upgraded(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite3"
    with sqlite3.connect(path) as con:  # the items table as it was without `options`
        con.execute("CREATE TABLE items (job_id TEXT NOT NULL, k INTEGER NOT NULL, task TEXT NOT"
                    " NULL, pos INTEGER NOT NULL, key TEXT, status TEXT NOT NULL, error TEXT,"
                    " PRIMARY KEY (job_id, k, task))")
    old = JobStore(path)
    _job(old)
    assert [item.options for item in old.claim(5)] == [None, None, None]


def test_wal_journal_and_schema(tmp_path: Path) -> None:
    JobStore(tmp_path / "a.db").close()
    with sqlite3.connect(tmp_path / "a.db") as con:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"jobs", "items", "designs", "cache"} <= tables


def test_unwritable_path_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(StoreUnavailable, match="cannot open the job store"):
        JobStore(tmp_path / "missing-dir" / "jobs.sqlite3")


def test_claim_finish_and_progress(store: JobStore) -> None:
    _job(store, n=3)
    assert store.get_job("j1", None).status == "queued"  # type: ignore[union-attr]
    claimed = store.claim(2)
    assert [(c.k, c.design) for c in claimed] == [(0, '{"k": 0}'), (1, '{"k": 1}')]
    job = store.get_job("j1", None)
    assert job is not None and job.status == "running" and job.started is not None
    assert store.finish([_ok(claimed[0])]) == 1
    assert store.get_job("j1", None).done == 1  # type: ignore[union-attr]
    # A repeated delivery of the same result is ignored: nothing is counted twice.
    assert store.finish([_ok(claimed[0])]) == 0
    rest = store.claim(10)
    assert [c.k for c in rest] == [2]
    store.finish([_ok(claimed[1]), Outcome("j1", 2, "spectrum", "key2", error="boom")])
    job = store.get_job("j1", None)
    assert job is not None and (job.status, job.done, job.total) == ("succeeded", 3, 3)
    rows = store.results("j1")
    assert [(r.k, r.status, r.result, r.error) for r in rows] == [
        (0, "done", {"x": 1}, None), (1, "done", {"x": 1}, None), (2, "error", None, "boom")]


def test_invalid_designs_are_finished_at_creation(store: JobStore) -> None:
    _job(store, n=3, errors=(1,))
    job = store.get_job("j1", None)
    assert job is not None and (job.status, job.done) == ("queued", 1)
    assert [c.k for c in store.claim(10)] == [0, 2]
    _job(store, "j2", n=2, errors=(0, 1))
    assert store.get_job("j2", None).status == "succeeded"  # type: ignore[union-attr]


def test_requeue_running_after_crash(tmp_path: Path) -> None:
    path = tmp_path / "jobs.sqlite3"
    first = JobStore(path)
    _job(first, n=3)
    claimed = first.claim(3)
    first.finish([_ok(claimed[0])])
    first._db.close()  # simulate the process dying: no clean shutdown of the store
    second = JobStore(path)
    assert second.requeue_running() == 2
    again = second.claim(10)
    assert [c.k for c in again] == [1, 2]  # only the missing results run again
    second.finish([_ok(c) for c in again])
    assert [r.status for r in second.results("j1")] == ["done"] * 3


def test_cancel_stops_pending_items(store: JobStore) -> None:
    _job(store, n=4)
    running = store.claim(1)
    job = store.cancel("j1", None)
    assert job is not None and job.status == "cancelled" and job.done == 4
    assert job.cancelled == 4  # finished, but none of them ran: counted apart
    assert store.claim(10) == []  # nothing of a cancelled job is handed out again
    assert store.finish([_ok(running[0])]) == 0  # a late result is dropped
    assert [r.status for r in store.results("j1")] == ["cancelled"] * 4
    assert store.cancel("missing", None) is None


def test_wall_time_cap_fails_the_job(store: JobStore) -> None:
    _job(store, n=2, wall_time=1.0)
    store.claim(1)
    assert store.expire(now=time.time() + 0.5) == []
    assert store.expire(now=time.time() + 5.0) == ["j1"]
    job = store.get_job("j1", None)
    assert job is not None and job.status == "failed" and "wall-time cap of 1 s" in str(job.error)
    assert {r.status for r in store.results("j1")} == {"error"}


def test_cached_results_finish_without_running(store: JobStore) -> None:
    _job(store, n=2)
    claimed = store.claim(2)
    store.finish([_ok(c, json.dumps({"v": c.k})) for c in claimed])
    _job(store, "j2", n=3)  # key0, key1 cached; key2 new
    assert store.finish_cached() == 2
    assert [c.k for c in store.claim(10)] == [2]
    assert [r.result for r in store.results("j2")][:2] == [{"v": 0}, {"v": 1}]


def test_owner_isolation_and_paging(store: JobStore) -> None:
    for i in range(5):
        _job(store, f"a{i}", owner="alice")
    _job(store, "b0", owner="bob")
    _job(store, "n0", owner=None)
    assert store.get_job("a0", "bob") is None
    assert store.get_job("a0", None) is None
    assert store.get_job("n0", None) is not None
    assert store.cancel("a0", "bob") is None
    page, total = store.list_jobs("alice", limit=2, offset=0)
    assert total == 5 and len(page) == 2
    rest, _ = store.list_jobs("alice", limit=10, offset=2)
    assert len(rest) == 3 and not {j.id for j in page} & {j.id for j in rest}
    assert [j.id for j in store.list_jobs("bob", 10, 0)[0]] == ["b0"]


def test_pending_count_and_ping(store: JobStore) -> None:
    _job(store, n=3)
    store.claim(1)
    assert store.pending_count() == 3
    assert store.ping()
