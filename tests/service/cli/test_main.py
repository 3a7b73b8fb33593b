"""`gtp`'s start-up: a command imports its own module and what its run needs, nothing more
(issue 18's whole-process time at n = 10 is mostly start-up; bench/bench_margins.py measures it)."""

from __future__ import annotations

import argparse

import pytest

from gtp.core.tasks import TASKS
from gtp.service.cli.main import COMMANDS, build_parser, main
from tests.helpers import PAPER_JSON, modules_loaded_by

# What `gtp margins FILE` must not have imported when its runner starts: the other commands'
# modules, the other tasks' schemas, the job store and client, and the heavy libraries of other
# tasks (the SDP, the simulation kernel, the figures, the web service).
NOT_FOR_MARGINS = (
    *(f"gtp.service.cli.{name}" for name in COMMANDS), "gtp.service.cli.client",
    "gtp.service.batch", "gtp.core.schemas.simulation", "gtp.core.schemas.spectrum",
    "gtp.core.schemas.synthesis", "gtp.core.schemas.delay", "gtp.core.schemas.probabilistic",
    "cvxpy", "numba", "matplotlib", "fastapi", "scipy.stats",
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
