"""Does a learned walk walk? Mean-prediction of every walk in ../shared under every learning.

For each walk (one CMU trial as one sequence at 60 Hz, ``nips62``, the default model:
first-order linear+RBF dynamics, d = 3) and each learning (constructor defaults otherwise),
fit, mean-predict 1000 steps from the last training latent point (`GPDM.simulate`), map them
to poses (`GPDM.reconstruct`) and, over the last 500 poses, issue 31's measure
(`gpdm.scores.near_and_pace`):

- ``near``: the median over those poses of the distance to the nearest training pose, over the
  median training frame-to-frame distance (good: <= 2; large: it left the data);
- ``pace``: the mean distance between generated poses 6 frames (0.1 s) apart over the same
  mean within the training frames (good: 0.75-1.33; under 0.25: frozen; large: it races).

Distances are Euclidean over all channels, in data units. Each row also says whether the fit
converged, whether a learned hyperparameter ended at the box, its seconds and iterations, and
for the default which dynamics its choice kept (`gpdm.choice`).

    OPENBLAS_NUM_THREADS=1 python benchmarks/generation.py [--walks walks|runs|07_01,35_01]
        [--learnings map,balanced,fixed,default] [--max-iter N] [--subsample K] [--frames N]

``--walks runs`` measures the ten run/jog trials of subject 35 (35_17-35_26, the CMU index's
"run/jog"), periodic motions of one to two strides each. ``--subsample 4`` (30 Hz) or ``1``
(120 Hz) and ``--frames N`` (N frames from the middle of each trial) make motions that are not
the shared files as they are (other rates, shorter stretches), for a check of the default
beyond the motions it was measured on; pace is always over 0.1 s at the rate used.

Baselines of the same measure, on the training motion itself: ``repeat`` (the last pose held:
pace 0) and ``loop`` (the training frames replayed from the start: near 0, pace 1 but for the
jump back).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

import numpy as np

import gpdm
from gpdm.scores import FROZEN, good, mean_generation, near_and_pace
from gpdm.settings import HELD_ALPHA, LEARNINGS

CMU = Path(
    os.environ.get("GPDM_CMU_DIR", Path(__file__).resolve().parents[2] / "shared/data/cmu-mocap")
)
#: every walk of ../shared (the CMU index's "walk" trials of subjects 07, 12, 16 and 35)
WALKS = (
    *("07_01", "07_02", "07_05", "07_09", "07_10", "07_11", "12_01", "12_02", "16_15"),
    *(f"35_{i:02d}" for i in range(1, 17)),
)
#: the run/jog trials of ../shared (subject 35), held out from every choice of the default
RUNS = tuple(f"35_{i}" for i in range(17, 27))
N_STEPS, TAIL = 1000, 500


#: the frame rate of the CMU files
CMU_RATE = 120.0


def load_walk(trial: str, subsample: int = 2, frames: int | None = None) -> np.ndarray:
    """CMU ``trial`` at ``CMU_RATE / subsample`` (60 Hz by default), encoded as ``nips62``:
    ``Y (T, 62)``; with ``frames``, that many from the middle of the trial."""
    subject = trial.split("_")[0]
    motion = gpdm.mocap.load_amc(CMU / subject / f"{subject}.asf", CMU / subject / f"{trial}.amc")
    Y = gpdm.mocap.PoseEncoder(preset="nips62").fit_transform(motion.subsample(subsample))
    if frames is None or frames >= len(Y):
        return Y
    first = (len(Y) - frames) // 2
    return Y[first : first + frames]


def at_box(model: gpdm.GPDM) -> list[str]:
    """Names of the learned hyperparameters that ended within 0.1% of the box."""
    settings = model.state_.settings
    low, high = settings.hyper_bounds
    held = settings.method == "fixed" or HELD_ALPHA.get(settings.dynamics_choice) is not None
    names = [*([] if held else [f"a{i + 1}" for i in range(model.alpha_.size)]), "b2", "b3"]
    values = [*([] if held else model.alpha_), *model.beta_[1:]]
    return [n for n, v in zip(names, values) if v <= low * 1.001 or v >= high / 1.001]


def run(trial: str, learning: str, max_iter: int | None, subsample: int, frames) -> dict:
    Y, rate = load_walk(trial, subsample, frames), CMU_RATE / subsample
    settings = {} if learning == "default" else {"learning": learning}
    if max_iter is not None:
        settings["max_iter"] = max_iter
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gpdm.JitterWarning)
        model = gpdm.GPDM(**settings).fit(Y, rate=rate)
    seconds = time.perf_counter() - start
    generated = mean_generation(model, model.X_[0][-1], N_STEPS, TAIL)
    return {
        **near_and_pace(generated, Y, rate),
        "choice": model.state_.settings.dynamics_choice,
        "converged": bool(model.converged_),
        "at_box": at_box(model),
        "seconds": seconds,
        "n_iter": model.n_iter_,
        "frames": len(Y),
    }


def baselines(trial: str, subsample: int, frames) -> dict[str, dict[str, float]]:
    Y, rate = load_walk(trial, subsample, frames), CMU_RATE / subsample
    loop = np.concatenate([Y] * (-(-N_STEPS // len(Y))))[N_STEPS - TAIL : N_STEPS]
    repeat = np.repeat(Y[-1:], TAIL, axis=0)
    return {"repeat": near_and_pace(repeat, Y, rate), "loop": near_and_pace(loop, Y, rate)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--walks", default="walks", help="'walks', 'runs' or trials separated by commas"
    )
    parser.add_argument("--learnings", default=",".join((*LEARNINGS, "default")))
    parser.add_argument("--max-iter", type=int, default=None, help="default: the setting's")
    parser.add_argument(
        "--subsample", type=int, default=2, help="keep every K-th frame of 120 Hz (default 2)"
    )
    parser.add_argument(
        "--frames", type=int, default=None, help="fit only this many frames from each middle"
    )
    args = parser.parse_args()
    learnings = args.learnings.split(",")
    print("| walk | frames | " + " | ".join(learnings) + " | repeat | loop |")
    print("|---|---|" + "---|" * (len(learnings) + 2))
    totals, frozen = dict.fromkeys(learnings, 0), dict.fromkeys(learnings, 0)
    walks = {"walks": WALKS, "runs": RUNS}.get(args.walks) or args.walks.split(",")
    for trial in walks:
        cells, frames = [], 0
        for learning in learnings:
            r = run(trial, learning, args.max_iter, args.subsample, args.frames)
            frames = r["frames"]
            totals[learning] += good(r)
            frozen[learning] += r["pace"] < FROZEN
            flags = ("" if r["converged"] else " nc") + (
                f" box:{','.join(r['at_box'])}" if r["at_box"] else ""
            )
            cells.append(
                f"{r['near']:.2f} / {r['pace']:.2f}{' ✓' if good(r) else ''} "
                f"({r['choice'] + '; ' if r['choice'] else ''}{r['seconds']:.0f} s, "
                f"{r['n_iter']} it{flags})"
            )
        base = baselines(trial, args.subsample, args.frames)
        cells += [f"{b['near']:.2f} / {b['pace']:.2f}" for b in base.values()]
        print(f"| {trial} | {frames} | " + " | ".join(cells) + " |", flush=True)
    print()
    print(
        "cells: near / pace (✓ good: near <= 2, pace 0.75-1.33), the default's dynamics "
        "choice, fit seconds, iterations;"
    )
    print("nc = not converged (max_iter reached); box: hyperparameters at the box")
    for learning, n in totals.items():
        print(
            f"{learning}: good on {n} of {len(walks)}, frozen (pace < {FROZEN}) on "
            f"{frozen[learning]}"
        )


if __name__ == "__main__":
    main()
