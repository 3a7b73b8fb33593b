"""/openapi.json says what this server does (issue 22, finding 10): security only when tokens
are set, the graph's forms as oneOf, enums for tasks and controllers, ranges as
minimum/maximum, and cancel / delete as two operations; a fixed-seed schemathesis run against
the open server finds nothing."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema  # type: ignore[import-untyped]
import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    ignored_auth,
    response_schema_conformance,
    status_code_conformance,
)

from gtp.core.tasks import TASKS
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import FUZZ_READ_TIMEOUT, FUZZ_TASK_TIMEOUT

TOKEN = "contract-token-0123456789"


def _openapi(tmp_path: Path, **settings: Any) -> dict[str, Any]:
    app = create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1, **settings))
    doc: dict[str, Any] = TestClient(app).get("/openapi.json").json()
    return doc


def _v1_operations(doc: dict[str, Any]) -> list[dict[str, Any]]:
    return [op for path, item in doc["paths"].items() if path.startswith("/v1")
            for op in item.values()]


@pytest.mark.slow  # 1.7 s CPU
def test_security_is_declared_only_when_tokens_are_set(tmp_path: Path) -> None:
    open_doc = _openapi(tmp_path)
    assert "securitySchemes" not in open_doc.get("components", {})
    assert all("security" not in op for op in _v1_operations(open_doc))
    secured = _openapi(tmp_path, api_tokens=TOKEN)
    assert secured["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert all(op["security"] == [{"bearer": []}] for op in _v1_operations(secured))


def _validator(doc: dict[str, Any], name: str) -> jsonschema.Draft202012Validator:
    # The component with the document's components beside it, so its $refs resolve.
    schema = {**doc["components"]["schemas"][name], "components": doc["components"]}
    return jsonschema.Draft202012Validator(schema)


def test_the_graph_forms_are_one_of(tmp_path: Path) -> None:
    graph = _validator(_openapi(tmp_path), "GraphSpec")
    lap = [[1, -1], [-1, 1]]
    edges = [{"from": 0, "to": 1}, {"from": 1, "to": 0}]
    for valid in ({"laplacian": lap}, {"adjacency": lap, "n": 2}, {"edges": edges, "n": 2},
                  {"laplacian": lap, "edges": None}):
        assert graph.is_valid(valid), valid
    for invalid in ({}, {"edges": edges}, {"laplacian": lap, "adjacency": lap},
                    {"laplacian": None}, {"n": 2}):
        assert not graph.is_valid(invalid), invalid


def test_enums_and_ranges(tmp_path: Path) -> None:
    doc = _openapi(tmp_path)
    schemas = doc["components"]["schemas"]
    job = schemas["JobRequest"]["properties"]
    assert job["tasks"]["items"]["enum"] == sorted(TASKS)
    assert job["options"]["propertyNames"]["enum"] == sorted(TASKS)
    controllers = schemas["SimulationSpec"]["properties"]["controllers"]["items"]
    assert controllers["enum"] == ["dob", "isc", "mrac", "fixed"]
    text = json.dumps(doc)
    assert '"ge":' not in text and '"le":' not in text and '"gt":' not in text
    starts = schemas["SynthesisSpec"]["properties"]["starts"]
    assert (starts["minimum"], starts["maximum"]) == (0, 64)


def test_cancel_and_delete_are_two_operations(tmp_path: Path) -> None:
    paths = _openapi(tmp_path)["paths"]
    assert paths["/v1/jobs/{job_id}/cancel"]["post"]["operationId"] == "cancel_job"
    delete = paths["/v1/jobs/{job_id}"]["delete"]
    assert delete["operationId"] == "delete_job" and "204" in delete["responses"]
    assert "cancel is now" in delete["description"]


CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance,
          response_schema_conformance, ignored_auth]
CASES = 25  # per operation, valid and invalid by the schema: ~30 s in all on a quiet machine


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_open_server_keeps_its_contract(tmp_path: Path) -> None:
    """Without tokens: no operation claims auth (ignored_auth finds nothing), every answer is
    documented, nothing is a 5xx. Fixed seed (derandomize), the same cases every run."""
    app = create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1, max_agents=6,
                              max_sim_steps=500, max_designs=4, task_timeout=FUZZ_TASK_TIMEOUT))
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    try:
        for path, item in app.openapi()["paths"].items():
            for method in item:
                _fuzz(schema[path][method])
    finally:
        app.state.jobs.stop()


def _fuzz(operation: Any) -> None:
    strategy = st.one_of(operation.as_strategy(GenerationMode.POSITIVE),
                         operation.as_strategy(GenerationMode.NEGATIVE))

    @settings(max_examples=CASES, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(case=strategy)
    def run(case: Any) -> None:
        response = case.call_and_validate(checks=CHECKS, timeout=FUZZ_READ_TIMEOUT)
        assert response.status_code < 500

    run()
