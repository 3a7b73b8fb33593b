"""Fuzzing: schemathesis against /openapi.json (no 5xx, every response as documented), and
hypothesis-generated invalid designs through the CLI (exit 2, `error:` on stderr, no traceback).

Budget: the API run spreads FUZZ_CASES generated cases over the operations; the server runs with
tight limits (few agents, few simulation steps) so the rare generated design that is valid stays
cheap to analyse, and the expensive operations get fewer cases than the cheap ones.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from fastapi import FastAPI
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    ignored_auth,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import FUZZ_READ_TIMEOUT, FUZZ_TASK_TIMEOUT, PAPER_JSON

TOKEN = "fuzz-token-0123456789abcdef"
FUZZ_CASES = 1000
# Cases per operation: analyses that may run solvers or simulations get fewer than lookups.
WEIGHTS = {"POST /v1/margins": 0.5, "POST /v1/simulate": 0.5, "POST /v1/analyze": 0.5,
           "POST /v1/jobs": 0.75}
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance,
          response_headers_conformance, response_schema_conformance, ignored_auth]


def _app(db: Path) -> FastAPI:
    return create_app(Settings(db=str(db), workers=1, api_tokens=TOKEN, max_agents=6,
                               max_sim_steps=500, max_designs=4, task_timeout=FUZZ_TASK_TIMEOUT))


# Function scope: schemathesis ends an ASGI app's lifespan (our job runner) with each test.
@pytest.fixture
def fuzz_app(tmp_path: Path) -> Iterator[FastAPI]:
    app = _app(tmp_path / "jobs.sqlite3")
    yield app
    app.state.jobs.stop()


# Collected from the app itself, so routes added later are fuzzed too (no store is opened).
PATHS: dict[str, Any] = _app(Path("unused.sqlite3")).openapi()["paths"]
OPERATIONS = [f"{m.upper()} {p}" for p, item in PATHS.items() for m in item]


def _budget() -> dict[str, int]:
    """FUZZ_CASES spread over the operations that take input (weighted); the parameterless
    probes have a single possible request and get one case each."""
    def takes_input(label: str) -> bool:
        method, path = label.split(" ", 1)
        op = PATHS[path][method.lower()]
        return bool(op.get("parameters") or op.get("requestBody"))

    weights = {op: WEIGHTS.get(op, 1.0) for op in OPERATIONS if takes_input(op)}
    scale = FUZZ_CASES / sum(weights.values())
    # Rounded up, so the budgets add up to at least FUZZ_CASES whatever the number of routes.
    return {op: math.ceil(weights[op] * scale) if op in weights else 1 for op in OPERATIONS}


BUDGET = _budget()


@pytest.fixture
def fuzz_schema(fuzz_app: FastAPI) -> Any:
    return schemathesis.openapi.from_asgi("/openapi.json", fuzz_app)


def _fuzz_operation(schema: Any, label: str) -> int:
    """Run the operation's budget of generated cases (valid and invalid by the schema); returns
    how many ran."""
    method, path = label.split(" ", 1)
    operation = schema[path][method]
    strategy = st.one_of(operation.as_strategy(GenerationMode.POSITIVE),
                         operation.as_strategy(GenerationMode.NEGATIVE))
    ran = 0

    @settings(max_examples=BUDGET[label], deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(case=strategy)
    def run(case: Any) -> None:
        nonlocal ran
        ran += 1
        response = case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"},
                                          checks=CHECKS,
                                          timeout=FUZZ_READ_TIMEOUT)
        assert response.status_code < 500, label
        assert "Traceback" not in response.text, label

    run()
    return ran


@pytest.mark.slow
def test_api_conforms_to_its_schema(fuzz_schema: Any) -> None:
    """Every operation in /openapi.json (whatever routes exist), >= FUZZ_CASES cases in all."""
    counts = {label: _fuzz_operation(fuzz_schema, label) for label in OPERATIONS}
    assert sum(counts.values()) >= FUZZ_CASES, counts
    assert {"POST /v1/spectrum", "POST /v1/jobs", "GET /v1/jobs/{job_id}"} <= set(counts)


@st.composite
def _valid_design(draw: st.DrawFn) -> dict[str, Any]:
    """The paper design with its numeric inputs drawn, within the fuzzed server's step cap."""
    doc: dict[str, Any] = json.loads(PAPER_JSON.read_text())
    doc["pair"] = draw(st.sampled_from([0, 1]))
    doc["uncertainty"] = {"bound": draw(st.floats(1e-4, 0.05)),
                          "horizon": draw(st.floats(1.0, 500.0)),
                          "tolerance": draw(st.floats(0.01, 1.0))}
    dt = draw(st.sampled_from([1e-3, 2e-3]))
    doc["simulation"] = {"t_sim": dt * draw(st.integers(10, 400)), "dt": dt,
                         "controllers": draw(st.lists(st.sampled_from(["dob", "isc", "fixed"]),
                                                      min_size=1, max_size=3, unique=True))}
    return doc


@pytest.mark.slow
@pytest.mark.parametrize("label", ["POST /v1/margins", "POST /v1/simulate", "POST /v1/analyze"])
def test_successful_analyses_match_their_schema(label: str, fuzz_schema: Any) -> None:
    """Generated designs are rarely valid; these are, so the 200 bodies of the expensive
    operations are checked against the documented response schema too."""
    method, path = label.split(" ", 1)
    operation = fuzz_schema[path][method]

    @settings(max_examples=3, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(doc=_valid_design())
    def run(doc: dict[str, Any]) -> None:
        case = operation.Case(body=doc, media_type="application/json")
        response = case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"},
                                          checks=CHECKS,
                                          timeout=FUZZ_READ_TIMEOUT)
        assert response.status_code == 200, response.text

    run()


# --- invalid designs through the CLI -----------------------------------------------------------

BASE: dict[str, Any] = json.loads(PAPER_JSON.read_text())
KNOWN_KEYS = set(BASE) | {"graph", "dimension", "axis"}
finite = st.floats(-1e6, 1e6, allow_nan=False)


_DROP = object()


def _with(**changes: Any) -> dict[str, Any]:
    """The paper design with top-level keys replaced (or dropped, with _DROP)."""
    doc: dict[str, Any] = json.loads(json.dumps(BASE))
    for key, value in changes.items():
        if value is _DROP:
            doc.pop(key, None)
        else:
            doc[key] = value
    return doc


@st.composite
def _broken_laplacian(draw: st.DrawFn) -> dict[str, Any]:
    """The paper's Laplacian with one entry moved by >= 0.01: a row no longer sums to 0."""
    rows = [list(r) for r in BASE["graph"]["laplacian"]]
    i, j = draw(st.integers(0, 4)), draw(st.integers(0, 4))
    rows[i][j] += draw(st.one_of(st.floats(0.01, 1e3), st.floats(-1e3, -0.01)))
    return _with(graph={"laplacian": rows})


@st.composite
def _not_square(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(3, 6))
    widths = draw(st.lists(st.integers(0, 8), min_size=n, max_size=n).filter(
        lambda w: any(x != n for x in w)))
    form = draw(st.sampled_from(["laplacian", "adjacency"]))
    return _with(graph={form: [draw(st.lists(finite, min_size=w, max_size=w)) for w in widths]})


@st.composite
def _negative_adjacency(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(3, 6))
    rows = [[draw(st.floats(0, 10)) for _ in range(n)] for _ in range(n)]
    rows[draw(st.integers(0, n - 1))][draw(st.integers(0, n - 1))] = draw(st.floats(-1e3, -1e-3))
    return _with(graph={"adjacency": rows})


@st.composite
def _edge_out_of_range(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(3, 8))
    bad = draw(st.one_of(st.integers(n, 10**6), st.integers(-(10**6), -1)))
    edge = draw(st.sampled_from([{"from": bad, "to": 0}, {"from": 0, "to": bad}]))
    return _with(graph={"edges": [{"from": 0, "to": 1}, edge], "n": n})


wrong_type = st.one_of(st.text(max_size=5), st.lists(st.integers(), max_size=3),
                       st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))

INVALID_DESIGNS = st.one_of(
    st.just(_with(graph=_DROP)),
    st.builds(lambda g: _with(graph=g), st.sampled_from([{}, {"laplacian": None},
              {"edges": [{"from": 0, "to": 1}]}, {**BASE["graph"], "adjacency": [[0]]}])),
    _broken_laplacian(), _not_square(), _negative_adjacency(), _edge_out_of_range(),
    st.builds(lambda v: _with(graph={"laplacian": v}), wrong_type),
    st.builds(lambda d: _with(dimension=d), st.integers().filter(lambda d: d not in (2, 3))),
    st.builds(lambda a: _with(axis=a), st.one_of(
        st.just([0, 0, 0]), st.lists(finite, max_size=2), st.lists(finite, min_size=4,
                                                                   max_size=6))),
    st.builds(lambda k, v: _with(**{k: v}),
              st.text(min_size=1, max_size=12).filter(lambda k: k not in KNOWN_KEYS),
              st.integers()),
    st.builds(lambda k, v: _with(**{k: v}),
              st.sampled_from(["pair", "uncertainty", "simulation", "requirements",
                               "initial_positions"]), st.text(max_size=5)),
    st.builds(lambda b: _with(uncertainty={"bound": b}), st.one_of(
        st.floats(max_value=0), st.lists(st.floats(0.001, 1), min_size=1, max_size=4),
        st.just(float("nan")), st.just(float("inf")))),
    st.builds(lambda p: _with(initial_positions=p), st.lists(
        st.lists(finite, min_size=3, max_size=3), max_size=4)),
    st.builds(lambda r: _with(requirements=r), st.one_of(
        st.builds(lambda m: {"min_margin": m}, st.floats(max_value=0)),
        st.builds(lambda c: {"controllers_keep_formation": [c]},
                  st.text(max_size=6).filter(lambda c: c not in ("dob", "isc", "mrac",
                                                                 "fixed"))),
        st.builds(lambda m: {"min_feasible_pairs": m}, st.integers(max_value=-1)))),
    st.builds(lambda t: _with(simulation={"t_sim": t}), st.floats(max_value=0)),
    # lax types: integers given as bools, floats or strings; numbers given as strings
    st.builds(lambda v: _with(pair=v), st.one_of(
        st.booleans(), st.floats(0, 3), st.integers(0, 3).map(str))),
    st.builds(lambda f, t: _with(graph={"edges": [{"from": f, "to": t}], "n": 3}),
              st.booleans(), st.booleans()),
    st.builds(lambda n: _with(graph={"edges": [{"from": 0, "to": 1}, {"from": 1, "to": 2}],
                                     "n": n}), st.one_of(st.integers(3, 10**7).map(str),
                                                         st.integers(3, 10**7).map(float))),
    st.builds(lambda k, v: _with(uncertainty={k: v}),
              st.sampled_from(["bound", "horizon", "tolerance"]),
              st.one_of(st.floats(0.01, 1).map(str), st.floats(1e13, 1e308))),
    # overflowing numbers
    st.builds(lambda k, v: _with(simulation={k: v}),
              st.sampled_from(["noise_rate", "noise_std", "h_p", "k_p", "t_sim", "q", "delta"]),
              st.floats(1e13, 1e308)),
    st.builds(lambda w: _with(graph={"adjacency": [[0, w, 0], [0, 0, w], [w, 0, 0]]}),
              st.floats(1e13, 1e308)),
    st.one_of(st.lists(st.integers(), max_size=3), st.integers(), st.text(max_size=20)),
)


def _as_text(doc: Any) -> str:
    # Most documents as JSON; some as raw text (not JSON, maybe YAML, never a valid design).
    return doc if isinstance(doc, str) else json.dumps(doc)


# The quick loop fuzzes the spectrum command; the others (1.5-2 s CPU each) run in `make test`.
@pytest.mark.parametrize("command", [pytest.param("check", marks=pytest.mark.slow), "spectrum",
                                     pytest.param("margins", marks=pytest.mark.slow),
                                     pytest.param("simulate", marks=pytest.mark.slow)])
def test_invalid_designs_through_the_cli(command: str, tmp_path: Path) -> None:
    path = tmp_path / "design.json"

    @settings(max_examples=100, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(doc=INVALID_DESIGNS)
    def run(doc: Any) -> None:
        path.write_text(_as_text(doc))
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([command, str(path)])
        stderr = err.getvalue()
        assert code == 2, (doc, stderr)
        assert stderr.startswith("error: ") and stderr.count("\n") == 1, stderr
        assert "Traceback" not in stderr and "internal error" not in stderr, stderr
        assert str(path) in stderr  # the message says which file

    run()
