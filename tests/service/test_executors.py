"""Executors: the worker entry point, the local process pool, and the Dask connection error."""

from __future__ import annotations

import time
from typing import Any

import pytest

from gtp.analysis.errors import GtpError
from gtp.service.batch.executors import DaskExecutor, LocalPool, make_executor, run_item
from gtp.service.batch.jobs import canonical_design
from gtp.service.loading import validate_design
from gtp.service.tasks import run_task
from tests.service.live_server import free_port


def _expected(doc: dict[str, Any]) -> dict[str, Any]:
    return run_task("spectrum", validate_design(doc)).model_dump(mode="json")


def test_run_item_returns_the_task_document(paper_document: dict[str, Any]) -> None:
    out = run_item("spectrum", canonical_design(paper_document, "d"))
    assert out == {"result": _expected(paper_document)}
    assert len(out["result"]["pairs"]) == 2


def test_run_item_reports_domain_errors() -> None:
    no_tree = '{"graph": {"adjacency": [[0, 0, 0], [0, 0, 0], [0, 0, 0]]}}'
    out = run_item("spectrum", no_tree)
    assert set(out) == {"error"} and "spanning tree" in out["error"]
    assert "graph" in run_item("spectrum", '{"graph": {}}')["error"]


def test_run_item_contains_bugs(monkeypatch: pytest.MonkeyPatch,
                                paper_document: dict[str, Any]) -> None:
    def broken(*_: Any, **__: Any) -> Any:
        raise RuntimeError("kaboom")

    monkeypatch.setattr("gtp.service.tasks.run_task", broken)
    out = run_item("spectrum", canonical_design(paper_document, "d"))
    assert out == {"error": "internal error (RuntimeError: kaboom)"}


def test_run_item_timeout_interrupts_the_task(monkeypatch: pytest.MonkeyPatch,
                                              paper_document: dict[str, Any]) -> None:
    monkeypatch.setattr("gtp.service.tasks.run_task", lambda *_a, **_k: time.sleep(10))
    started = time.monotonic()
    out = run_item("spectrum", canonical_design(paper_document, "d"), timeout=0.2)
    assert time.monotonic() - started < 2
    assert out == {"error": "task 'spectrum' timed out after 0.2 s"}


def test_local_pool_runs_items_in_worker_processes(paper_document: dict[str, Any]) -> None:
    pool = make_executor(2, None)
    assert isinstance(pool, LocalPool) and pool.capacity == 2 and pool.healthy()
    try:
        design = canonical_design(paper_document, "d")
        futures = [pool.submit(run_item, "spectrum", design, 30.0) for _ in range(4)]
        assert all(f.result(timeout=60) == {"result": _expected(paper_document)} for f in futures)
    finally:
        pool.shutdown()
    assert not pool.healthy()


def test_unreachable_dask_scheduler_is_a_clear_error() -> None:
    with pytest.raises(GtpError, match="cannot reach the Dask scheduler"):
        DaskExecutor(f"tcp://127.0.0.1:{free_port()}", connect_timeout=1.0)
