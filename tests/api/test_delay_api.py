"""gtp.delay: the task's result typed for Python, its overrides, plot(), and its part of
analyze."""

from __future__ import annotations

import numpy as np
import pytest

import gtp
from gtp.core.tasks import run_task
from tests.helpers import PAPER_AXIS, PAPER_JSON, PAPER_L


def test_delay_result_is_typed_and_equals_the_cli_document() -> None:
    r = gtp.delay(PAPER_L, axis=PAPER_AXIS, model="relative", sweep=(1e-5, 1e-2, 4),
                  nominal=0.05)
    assert isinstance(r, gtp.DelayResult)
    assert isinstance(r.slope, np.ndarray) and r.slope[0] == pytest.approx(1.3266, abs=1e-4)
    assert r.h_star == r.margin.h_star == pytest.approx(0.7213e-3, rel=1e-3)
    assert r.curve is not None and [p.mode for p in r.curve] == ["a"] * 4
    assert r.nominal is not None and r.nominal.feasible
    assert r.nominal.omega is not None and r.nominal.omega.shape == (2,)
    assert "h_star=0.00072133" in repr(r) and "model='relative'" in repr(r)
    document = gtp.load_design(PAPER_JSON).updated(delay={"model": "relative",
                                                          "nominal": 0.05})
    expected = run_task("delay", document.context, sweep=[1e-5, 1e-2, 4]).to_dict()
    assert r.to_dict() == expected


def test_delay_overrides_reach_the_margin() -> None:
    base = gtp.delay(PAPER_L, axis=PAPER_AXIS)
    longer = gtp.delay(PAPER_L, axis=PAPER_AXIS, horizon=200.0)
    assert base.model == "neighbours" and longer.margin.horizon == 200.0
    assert longer.h_star is not None and base.h_star is not None
    assert longer.h_star < base.h_star
    with pytest.raises(gtp.InvalidDesign, match=r"delay\.model"):
        gtp.delay(PAPER_L, axis=PAPER_AXIS, model="late")


@pytest.mark.slow  # 1.6 s CPU
def test_delay_plot_marks_h_star() -> None:
    pytest.importorskip("matplotlib")
    r = gtp.delay(PAPER_L, axis=PAPER_AXIS, sweep=(1e-5, 1e-2, 3))
    fig = r.plot()
    (ax,) = fig.axes
    labels = [line.get_label() for line in ax.get_lines()]
    assert any(label.startswith("$h^*$ = ") for label in labels)  # mathtext, as every label
    assert ax.get_xscale() == "log"


@pytest.mark.slow  # 4 s CPU
def test_analyze_has_the_delay_part() -> None:
    a = gtp.analyze(PAPER_JSON)
    assert isinstance(a.delay, gtp.DelayResult)
    assert a.to_dict()["delay"]["margin"]["h_star"] == pytest.approx(0.6224e-3, rel=1e-3)
    assert a.to_dict()["delay"]["curve"] is None  # the part is whole: its nulls are kept
