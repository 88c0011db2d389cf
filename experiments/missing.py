"""§3.4 / Fig. 4: learning a GPDM from a walk with missing frames and filling them in.

Data: CMU 07_01 at 60 Hz (158 frames, ``nips62``, 62 channels; the paper's walk has 157).
The paper removes 50 consecutive frames and does not say which; we remove frames [54, 104)
(0-based, half-open: the middle of the walk), as ``benchmarks/missing.py`` does. That
benchmark's ``run_gap``, ``figure``, model settings and baselines are reused here unchanged:

- GPDMs (3-D latent space, 500 L-BFGS iterations, gpdm's two-stage learning for gaps over 15
  frames, as the paper's subsample-then-restart scheme): ``MAP lin+RBF`` and ``MAP linear``,
  the paper's MAP learning (hyperparameters in the reference's box [1e-6, 1e6]), and
  ``bal lin+RBF``, TPAMI's balanced GPDM (``balance="auto"``, box [1e-6, 1e4]);
- baselines: a cubic spline of each channel in time (the paper's comparison) and k nearest
  neighbours in motion space (k chosen on artificial gaps of the observed frames).

Measured: the RMS over the missing frames of each frame's error norm over the 62 channels
(``common.frame_errors``, degrees for angles). Cases: the paper's 50-frame gap; the short
gaps for which the paper says spline initialisation alone works (10 and 15 frames, at 25%,
45% and 65% of the walk; single-stage learning there); and the 50-frame gap learned in one
stage (``two_stage_gaps=False``: spline-initialised latents only), where the paper says that
fails. The paper reports no error numbers for §3.4, only that both of its Fig. 4 models give
estimates "visually indistinguishable from the ground truth". Writes ``fig4_missing.png``
(four channels over time: ground truth, the GPDM estimates, the spline) and ``missing.json``.

    python experiments/missing.py [--max-iter 500] [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import importlib.util
import time
import warnings

import common

import gpdm


def load_benchmark():
    """``benchmarks/missing.py`` as a module (by path: its name is this script's name)."""
    path = common.ROOT / "benchmarks" / "missing.py"
    spec = importlib.util.spec_from_file_location("benchmark_missing", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


bench = load_benchmark()
PAPER_GAP = (54, 50)
SHORT = (10, 15)  # "good results for short missing segments (e.g., 10-15 frames)"
METHODS = (*bench.MODELS, "spline", "k-NN")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-iter", type=int, default=500)
    parser.add_argument(
        "--quick", action="store_true", help="only the paper's 50-frame gap; writes nothing"
    )
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    _, encoder, Y = common.load_trial("07_01")
    T = len(Y)
    cases = [PAPER_GAP]
    if not args.quick:
        cases += [(int(f * T), L) for L in SHORT for f in (0.25, 0.45, 0.65)]
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gpdm.JitterWarning)
        for i, (start, length) in enumerate(cases):
            row, fills, missing = bench.run_gap(Y, start, length, args.max_iter)
            rows.append(row)
            if i == 0 and not args.quick:
                common.OUT.mkdir(parents=True, exist_ok=True)
                bench.figure(Y, encoder.channels_, fills, missing, common.OUT / "fig4_missing.png")
            print(f"gap {row['gap']}: done at {time.perf_counter() - t0:.0f} s", flush=True)
        one_stage = {}
        if not args.quick:  # the paper's gap learned in one stage, from spline-initialised latents
            row, _, _ = bench.run_gap(Y, *PAPER_GAP, args.max_iter, two_stage_gaps=False)
            one_stage = {name: row[name] for name in bench.MODELS}

    print(
        f"\nCMU 07_01, 60 Hz, nips62: {T} frames x {Y.shape[1]} channels; RMS over the missing "
        "frames of the per-frame error norm (paper: no numbers, 'visually indistinguishable')"
    )
    print(f"{'gap':>12} {'len':>4} " + " ".join(f"{m:>12}" for m in METHODS) + "   k")
    for row in rows:
        print(
            f"{row['gap']:>12} {row['length']:>4} "
            + " ".join(f"{row[m]:12.2f}" for m in METHODS)
            + f"  {row['k']:>2}"
        )
    if one_stage:
        start, length = PAPER_GAP
        print(
            f"{f'[{start}, {start + length})':>12} {length:>4} "
            + " ".join(f"{one_stage[m]:12.2f}" for m in bench.MODELS)
            + "   (single stage: spline-initialised latents, no subsampled first stage)"
        )
    seconds = time.perf_counter() - t0
    print(f"\n{seconds:.0f} s")
    if args.quick:  # a partial run: docs/results keeps the numbers of the last full one
        return
    common.save_numbers(
        "missing",
        {
            "data": f"CMU 07_01, 60 Hz, nips62, {T} frames x {Y.shape[1]} channels",
            "error": "RMS over the missing frames of the per-frame error norm over the channels",
            "max_iter": args.max_iter,
            "models": {
                name: {"settings": settings, "hyper_bounds": list(bounds)}
                for name, (settings, bounds) in bench.MODELS.items()
            },
            "paper": {
                "gap": "50 consecutive frames of the 157-frame walk (position not given)",
                "numbers": None,
                "claim": "two-stage learning; lin+RBF and linear dynamics both give estimates "
                "visually indistinguishable from the ground truth; spline initialisation "
                "alone works for 10-15 missing frames and fails on long gaps",
            },
            "cases": rows,
            "single_stage_paper_gap": one_stage,
            "seconds": seconds,
        },
    )


if __name__ == "__main__":
    main()
