"""The OpenAPI document a reader meets in Swagger: clean operationIds, a description on every field,
typed job designs, request examples from examples/ that validate and run, local Swagger assets,
and error messages that name the user's field."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.core.loading import validate_design
from gtp.service.http.app import create_app
from gtp.service.http.docs import example_designs
from gtp.service.schemas.jobs import JobRequest
from gtp.service.settings import Settings
from tests.helpers import ROOT


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    db = tmp_path_factory.mktemp("openapi") / "jobs.sqlite3"
    with TestClient(create_app(Settings(db=str(db), workers=1))) as c:
        yield c


@pytest.fixture(scope="module")
def schema(client: TestClient) -> dict[str, Any]:
    doc: dict[str, Any] = client.get("/openapi.json").json()
    return doc


def _operations(schema: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            yield path, method, operation


def test_operation_ids_are_the_route_names(schema: dict[str, Any]) -> None:
    ids = [op["operationId"] for _, _, op in _operations(schema)]
    assert len(ids) == len(set(ids))
    assert all(re.fullmatch(r"[a-z]+(_[a-z]+)*", i) for i in ids), ids
    assert {"post_spectrum", "post_margins", "submit_job", "get_job", "cancel_job",
            "list_jobs", "get_report"} <= set(ids)


def test_every_field_has_a_description(schema: dict[str, Any]) -> None:
    missing = [f"{name}.{field}" for name, model in schema["components"]["schemas"].items()
               for field, spec in model.get("properties", {}).items()
               if not spec.get("description")]
    assert missing == []


def test_job_designs_are_typed(schema: dict[str, Any]) -> None:
    designs = schema["components"]["schemas"]["JobRequest"]["properties"]["designs"]
    assert designs["items"] == {"$ref": "#/components/schemas/DesignDocument"}
    assert "DesignDocument" in schema["components"]["schemas"]


def test_examples_are_the_example_files_and_validate(schema: dict[str, Any]) -> None:
    files = {p.stem: json.loads(p.read_text()) for p in (ROOT / "examples").glob("*.json")}
    assert example_designs() == files and files
    for path, method, op in _operations(schema):
        content = op.get("requestBody", {}).get("content", {}).get("application/json")
        if content is None:
            continue
        examples = content["examples"]
        assert examples, f"{method} {path} has no example"
        for example in examples.values():
            assert example["summary"]
            if path == "/v1/jobs":
                request = JobRequest.model_validate(example["value"])
                for design in request.designs:
                    validate_design(design)
            else:
                validate_design(example["value"])


@pytest.mark.slow
def test_examples_run(client: TestClient, schema: dict[str, Any]) -> None:
    """Swagger's "Try it out" with the shown examples: the fast routes answer 200, the job 202."""
    for path in ("/v1/spectrum", "/v1/margins", "/v1/jobs"):
        body = schema["paths"][path]["post"]["requestBody"]["content"]["application/json"]
        for name, example in body["examples"].items():
            response = client.post(path, json=example["value"])
            assert response.status_code in (200, 202), (path, name, response.text)


def test_probes_are_typed(client: TestClient, schema: dict[str, Any]) -> None:
    def response_schema(path: str, status: str) -> str:
        ref: str = (schema["paths"][path]["get"]["responses"][status]["content"]
                    ["application/json"]["schema"]["$ref"])
        return ref.rsplit("/", 1)[1]

    assert response_schema("/healthz", "200") == "Health"
    assert response_schema("/readyz", "200") == response_schema("/readyz", "503") == "Readiness"
    fields = schema["components"]["schemas"]["Readiness"]["properties"]
    assert {"ready", "store", "executor", "capacity", "queued", "draining"} <= set(fields)
    assert all(f.get("description") for f in fields.values())
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz").json()
    assert set(ready) == set(fields) and ready["ready"] is True


def test_route_texts_do_not_speak_cli(schema: dict[str, Any]) -> None:
    """A REST reader meets query parameters, not the command's flags."""
    for path, method, operation in _operations(schema):
        text = json.dumps([operation.get("summary"), operation.get("description"),
                           operation.get("parameters", [])])
        assert not re.search(r"(?<![\w-])--[a-z]|\bCLI\b", text), (path, method, text)


def test_swagger_and_redoc_are_served_locally(client: TestClient) -> None:
    for page in ("/docs", "/redoc"):
        html = client.get(page).text
        urls = re.findall(r"""(?:src|href)=["']([^"']+)""", html)
        assert urls and all(u.startswith(("/docs-assets/", "/redoc/")) for u in urls), urls
        assert "openapi.json" in html
        for url in urls:
            assert client.get(url).status_code == 200
    # The script ReDoc runs is the package's, with its CDN logo made local.
    script = client.get("/redoc/redoc.standalone.js")
    assert script.headers["content-type"].startswith("text/javascript")
    assert "cdn.redoc.ly" not in script.text and "/docs-assets/favicon.png" in script.text


@pytest.mark.parametrize(("body", "message"), [
    ({"graph": {"laplacian": [[1, -1], [-1, 1]]}, "simulaton": {}},
     "simulaton: unknown key; did you mean 'simulation'?"),
    ({"graph": {"laplacin": [[1, -1], [-1, 1]]}},
     "graph.laplacin: unknown key; did you mean 'laplacian'?"),
    ({"graph": {"laplacian": [[1, -1], [-1, 1]]}, "zzz": 1},
     "zzz: unknown key; expected one of: name, graph"),
])
def test_unknown_keys_suggest_the_closest(client: TestClient, body: dict[str, Any],
                                          message: str) -> None:
    response = client.post("/v1/spectrum", json=body)
    assert response.status_code == 422 and message in response.json()["detail"]


def test_a_body_that_is_not_json(client: TestClient) -> None:
    response = client.post("/v1/spectrum", content=b"graph: [1, 2",
                           headers={"content-type": "application/json"})
    assert response.status_code == 422
    assert response.json()["detail"] == "body: not valid JSON (Expecting value at character 0)"


def test_cli_suggests_too(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gtp.service.cli.main import main

    path = tmp_path / "typo.json"
    path.write_text(json.dumps({"graph": {"laplacian": [[1, -1], [-1, 1]]},
                                "uncertainty": {"bund": 0.1}}))
    assert main(["spectrum", str(path)]) == 2
    assert "uncertainty.bund: unknown key; did you mean 'bound'?" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.timeout(180)
def test_swagger_try_it_out_in_headless_chromium(tmp_path: Path) -> None:
    """/docs in a real browser: no request leaves the server, and "Try it out" with the shown
    example (the paper's design) answers 200."""
    from tests.helpers import headless_page, serve

    with (serve(tmp_path / "jobs.sqlite3", workers=1) as server,
          headless_page(1280, 1400) as browser):
        page = browser.page
        page.goto(f"{server.url}/docs")
        page.click("#operations-analysis-post_spectrum .opblock-summary")
        page.click("text=Try it out")
        page.click("button.execute")
        status = page.wait_for_selector(".live-responses-table tbody .response-col_status")
        assert status is not None and status.inner_text().strip() == "200"
    assert browser.errors == []
    assert browser.requests_elsewhere(server.url) == []


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.timeout(180)
def test_redoc_in_headless_chromium(tmp_path: Path) -> None:
    """/redoc in a real browser: every request it makes goes to the server itself (its script,
    the schema, no logo or font from a CDN), no console error, and the operations are drawn."""
    from tests.helpers import headless_page, serve

    with (serve(tmp_path / "jobs.sqlite3", workers=1) as server,
          headless_page(1400, 1000) as browser):
        page = browser.page
        page.goto(f"{server.url}/redoc", wait_until="load")
        page.wait_for_selector("text=\"/v1/spectrum\"", state="attached", timeout=60_000)
        page.wait_for_timeout(1000)  # anything the page fetches after drawing
        drawn = page.inner_text("body")
    assert browser.errors == []
    # ReDoc's search index runs in a web worker made from a blob of the page's own origin.
    assert browser.requests_elsewhere(server.url, f"blob:{server.url}") == []
    assert "/v1/spectrum" in drawn and "/healthz" in drawn
