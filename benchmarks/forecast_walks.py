"""§3.3's forecast on every walk of ../shared, with the default model, beside two baselines.

For each walk (one CMU trial at 60 Hz, ``nips62``, as `generation.py` loads it) learn
``GPDM()`` from the first 130 frames; from each of the next 20 frames t forecast the pose 8
frames ahead from the 10 frames ending at t (`GPDM.forecast` as it forecasts by default, the
map's mean averaged over sampled latent paths, and by mean-prediction, ``samples=0``; or,
with ``--optimize``, the mean-prediction optimised) — the protocol of
`experiments/forecast_default.py`, which runs it on 07_01.
Error: RMS over those frames of the per-frame Euclidean error over all channels (data units).
Baselines from the same frames: the nearest-training-frame lookup (the training frame nearest
the current pose, and the one 8 after it) and repeating the current pose.

    OPENBLAS_NUM_THREADS=1 python benchmarks/forecast_walks.py [--walks 07_01,35_01] [--optimize]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from generation import WALKS, load_walk
from selection import AHEAD, N_TRAIN, WINDOW, lookup

import gpdm
from gpdm.scores import frame_errors, rms

N_STARTS = 20


def run(trial: str, optimize: bool) -> dict[str, float]:
    Y = load_walk(trial)
    starts = list(range(N_TRAIN, min(len(Y) - AHEAD, N_TRAIN + N_STARTS)))
    model = gpdm.GPDM().fit(Y[:N_TRAIN])
    ways = {"gpdm": {"optimize": True} if optimize else {}, "mean": {"samples": 0}}
    errors = {way: [] for way in ways}
    for t in starts:
        for way, options in ways.items():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", gpdm.JitterWarning)
                guess = model.forecast(Y[t - WINDOW + 1 : t + 1], AHEAD, **options)[-1]
            errors[way].append(frame_errors(guess, Y[t + AHEAD]))
    return {
        **{way: rms(e) for way, e in errors.items()},
        "lookup": lookup(Y[:N_TRAIN], Y, starts),
        "repeat": rms(frame_errors(Y[starts], Y[np.add(starts, AHEAD)])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--walks", default=",".join(WALKS))
    parser.add_argument("--optimize", action="store_true", help="optimise each forecast (§3.2)")
    args = parser.parse_args()
    begin = time.perf_counter()
    first = "GPDM(), optimised" if args.optimize else "GPDM()"
    print(f"| walk | {first} | mean-prediction | lookup | repeat |\n|---|---|---|---|---|")
    rows = {}
    for trial in args.walks.split(","):
        rows[trial] = r = run(trial, args.optimize)
        best = min(r, key=r.get)
        cells = [f"**{v:.2f}**" if k == best else f"{v:.2f}" for k, v in r.items()]
        print(f"| {trial} | " + " | ".join(cells) + " |", flush=True)
    mean = {k: np.mean([r[k] for r in rows.values()]) for k in rows[trial]}
    print("| average | " + " | ".join(f"{v:.2f}" for v in mean.values()) + " |")
    wins = {way: sum(r[way] < r["lookup"] for r in rows.values()) for way in ("gpdm", "mean")}
    print(
        f"\n{first} below the lookup on {wins['gpdm']} of {len(rows)} walks, mean-prediction "
        f"on {wins['mean']}; {time.perf_counter() - begin:.0f} s"
    )


if __name__ == "__main__":
    main()
