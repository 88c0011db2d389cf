"""gpdm on a busy machine: each piece of work alone, beside busy processes, and pinned.

Every piece of work runs as a whole command in a fresh process (its imports and JAX's
compilation included, as a user meets them), under each condition in turn, all in one run:

- ``idle``: nothing else running (run this benchmark alone on the machine);
- ``busy1``, ``busy2``: beside one busy process, or one per core (``python``: a pure-Python
  loop; ``numpy``: 300 x 300 matrix products with OpenBLAS's default threads, the neighbour
  that hurts most), started here and bounded in time, so they end on their own;
- ``pinned``: beside one busy process per core, gpdm pinned to one core (``taskset -c 0``).

The works: ``fit`` (``gpdm fit`` of CMU 07_01 at 60 Hz, the default learning), ``demo``
(``gpdm demo``, whose fit is the synthetic walk's), ``predict`` (a 1000-step mean-prediction
and ``--samples`` HMC samples of 60 steps of the reference walk model, `predict.py`),
``sparse`` (one sparse objective evaluation at N = 20,000, M = 128, `scale.py`) and
``search`` (`gpdm.search` of two settings with 2 jobs). No thread variable is set for the
works: they run as a user runs them. Prints seconds per work and condition, and the ratios of
``busy2`` to ``pinned`` and to ``idle`` and of ``busy1`` to ``idle`` (issue 32's targets: at
most 1.5, 2.5 and 1.5).

    python benchmarks/load.py [--works fit,demo,predict,sparse,search]
        [--neighbour python|numpy] [--samples 25]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CMU = Path(os.environ.get("GPDM_CMU_DIR", HERE.parents[1] / "shared/data/cmu-mocap"))
CONDITIONS = ("idle", "busy1", "busy2", "pinned")
#: the longest a busy neighbour runs, in seconds (it is stopped as soon as its work ends)
BUSY_LIMIT = 900

BUSY = {
    "python": (
        "import time\nend = time.time() + {s}\nwhile time.time() < end:\n    sum(range(10000))"
    ),
    "numpy": (
        "import time, numpy as np\nend = time.time() + {s}\n"
        "A = np.random.default_rng(0).standard_normal((300, 300))\n"
        "while time.time() < end:\n    A = np.tanh(A @ A)"
    ),
}


def works(samples: int, out: Path) -> dict[str, list[str]]:
    """The command line of each work."""
    python, gpdm = sys.executable, str(Path(sys.executable).with_name("gpdm"))
    walk = [str(CMU / "07" / "07_01.amc"), "--asf", str(CMU / "07" / "07.asf")]
    predict = (
        f"import sys, time; sys.path.insert(0, {str(HERE)!r}); import predict\n"
        "m = predict.walk_model(); x0 = m.X_[0][-1]\n"
        f"t = time.perf_counter(); m.simulate(x0, 1000); m.sample(x0, 60, {samples}, seed=0)\n"
    )
    sparse = (
        f"import sys; sys.path.insert(0, {str(HERE)!r}); import scale\nscale.one(20000, 128, 1)\n"
    )
    search = (
        f"import sys; sys.path.insert(0, {str(HERE)!r})\nfrom generation import load_walk\n"
        "import gpdm\n"
        "gpdm.search(load_walk('07_01'), {'dynamics': ['rbf', 'linear+rbf']}, n_jobs=2,"
        " settings={'max_iter': 200})\n"
    )
    return {
        "fit": [gpdm, "fit", *walk, "--subsample", "2", "-o", str(out / "fit.gpdm")],
        "demo": [gpdm, "demo", "-o", str(out / "demo")],
        "predict": [python, "-c", predict],
        "sparse": [python, "-c", sparse],
        "search": [python, "-c", search],
    }


def timed(command: list[str], condition: str, neighbour: str) -> float:
    """Seconds of ``command`` under ``condition`` (busy neighbours started and stopped here)."""
    n_busy = {"idle": 0, "busy1": 1, "busy2": os.cpu_count() or 2}.get(condition)
    if condition == "pinned":
        n_busy, command = os.cpu_count() or 2, ["taskset", "-c", "0", *command]
    code = BUSY[neighbour].format(s=BUSY_LIMIT)
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "XLA_FLAGS")}
    busy = [subprocess.Popen([sys.executable, "-c", code], env=env) for _ in range(n_busy)]
    try:
        time.sleep(0.5 if busy else 0)
        start = time.perf_counter()
        subprocess.run(command, env=env, check=True, capture_output=True)
        return time.perf_counter() - start
    finally:
        for p in busy:
            p.kill()
            p.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--works", default="fit,demo,predict,sparse,search")
    parser.add_argument("--neighbour", choices=tuple(BUSY), default="python")
    parser.add_argument("--samples", type=int, default=25, help="HMC samples of 'predict'")
    args = parser.parse_args()
    print(
        f"{os.cpu_count()} cores; busy neighbours: {args.neighbour}; seconds per whole "
        "command (imports and compilation included)\n"
    )
    print("| work | " + " | ".join(CONDITIONS) + " | busy2/pinned | busy2/idle | busy1/idle |")
    print("|---|" + "---|" * (len(CONDITIONS) + 3))
    with tempfile.TemporaryDirectory() as tmp:
        commands = works(args.samples, Path(tmp))
        for name in args.works.split(","):
            t = {c: timed(commands[name], c, args.neighbour) for c in CONDITIONS}
            ratios = (t["busy2"] / t["pinned"], t["busy2"] / t["idle"], t["busy1"] / t["idle"])
            cells = [f"{t[c]:.1f}" for c in CONDITIONS] + [f"{r:.2f}" for r in ratios]
            print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
