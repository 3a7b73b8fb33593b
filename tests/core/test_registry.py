"""The task registry: one entry gives a CLI command, a REST route, a job task and its options."""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from dataclasses import replace
from typing import Annotated, Any

import pytest
from fastapi.testclient import TestClient
from pydantic import Field

from gtp import __version__
from gtp.core.schemas.spectrum import SpectrumResponse
from gtp.core.tasks import TASKS, Option, Task
from gtp.core.tasks.context import DesignContext
from gtp.errors import SolverFailure
from gtp.service.cli.main import build_parser, main
from gtp.service.http.app import create_app
from gtp.service.schemas.jobs import JobRequest
from tests.helpers import PAPER_JSON


def run_toy(ctx: DesignContext, scale: int | None = None) -> SpectrumResponse:
    """A task answering the spectrum with n multiplied by ``scale`` (to see the option arrive)."""
    from gtp.core.tasks.spectrum import run

    doc = run(ctx)
    return doc.model_copy(update={"n": doc.n * (scale or 1)})


TOY = Task(
    "toy", "a test task", runner=f"{__name__}:run_toy",
    response="gtp.core.schemas.spectrum:SpectrumResponse",
    options=(Option("scale", "--scale", "multiply n", annotation=Annotated[int, Field(ge=1)],
                    value=int, metavar="K"),),
)


@pytest.fixture
def toy() -> Iterator[Task]:
    TASKS["toy"] = TOY
    yield TOY
    del TASKS["toy"]


def test_one_entry_is_a_command_a_route_and_a_job_task(
    toy: Task, capsys: pytest.CaptureFixture[str], paper_document: dict[str, Any]
) -> None:
    assert main(["toy", str(PAPER_JSON), "--scale", "3"]) == 0
    assert json.loads(capsys.readouterr().out)["n"] == 15
    client = TestClient(create_app())
    response = client.post("/v1/toy?scale=2", json=paper_document)
    assert response.status_code == 200 and response.json()["n"] == 10
    assert "/v1/toy" in client.get("/openapi.json").json()["paths"]
    assert JobRequest(designs=[paper_document], tasks=["toy"]).tasks == ["toy"]


def test_options_are_validated_alike_on_every_front_end(
    toy: Task, capsys: pytest.CaptureFixture[str], paper_document: dict[str, Any]
) -> None:
    assert main(["toy", str(PAPER_JSON), "--scale", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --scale: ") and "greater than or equal to 1" in err
    response = TestClient(create_app()).post("/v1/toy?scale=0", json=paper_document)
    assert response.status_code == 422 and "scale" in response.json()["detail"]


def test_every_task_has_its_command_and_route() -> None:
    [commands] = [action.choices for action in build_parser()._actions
                  if isinstance(action, argparse._SubParsersAction)]
    paths = TestClient(create_app()).get("/openapi.json").json()["paths"]
    for name in TASKS:
        assert name in commands and f"/v1/{name}" in paths


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"gtp {__version__}"


def test_bound_given_once_is_the_scalar_bound() -> None:
    option = next(o for o in TASKS["margins"].options if o.name == "bound")
    assert option.validate([0.02], "--bound") == 0.02
    assert option.validate([0.01, 0.02], "--bound") == [0.01, 0.02]


def _failing(*_args: Any, **_kwargs: Any) -> Any:
    raise SolverFailure("simulation", "the state became non-finite before t = 1 s")


def test_a_solver_failure_is_not_invalid_input(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
    paper_document: dict[str, Any],
) -> None:
    """Valid input the solver could not answer: HTTP 500 and CLI exit 3 (not 422 / exit 2)."""
    monkeypatch.setitem(TASKS, "spectrum", replace(TASKS["spectrum"],
                                                   runner=f"{__name__}:_failing"))
    response = TestClient(create_app()).post("/v1/spectrum", json=paper_document)
    assert response.status_code == 500
    message = "simulation: the state became non-finite before t = 1 s"
    assert response.json() == {"detail": message}
    capsys.readouterr()
    assert main(["spectrum", str(PAPER_JSON)]) == 3
    assert capsys.readouterr().err == f"error: {message}\n"
