"""Hostile input (issue 10): lax types, overflowing numbers, huge n and deep nesting are invalid
input everywhere: the CLI exits 2 with exactly one `error:` line on stderr (never a traceback,
a warning or exit 3) and HTTP answers 422 (never 5xx), both naming the field."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

import gtp.service.cli.tasks
from gtp.analysis.rotation import unit_axis
from gtp.core.loading import MAX_NESTING, json_nesting, load_design, validate_design
from gtp.errors import InvalidDesign
from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON

BASE: dict[str, Any] = json.loads(PAPER_JSON.read_text())
LAP: list[list[float]] = BASE["graph"]["laplacian"]
CYCLE = [{"from": 0, "to": 1}, {"from": 1, "to": 2}, {"from": 2, "to": 0}]


def _doc(**changes: Any) -> dict[str, Any]:
    """The paper design with ``section__key`` or top-level keys replaced; a new graph drops the
    paper's 5-agent initial positions."""
    doc = copy.deepcopy(BASE)
    if "graph" in changes:
        doc.pop("initial_positions")
    for key, value in changes.items():
        section, _, name = key.partition("__")
        if name:
            doc[section][name] = value
        else:
            doc[key] = value
    return doc


def _chain(n: int) -> list[dict[str, int]]:
    return [{"from": i, "to": i + 1} for i in range(n - 1)]


def _edges(*first: dict[str, Any], n: Any = 3) -> dict[str, Any]:
    return {"edges": [*first, *CYCLE[len(first):]], "n": n}


BIG = 1e308
# (name, document or raw text, text the message must contain)
CASES: list[tuple[str, dict[str, Any] | str, str]] = [
    # integers are integers, numbers are numbers
    ("pair true", _doc(pair=True), "pair: Input should be a valid integer"),
    ("pair float", _doc(pair=1.0), "pair: Input should be a valid integer"),
    ("edge bools", _doc(graph=_edges({"from": False, "to": True})), "graph.edges[0].from"),
    ("n string", _doc(graph={"edges": _chain(8000), "n": "8000"}), "graph.n: Input should be a "
                                                                     "valid integer"),
    ("n float", _doc(graph={"edges": _chain(2500), "n": 2500.0}), "graph.n: Input should be a "
                                                                    "valid integer"),
    ("n string million", _doc(graph={"edges": _chain(10), "n": "1000000"}), "graph.n"),
    ("dimension float", _doc(dimension=2.0), "dimension: Input should be a valid integer"),
    ("max_steps float", _doc(simulation__max_steps=1e6), "simulation.max_steps"),
    ("seed string", _doc(simulation__seed="1"), "simulation.seed"),
    ("normalized int", _doc(simulation__normalized=1), "simulation.normalized"),
    ("weight string", _doc(graph=_edges({"from": 0, "to": 1, "weight": "1.5"})),
     "graph.edges[0].weight: Input should be a valid number"),
    ("laplacian string", _doc(graph={"laplacian": [[str(x) for x in r] for r in LAP]}),
     "graph.laplacian[0][0]: Input should be a valid number"),
    ("bound string", _doc(uncertainty__bound="0.01"),
     "uncertainty.bound: must be a number or a list of numbers (one per agent)"),
    ("bound list item", _doc(uncertainty__bound=[0.01, "x", 0.01, 0.01, 0.01]),
     "uncertainty.bound: item [1]: Input should be a valid number"),
    ("k_p string", _doc(simulation__k_p="10"), "simulation.k_p: must be a number or a list"),
    ("n disagrees", _doc(graph={"laplacian": LAP, "n": 7}),
     "graph.n: is 7 but graph.laplacian is 5 x 5"),
    # huge n: refused before anything of size n is built
    ("n million", _doc(graph={"edges": _chain(10), "n": 10**6}), "graph.n: 1000000 agents"),
    ("n 1e30", _doc(graph={"edges": _chain(10), "n": 10**30}), f"graph.n: {10**30} agents"),
    # overflow-proof ranges, each naming its own field
    ("adjacency 1e308", _doc(graph={"adjacency": [[0, BIG, 0], [0, 0, BIG], [BIG, 0, 0]]}),
     "graph.adjacency[0][1]"),
    ("laplacian 1e308", _doc(graph={"laplacian": [[BIG, -BIG, 0], [0, BIG, -BIG],
                                                  [-BIG, 0, BIG]]}), "graph.laplacian[0][0]"),
    ("in-weight sum", _doc(graph={"adjacency": [[0, 9e11, 9e11], [1, 0, 0], [1, 0, 0]]}),
     "graph.adjacency: the weights agent 0 receives sum to 1.8e+12, above 1e+12"),
    ("edge weight 1e308", _doc(graph=_edges({"from": 0, "to": 1, "weight": BIG})),
     "graph.edges[0].weight"),
    ("edge sum", _doc(graph=_edges({"from": 0, "to": 1, "weight": 9e11},
                                   {"from": 2, "to": 1, "weight": 9e11})),
     "graph: the weights agent 1 receives sum to 1.8e+12"),
    ("edge index 1e30", _doc(graph=_edges({"from": 0, "to": 10**30})),
     "graph.edges[0].to: agent 1000000000000000000000000000000 is out of range 0..2"),
    ("horizon 1e308", _doc(uncertainty__horizon=BIG), "uncertainty.horizon"),
    ("tolerance 1e-320", _doc(uncertainty__tolerance=1e-320), "uncertainty.tolerance"),
    ("bound 1e308", _doc(uncertainty__bound=BIG), "uncertainty.bound: Input should be less"),
    ("noise_rate 1e308", _doc(simulation__noise_rate=BIG), "simulation.noise_rate"),
    ("noise table", _doc(simulation__noise_rate=1e5), "simulation.noise_rate: t_sim * "),
    ("noise_std 1e308", _doc(simulation__noise_std=BIG), "simulation.noise_std"),
    ("h_p 1e308", _doc(simulation__h_p=BIG), "simulation.h_p"),
    ("h_v stiff", _doc(simulation__h_v=1e4), "simulation.dt: dt = 0.001 s is too large for "
                                             "simulation.h_v"),
    ("t_sim 1e308", _doc(simulation__t_sim=BIG), "simulation.t_sim"),
    ("dt 1e-320", _doc(simulation__dt=1e-320), "simulation.dt"),
    ("theta0 1e300", _doc(simulation__theta0=[1e300] * 5), "simulation.theta0[0]"),
    ("initial_positions 1e300", _doc(initial_positions=[[1e300, 0.0, 0.0]] * 5),
     "initial_positions[0][0]"),
    ("synthesis weights 1e300", _doc(synthesis={"weights": {"min": 1e299, "max": 1e300}}),
     "synthesis.weights.max: Input should be less than or equal to 1000000000000"),
    ("seed 1e30", _doc(simulation__seed=10**30), "simulation.seed"),
    ("pair 1e30", _doc(pair=10**30), "pair"),
    # deep nesting and unreadable text
    ("JSON 100000 deep", "[" * 100_000 + "]" * 100_000, "nested deeper than"),
    ("JSON objects 50000 deep", '{"a":' * 50_000 + "1" + "}" * 50_000, "nested deeper than"),
    ("integer of 5000 digits", '{"pair": ' + "9" * 5000 + "}", "4300 digits"),
]
CLI_ONLY: list[tuple[str, dict[str, Any] | str, str]] = [
    ("YAML flow 20000 deep", "[" * 20_000 + "]" * 20_000, "nested deeper than"),
    ("YAML blocks 2000 deep", "".join(" " * i + "- \n" for i in range(2000)),
     "nested deeper than"),
    ("YAML mappings 2000 deep", "".join(" " * i + "a:\n" for i in range(2000)),
     "nested deeper than"),
    ("YAML syntax error", "graph:\n  laplacian: [1, 2\n  n: 3\n", "at line 3, column 4"),
    ("YAML tab", "graph:\n\t- a\n", "at line 2, column 1"),
    ("YAML integer of 5000 digits", "pair: " + "9" * 5000 + "\n", "4300 digits"),
]


def _ids(cases: list[Any]) -> list[str]:
    return [c[0] for c in cases]


def _text(doc: dict[str, Any] | str) -> str:
    return doc if isinstance(doc, str) else json.dumps(doc)


def _cli(command: str, path: Path) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([command, str(path)])
    return code, err.getvalue()


@pytest.mark.parametrize(("name", "doc", "needle"), CASES + CLI_ONLY, ids=_ids(CASES + CLI_ONLY))
def test_cli_refuses_with_exit_2_and_one_line(name: str, doc: dict[str, Any] | str, needle: str,
                                              tmp_path: Path) -> None:
    path = tmp_path / "design.json"
    path.write_text(_text(doc))
    code, stderr = _cli("spectrum", path)
    assert code == 2, stderr
    assert stderr.startswith(f"error: {path}: ") and stderr.count("\n") == 1, stderr
    assert needle in stderr, stderr
    assert "Traceback" not in stderr and "Warning" not in stderr


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    db = tmp_path_factory.mktemp("hostile") / "jobs.sqlite3"
    return TestClient(create_app(Settings(db=str(db), workers=1)))


@pytest.mark.parametrize(("name", "doc", "needle"), CASES, ids=_ids(CASES))
def test_http_refuses_with_422(name: str, doc: dict[str, Any] | str, needle: str,
                               client: TestClient) -> None:
    r = client.post("/v1/spectrum", content=_text(doc),
                    headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "\n" not in detail and "Traceback" not in detail
    if not isinstance(doc, str):  # a body FastAPI cannot decode is named as such
        assert needle in detail, detail


@pytest.mark.parametrize("route", ["/v1/simulate", "/v1/margins"])
def test_every_route_validates_the_same_way(route: str, client: TestClient) -> None:
    r = client.post(route, json=_doc(simulation__noise_rate=BIG))
    assert r.status_code == 422 and r.json()["detail"].startswith("simulation.noise_rate: ")


@pytest.mark.parametrize(("graph", "expected"), [
    ({"laplacian": [["1"] * 1000 for _ in range(1000)]},
     "graph.laplacian[0][0]: Input should be a valid number"),
    ({"edges": [{"from": "0", "to": 1}] * 100_000, "n": 3},
     "graph.edges[0].from: Input should be a valid integer"),
])
def test_a_million_bad_entries_cost_one_error(graph: dict[str, Any], expected: str,
                                              client: TestClient) -> None:
    """Lists stop at their first bad item (no error object per entry: that was 1.2 GB)."""
    assert client.post("/v1/spectrum", json={"graph": graph}).json()["detail"] == expected


def test_many_problems_are_named_five_at_a_time(client: TestClient) -> None:
    doc = {"graph": {"laplacian": LAP}, **{f"unknown_{k}": k for k in range(7)}}
    detail = client.post("/v1/spectrum", json=doc).json()["detail"]
    assert detail.count(": unknown key") == 5 and detail.endswith("; and 2 more")


VALID: list[tuple[str, dict[str, Any], Callable[[dict[str, Any]], bool]]] = [
    ("axis 1e308", _doc(axis=[BIG, BIG, BIG]), lambda out: out["n"] == 5),
    ("smallest subnormal axis", _doc(axis=[5e-324, 0.0, 0.0]), lambda out: out["n"] == 5),
    ("weights at the limit", _doc(graph={"laplacian": [[1e12, -1e12, 0], [0, 1e12, -1e12],
                                                       [-1e12, 0, 1e12]]}),
     lambda out: out["n"] == 3),
    ("sparse chain of 3000", _doc(graph={"edges": _chain(3000), "n": 3000}),
     lambda out: out["n"] == 3000),
]


@pytest.mark.parametrize(("name", "doc", "check"), VALID, ids=_ids(VALID))
def test_extreme_but_valid_designs_are_answered(name: str, doc: dict[str, Any],
                                                check: Callable[[dict[str, Any]], bool],
                                                tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    assert main(["spectrum", str(path)]) == 0
    captured = capsys.readouterr()
    assert check(json.loads(captured.out)) and captured.err == ""


def test_python_callers_may_pass_numpy_integers() -> None:
    """Strict means no bool, float or string; numpy integers from library callers are integers."""
    doc = _doc(graph={"edges": CYCLE, "n": np.int64(3)}, pair=np.int32(0))
    assert validate_design(doc).graph.n == 3
    with pytest.raises(InvalidDesign, match=r"graph\.n: Input should be a valid integer"):
        validate_design(_doc(graph={"edges": CYCLE, "n": np.float64(3)}))


@pytest.mark.parametrize("axis", [[1e308, 1e308, 1e308], [1e-320, 1e-320, 1e-320], [3, 0, 4]])
def test_unit_axis_scales_before_the_norm(axis: list[float]) -> None:
    expected = {3: [0.6, 0.0, 0.8]}.get(int(axis[0]), [3**-0.5] * 3)
    assert unit_axis(axis) == pytest.approx(expected, rel=1e-15)


def test_json_nesting_skips_strings() -> None:
    assert json_nesting('{"a": [[1], {"b": "[[[[{{{{"}]}') == 3
    assert json_nesting('["\\"[[[", [[]]]') == 3
    assert json_nesting("[" * (MAX_NESTING + 1)) == MAX_NESTING + 1


EXTREME_SIMULATIONS: list[tuple[str, dict[str, Any]]] = [
    ("positions at the limit", {"initial_positions": [[1e9, -1e9, 1e9]] * 5}),
    ("axis 1e308", {"axis": [BIG, BIG, BIG]}),
    ("k_p at the limit", {"simulation__k_p": 1e6}),
    ("h_p at the limit", {"simulation__h_p": 1e6}),
    ("noise_std at the limit", {"simulation__noise_std": 1e6}),
    ("disturbance at the limit", {"simulation__delta": 1e6, "simulation__omega": 1e6,
                                  "simulation__step_sizes": 1e6}),
    ("theta0 at the limit", {"simulation__theta0": [1e3, -1e3, 1e3, -1e3, 1e3]}),
]


@pytest.mark.parametrize(("name", "changes"), EXTREME_SIMULATIONS, ids=_ids(EXTREME_SIMULATIONS))
def test_values_at_the_limits_raise_no_warning(name: str, changes: dict[str, Any],
                                               tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Prevented, not filtered: with the CLI's filter off (GTP_DEBUG) and warnings as errors,
    a simulation at the edges of the input ranges runs clean."""
    doc = _doc(**changes)
    doc["simulation"].update(t_sim=0.2, controllers=["dob", "isc", "fixed"])
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    monkeypatch.setenv("GTP_DEBUG", "1")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _cli("simulate", path) == (0, "")


def test_a_warning_never_reaches_stderr(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The last-resort filter of the CLI entry: stderr stays empty (or one error line)."""
    def warn_then_load(path: str) -> Any:
        warnings.warn("overflow encountered in reduce", RuntimeWarning, stacklevel=1)
        return load_design(path)

    monkeypatch.setattr(gtp.service.cli.tasks, "load_design", warn_then_load)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # without the CLI's filter: an internal error, exit 3
        assert _cli("spectrum", PAPER_JSON) == (0, "")


@pytest.mark.slow
def test_margins_of_a_huge_axis_are_those_of_its_direction(client: TestClient) -> None:
    """/v1/margins with axis [1e308] * 3 (its norm overflowed before): the answer of [1, 1, 1]."""
    huge = client.post("/v1/margins", json=_doc(axis=[BIG, BIG, BIG]))
    assert huge.status_code == 200, huge.text
    unit = client.post("/v1/margins", json=_doc(axis=[1.0, 1.0, 1.0])).json()
    for part, key in (("worst_case", "alpha"), ("margin", "bound")):
        assert huge.json()[part][key] == pytest.approx(unit[part][key], rel=1e-6)


@pytest.mark.parametrize("argv", [[], ["spectrum"], ["spectrum", "x.json", "--no-such-flag"],
                                  ["simulate", "x.json", "--series", "zero"]])
def test_usage_errors_are_one_line_too(argv: list[str]) -> None:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert err.getvalue().startswith("error: ") and err.getvalue().count("\n") == 1
    assert err.getvalue().endswith(" --help`)\n")
