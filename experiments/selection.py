"""The §3.3 setting choice redone through `gpdm.search`: pick kernel and learning on a
validation split, then forecast the test frames with the model chosen.

Data and protocol as `experiments/forecast.py` (CMU 07_01 at 60 Hz, ``nips62``, 3-D latent
space, first-order dynamics, windows of 10 frames, 8 frames ahead, mean-prediction):

- the search: frames 0-129, of which the last 30 are held out (``validation=30/130``), so
  every setting is learned from frames 0-99 and forecasts from frames 100-121 (targets
  108-129), as forecast.py's validation split; the grid is dynamics linear, rbf, linear+rbf
  × learning map, balanced (in the box 1e-6..1e4, as ``common.LEARNING``), and TPAMI's
  fixed α for linear+rbf: 7 settings, ``max_iter`` 500;
- the test: the best setting refitted on frames 0-129 (the search's refit) forecasts from
  frames 130-149 (targets 138-157). Every setting's test error is printed too (each refitted
  on frames 0-129), so that the choice can be judged, with "repeat the current pose" and a
  nearest-training-frame lookup (the training frame nearest the current pose, answered with
  the frame 8 after it) as baselines.

    python experiments/selection.py [--max-iter 500] [--jobs 2]
"""

from __future__ import annotations

import argparse
import time

import common
import numpy as np

import gpdm
from gpdm.kernels import TPAMI_ALPHA
from gpdm.scores import forecast_error, forecast_starts, frame_errors, rms

N_TRAIN, AHEAD, WINDOW = 130, 8, 10
GRID = [
    {
        "dynamics": ["linear", "rbf", "linear+rbf"],
        "learning": ["map"],
    },
    {
        "dynamics": ["linear", "rbf", "linear+rbf"],
        "learning": ["balanced"],
        "hyper_bounds": [(1e-6, 1e4)],
    },
    {"dynamics": ["linear+rbf"], "learning": ["fixed"], "fix_dynamics": [TPAMI_ALPHA]},
]


def lookup(Y_train: np.ndarray, Y: np.ndarray, starts: list[int]) -> float:
    """RMS error of answering the frame ``AHEAD`` after the training frame nearest y_t."""
    candidates = Y_train[: len(Y_train) - AHEAD]
    answers = []
    for t in starts:
        nearest = int(np.argmin(np.linalg.norm(candidates - Y[t], axis=1)))
        answers.append(Y_train[nearest + AHEAD])
    return rms(frame_errors(np.array(answers), Y[np.add(starts, AHEAD)]))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-iter", type=int, default=500)
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    _, _, Y = common.load_trial("07_01")
    result = gpdm.search(
        Y[:N_TRAIN],
        GRID,
        validation=30 / N_TRAIN,
        score="forecast",
        horizon=AHEAD,
        window=WINDOW,
        settings={"max_iter": args.max_iter, "latent_dim": 3},
        n_jobs=args.jobs,
    )
    searched = time.perf_counter() - start
    starts = forecast_starts(len(Y), N_TRAIN, AHEAD, WINDOW)
    print(f"CMU 07_01, 60 Hz: search on frames 0-{N_TRAIN - 1} ({searched:.0f} s)")
    print()
    print("| dynamics | learning | validation (frames 100-121) | test (frames 130-149) |")
    print("|---|---|---|---|")
    for record in result.records:
        settings = {k: v for k, v in record.items() if k in result.names and v is not None}
        if settings == {**result.best}:
            model = result.model  # the search's refit on frames 0-129
        else:
            model = gpdm.GPDM(max_iter=args.max_iter, latent_dim=3, **settings).fit(Y[:N_TRAIN])
        test = forecast_error(model, Y, starts, AHEAD, WINDOW)
        mark = "**" if settings == result.best else ""
        print(
            f"| {record['dynamics']} | {record['learning']} | {mark}{record['forecast']:.2f}"
            f"{mark} | {mark}{test:.2f}{mark} |"
        )
    repeat = rms(frame_errors(Y[starts], Y[np.add(starts, AHEAD)]))
    print(f"| repeat the current pose | | | {repeat:.2f} |")
    print(f"| nearest training frame, 8 later | | | {lookup(Y[:N_TRAIN], Y, starts):.2f} |")
    print()
    print(f"chosen (bold): {', '.join(f'{k}={v}' for k, v in result.best.items())}")
    print(f"{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
