"""Quality of the sparse GPDM against the exact one: objective, generation, gap filling.

Every model is learned with the constructor's defaults (the default learning, 1000
iterations; ``--learning`` picks another) and ``inducing`` = None (exact) or M = 32, 64, 128,
on:

- **TPAMI Table 2** (`experiments/tpami.py`: the three walkers 35_02, 12_01, 16_15 at 30 Hz,
  ``wang50``, three sequences of one latent space; 31-frame windows of the test trials
  35_03, 12_02, 07_01, 07_02 filled): the average fill error, beside k-NN-15 and a cubic
  spline of the same run;
- **the subject-07 walks** (07_01, 07_02, 07_05, 07_09, 07_10, 07_11 at 30 Hz, ``nips62``, six
  sequences of one latent space): issue 31's generation measure (`benchmarks/generation.py`:
  1000 mean-prediction steps from the last point of the first sequence; ``near`` and
  ``pace`` of the last 500 poses against that sequence);
- **§3.4's gap** (07_01 at 60 Hz, frames 54-103 missing, learned with the gap): the RMS error
  of the filled frames, beside the spline;
- **the subject-35 set** (all 26 trials of ``../shared`` at 30 Hz, ``nips62``, one latent
  space, about 2,900 frames): sparse models only (the exact model would need about 1 s per
  evaluation there), generation as above.

For each sparse model also its objective against the exact model's (relative difference of the
final values) and the bound's gap at its own parameters (sparse value minus the exact
objective there, over the exact objective's magnitude: 0 for a tight bound).

    python benchmarks/sparse_quality.py [--learning balanced] [--sparse-method dtc]
        [--parts table2,walks07,gap,walks35] [--sizes exact,32,64,128] [--max-iter 1000] [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "experiments"))

import tpami  # noqa: E402  (the experiment's protocol, reused)
from baselines import rms_error, spline_fill  # noqa: E402

import gpdm  # noqa: E402
from gpdm.objective import evaluate  # noqa: E402
from gpdm.runtime import compute  # noqa: E402
from gpdm.scores import generation_measure  # noqa: E402

SIZES = (None, 32, 64, 128)
PARTS = ("table2", "walks07", "gap", "walks35")
WALKS_07 = ("07_01", "07_02", "07_05", "07_09", "07_10", "07_11")


LEARNING: dict = {}  # the --learning option, as constructor settings
SPARSE: dict = {}  # the --sparse-method option, for the sparse models


def fit(Ys, M, max_iter, **kwargs) -> tuple[gpdm.GPDM, float]:
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gpdm.JitterWarning)
        sparse = {} if M is None else SPARSE
        model = gpdm.GPDM(inducing=M, max_iter=max_iter, **LEARNING, **sparse).fit(Ys, **kwargs)
    return model, time.perf_counter() - start


@compute
def bound_gap(model: gpdm.GPDM) -> float:
    """(sparse value - exact objective at the same parameters) / |exact objective|."""
    state = model.state_
    exact = evaluate(state.Y, state.X, state.alpha, state.beta, state.w, state.structure)[0]
    return (state.neg_log_posterior() - exact) / abs(exact)


def generation(model: gpdm.GPDM, Y: np.ndarray) -> dict[str, float]:
    return generation_measure(model, Y, model.X_[0][-1], rate=30.0)


def name(M) -> str:
    return "exact" if M is None else f"M = {M}"


def cmu(trials, step: int, preset: str):
    motions = [
        m.subsample(step)
        for m in gpdm.datasets.cmu(list(trials), data_dir=tpami.common.CMU, download=False)
    ]
    return gpdm.mocap.PoseEncoder(preset).fit_transform(motions)


def table2(max_iter: int | None, sizes=SIZES) -> None:
    encoder = gpdm.mocap.PoseEncoder("wang50")
    train = tpami.training_data(encoder)
    tests, _ = tpami.test_data(encoder)
    print(f"TPAMI Table 2 (three walkers, {sum(map(len, train))} frames): average fill error")
    knn = tpami.fill_errors(lambda Y, m: tpami.knn_fill(train, Y, m), tests)["average"]
    spline = tpami.fill_errors(lambda Y, m: spline_fill(np.where(m[:, None], np.nan, Y), m), tests)
    print(f"  k-NN-15 {knn:.2f}, spline {spline['average']:.2f}")
    exact_value = None
    for M in sizes:
        model, seconds = fit(train, M, max_iter)

        def fill(Y, mask, model=model):
            return model.fill_missing(np.where(mask[:, None], np.nan, Y), mask)

        error = tpami.fill_errors(fill, tests)["average"]
        extra = ""
        if M is None:
            exact_value = model.value_
        else:
            if exact_value is not None:
                change = (model.value_ - exact_value) / abs(exact_value)
                extra = f", objective {change:+.2%} of the exact"
            extra += f", bound gap {bound_gap(model):.2%}"
        print(f"  {name(M):<8} fill {error:6.2f}  ({seconds:.0f} s, {model.n_iter_} it{extra})")


def walks(trials, label: str, sizes, max_iter: int | None) -> None:
    Ys = cmu(trials, 4, "nips62")
    print(f"{label} ({len(Ys)} sequences, {sum(map(len, Ys))} frames at 30 Hz): generation")
    exact_value = None
    for M in sizes:
        model, seconds = fit(Ys, M, max_iter)
        g = generation(model, Ys[0])
        extra = ""
        if M is None:
            exact_value = model.value_
        elif exact_value is not None:
            extra = (
                f", objective {(model.value_ - exact_value) / abs(exact_value):+.2%} of the exact"
            )
        if M is not None:
            extra += f", bound gap {bound_gap(model):.2%}"
        print(
            f"  {name(M):<8} near {g['near']:5.2f}  pace {g['pace']:5.2f}  "
            f"({seconds:.0f} s, {model.n_iter_} it{extra})",
            flush=True,
        )


def gap_fill(max_iter: int | None, sizes=SIZES) -> None:
    Y = cmu(["07_01"], 2, "nips62")[0]
    missing = np.zeros(len(Y), bool)
    missing[54:104] = True
    Y_obs = np.where(missing[:, None], np.nan, Y)
    spline = rms_error(spline_fill(Y_obs, missing), Y, missing)
    print(f"§3.4 gap (07_01 at 60 Hz, frames 54-103 missing): spline {spline:.2f}")
    for M in sizes:
        if M is not None and M > (~missing).sum():
            print(f"  {name(M):<8} (more than the {(~missing).sum()} observed frames)")
            continue
        model, seconds = fit(Y_obs, M, max_iter, missing=missing)
        error = rms_error(model.fill_missing(Y_obs, missing), Y, missing)
        print(
            f"  {name(M):<8} fill {error:6.2f}  ({seconds:.0f} s, {model.n_iter_} it)", flush=True
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-iter", type=int, default=None, help="default: the learning's")
    parser.add_argument("--quick", action="store_true", help="20 iterations, a smoke test")
    parser.add_argument(
        "--learning",
        choices=[n for n in gpdm.settings.LEARNINGS if n != "two_stage"],  # not sparse yet
        help="default: the default",
    )
    parser.add_argument("--sparse-method", choices=gpdm.sparse.SPARSE_METHODS)
    parser.add_argument(
        "--parts", default=",".join(PARTS), help=f"some of {','.join(PARTS)} (default all)"
    )
    parser.add_argument(
        "--sizes", help="M values, comma-separated (default 32,64,128; 'exact' for the exact)"
    )
    args = parser.parse_args()
    max_iter = 20 if args.quick else args.max_iter
    if args.learning:
        LEARNING["learning"] = args.learning
    if args.sparse_method:
        SPARSE["sparse_method"] = args.sparse_method
    sizes = SIZES
    if args.sizes:
        sizes = tuple(None if v == "exact" else int(v) for v in args.sizes.split(","))
    print(
        f"learning: {args.learning or gpdm.settings.DEFAULT_LEARNING}; sparse method: "
        f"{gpdm.Settings(inducing=8, **LEARNING, **SPARSE).sparse}"
    )
    parts = args.parts.split(",")
    if "table2" in parts:
        table2(max_iter, sizes)
    if "walks07" in parts:
        walks(WALKS_07, "subject-07 walks", sizes, max_iter)
    if "gap" in parts:
        gap_fill(max_iter, sizes)
    if "walks35" in parts:
        trials = sorted(p.stem for p in (tpami.common.CMU / "35").glob("35_*.amc"))
        walks(trials, "subject-35 walk/jog set", [M for M in sizes if M is not None], max_iter)


if __name__ == "__main__":
    main()
