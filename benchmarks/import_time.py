"""How long ``import gpdm`` takes beside ``import jax`` (target: at most 1.2 times).

    python benchmarks/import_time.py [--runs 7]

Each import runs in a fresh interpreter, alternating between the two so that both see the
same machine load; the figure is the fastest run of each (wall time of the whole process,
Python's own start included) and their ratio. matplotlib, blackjax and the heavy parts of
scipy load on first use, not on ``import gpdm``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time


def seconds(statement: str) -> float:
    """Wall time of ``python -c statement`` in a fresh process."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", statement], check=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args()
    times: dict[str, list[float]] = {"import jax": [], "import gpdm": []}
    for _ in range(args.runs):
        for statement, runs in times.items():
            runs.append(seconds(statement))
    jax_s, gpdm_s = min(times["import jax"]), min(times["import gpdm"])
    print(f"python -c 'import jax':  {jax_s:.2f} s (fastest of {args.runs})")
    print(f"python -c 'import gpdm': {gpdm_s:.2f} s (fastest of {args.runs})")
    print(f"ratio: {gpdm_s / jax_s:.2f} (target <= 1.2)")


if __name__ == "__main__":
    main()
