"""Validate once per process (issue 17): a synchronous request's worker trusts the document the
HTTP process validated, and one margins request checks its bound and computes the sensitivities
once."""

from __future__ import annotations

import pickle
import sys
from typing import Any

import pytest

import gtp.analysis.sensitivity
import gtp.solvers.worst_case
from gtp.core.loading import validate_design
from gtp.core.tasks import TASKS, run_task
from gtp.service.batch.executors import run_document


def test_the_worker_validates_nothing_again(monkeypatch: pytest.MonkeyPatch,
                                            paper_document: dict[str, Any]) -> None:
    design = validate_design(paper_document)  # the HTTP process
    handed = pickle.loads(pickle.dumps(design))  # what the pool's pipe carries

    def refuse(*_: Any, **__: Any) -> Any:
        raise AssertionError("the worker validated the document again")

    monkeypatch.setattr("gtp.core.loading.validate_design", refuse)
    monkeypatch.setattr("gtp.analysis.graph.require_spanning_tree", refuse)
    monkeypatch.setattr("gtp.core.schemas.design.require_spanning_tree", refuse)
    reply = run_document(TASKS["spectrum"], handed, {})
    assert reply.error is None and reply.result == run_task("spectrum", design).to_json()


@pytest.mark.slow  # 3 s CPU
def test_one_margins_request_computes_the_sensitivities_once(
        monkeypatch: pytest.MonkeyPatch, paper_document: dict[str, Any]) -> None:
    calls = []
    inner = gtp.analysis.sensitivity.sensitivities

    def counted(*args: Any) -> Any:
        calls.append(args)
        return inner(*args)

    for module in ("gtp.core.tasks.margins", "gtp.solvers.margin"):  # every importer of it
        monkeypatch.setattr(f"{module}.sensitivities", counted)
    # a fresh network object: the worst case's modal data are cached per network
    run_task("margins", validate_design(paper_document))
    assert len(calls) == 1


@pytest.mark.slow  # 3 s CPU
def test_one_margins_request_checks_the_bound_once(
        monkeypatch: pytest.MonkeyPatch, paper_document: dict[str, Any]) -> None:
    """The edge checks ``uncertainty.bound`` (per_agent); the worst case, the certificate and
    the margin searches trust the array (16 checks per request before)."""
    calls = []
    inner = gtp.solvers.worst_case.per_agent

    def counted(*args: Any) -> Any:
        calls.append(args)
        return inner(*args)

    run_task("spectrum", validate_design(paper_document))  # loads the task modules
    importers = [name for name, module in sys.modules.items()
                 if name.startswith("gtp") and getattr(module, "per_agent", None) is inner]
    assert "gtp.core.tasks.margins" in importers
    for name in importers:
        monkeypatch.setattr(f"{name}.per_agent", counted)
    run_task("margins", validate_design(paper_document))
    assert len(calls) == 1
