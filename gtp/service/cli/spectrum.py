"""`gtp spectrum FILE [--format json|table]`."""

from __future__ import annotations

import argparse
import sys

from gtp.service.cli.output import emit_json
from gtp.service.loading import load_design
from gtp.service.schemas.common import Complex
from gtp.service.schemas.spectrum import SpectrumResponse
from gtp.service.tasks import run_task


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="design document (JSON or YAML, '-' for stdin)")
    parser.add_argument("--format", choices=["json", "table"], default="json")


def _c(z: Complex) -> str:
    return f"{z.re:.6f}{z.im:+.6f}i"


def format_table(doc: SpectrumResponse) -> str:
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


def main(args: argparse.Namespace) -> int:
    doc = run_task("spectrum", load_design(args.file))
    assert isinstance(doc, SpectrumResponse)
    if args.format == "table":
        sys.stdout.write(format_table(doc) + "\n")
    else:
        emit_json(doc)
    return 0
