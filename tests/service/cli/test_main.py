"""`gtp`'s start-up: a command imports its own module and what its run needs, nothing more
(issue 18's whole-process time at n = 10 is mostly start-up; bench/bench_margins.py measures it)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from gtp.core.tasks import TASKS
from gtp.service.cli.main import COMMANDS, build_parser, main
from tests.corpus import large
from tests.helpers import PAPER_JSON, modules_loaded_by, ring_design

# What `gtp margins FILE` must not have imported when its runner starts: the other commands'
# modules, the other tasks' schemas, the job store and client, and the heavy libraries of other
# tasks (the SDP, the simulation kernel, the figures, the web service).
NOT_FOR_MARGINS = (
    *(f"gtp.service.cli.{name}" for name in COMMANDS), "gtp.service.cli.client",
    "gtp.service.batch", "gtp.core.schemas.simulation", "gtp.core.schemas.spectrum",
    "gtp.core.schemas.synthesis", "gtp.core.schemas.delay", "gtp.core.schemas.probabilistic",
    "cvxpy", "numba", "matplotlib", "fastapi", "scipy.stats",
)
# ... and what a whole run on a 10-agent design must not have imported at its end: the SDP (above
# SDP_MAX_AGENTS agents), the other tasks' solvers and libraries, and scipy's packages no margins
# step uses (each solver imports its large-n optimiser where it runs: L-BFGS-B, scipy.sparse).
NOT_IN_A_MARGINS_RUN = (
    "cvxpy", "clarabel", "numba", "matplotlib", "fastapi", "yaml", "scipy.stats",
    "scipy.integrate", "scipy.interpolate", "scipy.signal", "gtp.solvers.synthesis",
    "gtp.solvers.delay", "gtp.solvers.integrator", "gtp.solvers.comparison", "gtp.figures",
    "gtp.core.schemas.simulation", "gtp.solvers.probabilistic",
)
# ... and what `gtp --help` must not import: no command's module, no schema, no solver library.
NOT_FOR_HELP = (
    "gtp.service.cli.tasks", "gtp.service.cli.check", "gtp.core.schemas.design",
    "gtp.core.results", "gtp.core.tasks.context", "scipy", "casadi",
)

# The registry's margins runner swapped for one that stops the process where the run would begin.
_UP_TO_THE_RUN = (
    "import dataclasses\n"
    "from gtp.core.tasks import TASKS\n"
    "def stop(ctx, **options):\n"
    "    raise SystemExit(0)\n"
    "TASKS['margins'] = dataclasses.replace(TASKS['margins'], runner='__main__:stop')\n"
    "from gtp.service.cli.main import main\n"
    "try:\n"
    f"    main(['margins', {str(PAPER_JSON)!r}])\n"
    "except SystemExit:\n"
    "    print('stopped at the run')\n"
)


def test_margins_imports_nothing_of_the_other_commands_before_its_run() -> None:
    loaded, out = modules_loaded_by(_UP_TO_THE_RUN, (*NOT_FOR_MARGINS, "gtp.core.loading"))
    assert out.strip() == "stopped at the run"  # the stop was reached, after the design loaded
    assert loaded == ["gtp.core.loading"]


def test_a_ten_agent_margins_run_imports_no_other_task_s_solver(tmp_path: Path) -> None:
    design = tmp_path / "ring.json"
    design.write_text(json.dumps(ring_design(10, skew=0.5)))
    loaded, out = modules_loaded_by(
        "from gtp.service.cli.main import main\n"
        "try:\n"
        f"    main(['margins', {str(design)!r}])\n"
        "except SystemExit:\n"
        "    pass\n", (*NOT_IN_A_MARGINS_RUN, "casadi"))
    certified = json.loads(out)["certified"]
    assert certified["status"] == "certified" and certified["method"] == "riccati"  # the whole run
    assert loaded == ["casadi"]  # IPOPT's worst case (n <= 20), nothing else of the list


# ... and on the margins bench's seeded 10-agent digraph (the structured certificate): none of
# scipy's optimisers, qhull or special functions (~0.23 s of start-up CPU; gtp.solvers.scalar
# and gtp.solvers.sphere do their work).
NOT_IN_A_STRUCTURED_RUN = ("scipy.optimize", "scipy.spatial", "scipy.special")


def test_a_ten_agent_structured_margins_run_imports_no_scipy_optimiser(tmp_path: Path) -> None:
    design = tmp_path / "n10.json"
    design.write_text(json.dumps(next(large((10,), seed=1)).document(1e-3, 100.0, 0.1)))
    loaded, out = modules_loaded_by(
        "from gtp.service.cli.main import main\n"
        "try:\n"
        f"    main(['margins', {str(design)!r}])\n"
        "except SystemExit:\n"
        "    pass\n", (*NOT_IN_A_MARGINS_RUN, *NOT_IN_A_STRUCTURED_RUN))
    result = json.loads(out)
    assert result["certified"]["method"] == "structured"  # the whole run, both margins
    assert result["margin"]["guaranteed_bound"] > 0
    assert loaded == []


def _entry_point(argv: list[str], before: str = "") -> subprocess.CompletedProcess[str]:
    """The installed `gtp` with ``argv``, after ``before`` ran and an exit hook was registered
    that says whether the interpreter's teardown ran."""
    code = ("import atexit, sys\n"
            f"{before}\n"
            "atexit.register(lambda: sys.stderr.write('teardown'))\n"
            f"sys.argv = ['gtp', *{argv!r}]\n"
            "from gtp.service.cli.main import main\n"
            "raise SystemExit(main())\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)


def test_a_task_s_process_ends_after_its_output_without_the_teardown() -> None:
    run = _entry_point(["spectrum", str(PAPER_JSON)])
    assert (run.returncode, run.stderr) == (0, "")  # no teardown (~0.2 s CPU at n = 10)
    assert json.loads(run.stdout)["eigenvalues"]  # the whole answer, flushed
    missing = _entry_point(["spectrum", str(PAPER_JSON.with_name("absent.json"))])
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1  # its one error line only


def test_a_process_with_other_threads_or_another_command_tears_down() -> None:
    thread = _entry_point(["spectrum", str(PAPER_JSON)],
                          "import threading\n"
                          "threading.Thread(target=threading.Event().wait, daemon=True).start()")
    assert (thread.returncode, thread.stderr) == (0, "teardown")
    other = _entry_point(["jobs", "--url", "http://127.0.0.1:9"])  # a client command
    assert other.stderr.endswith("teardown")


# Four 2 MB arrays made and freed 50 times: glibc's default thresholds give the freed heap top
# back each time (the dynamic mmap threshold rises to 2 MB, the trim threshold to 4 MB), so
# every round faults its 8 MB in again; kept, only the first round does.
_FAULTS_OF_A_LOOP = (
    "import resource, sys\n"
    "import numpy as np\n"
    "from gtp.service.cli.main import keep_freed_memory\n"
    "if sys.argv[1] == 'kept':\n"
    "    keep_freed_memory()\n"
    "before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
    "for _ in range(50):\n"
    "    arrays = [np.ones(1 << 18) for _ in range(4)]\n"
    "    del arrays\n"
    "print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)\n"
)


def test_freed_memory_is_kept_for_the_next_allocation() -> None:
    def faults(mode: str) -> int:
        run = subprocess.run([sys.executable, "-c", _FAULTS_OF_A_LOOP, mode],
                             capture_output=True, text=True, check=True)
        return int(run.stdout)

    assert faults("kept") * 10 < faults("default")


def test_an_analysis_task_s_process_keeps_freed_memory_and_a_client_command_not() -> None:
    mark = ("import gtp.service.cli.main as cli\n"
            "cli.keep_freed_memory = lambda: sys.stderr.write('kept ')")
    assert _entry_point(["spectrum", str(PAPER_JSON)], mark).stderr == "kept "
    assert "kept" not in _entry_point(["jobs", "--url", "http://127.0.0.1:9"], mark).stderr


def test_help_imports_no_command_and_no_schema() -> None:
    loaded, out = modules_loaded_by(
        "from gtp.service.cli.main import main\n"
        "try:\n"
        "    main(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n", NOT_FOR_HELP)
    assert loaded == []
    assert all(name in out for name in (*TASKS, *COMMANDS))  # every command is still listed


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    [commands] = [a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(commands)


def test_a_command_gets_its_options_and_only_it() -> None:
    commands = _commands(build_parser("margins"))
    assert set(commands) == {*TASKS, *COMMANDS}
    assert "--sweep" in commands["margins"].format_help()
    assert "--junit" not in commands["check"].format_help()
    assert "--junit" in _commands(build_parser())["check"].format_help()


@pytest.mark.parametrize("argv", [["--version"], ["margin", str(PAPER_JSON)]])
def test_no_command_or_a_wrong_one_still_answers(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    if argv == ["--version"]:
        assert exc.value.code == 0 and capsys.readouterr().out.startswith("gtp ")
    else:
        assert exc.value.code == 2
        assert "invalid choice: 'margin'" in capsys.readouterr().err
