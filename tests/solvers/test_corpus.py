"""Margins on the seeded corpus (tests/corpus.py): every design answers, the worst case is never
beaten by a vertex or a sample, the witness reproduces alpha on the full A, the certificate is
above alpha and no switching adversary dtheta(t) grows faster than it certifies. The fast lane
takes a few small designs; the slow lane a sparse sample of the whole corpus (the benchmark runs
all of it)."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import expm

from gtp.analysis.network import gain_for_angle
from gtp.analysis.sensitivity import circular_block, sensitivities
from gtp.solvers.certificate import Certificate, certified_bound
from gtp.solvers.margin import margin, sweep
from gtp.solvers.worst_case import WorstCase, per_agent, worst_case
from tests.corpus import HARD_NAMES, CorpusDesign, corpus, hard_corpus, issue_designs
from tests.helpers import all_mode_rates_on, full_eigenvalues, mode_rates_on

MAX_VERTEX_AGENTS = 12


def brute_points(design: CorpusDesign, eps: float, samples: int) -> np.ndarray:
    """Every vertex of the box (n <= 12) and seeded uniform samples."""
    n = design.network.n
    rng = np.random.default_rng(len(design.name))
    points = [rng.uniform(-eps, eps, (samples, n))]
    if n <= MAX_VERTEX_AGENTS:
        points.append(np.array(list(itertools.product([-eps, eps], repeat=n))))
    return np.vstack(points)


def test_brute_force_spectrum_is_numpys_on_the_whole_a() -> None:
    """The brute force's spectrum (tests/helpers.full_eigenvalues: A split in the test's own
    rotation basis) is numpy's on the whole dn x dn A, eigenvalue for eigenvalue, on 2-D and 3-D
    designs (a follower cluster among them) at the nominal angle and inside boxes."""
    designs = [d for d in HARD_SAMPLE if d.network.n <= 17] + list(itertools.islice(corpus(40), 6))
    assert {d.network.dimension for d in designs} == {2, 3}
    rng = np.random.default_rng(8)
    for design, eps in itertools.product(designs, (0.0, 1e-3, 1e-2)):
        net, pair = design.network, design.pair
        delta = rng.uniform(-eps, eps, net.n)
        theta = pair.theta_f + delta
        a = net.system_matrix(theta, gain_for_angle(pair.mu_a, theta))
        ours, whole = full_eigenvalues(net, pair, delta), np.linalg.eigvals(a)
        apart = np.abs(ours[:, None] - whole[None, :])
        assert ours.shape == whole.shape, design.name
        assert max(apart.min(axis=0).max(), apart.min(axis=1).max()) <= 1e-10 * np.abs(a).max()


def _checked(design: CorpusDesign, eps: float, samples: int = 200
             ) -> tuple[WorstCase, Certificate]:
    net, pair = design.network, design.pair
    wc = worst_case(net, pair, per_agent(eps, net.n))
    points = brute_points(design, eps, samples)
    tol = 1e-10 * max(1.0, abs(wc.alpha))
    assert wc.alpha >= all_mode_rates_on(net, pair, points).max() - tol, design.name
    sampled = mode_rates_on(net, pair, points[:samples], 4 if wc.reason is None else 32)
    assert wc.beta >= -sampled.min() - 1e-10 * max(1.0, abs(wc.beta)), design.name
    assert np.all(np.abs(wc.delta_theta) <= eps)
    again = all_mode_rates_on(net, pair, wc.delta_theta[None, :])[0]
    assert again == pytest.approx(wc.alpha, abs=1e-8), design.name
    cert = certified_bound(net, pair, per_agent(eps, net.n), lower=wc.alpha)
    assert cert.alpha_upper is not None, (design.name, cert.reason)
    assert cert.alpha_upper >= wc.alpha, design.name
    return wc, cert


def _block(design: CorpusDesign, delta: np.ndarray) -> np.ndarray:
    return circular_block(design.network.laplacian, design.pair.mu_a,
                          design.pair.theta_f + delta)


def _adversaries(design: CorpusDesign, wc: WorstCase, cert: Certificate, eps: float) -> None:
    """Greedy switching on d/dt z^H P z among worst vertices, and periodic switching between the
    two modes' worst witnesses: neither beats the certified rate."""
    assert cert.circular is not None and cert.alpha_upper is not None
    n, p = design.network.n, cert.lyapunov()
    rng = np.random.default_rng(3)
    rates = sensitivities(design.network.laplacian, design.pair, design.network.axis,
                          design.network.dimension).rate
    candidates = [e.delta_theta for e in wc.extremes if e.direction == "max"]
    candidates += [s * np.sign(rates[:, k]) * eps for k in range(2) for s in (1.0, -1.0)]
    candidates += list(rng.choice([-eps, eps], (12, n)))
    h = 0.05
    flows = [expm(_block(design, np.asarray(c)) * h) for c in candidates]
    z = rng.normal(size=n) + 1j * rng.normal(size=n)
    for _ in range(1500):
        nexts = [f @ z for f in flows]
        values = [float(np.real(x.conj() @ p @ x)) for x in nexts]
        best = int(np.argmax(values))
        growth = np.log(values[best] / float(np.real(z.conj() @ p @ z))) / (2.0 * h)
        assert growth <= cert.circular * (1 + 1e-9) + 1e-12, design.name
        z = nexts[best] / np.linalg.norm(nexts[best])
    # periodic switching between the worst vertices of the two modes, long horizon, full norm
    wa, wb = (next(e.delta_theta for e in wc.extremes if e.mode == m and e.direction == "max")
              for m in "ab")
    gap = abs(design.pair.omega_a - design.pair.omega_b)
    half = max(round(np.pi / max(gap, 1e-3) / h), 1)
    fa, fb = expm(_block(design, wa) * h), expm(_block(design, wb) * h)
    z0 = rng.normal(size=n) + 1j * rng.normal(size=n)
    z, log_norm, steps = z0 / np.linalg.norm(z0), 0.0, 4000
    for step in range(steps):
        z = (fa if (step // half) % 2 == 0 else fb) @ z
        log_norm += np.log(np.linalg.norm(z))
        z /= np.linalg.norm(z)
    slack = 0.5 * np.log(np.linalg.cond(p)) / (steps * h)
    assert log_norm / (steps * h) <= cert.circular + slack, design.name


def test_small_designs_of_every_family() -> None:
    """One design of each of three families (n <= 8) at eps = 1e-3: all checks, adversaries
    on the first."""
    picked = [d for d in corpus(40) if d.network.n <= 8][:3]
    assert len({d.family for d in picked}) == 3
    for k, design in enumerate(picked):
        wc, cert = _checked(design, 1e-3)
        if k == 0:
            _adversaries(design, wc, cert, 1e-3)


@pytest.mark.slow  # 3 s CPU
def test_issue_family_is_certified_at_every_reported_bound() -> None:
    """Issue 9's designs (tree + random edges, axis [0.3, -1, 2]) at 1e-4, 1e-3 and 1e-2: the
    certificate that used to fail ('inaccurate'/'failed', or an error at 1e-4) answers."""
    design = next(issue_designs(1, low=9, high=9))
    for eps in (1e-4, 1e-3, 1e-2):
        _checked(design, eps, samples=50)


@pytest.mark.slow
def test_corpus_sample() -> None:
    """A sparse sample of the corpus (every 25th design, 3-60 agents, all families, 2-D and
    3-D) at eps = 1e-3, adversaries on the small ones."""
    designs = list(itertools.islice(corpus(300), 0, 300, 25))
    assert {d.family for d in designs} >= {"sparse", "ring", "leader", "near_degenerate"}
    for design in designs:
        wc, cert = _checked(design, 1e-3, samples=100)
        if design.network.n <= 6:
            _adversaries(design, wc, cert, 1e-3)


@pytest.mark.slow
def test_issue_designs_through_the_margins_task() -> None:
    """The whole task (worst case, certificate, attained and guaranteed margins) on the issue's
    designs: never an error; every part certified or a reason."""
    from gtp.core.schemas.design import DesignDocument
    from gtp.core.tasks import run_task

    for design in issue_designs(3, low=6, high=12):
        net = design.network
        doc = DesignDocument.model_validate({
            "graph": {"laplacian": net.laplacian.tolist()}, "axis": net.axis.tolist(),
            "dimension": net.dimension, "pair": design.pair.index,
            "uncertainty": {"bound": 1e-4}})
        out = run_task("margins", doc).model_dump(mode="json")
        assert out["certified"]["status"] == "certified", out["certified"]
        assert out["margin"]["guaranteed_bound"] is not None, out["margin"]
        assert 0 < out["margin"]["guaranteed_bound"] <= out["margin"]["bound"]


SCRIPT = """
import json, numpy as np
from tests.corpus import issue_designs
from gtp.solvers.worst_case import per_agent, worst_case
from gtp.solvers.certificate import certified_bound
d = next(issue_designs(1, low=10, high=10))
eps = per_agent(1e-3, d.network.n)
wc = worst_case(d.network, d.pair, eps)
c = certified_bound(d.network, d.pair, eps, lower=wc.alpha)
print(json.dumps([wc.alpha, wc.beta, c.alpha_upper, wc.delta_theta.tolist()]))
"""


@pytest.mark.slow
def test_same_answer_with_one_and_two_blas_threads() -> None:
    outs = []
    for threads in ("1", "2"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads}
        run = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                             check=True, env=env, cwd=os.path.dirname(os.path.dirname(
                                 os.path.dirname(os.path.abspath(__file__)))))
        outs.append(json.loads(run.stdout))
    (a1, b1, u1, w1), (a2, b2, u2, w2) = outs
    assert a1 == pytest.approx(a2, rel=1e-9) and b1 == pytest.approx(b2, rel=1e-9)
    assert u1 == pytest.approx(u2, rel=1e-6)
    np.testing.assert_allclose(w1, w2, atol=1e-9)


# --- issue 18's six families (tests/corpus.py hard_corpus) -----------------------------------


def _no_constant_error_loses_the_pattern(design: CorpusDesign, eps: float, limit: float,
                                         samples: int) -> None:
    """At the reported eps*: no vertex (n <= 12) or sample of the box makes any mode of the full
    A grow, or a critical mode decay, faster than the limit."""
    net, pair = design.network, design.pair
    points = np.vstack([brute_points(design, eps, samples), np.full((1, net.n), eps),
                        np.full((1, net.n), -eps)])
    grow = all_mode_rates_on(net, pair, points)
    assert grow.max() <= limit * (1 + 1e-9), (design.name, grow.max(), limit)
    decay = -mode_rates_on(net, pair, points[:samples], 32).min()
    assert decay <= limit * (1 + 1e-9), (design.name, decay, limit)


def _sweep_is_monotone(design: CorpusDesign, low: float, high: float, count: int) -> None:
    points = sweep(design.network, design.pair, low, high, count)
    for small, large in itertools.pairwise(points):
        assert large.alpha >= small.alpha and large.beta >= small.beta, design.name
        if small.alpha_upper is not None and large.alpha_upper is not None:
            assert large.alpha_upper >= small.alpha_upper, design.name


@pytest.mark.slow  # 26 s CPU
def test_hard_families_one_small_design_each() -> None:
    """One design per family (n <= 8) at eps = 1e-3: all-mode brute force, witness on the
    full A, certificate above alpha; the margin never beaten by a constant error."""
    seen: dict[str, CorpusDesign] = {}
    for design in hard_corpus(60, high=8):
        seen.setdefault(design.family, design)
    assert set(seen) == set(HARD_NAMES)
    for k, design in enumerate(seen.values()):
        wc, cert = _checked(design, 1e-3, samples=60)
        if k == 0:
            _adversaries(design, wc, cert, 1e-3)
        m = margin(design.network, design.pair, 100.0, 0.1, guaranteed=False)
        if m.bound > 0:
            _no_constant_error_loses_the_pattern(design, m.bound, m.rate_limit, 60)


def test_a_third_mode_is_counted_on_a_follower_design() -> None:
    """A follower delta inside the critical edge: at a wide box its own mode is the fastest, and
    the worst case says so (mode 'other', nominal eigenvalue off the axis)."""
    design = next(d for d in hard_corpus(40, high=10) if d.family == "follower_edge")
    wc = worst_case(design.network, design.pair, per_agent(1e-2, design.network.n))
    rates = all_mode_rates_on(design.network, design.pair, wc.delta_theta[None, :])[0]
    assert rates == pytest.approx(wc.alpha, abs=1e-8)
    critical = mode_rates_on(design.network, design.pair, wc.delta_theta[None, :], 64)[0].max()
    if wc.mode == "other":
        assert abs(wc.nominal.real) > 0 and wc.alpha > critical
    else:
        assert wc.alpha == pytest.approx(critical, abs=1e-8)


HARD_SAMPLE = list(itertools.islice(hard_corpus(48), 0, 48, 5))


def test_hard_corpus_sample_meets_every_family() -> None:
    """Every 5th of 48 designs: the six families come in turn, so a step coprime with six meets
    each of them."""
    assert {d.family for d in HARD_SAMPLE} == set(HARD_NAMES)


@pytest.mark.slow
@pytest.mark.parametrize("design", HARD_SAMPLE, ids=lambda d: d.name)
def test_hard_corpus_sample(design: CorpusDesign) -> None:
    """5-60 agents, 2-D and 3-D: all-mode brute force at 1e-3 and 1e-2, a monotone sweep, no
    constant error beating eps*, adversaries on small ones."""
    for eps in (1e-3, 1e-2):
        wc, cert = _checked(design, eps, samples=60)
        if design.network.n <= 8 and eps == 1e-3:
            _adversaries(design, wc, cert, eps)
    _sweep_is_monotone(design, 1e-4, 3e-2, 5)
    m = margin(design.network, design.pair, 100.0, 0.1, guaranteed=False)
    if m.bound > 0:
        _no_constant_error_loses_the_pattern(design, m.bound, m.rate_limit, 100)


@pytest.mark.slow
def test_old_corpus_sweeps_never_fall() -> None:
    for design in itertools.islice(corpus(300), 0, 300, 30):
        _sweep_is_monotone(design, 1e-4, 3e-2, 5)


def test_beta_follows_a_critical_mode_through_its_follower_cluster() -> None:
    """Mode b of a follower_edge design has the follower's eigenvalue 6e-4 away: at eps = 1e-2
    a fixed-step continuation jumps to the follower, so the decay the descent reaches was once
    discarded and beta fell below what uniform samples of the box show. Refined continuation:
    beta is at least every sample's decay, and its witness reproduces it on the full A."""
    design = next(d for d in HARD_SAMPLE if d.name == "follower_edge-n5-d2-s1800094")
    net, pair = design.network, design.pair
    wc = worst_case(net, pair, per_agent(1e-2, net.n))
    sampled = mode_rates_on(net, pair, brute_points(design, 1e-2, 200)[:200], 4)
    assert wc.beta >= -sampled.min() - 1e-12
    again = mode_rates_on(net, pair, wc.beta_delta_theta[None, :], 4)[0]
    assert -again.min() == pytest.approx(wc.beta, abs=1e-9)
