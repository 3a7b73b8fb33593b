"""The documentation site (issue 21): `make docs`'s build, offline with warnings as errors and the
tutorial notebook executed, run by the suite so CI builds it; every public name of ``gtp`` has an
API page; the built pages open in Chromium with no request leaving the files and the maths and
the notebook's figures rendered."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import gtp
from tests.helpers import ROOT, headless_page

DOCS = ROOT / "docs"
# One process (pytest-xdist) for the tests of the one build: the site is built once.
pytestmark = pytest.mark.xdist_group("docs_site")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The command of `make docs` (the Makefile's recipe), into a temporary directory."""
    recipe = re.search(r"^docs:.*\n\t(.+)$", (ROOT / "Makefile").read_text(), re.MULTILINE)
    assert recipe, "the Makefile has a docs target"
    args = recipe[1].split()
    assert args[0] == "$(BIN)/sphinx-build" and args[-2:] == ["docs", "docs/_build/html"]
    out = tmp_path_factory.mktemp("docs") / "html"
    build = subprocess.run([sys.executable, "-m", "sphinx", *args[1:-1], str(out)], cwd=ROOT,
                           capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stderr[-4000:]
    return out


@pytest.mark.slow
def test_every_public_name_has_an_api_page(site: Path) -> None:
    listed = set(re.findall(r"^   (\w+)$", (DOCS / "api.rst").read_text(), re.MULTILINE))
    missing = sorted(set(gtp.__all__) - {"__version__"} - listed)
    assert not missing, f"add to docs/api.rst: {missing}"
    for name in listed:
        page = (site / "generated" / f"gtp.{name}.html").read_text()
        assert "Parameters" in page or "Attributes" in page or name.endswith(
            ("Error", "Design", "Request", "Applicable", "Failure", "Result")), name


@pytest.mark.slow
def test_the_tutorial_ran_at_build_time(site: Path) -> None:
    page = (site / "tutorial.html").read_text()
    # The notebook's own outputs: the paper's numbers (SPEC section 3 and 4) and three figures.
    assert "theta_f = 3.0772951 rad, g_f = 2.2175282 1/s" in page
    assert re.search(r"alpha = 0\.01294\d+ 1/s \(mode b\)", page)
    assert page.count('<img alt="_images/') >= 3 or page.count("<img") >= 3
    assert "CheckResult(passed=True" in page


@pytest.mark.slow
@pytest.mark.integration
def test_pages_load_nothing_from_elsewhere(site: Path) -> None:
    with headless_page(1400, 900) as browser:
        page = browser.page
        for name in ("index", "getting-started", "tutorial", "maths", "api",
                     "generated/gtp.margins", "howto/ci"):
            page.goto((site / f"{name}.html").as_uri(), wait_until="load")
            if name == "maths":  # MathJax (local) typeset the formulas
                page.wait_for_selector("mjx-container", timeout=20_000)
                assert page.locator("mjx-container").count() > 30
    assert browser.errors == []
    assert browser.requests_elsewhere("file:", "data:", "blob:") == []
