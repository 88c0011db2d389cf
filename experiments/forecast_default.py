"""§3.3 forecasting with every learning at the constructor's defaults (no per-kernel choice).

The protocol of `experiments/forecast.py` (CMU 07_01 at 60 Hz, ``nips62``; learn from frames
0-129; from each test frame t = 130-149 forecast the pose 8 frames ahead from the 10 frames
ending at t; RMS over the test frames of the per-frame Euclidean error), with
``GPDM(learning=L)`` and nothing else set: first-order linear+RBF dynamics, d = 3, the default
``max_iter``; each forecast as the library makes it by default (the map's mean averaged over
256 latent paths drawn from the dynamics, ``model.forecast(window, 8)``), mean-predicted as
the paper does (``samples=0``) and, as the paper's second row, that prediction optimised
(``model.forecast(window, 8, optimize=True)``). Beside it, from the same frames:
repeating the current pose and the nearest-training-frame lookup (`selection.lookup`), and
the best setting of the per-kernel table in ``docs/results.md`` when the default learning was
asked for (TPAMI's fixed α, mean-prediction, 25.78).

    python experiments/forecast_default.py [--learnings map,well_posed]

Writes ``docs/results/forecast_default.json``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import common
import numpy as np
from selection import AHEAD, N_TRAIN, WINDOW, lookup

import gpdm
from gpdm.scores import forecast_error, forecast_starts, frame_errors, rms
from gpdm.settings import DEFAULT_LEARNING, LEARNINGS

#: what the default learning was asked to reach (issue 11): the best per-kernel setting of
#: docs/results.md when it was asked, TPAMI's fixed α with linear+RBF at 500 iterations
ASKED = 25.78


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--learnings",
        default=",".join(LEARNINGS),
        help="refit only these; the others' numbers are kept from docs/results/"
        "forecast_default.json",
    )
    args = parser.parse_args(argv)
    chosen = args.learnings.split(",")
    unknown = sorted(set(chosen) - set(LEARNINGS))
    if unknown:
        parser.error(f"--learnings: unknown {unknown}; expected some of {', '.join(LEARNINGS)}")
    saved = common.OUT / "forecast_default.json"
    kept = json.loads(saved.read_text())["learnings"] if saved.exists() else {}
    begin = time.perf_counter()
    _, _, Y = common.load_trial("07_01")
    starts = forecast_starts(len(Y), N_TRAIN, AHEAD, WINDOW)
    numbers = {
        "default": DEFAULT_LEARNING,
        "repeat": rms(frame_errors(Y[starts], Y[np.add(starts, AHEAD)])),
        "lookup": lookup(Y[:N_TRAIN], Y, starts),
        "asked": ASKED,
        "learnings": {k: v for k, v in kept.items() if k not in chosen},
    }
    columns = ("averaged", "mean-prediction", "optimisation", "fit s", "iterations", "converged")
    print(f"| learning | {' | '.join(columns)} |")
    print("|---|---|---|---|---|---|---|")
    for learning in chosen:
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", gpdm.JitterWarning)
            model = gpdm.GPDM(learning=learning).fit(Y[:N_TRAIN])
        seconds = time.perf_counter() - start
        averaged = forecast_error(model, Y, starts, AHEAD, WINDOW)
        error = forecast_error(model, Y, starts, AHEAD, WINDOW, samples=0)
        optimised = forecast_error(model, Y, starts, AHEAD, WINDOW, optimize=True)
        numbers["learnings"][learning] = {
            "averaged": averaged,
            "forecast": error,
            "optimised": optimised,
            "seconds": seconds,
            "n_iter": model.n_iter_,
            "converged": bool(model.converged_),
        }
        mark = " (default)" if learning == DEFAULT_LEARNING else ""
        print(
            f"| {learning}{mark} | {averaged:.2f} | {error:.2f} | {optimised:.2f} | "
            f"{seconds:.0f} | {model.n_iter_} | {model.converged_} |",
            flush=True,
        )
    print(f"| repeat the current pose | {numbers['repeat']:.2f} | | | | | |")
    print(f"| nearest training frame, 8 later | {numbers['lookup']:.2f} | | | | | |")
    fitted = numbers["learnings"]
    numbers["learnings"] = {k: fitted[k] for k in LEARNINGS if k in fitted}  # in their order
    numbers["seconds"] = time.perf_counter() - begin
    common.save_numbers("forecast_default", numbers)


if __name__ == "__main__":
    main()
