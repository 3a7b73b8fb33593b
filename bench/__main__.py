"""`python -m bench [NAME ...]` (`make bench`): run bench/bench_NAME.py for each NAME, or all.

Each benchmark runs as its own process, as when started by hand, and writes its table to
bench/results/. Extra options go to one benchmark directly: `python bench/bench_NAME.py --help`.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(names: list[str]) -> int:
    available = {p.stem.removeprefix("bench_"): p for p in sorted(HERE.glob("bench_*.py"))}
    unknown = [n for n in names if n not in available]
    if unknown:
        sys.stderr.write(f"error: no benchmark {', '.join(unknown)}; "
                         f"choose from {', '.join(available)}\n")
        return 2
    for name in names or list(available):
        print(f"== bench/{available[name].name}", flush=True)
        done = subprocess.run([sys.executable, str(available[name])], cwd=HERE.parent)
        if done.returncode != 0:
            return done.returncode
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
