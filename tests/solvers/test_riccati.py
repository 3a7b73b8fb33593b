"""The full-matrix Riccati bound: its rate is the S-procedure LMI's for the returned matrices
(checked on the whole LMI, not its Schur complement), it holds at vertices and samples of the
box, and it closes the wide-box gap the block-diagonal bound leaves."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.linalg import block_diag, eigh

from gtp.analysis.sensitivity import circular_block
from gtp.solvers.certificate import certified_bound
from gtp.solvers.riccati import (
    Channels,
    RiccatiCertificate,
    _SlowBlock,
    _SmoothRate,
    certified_rate,
    channels,
    modal_bound,
    riccati_bound,
)
from gtp.solvers.structured import ModalSplit, lyapunov_matrix, structured_bound
from gtp.solvers.worst_case import worst_case
from tests.corpus import CorpusDesign, hard_corpus, large


def _design(name: str) -> CorpusDesign:
    return next(d for d in hard_corpus(12) if d.name == name)


def _bound(design: CorpusDesign, eps: NDArray[np.float64]
           ) -> tuple[Channels, RiccatiCertificate, float]:
    split = ModalSplit(design.network, design.pair)
    structured = structured_bound(split, eps)
    ch = channels(design.network, design.pair, eps)
    found = riccati_bound(ch, lyapunov_matrix(split, structured))
    assert found is not None
    return ch, found, structured.circular


def _lmi(ch: Channels, found: RiccatiCertificate, gamma: float) -> NDArray[np.complex128]:
    """``[[A^H P + P A + C^H S C, P B + i C^H G], [(.)^H, -S]]`` with A = Mc - gamma I."""
    p, s, g = found.lyapunov, found.scales, found.skew
    b = np.zeros((ch.n, len(ch.agents)))
    b[ch.agents, np.arange(len(ch.agents))] = 1.0
    a = ch.centre - gamma * np.eye(ch.n)
    top = a.conj().T @ p + p @ a + ch.rows.conj().T @ np.diag(s) @ ch.rows
    side = p @ b + 1j * ch.rows.conj().T @ np.diag(g)
    out: NDArray[np.complex128] = np.block([[top, side], [side.conj().T, -np.diag(s)]])
    return out


def test_the_reported_rate_is_the_lmi_of_the_returned_matrices() -> None:
    design = _design("follower_edge-n10-d3-s1800064")
    ch, found, _ = _bound(design, np.full(design.network.n, 1e-2))
    assert np.all(found.scales > 0) and np.linalg.eigvalsh(found.lyapunov)[0] > 0
    # congruent by blockdiag(L^{-1}, S^{-1/2}) (P = L L^H), which keeps the inertia: unscaled, S
    # spans 1e-5..1e3 and the top eigenvalue of a matrix of norm 1e3 is only known to ~1e-13
    half = np.linalg.inv(np.linalg.cholesky(found.lyapunov))
    scale = block_diag(half, np.diag(found.scales ** -0.5))

    def top(gamma: float) -> float:
        lmi = scale @ _lmi(ch, found, gamma) @ scale.conj().T
        return float(np.linalg.eigvalsh((lmi + lmi.conj().T) / 2)[-1])

    assert top(found.circular) < 0
    # and no slack beyond the rounding margin: slightly below, the LMI fails
    assert top(found.circular * (1 - 1e-6)) > 0


@pytest.mark.parametrize(("name", "eps"), [
    ("follower_edge-n10-d3-s1800064", 1e-2),
    pytest.param("lognormal-n12-d2-s1800062", 3e-3, marks=pytest.mark.slow)])  # 1.4 s CPU
def test_growth_in_its_metric_at_vertices_and_samples(name: str, eps: float) -> None:
    design = _design(name)
    box = np.full(design.network.n, eps)
    _, found, _ = _bound(design, box)
    p, rng = found.lyapunov, np.random.default_rng(7)
    lap, pair = design.network.laplacian, design.pair
    for k in range(300):
        delta = rng.choice([-1.0, 1.0], box.size) * box if k % 2 else rng.uniform(-box, box)
        m = circular_block(lap, pair.mu_a, pair.theta_f + delta)
        assert eigh(p @ m + m.conj().T @ p, p, eigvals_only=True)[-1] / 2 <= found.circular


@pytest.mark.slow  # 2.9 s CPU
def test_wide_box_on_a_lattice_closes_the_block_diagonal_gap() -> None:
    """lattice n = 21 at eps = 1e-2: the structured bound is 3.0x alpha (modes at other
    frequencies coupled entry by entry); the full P is within 10 % and the certificate
    reports it."""
    design = _design("lattice-n21-d2-s1800061")
    box = np.full(design.network.n, 1e-2)
    alpha = worst_case(design.network, design.pair, box).alpha
    _, found, structured = _bound(design, box)
    assert structured > 2.5 * alpha
    assert alpha <= found.circular <= 1.1 * alpha
    cert = certified_bound(design.network, design.pair, box, lower=alpha)
    assert cert.method == "riccati" and cert.riccati is not None
    assert cert.alpha_upper is not None and alpha <= cert.alpha_upper <= 1.1 * alpha
    assert np.array_equal(cert.lyapunov(), cert.riccati.lyapunov)


def test_an_agent_without_error_has_no_channel() -> None:
    design = _design("follower_edge-n10-d3-s1800064")
    box = np.full(design.network.n, 1e-2)
    box[3] = 0.0
    ch = channels(design.network, design.pair, box)
    assert len(ch.agents) == 2 * (design.network.n - 1) and 3 not in ch.agents


def _scale_design() -> CorpusDesign:
    """A seeded 300-agent digraph: above RICCATI_MAX_AGENTS, where the modal form runs."""
    return next(large((300,), seed=1))


@pytest.mark.slow  # 4.6 s CPU
def test_modal_form_at_scale_is_certified_and_far_below_the_structured_bound() -> None:
    """n = 300, eps = 1e-3 (one agent without error): the structured bound is ~40x the rate a
    constant error reaches (its fast block's Lyapunov metric); the modal P with closed-form
    multipliers certifies within 2x of it. The rate is the whole LMI's for the returned
    matrices, and no sampled constant error grows faster in its metric."""
    design = _scale_design()
    n, lap, pair = design.network.n, design.network.laplacian, design.pair
    box = np.full(n, 1e-3)
    box[3] = 0.0
    split = ModalSplit(design.network, pair)
    structured = structured_bound(split, box)
    found = modal_bound(split, structured, box)
    assert found is not None
    ch = channels(design.network, pair, box)
    assert found.circular == certified_rate(ch, found.lyapunov, found.scales, found.skew)
    assert np.all(found.scales > 0) and np.linalg.eigvalsh(found.lyapunov)[0] > 0
    assert np.linalg.eigvalsh(_lmi(ch, found, found.circular))[-1] < 0
    rng = np.random.default_rng(3)
    for k in range(8):
        delta = rng.choice([-1.0, 1.0], n) * box if k % 2 else rng.uniform(-box, box)
        m = circular_block(lap, pair.mu_a, pair.theta_f + delta)
        grown = found.lyapunov @ m + m.conj().T @ found.lyapunov
        assert eigh(grown, found.lyapunov, eigvals_only=True)[-1] / 2 <= found.circular
    alpha = worst_case(design.network, pair, box).alpha
    assert alpha <= found.circular <= 2.0 * alpha
    assert structured.circular > 20.0 * found.circular


@pytest.mark.slow  # 2.6 s CPU
def test_the_certificate_takes_the_modal_form_above_the_riccati_size() -> None:
    design = _scale_design()
    box = np.full(design.network.n, 1e-3)
    cert = certified_bound(design.network, design.pair, box)
    assert cert.method == "riccati" and cert.riccati is not None
    assert cert.structured is not None and cert.alpha_upper is not None
    assert cert.riccati.circular <= cert.alpha_upper < cert.structured.circular
    assert np.array_equal(cert.lyapunov(), cert.riccati.lyapunov)


@pytest.mark.slow  # 4.7 s CPU
def test_modes_above_the_critical_bound_share_the_multipliers(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """n = 300, eps = 1e-2: for the critical pair's multipliers some stable modes' own entries
    exceed the critical node's bound; letting those modes' coordinates shape the multipliers
    too lowers the certified rate (3.5 -> 2.2 measured)."""
    design = _scale_design()
    box = np.full(design.network.n, 1e-2)
    split = ModalSplit(design.network, design.pair)
    structured = structured_bound(split, box)
    mixed = modal_bound(split, structured, box)
    monkeypatch.setattr("gtp.solvers.riccati.MIX_ROUNDS", 0)
    plain = modal_bound(split, structured, box)
    assert mixed is not None and plain is not None
    assert mixed.circular < 0.8 * plain.circular
    ch = channels(design.network, design.pair, box)
    assert mixed.circular == certified_rate(ch, mixed.lyapunov, mixed.scales, mixed.skew)


@pytest.mark.slow  # 2.4 s CPU
def test_a_full_p_on_the_slow_block_lowers_the_modal_rate(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """n = 300, eps = 3e-3: a full P on the critical pair and the slowest-binding stable modes
    (the rest modal) certifies below the modal P with the same multipliers (0.0457 -> 0.0412
    measured; at n = 1000, 1e-3: 0.551 -> 0.191), and its rate is still the whole LMI's."""
    design = _scale_design()
    box = np.full(design.network.n, 3e-3)
    split = ModalSplit(design.network, design.pair)
    structured = structured_bound(split, box)
    full = modal_bound(split, structured, box)
    monkeypatch.setattr("gtp.solvers.riccati.SLOW_TEMPERATURES", ())
    modal = modal_bound(split, structured, box)
    assert full is not None and modal is not None
    assert full.circular < 0.95 * modal.circular
    ch = channels(design.network, design.pair, box)
    assert full.circular == certified_rate(ch, full.lyapunov, full.scales, full.skew)
    ratio = full.scales / modal.scales  # the same multipliers, P and S scaled together
    assert np.allclose(ratio, ratio[0], rtol=1e-12)
    assert np.linalg.eigvalsh(_lmi(ch, full, full.circular))[-1] < 0
    assert structured.critical <= full.circular


@pytest.mark.slow  # 3.0 s CPU
def test_joint_polish_lowers_the_rate_where_alternating_stalls(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """lognormal n = 12 at eps = 1e-2: the alternation stops at 1.22x alpha (a corner where the
    top eigenvalues coincide); the joint descent in (P, S, G) takes 4 % off (1.17x), and what it
    returns is still exactly the LMI's rate."""
    design = _design("lognormal-n12-d3-s1800056")
    box = np.full(design.network.n, 1e-2)
    alpha = worst_case(design.network, design.pair, box).alpha
    ch, polished, _ = _bound(design, box)
    monkeypatch.setattr("gtp.solvers.riccati.POLISH_MAX_AGENTS", 0)
    _, alternated, _ = _bound(design, box)
    assert alternated.circular > 1.2 * alpha
    assert alpha <= polished.circular <= 0.975 * alternated.circular
    assert np.linalg.eigvalsh(_lmi(ch, polished, polished.circular))[-1] < 0
    assert np.linalg.eigvalsh(_lmi(ch, polished, polished.circular * (1 - 1e-6)))[-1] > 0


def _central_differences(f: Callable[[NDArray[np.float64]], float], x: NDArray[np.float64],
                         step: float = 1e-6) -> NDArray[np.float64]:
    out = np.zeros_like(x)
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = step
        out[i] = (f(x + e) - f(x - e)) / (2 * step)
    return out


@pytest.mark.parametrize("through", ["agents", "inputs"])
def test_the_smoothed_rate_and_its_gradient_are_the_definitions(through: str) -> None:
    """The log-sum-exp of the eigenvalues of ``Q^{-1} Z Q^{-H}`` (Z straight from the module's
    formula) and its gradient in (Q, log s, g) against central differences, for B a selector
    of agents and a general B (the adjoint's); the slow block's, with S fixed and G = 0, is
    the same function (its gradient was once half the true one)."""
    rng = np.random.default_rng(4)
    k, m, t = 6, 9, 0.3
    a = (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)) - 3 * np.eye(k)).astype(complex)
    rows = rng.normal(size=(m, k)) + 1j * rng.normal(size=(m, k))
    into = rng.normal(size=(m, k)) + 1j * rng.normal(size=(m, k))
    ch = (Channels(a, rows, rng.integers(0, k, m)) if through == "agents"
          else Channels(a, rows, np.zeros(m, dtype=np.intp), into.T.copy()))
    s, g = np.exp(rng.normal(size=m)), rng.normal(size=m)
    q = np.eye(k) + 0.1 * (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)))
    x = np.concatenate([q.real.ravel(), q.imag.ravel(), np.log(s), g])
    smooth = _SmoothRate(ch, np.eye(k, dtype=complex))
    value, grad = smooth.value(x, t)
    p, b = q @ q.conj().T, ch.input_matrix()
    y = p @ b + 1j * rows.conj().T * g
    z = a.conj().T @ p + p @ a + (rows.conj().T * s) @ rows + (y / s) @ y.conj().T
    inv = np.linalg.inv(q)
    lam = np.linalg.eigvalsh(inv @ z @ inv.conj().T)
    assert value == pytest.approx((lam[-1] + t * np.log(np.exp((lam - lam[-1]) / t).sum())) / 2)
    assert np.allclose(grad, _central_differences(lambda v: smooth.value(v, t)[0], x),
                       rtol=1e-6, atol=1e-6 * np.abs(grad).max())
    if through == "inputs":
        block, qx = _SlowBlock(a, s, rows, into), x[: 2 * k * k]
        slow_value, slow_grad = block.smoothed(qx, t)
        fixed = smooth.value(np.concatenate([qx, np.log(s), np.zeros(m)]), t)[0]
        assert slow_value == pytest.approx(fixed, rel=1e-12)
        assert np.allclose(slow_grad, _central_differences(lambda v: block.smoothed(v, t)[0], qx),
                           rtol=1e-6, atol=1e-6 * np.abs(slow_grad).max())


def test_the_polish_variables_are_a_basis_times_r_and_the_rate_over_a_unit() -> None:
    """The polish descends in R with Q = L R (L fixed) on the rate divided by a unit: the same
    function of Q, scaled, and its gradient in R against central differences."""
    rng = np.random.default_rng(6)
    k, m, t, unit = 5, 8, 0.2, 0.37
    a = (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)) - 3 * np.eye(k)).astype(complex)
    ch = Channels(a, rng.normal(size=(m, k)) + 1j * rng.normal(size=(m, k)),
                  rng.integers(0, k, m))
    basis = (np.eye(k) + 0.3 * (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)))
             ).astype(complex)
    r = np.eye(k) + 0.1 * (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)))
    tail = np.concatenate([rng.normal(size=m), rng.normal(size=m)])
    x = np.concatenate([r.real.ravel(), r.imag.ravel(), tail])
    scaled = _SmoothRate(ch, basis, unit)
    q = basis @ r
    plain = _SmoothRate(ch, np.eye(k, dtype=complex)).value(
        np.concatenate([q.real.ravel(), q.imag.ravel(), tail]), t)[0]
    value, grad = scaled.value(x, t)
    assert value == pytest.approx(plain / unit, rel=1e-12)
    assert np.allclose(scaled.unpack(x)[0], q)
    assert np.allclose(grad, _central_differences(lambda v: scaled.value(v, t)[0], x),
                       rtol=1e-6, atol=1e-6 * np.abs(grad).max())


def test_the_multipliers_descend_twice_where_one_descent_stops_at_a_kink() -> None:
    """A directed lattice (n = 21) at eps = 3.5e-4 (its eps* 3.54e-4): L-BFGS-B on the raw rate
    (1e-4..1e-3 1/s, under its absolute tolerances) stopped the multipliers at 1.11x alpha;
    with the descent on the normalised rate beside it the bound is within 1.05x."""
    _riccati_within("lattice-n21-d2-s1800061", 3.5e-4, 1.05)


@pytest.mark.slow  # ~1.5 s CPU
def test_the_polish_in_unit_scale_closes_a_wide_box_on_heavy_tailed_weights() -> None:
    """Lognormal weights (sigma 1.5, n = 12) at eps = 1e-2: polished in Q's own coordinates, on
    the raw rate (1e-2 1/s, under L-BFGS-B's absolute tolerances), the bound stopped at 1.27x
    alpha; in R (Q = L R from R = I) on the rate over the start's, within 1.1x."""
    _riccati_within("lognormal-n12-d3-s1800056", 1e-2, 1.1)


def _riccati_within(name: str, eps: float, within: float) -> None:
    design = _design(name)
    box = np.full(design.network.n, eps)
    alpha = worst_case(design.network, design.pair, box).alpha
    cert = certified_bound(design.network, design.pair, box, lower=alpha)
    assert cert.method == "riccati" and cert.circular is not None
    assert alpha <= cert.circular <= within * alpha
