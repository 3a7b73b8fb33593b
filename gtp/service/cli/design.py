"""`gtp design FILE [--out NEW.json]`: weights for the design's edges that make its pattern most
robust at the same time scale (SPEC section 7). The whole result goes to stdout; ``--out`` also
writes the new design document on its own, ready for `gtp check` or `gtp analyze`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gtp.analysis.errors import InvalidDesign
from gtp.service.cli.output import emit_json
from gtp.service.loading import load_design
from gtp.service.tasks import run_task


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="design document (JSON or YAML, '-' for stdin); its graph "
                                     "lists the allowed edges, its `synthesis` block the goals")
    parser.add_argument("--out", metavar="NEW.json", default=None,
                        help="also write the design document with the new weights here")


def main(args: argparse.Namespace) -> int:
    result = run_task("design", load_design(args.file)).model_dump(mode="json")
    if args.out:
        write_document(args.out, result["design"])
    emit_json(result)
    return 0


def write_document(path: str, document: dict[str, object]) -> None:
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    except OSError as err:
        raise InvalidDesign("--out", f"cannot write {path} ({err.strerror or err})") from None
