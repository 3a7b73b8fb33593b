"""The README (issue 21): what a newcomer reads in one sitting (at most 300 lines), its links
into the documentation exist, and every number and repr it shows comes from running its
```pycon blocks as doctests here, so none can drift from what the code computes."""

from __future__ import annotations

import doctest
import re

import pytest

from tests.helpers import CONTROLLER_FILES, CONTROLLER_PARAMETER_FILES, ROOT, TASK_FILES

README = ROOT / "README.md"
MAX_LINES = 300


def test_readme_is_short_and_its_links_exist() -> None:
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_LINES
    assert text.startswith("# gtp\n\n```\nmake serve\nmake test\n```")  # the two commands first
    links = re.findall(r"\]\(([^)#]+)\)", text)
    assert links and all((ROOT / link).exists() for link in links if "://" not in link), links


def _examples() -> str:
    blocks = re.findall(r"```pycon\n(.*?)```", README.read_text(encoding="utf-8"), re.DOTALL)
    assert blocks, "the README's Python example is a pycon block"
    return "\n".join(blocks)


@pytest.mark.slow  # margins, a 20 s simulation and the requirements (a 100 s one): ~15 s CPU
def test_readme_examples_run_as_shown(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)  # the examples read examples/paper.json as a checkout has it
    test = doctest.DocTestParser().get_doctest(_examples(), {}, "README.md", str(README), 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    assert runner.summarize(verbose=False).failed == 0
    assert len(test.examples) >= 15


def test_readme_counts_the_files_the_extension_tests_touch() -> None:
    """The sentence on adding a task or a controller says the counts of tests/helpers.py, which
    tests/api/test_add_a_task.py and test_add_a_controller.py follow."""
    text = " ".join(README.read_text(encoding="utf-8").split())
    assert f"Adding a task touches {len(TASK_FILES)} files" in text
    controllers = len(CONTROLLER_FILES)
    assert f"adding a controller that acts on the gain angle touches {controllers}" in text
    with_parameters = controllers + len(CONTROLLER_PARAMETER_FILES)
    assert f"{with_parameters} when the design document sets its parameters" in text
