"""The layers of gtp (README "Architecture"): every import of gtp's own modules, read from the
source (module level, in functions and under TYPE_CHECKING alike), goes down the stack, and no
two modules import each other, directly or in a loop.

    errors <- analysis <- solvers <- core <- figures <- api, results <- service

Counted here with the standard library (ast + graphlib), and what the Python face loads at run
time in a fresh interpreter.
"""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest

from tests.helpers import PAPER_JSON, ROOT, modules_loaded_by

PACKAGE = ROOT / "gtp"
# Layer of each top-level part of gtp, bottom (0) to top.
LAYERS = {"errors": 0, "analysis": 1, "solvers": 2, "core": 3, "figures": 4, "api": 5,
          "results": 5, "service": 6, "__main__": 7}


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """gtp module -> the gtp modules it imports (``from gtp.x import y`` names gtp.x.y when that
    is a module, else gtp.x)."""
    modules = {_module(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets |= {f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules
                            else node.module for a in node.names}
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None  # the package itself: the front door


def test_no_import_loop_in_gtp() -> None:
    graph = import_graph()
    assert len(graph) > 80  # every module was read
    # The package __init__ files that only hand names on are not a loop's link: skip the root,
    # which imports nothing at run time but names its exports for mypy.
    graph = {m: {t for t in ts if t != "gtp"} for m, ts in graph.items() if m != "gtp"}
    try:
        TopologicalSorter(graph).prepare()
    except CycleError as err:
        pytest.fail(f"import loop: {' -> '.join(err.args[1])}")


def test_every_import_goes_down_the_layers() -> None:
    upward = [f"{m} -> {t}" for m, targets in import_graph().items() for t in targets
              if (lm := _layer(m)) is not None and (lt := _layer(t)) is not None and lt > lm]
    assert upward == []


@pytest.mark.slow  # 10 s CPU
def test_the_python_face_loads_no_service() -> None:
    """spectrum, margins, simulate and check from Python: no gtp.service, FastAPI or uvicorn."""
    loaded, out = modules_loaded_by(
        "import gtp, sys\n"
        f"d = gtp.load_design({str(PAPER_JSON)!r}).updated(simulation={{'t_sim': 0.2}})\n"
        "gtp.spectrum(d); gtp.margins(d); gtp.simulate(d); gtp.check(d)\n"
        "print(sorted(m for m in sys.modules if m.startswith('gtp.service')))",
        ("fastapi", "uvicorn", "starlette", "gtp.service"),
    )
    assert loaded == [] and out.strip() == "[]"
