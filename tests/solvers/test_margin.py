"""Margins: the paper's eps* ~ 7.4e-4 rad for T = 100 s, tau = 0.1, and the guaranteed one."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest

from gtp.analysis.network import Network
from gtp.errors import InvalidDesign
from gtp.solvers.certificate import certified_bound
from gtp.solvers.margin import margin
from gtp.solvers.worst_case import per_agent, worst_case
from tests.helpers import PAPER_AXIS as AXIS
from tests.helpers import PAPER_L, PAPER_PAIR
from tests.helpers import PAPER_NETWORK as PAPER


def _rate(eps: float) -> float:
    wc = worst_case(PAPER, PAPER_PAIR, per_agent(eps, 5))
    return max(wc.alpha, wc.beta)


def test_paper_margin() -> None:
    m = margin(PAPER, PAPER_PAIR, 100.0, 0.1)
    assert m.rate_limit == pytest.approx(math.log(1.1) / 100.0)
    assert m.bound == pytest.approx(7.4e-4, rel=0.01)
    # The defining inequality holds at eps* and fails just above it.
    assert _rate(m.bound) * 100.0 <= math.log(1.1)
    assert _rate(m.bound * 1.003) * 100.0 > math.log(1.1)
    assert m.evaluations <= 10 and m.certificates <= 20
    # Guaranteed: certified at its value, and below the attained margin by about the gap.
    assert m.guaranteed_bound is not None
    assert m.guaranteed_bound < m.bound
    guaranteed = per_agent(m.guaranteed_bound, 5)
    alpha = worst_case(PAPER, PAPER_PAIR, guaranteed).alpha
    cert = certified_bound(PAPER, PAPER_PAIR, guaranteed, lower=alpha, sdp=False)
    assert cert.alpha_upper is not None and cert.alpha_upper * 100.0 <= math.log(1.1)
    assert m.guaranteed_bound > m.bound / 1.5


@pytest.mark.slow  # 1.5 s CPU
def test_margin_scales_with_the_horizon() -> None:
    short = margin(PAPER, PAPER_PAIR, 10.0, 0.1, guaranteed=False)
    assert short.guaranteed_bound is None
    assert short.bound == pytest.approx(7.4e-3, rel=0.02)  # rates are about linear in eps


@pytest.mark.parametrize(("horizon", "tolerance", "field"),
                         [(0.0, 0.1, "horizon"), (100.0, -1.0, "tolerance"),
                          (float("nan"), 0.1, "horizon")])
def test_invalid_mission_is_rejected(horizon: float, tolerance: float, field: str) -> None:
    with pytest.raises(InvalidDesign, match="^" + re.escape(field)):
        margin(PAPER, PAPER_PAIR, horizon, tolerance)


@pytest.mark.slow  # 3 s CPU
def test_two_dimensional_design() -> None:
    m = margin(Network(PAPER_L, AXIS, 2), PAPER_PAIR, 100.0, 0.1, guaranteed=False)
    # In 2-D the axis part is absent but the critical modes are the same: same margin.
    assert m.bound == pytest.approx(margin(PAPER, PAPER_PAIR, 100.0, 0.1,
                                           guaranteed=False).bound, rel=1e-6)
    assert np.isfinite(m.bound)


@pytest.mark.slow  # 1.5 s CPU
def test_no_certifiable_bound_is_a_reason_not_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 9's crash: when no eps could be certified, the search reached eps = 0 and the next
    worst case rejected it as if the user had typed it. Now: guaranteed_bound None + reason."""
    import gtp.solvers.structured as structured

    def nothing(*args: object, **kwargs: object) -> object:
        raise np.linalg.LinAlgError("singular modal basis")

    monkeypatch.setattr(structured, "structured_bound", nothing)
    monkeypatch.setattr("gtp.solvers.certificate.structured_bound", nothing)
    monkeypatch.setattr("gtp.solvers.certificate.riccati_bound", lambda *a, **k: None)
    m = margin(PAPER, PAPER_PAIR, 100.0, 0.1)
    assert m.bound == pytest.approx(7.4e-4, rel=0.01)
    assert m.guaranteed_bound is None and m.guaranteed_reason is not None
    assert "certified" in m.guaranteed_reason


@pytest.mark.slow  # 1.7 s CPU
def test_a_failed_certificate_keeps_the_worst_case(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 9's second message ('no common Lyapunov matrix certifies this box') threw the worst
    case away with the certificate; now the margins task answers with certified.status failed."""
    from gtp.core.loading import load_design
    from gtp.core.tasks import run_task
    from tests.helpers import PAPER_JSON

    def nothing(*args: object, **kwargs: object) -> object:
        raise np.linalg.LinAlgError("no positive Lyapunov solution")

    monkeypatch.setattr("gtp.solvers.certificate.structured_bound", nothing)
    monkeypatch.setattr("gtp.solvers.certificate.sdp_bound", lambda *a, **k: None)
    monkeypatch.setattr("gtp.solvers.certificate.riccati_bound", lambda *a, **k: None)
    doc = run_task("margins", load_design(str(PAPER_JSON))).model_dump(mode="json")
    assert doc["worst_case"]["alpha"] == pytest.approx(0.0129454, abs=1e-6)
    cert = doc["certified"]
    assert cert["status"] == "failed" and cert["alpha_upper"] is None and cert["gap"] is None
    assert "structured bound unavailable" in cert["reason"] and "SDP" in cert["reason"]
    assert doc["margin"]["guaranteed_bound"] is None and doc["margin"]["guaranteed_reason"]


@pytest.mark.slow  # 4 s CPU
def test_sweep_never_falls_and_its_upper_bound_is_monotone() -> None:
    """Each bound starts from the smaller bounds' witnesses: alpha and beta never fall; a larger
    box's certificate covers the smaller ones: alpha_upper never falls either."""
    from gtp.solvers.margin import sweep

    points = sweep(PAPER, PAPER_PAIR, 1e-3, 3e-2, 5)
    for low, high in itertools.pairwise(points):
        assert high.alpha >= low.alpha and high.beta >= low.beta
        assert low.alpha_upper is not None and high.alpha_upper is not None
        assert high.alpha_upper >= low.alpha_upper
    assert all(p.alpha_upper is not None and p.alpha_upper >= p.alpha for p in points)


@pytest.mark.slow  # 1.4 s CPU
def test_margin_names_what_binds_and_no_constant_error_beats_it() -> None:
    from gtp.analysis.modes import mode_rates

    m = margin(PAPER, PAPER_PAIR, 100.0, 0.1, guaranteed=False)
    assert m.binding is not None and m.binding.startswith(("growth of", "decay of"))
    rng = np.random.default_rng(2)
    box = np.vstack([np.array(list(itertools.product([-1.0, 1.0], repeat=5))),
                     rng.uniform(-1.0, 1.0, (300, 5))]) * m.bound
    assert not mode_rates(PAPER, PAPER_PAIR, box).lost(m.rate_limit).any()


@pytest.mark.slow  # 1.4 s CPU
def test_per_agent_tolerances() -> None:
    """+-eps_i* on agent i alone keeps the pattern and 1 % more loses it (one sign). Agent 4
    (the fifth) has zero first-order sensitivity: the critical modes ignore it, but at 0.17 rad
    its own follower mode grows past the limit (every mode counts), far above the others."""
    from gtp.analysis.modes import mode_rates
    from gtp.solvers.margin import per_agent_tolerances

    limit = math.log(1.1) / 100.0
    tolerances = per_agent_tolerances(PAPER, PAPER_PAIR, limit)
    assert all(t.bound is not None and t.reason is None for t in tolerances)
    assert (tolerances[4].bound or 0.0) > 5 * max(t.bound or 0.0 for t in tolerances[:4])
    for i, tol in enumerate(tolerances):
        assert tol.bound is not None and tol.reason is None
        assert tol.bound is not None
        rows = np.zeros((4, 5))
        rows[:, i] = [tol.bound, -tol.bound, 1.01 * tol.bound, -1.01 * tol.bound]
        lost = mode_rates(PAPER, PAPER_PAIR, rows).lost(limit)
        assert not lost[:2].any() and lost[2:].any(), (i, tol.bound)
    # one agent alone tolerates more than the uniform margin
    uniform = margin(PAPER, PAPER_PAIR, 100.0, 0.1, guaranteed=False).bound
    assert min(t.bound or 0.0 for t in tolerances) > uniform

