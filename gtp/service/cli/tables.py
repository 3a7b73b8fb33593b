"""Text renderings of task results (``--format table``), one function per task, listed in
:data:`TABLES` (a task listed there gets ``--format json|table``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # every task command imports this module: no other task's schema at start-up
    from gtp.core.schemas.margins import MarginsResponse
    from gtp.core.schemas.simulation import SimulateResponse
    from gtp.core.schemas.spectrum import SpectrumResponse


def _c(z: complex) -> str:
    return f"{z.real:.6f}{z.imag:+.6f}i"


def spectrum(doc: SpectrumResponse) -> str:
    lines = [f"n = {doc.n}, dimension = {doc.dimension}", "eigenvalues of -L:"]
    lines += [f"  {_c(z)}" for z in doc.eigenvalues]
    lines.append(f"feasible pairs: {len(doc.pairs)}")
    header = f"  {'#':>2}  {'mu_a':>22}  {'mu_b':>22}  {'theta_f':>10}  {'g_f':>9}  " \
             f"{'omega_a':>10}  {'omega_b':>10}  mirror  pattern"
    if doc.pairs:
        lines.append(header)
    for p in doc.pairs:
        shape = f"closed, period {p.pattern.period:.4g} s" if p.pattern.closed else "covers annulus"
        mirror = "-" if p.mirror_of is None else str(p.mirror_of)
        lines.append(
            f"  {p.index:>2}  {_c(p.mu_a):>22}  {_c(p.mu_b):>22}  {p.theta_f:>10.7f}  "
            f"{p.g_f:>9.7f}  {p.omega[0]:>10.7f}  {p.omega[1]:>10.7f}  {mirror:>6}  {shape}"
        )
    lines.append(f"rejected hull edges: {len(doc.rejected)}")
    lines += [f"  {_c(r.mu_a)} -> {_c(r.mu_b)}: {r.reason}" for r in doc.rejected]
    return "\n".join(lines)


def margins(doc: MarginsResponse) -> str:
    wc, cert, m = doc.worst_case, doc.certified, doc.margin
    upper = "not computed" if cert.alpha_upper is None else f"{cert.alpha_upper:.6g} 1/s"
    gap = "" if cert.gap is None else f" (gap alpha_upper/alpha = {cert.gap:.4g})"
    guaranteed = "-" if m.guaranteed_bound is None else f"{m.guaranteed_bound:.6g} rad"
    lines = [
        f"pair {doc.pair}, bound eps = {doc.to_dict()['bound']} rad",
        f"worst case: alpha = {wc.alpha:.6g} 1/s (mode {wc.mode}), "
        f"beta = {wc.beta:.6g} 1/s (mode {wc.beta_mode}), IPOPT {wc.status}",
        f"certified:  alpha_upper = {upper}{gap}, {cert.status}"
        + (f" ({cert.reason})" if cert.reason else ""),
        f"margin:     eps* = {m.bound:.6g} rad attained, {guaranteed} guaranteed "
        f"(T = {m.horizon:g} s, tolerance {m.tolerance:g}, rate limit {m.rate_limit:.4g} 1/s)",
        f"            normalised eps*/bound = {m.normalized:.4g} attained, "
        + ("-" if m.guaranteed_normalized is None else f"{m.guaranteed_normalized:.4g}")
        + " guaranteed" + (f"; binds: {m.binding}" if m.binding else ""),
    ]
    if wc.reason:
        lines.append(f"note:       {wc.reason}")
    other = doc.sensitivity_other
    head = (f"  {'agent':>5}  {'witness dtheta':>14}  {'dRe(l_a)/dtheta':>15}  "
            f"{'dRe(l_b)/dtheta':>15}  {'other':>10}  {'eps_i* (rad)':>12}")
    lines.append(head)
    for i, (d, (s_a, s_b)) in enumerate(zip(wc.delta_theta, doc.sensitivity, strict=True)):
        mark = "  <- most sensitive" if i == doc.most_sensitive_agent else ""
        s_o = "-" if other is None else f"{other.rate[i]:.4g}"
        tol = float(m.per_agent[i])
        lines.append(f"  {i:>5}  {d:>14.6g}  {s_a:>15.6g}  {s_b:>15.6g}  {s_o:>10}  "
                     f"{'-' if np.isnan(tol) else f'{tol:.4g}':>12}{mark}")
    if other is not None:
        lines.append(f"  other: the slowest non-critical mode, nominal {_c(other.nominal)}")
    if doc.sweep:
        lines.append(f"sweep:  {'eps (rad)':>10}  {'alpha':>11}  {'mode':>5}  {'beta':>11}  "
                     f"{'alpha_upper':>11}")
        for p in doc.sweep:
            upper = "-" if p.alpha_upper is None else f"{p.alpha_upper:.5g}"
            lines.append(f"        {p.bound:>10.4g}  {p.alpha:>11.5g}  {p.mode:>5}  "
                         f"{p.beta:>11.5g}  {upper:>11}")
    return "\n".join(lines)


def simulate(doc: SimulateResponse) -> str:
    from gtp.core.schemas.simulation import NotApplicableOut

    info = doc.info
    lines = [f"pair {info.pair}, t_sim = {info.t_sim:g} s, dt = {info.dt:g} s, {info.steps} steps, "
             f"seed {info.seed}, initial positions: {info.initial_positions}",
             f"  {'controller':<11}  {'rel. effort':>11}  {'effort':>10}  {'max err':>9}  "
             f"{'rms err':>9}  {'radius':>7}  {'r_a':>7}  {'r_b':>7}  kept  "
             f"{'drift 1/s':>9}  holds"]
    for name, c in doc.controllers.items():
        if isinstance(c, NotApplicableOut):
            lines.append(f"  {name:<11}  not applicable: {c.reason}")
            continue
        r_a, r_b = ("-" if np.isnan(r) else f"{r:.4f}" for r in c.mode_amplitude_ratio)
        lines.append(f"  {name:<11}  {c.relative_effort:>11.3f}  {c.control_effort:>10.4g}  "
                     f"{c.max_error:>9.4g}  {c.rms_error:>9.4g}  {c.radius_ratio:>7.4f}  "
                     f"{r_a:>7}  {r_b:>7}  {'yes' if c.kept else 'NO ':<4}  "
                     f"{'-' if c.drift is None else f'{c.drift:.3g}':>9}  "
                     f"{'yes' if c.holds else 'NO'}")
    lines.append(f"kept: both mode amplitude ratios within [1/(1+tol), 1+tol] at t_sim, "
                 f"tol = {info.tolerance:g}; holds: drift (slope of ln r_k over the last half) "
                 f"* T <= ln(1+tol), T = {info.horizon:g} s")
    return "\n".join(lines)


# Task name -> its text rendering (each takes that task's result).
TABLES: dict[str, Callable[[Any], str]] = {"spectrum": spectrum, "margins": margins,
                                           "simulate": simulate}
