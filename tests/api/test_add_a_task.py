"""Adding a task (the registry's docstring): a result, a runner, a registry entry and a Python
function give the command, the route, the job task and ``gtp.<task>``, with the same answer. The
files it touches are :data:`tests.helpers.TASK_FILES` (the README states their count)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import Field

import gtp.api
from gtp.core.design import DesignLike
from gtp.core.results import Result
from gtp.core.schemas.common import ComplexArray, FloatArray
from gtp.core.tasks import TASKS, Option, Task
from gtp.core.tasks.context import DesignContext
from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON


# File 1, the task's module: its result and its runner.
class ToyResult(Result):
    n: int = Field(description="number of agents, times `scale`")
    eigenvalues: ComplexArray = Field(description="eigenvalues of -L")
    degrees: FloatArray = Field(description="in-degree of every agent (diagonal of L)")


def run_toy(ctx: DesignContext, scale: int | None = None) -> ToyResult:
    lap = ctx.network.laplacian
    return ToyResult(n=ctx.network.n * (scale or 1), eigenvalues=ctx.spectrum.eigenvalues,
                     degrees=np.diag(lap).copy())


# File 2, the registry (gtp/core/tasks/__init__.py): its entry.
TOY = Task(
    "toy", "a test task", runner=f"{__name__}:run_toy", response=f"{__name__}:ToyResult",
    options=(Option("scale", "--scale", "multiply n", annotation=Annotated[int, Field(ge=1)],
                    value=int, metavar="K"),),
)


# File 3, gtp/api.py: its Python function (file 4, gtp/__init__.py, only exports the name).
def toy(design: DesignLike, *, scale: int | None = None) -> ToyResult:
    return gtp.api._run(ToyResult, "toy", design, None, 3, scale=scale)


@pytest.fixture
def registered() -> Iterator[Task]:
    TASKS["toy"] = TOY
    yield TOY
    del TASKS["toy"]


def _wait(client: TestClient, job_id: str) -> dict[str, Any]:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        if doc["status"] in ("succeeded", "failed", "cancelled"):
            return doc
        time.sleep(0.05)
    raise TimeoutError(job_id)


@pytest.mark.slow  # a real server: 30 s on a busy machine
def test_a_toy_task_is_served_by_every_front_end(
    registered: Task, capsys: pytest.CaptureFixture[str], paper_document: dict[str, Any],
    tmp_path: Path,
) -> None:
    result = toy(PAPER_JSON, scale=2)  # Python: the typed result
    assert isinstance(result, ToyResult) and result.n == 10
    assert result.eigenvalues.dtype == np.complex128
    assert result.degrees.tolist() == [1.5, 1.5, 1.5, 2.0, 2.0]
    capsys.readouterr()
    assert main(["toy", str(PAPER_JSON), "--scale", "2"]) == 0  # the CLI
    printed = json.loads(capsys.readouterr().out)
    assert printed == result.to_dict() and printed["eigenvalues"][0].keys() == {"re", "im"}
    with TestClient(create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1))) as client:
        response = client.post("/v1/toy?scale=2", json=paper_document)  # REST
        assert response.status_code == 200 and response.json() == printed
        schema = client.get("/openapi.json").json()
        assert "ToyResult" in schema["components"]["schemas"]
        job = client.post("/v1/jobs", json={"designs": [paper_document], "tasks": ["toy"],
                                            "options": {"toy": {"scale": 2}}})
        assert job.status_code == 202, job.text
        done = _wait(client, job.json()["id"])  # the jobs, in a worker process
    assert done["status"] == "succeeded", done
    assert done["results"][0]["result"] == printed
