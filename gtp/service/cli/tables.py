"""Text renderings of task results (``--format table``), one function per task."""

from __future__ import annotations

from gtp.service.schemas.common import Complex
from gtp.service.schemas.spectrum import SpectrumResponse


def _c(z: Complex) -> str:
    return f"{z.re:.6f}{z.im:+.6f}i"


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
