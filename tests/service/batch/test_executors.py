"""Executors: the worker entry point, the local process pool, and the Dask connection error."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest

from gtp.core.loading import validate_design
from gtp.core.tasks import TASKS, run_task
from gtp.errors import GtpError
from gtp.service.batch.executors import DaskExecutor, LocalPool, Reply, make_executor, run_item
from gtp.service.batch.jobs import canonical_design
from tests.helpers import free_port, ring_design


def _expected(doc: dict[str, Any]) -> dict[str, Any]:
    return run_task("spectrum", validate_design(doc)).model_dump(mode="json")


def test_run_item_returns_the_task_document(paper_document: dict[str, Any]) -> None:
    out = run_item(TASKS["spectrum"], canonical_design(paper_document, "d"))
    assert out.error is None and out.result is not None
    assert json.loads(out.result) == _expected(paper_document)
    assert len(json.loads(out.result)["pairs"]) == 2


def test_run_item_reports_domain_errors() -> None:
    no_tree = '{"graph": {"adjacency": [[0, 0, 0], [0, 0, 0], [0, 0, 0]]}}'
    out = run_item(TASKS["spectrum"], no_tree)
    assert out.result is None and out.error is not None and "spanning tree" in out.error
    assert out.error_class == "InvalidDesign"
    assert "graph" in str(run_item(TASKS["spectrum"], '{"graph": {}}').error)


def test_run_item_contains_bugs_without_showing_internals(
    monkeypatch: pytest.MonkeyPatch, paper_document: dict[str, Any],
    caplog: pytest.LogCaptureFixture,
) -> None:
    def broken(*_: Any, **__: Any) -> Any:
        raise RuntimeError("kaboom")

    monkeypatch.setattr("gtp.core.tasks.run_task", broken)
    out = run_item(TASKS["spectrum"], canonical_design(paper_document, "d"))
    error = out.error
    assert error is not None and out.error_class is None
    assert error.startswith("internal error while running task 'spectrum' (reference ")
    assert "kaboom" not in error and "RuntimeError" not in error
    reference = error.split("reference ")[1].split(";")[0]
    assert any(reference in r.getMessage() and "kaboom" in r.getMessage() for r in caplog.records)


def test_local_pool_runs_items_in_worker_processes(paper_document: dict[str, Any]) -> None:
    pool = make_executor(2, None)
    assert isinstance(pool, LocalPool) and pool.capacity == 2 and pool.healthy()
    try:
        design = canonical_design(paper_document, "d")
        futures = [pool.run("spectrum", design, 30.0) for _ in range(4)]
        assert all(json.loads(str(f.result(timeout=60).result)) == _expected(paper_document)
                   for f in futures)
    finally:
        pool.shutdown()
    assert not pool.healthy()


def test_local_pool_timeout_kills_the_item_whatever_it_is_doing() -> None:
    """The worker is killed at the timeout (no signal raised inside it), so the outcome is the
    same whether the item is importing, validating or inside a solver: deterministic."""
    pool = LocalPool(1)
    try:
        slow = canonical_design(ring_design(700, skew=0.2), "d")  # seconds of work
        out = pool.run("spectrum", slow, 0.05).result(timeout=60)
        assert out == Reply(message="task 'spectrum' timed out after 0.05 s")
        cancelled = pool.run("spectrum", slow, 60.0)
        time.sleep(0.2)
        cancelled.cancel()  # a cancelled job's running item: its worker is killed
        small = pool.run("spectrum", canonical_design(ring_design(5), "d"), 60.0)
        assert json.loads(str(small.result(timeout=60).result))["n"] == 5
    finally:
        pool.shutdown()


def test_unreachable_dask_scheduler_is_a_clear_error() -> None:
    with pytest.raises(GtpError, match="cannot reach the Dask scheduler"):
        DaskExecutor(f"tcp://127.0.0.1:{free_port()}", connect_timeout=1.0)
