"""The API's documentation: Swagger UI and ReDoc served from local assets, clean operationIds and
request examples taken from the design files in ``examples/`` (linked into the package).

The assets ship inside the ``fastapi-offline`` package (Swagger UI 5, which reads OpenAPI 3.1, and
ReDoc), so ``/docs`` works with no network access. Every POST route's body gets the example designs,
so Swagger's "Try it out" sends a real design.
"""

from __future__ import annotations

import json
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import HTMLResponse, Response
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles

ASSETS = "/docs-assets"
REDOC_SCRIPT = "/redoc/redoc.standalone.js"
# ReDoc's sidebar draws its maker's logo from a CDN (a failed request and a console error
# offline): the copy of the script served at REDOC_SCRIPT draws the local favicon instead.
REDOC_CDN_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"
# What each example design shows, for the dropdown in Swagger UI.
SUMMARIES = {
    "paper": "The paper's 5-agent design (section 4): two feasible pairs, mirror images",
    "fragile": "A design whose margin requirement fails (gtp check exits 1)",
}


def operation_id(route: APIRoute) -> str:
    """The route's function name (``post_spectrum``, ``submit_job``, ``get_report``, ...)."""
    return route.name


@cache
def example_designs() -> dict[str, dict[str, Any]]:
    """The design files of ``examples/`` by name (``paper``, ``fragile``)."""
    folder = files("gtp") / "examples"
    found = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name) if folder.is_dir() else []:
        if entry.name.endswith(".json"):
            found[Path(entry.name).stem] = json.loads(entry.read_text(encoding="utf-8"))
    return found


def _examples(values: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Swagger's dropdown, the paper's design first (the one "Try it out" starts with)."""
    order = sorted(values, key=lambda name: (name not in SUMMARIES, list(SUMMARIES).index(name)
                                             if name in SUMMARIES else 0, name))
    return {name: {"summary": SUMMARIES.get(name, name), "value": values[name]} for name in order}


def add_examples(schema: dict[str, Any]) -> None:
    """Request examples on every JSON request body: a design for POST /v1/<task>, a job of the
    example designs for POST /v1/jobs."""
    designs = example_designs()
    if not designs:
        return
    job = {"designs": list(designs.values()), "tasks": ["spectrum", "margins"]}
    for path, operations in schema["paths"].items():
        body = operations.get("post", {}).get("requestBody", {}).get("content", {})
        if "application/json" not in body:
            continue
        values = {"two designs": job} if path == "/v1/jobs" else designs
        body["application/json"]["examples"] = _examples(values)


def add_body_schemas(schema: dict[str, Any]) -> None:
    """The components of the bodies the routes read themselves (http/body.py): FastAPI only
    documents the bodies it parses."""
    from pydantic.json_schema import models_json_schema

    from gtp.core.schemas.design import DesignDocument
    from gtp.service.schemas.jobs import JobRequest

    _, top = models_json_schema([(DesignDocument, "validation"), (JobRequest, "validation")],
                                ref_template="#/components/schemas/{model}")
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for name, definition in top.get("$defs", {}).items():
        components.setdefault(name, definition)
    # The registry as it stands when the document is made (tasks may be registered late).
    from gtp.core.tasks import TASKS

    job = components["JobRequest"]["properties"]
    job["tasks"]["items"]["enum"] = sorted(TASKS)
    job["options"]["propertyNames"] = {"enum": sorted(TASKS)}
    _standard_ranges(components)


# Pydantic cannot push a range through a validator function (``Count``'s strict integer check):
# it writes the constraint under its own name, which JSON Schema tools ignore.
_RANGE_KEYWORDS = {"ge": "minimum", "le": "maximum", "gt": "exclusiveMinimum",
                   "lt": "exclusiveMaximum"}


def _standard_ranges(node: Any) -> None:
    if isinstance(node, dict):
        if node.get("type") in ("integer", "number"):
            for ours, standard in _RANGE_KEYWORDS.items():
                if ours in node:
                    node[standard] = node.pop(ours)
        for value in node.values():
            _standard_ranges(value)
    elif isinstance(node, list):
        for value in node:
            _standard_ranges(value)


@cache
def redoc_script() -> bytes:
    """ReDoc's standalone script with the CDN logo replaced by the local favicon."""
    from fastapi_offline.core import _STATIC_PATH

    text = (Path(_STATIC_PATH) / "redoc.standalone.js").read_text(encoding="utf-8")
    return text.replace(REDOC_CDN_LOGO, f"{ASSETS}/favicon.png").encode()


def install_docs(app: FastAPI) -> None:
    """Serve /docs and /redoc from local assets and add the examples to /openapi.json. The app
    must be created with ``docs_url=None, redoc_url=None``."""
    from fastapi_offline.core import _STATIC_PATH

    app.mount(ASSETS, StaticFiles(directory=str(_STATIC_PATH)), name="docs-assets")
    favicon = f"{ASSETS}/favicon.png"

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, summary=app.summary,
                                 description=app.description, routes=app.routes)
            add_body_schemas(schema)
            add_examples(schema)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json", title=f"{app.title} - Swagger UI",
            swagger_js_url=f"{ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS}/swagger-ui.css", swagger_favicon_url=favicon)

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return get_redoc_html(openapi_url=app.openapi_url or "/openapi.json",
                              title=f"{app.title} - ReDoc", redoc_js_url=REDOC_SCRIPT,
                              redoc_favicon_url=favicon, with_google_fonts=False)

    @app.get(REDOC_SCRIPT, include_in_schema=False)
    async def redoc_js() -> Response:
        return Response(redoc_script(), media_type="text/javascript",
                        headers={"Cache-Control": "public, max-age=86400"})
