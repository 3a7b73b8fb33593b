"""Adding a controller (gtp/analysis/controllers.py's docstring): an angle law and one registry
entry give the design document's enum, the compiled kernel's dispatch, the figures' styles and
the tables; the same answer from ``gtp.simulate`` and the CLI's JSON, equal to a plain-numpy
RK4 of the law. The files a new controller touches are :data:`tests.helpers.CONTROLLER_FILES`."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

import gtp
from gtp.analysis.controllers import REGISTRY, Controller, LineStyle, register
from gtp.analysis.simulation import time_grid
from gtp.core.loading import validate_design
from gtp.core.schemas.design import SimulationSpec
from gtp.core.schemas.simulation import ControllerOut
from gtp.core.tasks.context import DesignContext
from gtp.core.tasks.simulate import run_simulation
from gtp.figures.style import style
from gtp.service.cli.main import main
from tests.helpers import CONTROLLER_FILES, CONTROLLER_PARAMETER_FILES, PAPER_JSON, ROOT
from tests.solvers.numpy_model import numpy_rk4

K_I = 0.5


# File 1, gtp/analysis/controllers.py: the law (one agent's floats, compiled by the kernel) ...
def pi_step(theta: float, omega: float, z: float, u0: float, par: NDArray[np.float64], row: int,
            i: int) -> tuple[float, float]:
    """PD plus a small integral of its own command: ``u = u0 + k_i z``, ``z' = u0`` (a PID with
    gains k_p + k_i k_v, k_v and k_i k_p: integral action against the step disturbance)."""
    return u0 + par[row, i] * z, u0


# ... and its registry entry.
PI = Controller("pi", "PD + integral", "angle",
                LineStyle("#9467bd", (0, (3, 1)), "dashdot", 1.2, 1.5, 4),
                (("theta", "1"), ("omega", "1"), ("z", "1")), pi_step,
                parameters=("k_i",), defaults={"k_i": K_I})


def numpy_pi(theta: Any, omega: Any, z: Any, u0: Any) -> tuple[Any, Any]:
    """The same law restated for the oracle (tests/solvers/numpy_model.py), vectorised."""
    return u0 + K_I * z, u0


@pytest.fixture
def registered() -> Iterator[Controller]:
    register(PI)
    yield PI
    del REGISTRY["pi"]


def _document(**simulation: Any) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 0.4, "controllers": ["dob", "pi", "fixed"], **simulation}
    return doc


@pytest.mark.slow  # 22 s CPU
def test_a_toy_controller_runs_through_every_front_end(
    registered: Controller, capsys: pytest.CaptureFixture[str], tmp_path: Path,
) -> None:
    result = gtp.simulate(_document())  # Python: the typed result, in the registry's order
    assert list(result.controllers) == ["dob", "fixed", "pi"]
    pi = result.controllers["pi"]
    assert isinstance(pi, ControllerOut) and pi.control_effort > 0
    design = tmp_path / "design.json"
    design.write_text(json.dumps(_document()))
    capsys.readouterr()
    assert main(["simulate", str(design)]) == 0  # the CLI's JSON: the same answer
    assert json.loads(capsys.readouterr().out) == result.to_dict()
    assert main(["simulate", str(design), "--format", "table"]) == 0  # the table lists it
    assert any(line.split()[0] == "pi" for line in capsys.readouterr().out.splitlines()[2:])
    # The document's enum and its check are the registry's; so is the figures' style.
    items = SimulationSpec.model_json_schema()["properties"]["controllers"]["items"]
    assert items["enum"] == ["dob", "isc", "mrac", "fixed", "pi"]
    assert style("pi").color == "#9467bd" and style("pi").label == "PD + integral"


def test_the_kernel_runs_the_registered_law(registered: Controller) -> None:
    """Every block after 60 steps (a noise switch inside) equals a numpy RK4 of the model with
    the law restated: the compiled loop called the registered function, not another."""
    doc = _document(t_sim=0.06, noise_rate=50.0)
    run = run_simulation(DesignContext(validate_design(doc)), 2)
    expected = numpy_rk4(run, time_grid(0.06, 1e-3, run.disturbance.switch_times(), 2),
                         {"pi": numpy_pi})
    got = run.trajectory.final
    assert np.max(np.abs(got - expected)) <= 1e-12 * max(1.0, float(np.abs(expected).max()))


def test_integral_action_rejects_the_step(registered: Controller) -> None:
    """A constant disturbance step alone: without maintenance the angle stays off by theta(0)'s
    offset plus step / k_p = 0.05 rad; the integral drives the error to zero (its slowest pole,
    a root of s^3 + 10 s^2 + 15 s + 5, is -0.48: e^{-0.48 * 20} ~ 7e-5)."""
    quiet = {"t_sim": 20.0, "delta": 0.0, "noise_std": 0.0, "step_times": 0.0,
             "step_sizes": 0.5}
    result = gtp.simulate(_document(**quiet, controllers=["pi", "fixed"]))
    pi, fixed = result.controllers["pi"], result.controllers["fixed"]
    assert isinstance(pi, ControllerOut) and isinstance(fixed, ControllerOut)
    assert fixed.theta_error_final > 0.04
    assert pi.theta_error_final < 1e-4


# The same controller as a product change, its gain k_i set by the design document: the edits
# of each file, applied to a copy of the package (the oracle and docs/maths.md only describe it).
_LAW = """

def pi_step(theta: float, omega: float, z: float, u0: float, par: NDArray[np.float64], row: int,
            i: int) -> tuple[float, float]:
    return u0 + par[row, i] * z, u0


register(Controller("pi", "PD + integral", "angle",
                    LineStyle("#9467bd", (0, (3, 1)), "dashdot", 1.2, 1.5, 4),
                    _angle_state("z"), pi_step, parameters=("k_i",)))
"""
EDITS: dict[str, Callable[[str], str]] = {
    "gtp/analysis/controllers.py": lambda text: text + _LAW,
    "gtp/analysis/scenario.py": lambda text: text.replace(
        "    m: PerAgent = ISC_GAIN\n", "    m: PerAgent = ISC_GAIN\n    k_i: PerAgent = 0.5\n"
    ).replace('PER_AGENT = ("delta", ', 'PER_AGENT = ("k_i", "delta", '),
    "gtp/core/schemas/design.py": lambda text: text.replace(
        "    m: PerAgent = Field(", '    k_i: PerAgent = Field(0.5, description="PI gain")\n'
        "    m: PerAgent = Field("),
}


def test_the_files_a_controller_touches_exist() -> None:
    assert len(CONTROLLER_FILES) + len(CONTROLLER_PARAMETER_FILES) <= 5
    assert all((ROOT / path).is_file() for path in CONTROLLER_FILES + CONTROLLER_PARAMETER_FILES)
    assert set(EDITS) == {CONTROLLER_FILES[0], *CONTROLLER_PARAMETER_FILES}


@pytest.mark.slow
@pytest.mark.integration  # a copy of the package: its kernel compiles afresh (about 30 s CPU)
def test_a_controller_with_document_parameters_takes_these_files(tmp_path: Path) -> None:
    """In a copy of gtp edited in exactly :data:`EDITS`' files, ``gtp simulate`` runs the new
    controller with the document's ``simulation.k_i``, and the answer depends on it."""
    shutil.copytree(ROOT / "gtp", tmp_path / "gtp",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for path, edit in EDITS.items():
        before = (tmp_path / path).read_text()
        after = edit(before)
        assert after != before, f"{path}: the edit's anchor is gone"
        (tmp_path / path).write_text(after)
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "nb")}
    outputs = []
    for gain in (0.5, 2.0):
        design = tmp_path / f"design-{gain}.json"
        doc = _document(controllers=["pi"], k_i=gain)
        design.write_text(json.dumps(doc))
        done = subprocess.run([sys.executable, "-m", "gtp", "simulate", str(design)],
                              capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
        assert done.returncode == 0, done.stderr
        outputs.append(json.loads(done.stdout)["controllers"]["pi"])
    assert outputs[0]["applicable"] and outputs[0]["control_effort"] > 0
    assert outputs[0]["control_effort"] != outputs[1]["control_effort"]


_SIMULATE = """
import json, sys
import gtp
from tests.api.test_add_a_controller import PI, _document
from gtp.analysis.controllers import register
runs = sys.argv[1:]
out = {}
for run in runs:
    if run == "pi":
        register(PI)
    doc = _document()
    if run == "default":
        doc["simulation"]["controllers"] = ["dob", "fixed"]
    result = gtp.simulate(doc)
    out[run] = {name: c.control_effort for name, c in result.controllers.items()}
import gc
from numba.core.registry import CPUDispatcher
loops = [res.fndesc.mangled_name for obj in gc.get_objects() if isinstance(obj, CPUDispatcher)
         and obj.py_func.__name__.startswith("integrate") for res in obj.overloads.values()]
print(json.dumps({"effort": out, "loops": loops}))
"""


@pytest.mark.slow
@pytest.mark.integration  # three processes, two cold kernel compiles (about 60 s CPU)
def test_kernels_cached_by_two_processes_load_side_by_side(tmp_path: Path) -> None:
    """Two registries' loops compiled by two processes, then both loaded from the disk cache
    by a third: each must keep its own machine code (numba mangles symbols with a per-process
    counter, so same-named copies once crashed or returned another registry's numbers)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}

    def run(*runs: str) -> dict[str, Any]:
        done = subprocess.run([sys.executable, "-c", _SIMULATE, *runs], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=600, check=False)
        assert done.returncode == 0, done.stderr[-2000:]
        out: dict[str, Any] = json.loads(done.stdout.splitlines()[-1])
        return out

    alone = run("default")["effort"] | run("pi")["effort"]
    together = run("default", "pi")
    assert together["effort"] == alone
    assert len(set(together["loops"])) == len(together["loops"]) == 2  # one symbol each
