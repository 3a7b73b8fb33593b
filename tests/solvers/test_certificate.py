"""Certified growth bound: above the attained worst case, and sound for time-varying errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.linalg import eigh, expm

from gtp.analysis.network import Network, gain_for_angle, system_matrix
from gtp.analysis.pattern import Pair, feasible_pairs
from gtp.analysis.sensitivity import circular_block, circular_block_derivative
from gtp.analysis.spectrum import spectrum
from gtp.solvers.certificate import (
    SDP_DIGITS,
    Certificate,
    _lft,
    certified_bound,
    modal_coordinates,
    round_up,
)
from gtp.solvers.margin import sweep
from gtp.solvers.structured import ModalSplit
from gtp.solvers.worst_case import per_agent, worst_case
from tests.corpus import CorpusDesign, hard_corpus
from tests.helpers import PAPER_AXIS as AXIS
from tests.helpers import PAPER_L, PAPER_PAIR, random_design
from tests.helpers import PAPER_NETWORK as PAPER

EPS = 0.01
# One process (pytest-xdist) for this module: the paper's certificate is solved once.
pytestmark = pytest.mark.xdist_group("paper_certificate")


@pytest.fixture(scope="module")
def paper() -> tuple[float, Certificate]:
    eps = per_agent(EPS, 5)
    alpha = worst_case(PAPER, PAPER_PAIR, eps).alpha
    return alpha, certified_bound(PAPER, PAPER_PAIR, eps, lower=alpha)


def _block(lap: np.ndarray, pair: Pair, delta: np.ndarray) -> np.ndarray:
    return circular_block(lap, pair.mu_a, pair.theta_f + delta)


def test_paper_bound_is_above_alpha_with_a_small_gap(paper: tuple[float, Certificate]) -> None:
    alpha, cert = paper
    assert cert.alpha_upper is not None and cert.alpha_upper >= alpha
    assert cert.alpha_upper / alpha <= 1.5
    assert cert.method == "sdp" and cert.sdp is not None  # tighter than the structured one here
    assert cert.sdp.lower >= alpha * (1 - 1e-9)
    g = gain_for_angle(PAPER_PAIR.mu_a, PAPER_PAIR.theta_f + np.array([-EPS, EPS]))
    assert cert.axis == pytest.approx(-g.min(), rel=1e-12)
    assert cert.circular is not None  # the axis part decays at about -g_f
    assert cert.alpha_upper == round_up(cert.circular, SDP_DIGITS)


def test_lyapunov_inequality_holds_on_vertices_and_samples(paper: tuple[float, Certificate]
                                                           ) -> None:
    _, cert = paper
    p, gamma = cert.lyapunov(), cert.circular
    assert gamma is not None
    rng = np.random.default_rng(0)
    points = np.vstack([np.array(list(itertools.product([-EPS, EPS], repeat=5))),
                        rng.uniform(-EPS, EPS, (300, 5))])
    for delta in points:
        m = _block(PAPER_L, PAPER_PAIR, delta)
        worst = eigh(p @ m + m.conj().T @ p, p, eigvals_only=True)[-1] / 2.0
        assert worst <= gamma


def _p_norm_rate(p: np.ndarray, steps: list[np.ndarray], z0: np.ndarray, h: float) -> float:
    """Largest per-step growth rate of z^H P z / 2 along the switched trajectory."""
    z, worst = z0, -np.inf
    for step in steps:
        nxt = step @ z
        worst = max(worst, np.log(np.real(nxt.conj() @ p @ nxt) / np.real(z.conj() @ p @ z))
                    / (2.0 * h))
        z = nxt / np.linalg.norm(nxt)
    return float(worst)


def test_random_fast_switching_stays_below_the_bound(paper: tuple[float, Certificate]) -> None:
    alpha, cert = paper
    h, rng = 0.02, np.random.default_rng(1)
    vertices = np.array(list(itertools.product([-EPS, EPS], repeat=5)))
    flows = [expm(_block(PAPER_L, PAPER_PAIR, v) * h) for v in vertices]
    # Random vertices and random interior points, switched every h.
    steps = [flows[k] for k in rng.integers(0, len(flows), 2000)]
    steps += [expm(_block(PAPER_L, PAPER_PAIR, rng.uniform(-EPS, EPS, 5)) * h)
              for _ in range(300)]
    z0 = rng.normal(size=5) + 1j * rng.normal(size=5)
    assert cert.circular is not None
    assert _p_norm_rate(cert.lyapunov(), steps, z0, h) <= cert.circular
    # Greedy switching, the worst for this Lyapunov function: still below, and above alpha's
    # frozen-parameter growth only by what the gap allows.
    z, p, logs = z0 / np.linalg.norm(z0), cert.lyapunov(), []
    for _ in range(3000):
        cands = [f @ z for f in flows]
        vals = [np.real(c.conj() @ p @ c) for c in cands]
        best = int(np.argmax(vals))
        logs.append(np.log(vals[best] / np.real(z.conj() @ p @ z)) / (2.0 * h))
        z = cands[best] / np.linalg.norm(cands[best])
    assert max(logs) <= cert.circular
    # After the stable modes' transient, the switching really does push the critical modes.
    assert np.mean(logs[1000:]) >= 0.25 * alpha


def test_full_system_growth_under_switching_is_below_alpha_upper(
        paper: tuple[float, Certificate]) -> None:
    _, cert = paper
    h, t_end, rng = 0.05, 400.0, np.random.default_rng(2)
    flows = []
    for vertex in itertools.product([-EPS, EPS], repeat=5):
        th = PAPER_PAIR.theta_f + np.array(vertex)
        a = system_matrix(PAPER_L, th, gain_for_angle(PAPER_PAIR.mu_a, th), AXIS, 3)
        flows.append(expm(a * h))
    x = rng.normal(size=15)
    x0 = np.linalg.norm(x)
    for k in rng.integers(0, len(flows), int(t_end / h)):
        x = flows[k] @ x
    # Euclidean norm: the P-norm bound up to sqrt(cond P), a constant factor.
    assert cert.alpha_upper is not None
    slack = 0.5 * np.log(np.linalg.cond(cert.lyapunov())) / t_end
    assert np.log(np.linalg.norm(x) / x0) / t_end <= cert.alpha_upper + slack


@pytest.mark.parametrize(("seed", "n", "dim", "eps"),
                         [(21, 4, 3, 0.02),
                          pytest.param(22, 6, 2, 0.01, marks=pytest.mark.slow),  # 3 s CPU
                          pytest.param(23, 7, 3, 0.005, marks=pytest.mark.slow)])  # 7 s CPU
def test_random_digraphs_bound_is_above_alpha(seed: int, n: int, dim: int, eps: float) -> None:
    lap, pair = random_design(seed, n)
    net = Network(lap, AXIS, dim)
    box = per_agent(eps, n)
    alpha = worst_case(net, pair, box).alpha
    cert = certified_bound(net, pair, box, lower=alpha)
    assert cert.alpha_upper is not None and cert.alpha_upper >= alpha
    assert (cert.axis is None) == (dim == 2)
    # Each method is sound on its own, the SDP also without the worst case's help (from 0).
    for method in (certified_bound(net, pair, box, sdp=False),
                   certified_bound(net, pair, box, sdp=True)):
        assert method.alpha_upper is not None and method.alpha_upper >= alpha


def test_per_agent_bounds() -> None:
    eps = per_agent([0.02, 0.001, 0.01, 0.005, 0.03], 5)
    alpha = worst_case(PAPER, PAPER_PAIR, eps).alpha
    cert = certified_bound(PAPER, PAPER_PAIR, eps, lower=alpha)
    assert cert.alpha_upper is not None and alpha <= cert.alpha_upper <= 1.5 * alpha


def test_a_solver_panic_is_a_failed_step_not_a_crash(monkeypatch: pytest.MonkeyPatch) -> None:
    """Clarabel's Rust core raises pyo3's PanicException (a BaseException) on internal faults;
    the bisection treats it as one failed solve, and the bound still comes from solves that
    were re-checked in numpy."""
    import gtp.solvers.certificate as certificate

    class PanicException(BaseException):  # same name and base as pyo3's
        pass

    lmi = certificate._lmi(5)
    real_solve = lmi.problem.solve
    calls = {"n": 0}

    def flaky_solve(*args: object, **kwargs: object) -> object:
        calls["n"] += 1
        if calls["n"] == 2:
            raise PanicException("Eigval error: Eigen(1)")
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(lmi.problem, "solve", flaky_solve)
    pair = feasible_pairs(spectrum(PAPER_L)).pairs[0]
    eps = per_agent(0.01, 5)
    alpha = worst_case(PAPER, pair, eps).alpha
    cert = certified_bound(PAPER, pair, eps, lower=alpha, sdp=True)
    assert calls["n"] >= 3 and cert.sdp is not None and cert.sdp.circular >= alpha


def test_reported_digits_are_the_ones_the_tolerance_supports() -> None:
    """Two processes' SDP bounds 0.0144646 and 0.0144720 (the same bisection to 1 %) print the
    same number, rounded up: still upper bounds."""
    from gtp.solvers.certificate import SDP_DIGITS, round_up
    from gtp.solvers.margin import round_down

    first, second = round_up(0.0144646, SDP_DIGITS), round_up(0.0144720, SDP_DIGITS)
    assert first == second == 0.0145
    assert round_up(0.0145, SDP_DIGITS) == 0.0145 and round_down(7.349e-4, 3) == 7.34e-4


@pytest.mark.parametrize("width", [1.0, 2.0, 2.8])
def test_the_sdp_box_covers_the_sine_term_of_every_angle_in_it(width: float) -> None:
    """The LMI's q-channels are diag(r_q) N0 with |q_i / r_q_i| <= 1 assumed: r_q must reach
    max |sin d_i| over the box. With sin(eps) it fell short once eps > pi/2 (eps = 2.8: 0.33
    against 1), and the bound no longer covered angles near pi/2."""
    eps = np.full(PAPER.n, width)
    lft = _lft(PAPER.laplacian, PAPER_PAIR, eps)
    n0 = circular_block_derivative(PAPER.laplacian, PAPER_PAIR.mu_a,
                                   np.full(PAPER.n, PAPER_PAIR.theta_f))
    radius = np.abs(lft.channels).sum(axis=1) / np.abs(n0).sum(axis=1)
    angles = np.linspace(-width, width, 2001)
    assert np.all(radius >= np.abs(np.sin(angles)).max() - 1e-12)


@pytest.mark.slow  # ~15 s CPU: one SCS solve on 32 agents and the polish
def test_one_solve_sdp_closes_the_gap_on_near_identical_cycles() -> None:
    """A leader with near-identical cycles (n = 32, eps = 1e-2): modes at the critical
    frequencies decaying at 6e-5..1e-3 leave the structured and Riccati bounds above 4x alpha;
    one SCS solve of the SDP's LMI (Clarabel: 421 s and 4.4 GB here), polished in the adjoint
    form, certifies below 1.3x, and its Lyapunov matrix bounds the growth at vertices and
    samples of the box."""
    _certifies_near_alpha("leader_cycles-n32-d2-s1800057", 4.0, 1.3)


@pytest.mark.slow  # 2.5 s CPU
def test_one_solve_sdp_by_clarabel_on_a_follower_design() -> None:
    """A follower whose eigenvalue sits inside the critical hull edge (n = 10, eps = 1e-2):
    Riccati 1.9x alpha; one Clarabel solve (~1 s) and the polish, below 1.4x."""
    _certifies_near_alpha("follower_edge-n10-d3-s1800064", 1.5, 1.4)


@pytest.mark.slow  # 2.7 s CPU
def test_one_solve_sdp_in_modal_coordinates_where_a_mode_is_ill_conditioned() -> None:
    """The same follower at eps = 3e-4 (its eps* 3.1e-4): mode b and the follower's mode are
    nearly parallel (eigenvalue condition 3.5e3), the structured bound is 2.5x alpha and
    Clarabel failed on the LMI in the agents' coordinates; in modal coordinates one solve
    certifies below 1.4x."""
    design = next(d for d in hard_corpus(12) if d.name == "follower_edge-n10-d3-s1800064")
    modal = modal_coordinates(ModalSplit(design.network, design.pair))
    assert modal is not None
    into, back = modal
    assert np.allclose(into @ back, np.eye(design.network.n), atol=1e-9)
    _certifies_near_alpha(design.name, 2.0, 1.4, eps=3e-4)


@pytest.mark.slow  # ~40 s CPU: four SCS solves and one Clarabel solve on 17 agents
def test_one_solve_sdp_tries_both_coordinates_both_targets_then_clarabel() -> None:
    """A follower design of seed 8 (n = 17, eps = 1e-2, eigenvalue condition 1.9e3): the
    structured bound is 3.8x alpha; at 1.2 alpha SCS's solutions certify 10x (modal) and 8.5x
    (agents); at 2 alpha nothing in modal coordinates and 1.97x in the agents'; one Clarabel
    solve (interior point, up to CLARABEL_FALLBACK_AGENTS) then certifies ~1.2x."""
    _certifies_near_alpha("follower_edge-n17-d2-s800034", 3.0, 1.3, seed=8, count=40)


@pytest.mark.slow  # ~40 s CPU: one SCS solve on 44 agents, the Riccati bound twice
def test_one_solve_sdp_above_40_agents_only_where_the_bound_is_far_above_alpha() -> None:
    """A leader with near-identical cycles of seed 8 (n = 44, eps = 2.2e-3, near its eps*):
    slow modes within 0.003 rad/s of each critical frequency leave the structured and Riccati
    bounds above 3x alpha; one SCS solve in modal coordinates certifies below 1.2x. A sweep
    through the same bound does not run it (and keeps the looser bound)."""
    design, alpha = _certifies_near_alpha("leader_cycles-n44-d3-s800045", 2.5, 1.2, eps=2.2e-3,
                                          seed=8, count=48)
    net, pair = design.network, design.pair
    (point,) = sweep(net, pair, 2.2e-3, 2.2e-3, 1)
    assert point.alpha_upper is not None and point.alpha_upper > 2.5 * alpha


@pytest.mark.slow  # ~13 s CPU: one SCS solve on 34 agents and the polish
def test_one_solve_sdp_in_modal_coordinates_on_a_well_conditioned_design() -> None:
    """A leader with near-identical cycles of another seed (n = 34, eps = 3.2e-3, near its
    eps*): every eigenvalue condition number below 3, structured and Riccati bounds above 5x
    alpha; one SCS solve in the agents' coordinates certified 1.36x, in modal coordinates (where
    the nominal is diagonal, SCS's first-order accuracy goes to the certificate) below 1.25x."""
    design, _ = _certifies_near_alpha("leader_cycles-n34-d3-s700030", 5.0, 1.25, eps=3.2e-3,
                                      seed=7, count=40)
    v, w, _, _, _ = ModalSplit(design.network, design.pair).basis
    assert (np.linalg.norm(w, axis=1) * np.linalg.norm(v, axis=0)).max() < 3.0


def _certifies_near_alpha(name: str, structured_above: float, within: float,
                          eps: float = 1e-2, seed: int = 18, count: int = 12
                          ) -> tuple[CorpusDesign, float]:
    """The certificate of hard-corpus design ``name`` at ``eps`` is the SDP's, from above
    ``structured_above`` to within ``within`` times alpha, and its Lyapunov matrix bounds the
    growth at vertices and samples of the box; (design, alpha)."""
    design = next(d for d in hard_corpus(count, seed=seed) if d.name == name)
    box = np.full(design.network.n, eps)
    alpha = worst_case(design.network, design.pair, box).alpha
    cert = certified_bound(design.network, design.pair, box, lower=alpha)
    assert cert.structured is not None and cert.structured.circular > structured_above * alpha
    assert cert.method == "sdp" and cert.circular is not None
    assert alpha <= cert.circular <= within * alpha
    p, rng = cert.lyapunov(), np.random.default_rng(5)
    lap, pair = design.network.laplacian, design.pair
    for k in range(200):
        delta = rng.choice([-1.0, 1.0], box.size) * box if k % 2 else rng.uniform(-box, box)
        m = circular_block(lap, pair.mu_a, pair.theta_f + delta)
        assert eigh(p @ m + m.conj().T @ p, p, eigvals_only=True)[-1] / 2 <= cert.circular
    return design, alpha
