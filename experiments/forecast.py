"""§3.3 forecasting table: predict the pose 8 frames ahead on the held-out end of the walk.

Data: CMU 07_01 at 60 Hz (158 frames, ``nips62``, 62 channels). Each GPDM (first order,
linear, RBF and linear+RBF dynamics, RBF map, 3-D latent space) is learned from frames 0-129.
For every test frame t = 130 ... 149 (all frames whose target t + 8 exists, targets 138-157):

1. the latent points of the ``--window`` frames ending at t, Y[t-W+1 : t+1], are inferred
   with the model fixed (``model.infer_latents``: the window as a new sequence, its poses
   scored against the map's mean, ``--likelihood mean``, or with the map's full joint
   likelihood, ``--likelihood joint``). Only frames up to t are used; for t close to 130 the
   window contains training frames, which is allowed (they were observed).
2. **mean-prediction**: ``model.simulate`` 8 steps from the window's last latent point;
   **optimisation**: that prediction optimised by ``model.optimize_trajectory`` with the
   window's latents as the fixed history (this is ``model.forecast(window, 8, samples=0)`` and
   ``model.forecast(window, 8, optimize=True)``; the library's default forecast averages over
   sampled paths instead, `experiments/forecast_default.py`).
3. the 8th predicted latent point is mapped to a pose (``model.reconstruct``).

Error: the Euclidean norm of the predicted pose's error over the 62 channels (degrees for
angles, the root's velocities in the data's units), RMS over the 20 test frames. The trivial
forecast "repeat the current pose" (y_t for y_{t+8}) is printed beside. Also recorded: how well
the inferred latents reconstruct the window's own frames (RMS over the starts of the RMS
per-frame error norm of ``model.reconstruct`` at the window's latents).

Model settings are chosen on a validation split inside the training frames: learn from
frames 0-99, forecast from frames 100-121 (targets 108-129), and pick for each kernel the
setting with the smallest mean of its two validation errors; the test frames are not used for
the choice (all settings' test numbers are still printed, so nothing is hidden).

Writes ``docs/results/forecast.json`` (``forecast_joint.json`` with ``--likelihood joint``).

    python experiments/forecast.py [--window 10] [--max-iter 500] [--likelihood mean|joint]
                                   [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
import warnings

import common
import numpy as np

import gpdm

N_TRAIN = 130
AHEAD = 8
KERNELS = ("linear", "rbf", "linear+rbf")
PAPER = {
    "mean-prediction": {"linear": 59.69, "rbf": 48.72, "linear+rbf": 36.74},
    "optimisation": {"linear": 58.32, "rbf": 45.89, "linear+rbf": 31.97},
}
#: the learning settings compared (``common.LEARNING``) and the kernels each applies to
SETTINGS = {
    "MAP": KERNELS,
    "balanced": KERNELS,
    "fixed alpha": ("linear+rbf",),  # TPAMI's fixed α exist for linear+RBF only
}


def forecasts(model, Y, starts, window, infer_iter, likelihood):
    """Predicted poses ``AHEAD`` frames after each start, ``(mean-prediction, optimised)``, and
    the RMS over the starts of the window's reconstruction error (per-frame norm)."""
    mean, opt, fit = [], [], []
    given = dict(likelihood=likelihood, max_iter=infer_iter)
    for t in starts:
        observed = Y[max(0, t - window + 1) : t + 1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", gpdm.JitterWarning)
            history = model.infer_latents(observed, **given)
            mean.append(model.forecast(observed, AHEAD, samples=0, **given)[-1])
            opt.append(model.forecast(observed, AHEAD, optimize=True, **given)[-1])
        fit.append(common.rms(common.frame_errors(model.reconstruct(history)[0], observed)))
    return np.array(mean), np.array(opt), common.rms(fit)


def evaluate(Y, n_train, starts, setting, window, max_iter, infer_iter, likelihood):
    """RMS errors ``{kernel: (mean-prediction, optimisation, window reconstruction)}``."""
    targets = Y[np.asarray(starts) + AHEAD]
    errors = {}
    for kernel in SETTINGS[setting]:
        model = common.fit(Y[:n_train], setting, max_iter, dynamics=kernel)
        mean, opt, reconstruction = forecasts(model, Y, starts, window, infer_iter, likelihood)
        errors[kernel] = (
            common.rms(common.frame_errors(mean, targets)),
            common.rms(common.frame_errors(opt, targets)),
            reconstruction,
        )
    return errors


def table(results, chosen, repeat) -> str:
    """The Markdown table: the paper's numbers, ours (setting chosen per kernel), repeat."""
    names = {"linear": "linear", "rbf": "RBF", "linear+rbf": "lin+RBF"}
    lines = ["| | " + " | ".join(names[k] for k in KERNELS) + " |", "|---" * 4 + "|"]
    for what, col in (("mean-prediction", 0), ("optimisation", 1)):
        lines.append(
            f"| paper, {what} | " + " | ".join(f"{PAPER[what][k]:.2f}" for k in KERNELS) + " |"
        )
        cells = [
            f"{results[chosen[k]]['test'][k][col]:.2f}" if k in chosen else "-" for k in KERNELS
        ]
        lines.append(f"| **ours, {what}** | " + " | ".join(f"**{c}**" for c in cells) + " |")
    lines.append(
        "| repeat the current pose | " + " | ".join(f"{repeat:.2f}" for _ in KERNELS) + " |"
    )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--window", type=int, default=10, help="observed frames per forecast")
    parser.add_argument("--max-iter", type=int, default=500)
    parser.add_argument("--infer-iter", type=int, default=500, help="L-BFGS steps of inference")
    parser.add_argument(
        "--likelihood", default="mean", choices=("mean", "joint"), help="of infer_latents"
    )
    parser.add_argument("--quick", action="store_true", help="only fixed alpha; writes nothing")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    _, _, Y = common.load_trial("07_01")
    test_starts = list(range(N_TRAIN, len(Y) - AHEAD))
    val_train, val_starts = 100, list(range(100, N_TRAIN - AHEAD))

    repeat_test = common.rms(common.frame_errors(Y[test_starts], Y[np.add(test_starts, AHEAD)]))
    repeat_val = common.rms(common.frame_errors(Y[val_starts], Y[np.add(val_starts, AHEAD)]))
    settings = ["fixed alpha"] if args.quick else list(SETTINGS)
    results = {}
    for setting in settings:
        results[setting] = {
            split: evaluate(
                Y, n, starts, setting, args.window, args.max_iter, args.infer_iter, args.likelihood
            )
            for split, n, starts in (
                ("validation", val_train, val_starts),
                ("test", N_TRAIN, test_starts),
            )
        }
        print(f"{setting}: done at {time.perf_counter() - t0:.0f} s", flush=True)

    # per kernel, the setting with the smallest validation error (mean of both predictions)
    chosen = {
        k: min(
            (s for s in results if k in results[s]["test"]),
            key=lambda s: np.mean(results[s]["validation"][k]),
        )
        for k in KERNELS
        if any(k in results[s]["test"] for s in results)
    }
    print(
        f"\nCMU 07_01, 60 Hz, nips62: train frames 0-{N_TRAIN - 1}, forecasts {AHEAD} frames "
        f"ahead from frames {test_starts[0]}-{test_starts[-1]} (window {args.window} frames)"
    )
    print(
        "setting chosen on the validation split: "
        + ", ".join(f"{k}: {v}" for k, v in chosen.items())
    )
    print()
    print(table(results, chosen, repeat_test))
    print("\nall settings (mean-prediction / optimisation):")
    for setting, r in results.items():
        for split in ("validation", "test"):
            cells = "  ".join(f"{k}: {v[0]:6.2f} / {v[1]:6.2f}" for k, v in r[split].items())
            print(f"  {setting:12} {split:10} {cells}")
    print(f"  repeat the current pose: validation {repeat_val:.2f}, test {repeat_test:.2f}")
    seconds = time.perf_counter() - t0
    print(f"\n{seconds:.0f} s")
    if args.quick:  # a partial run: docs/results keeps the numbers of the last full one
        return
    common.save_numbers(
        "forecast" if args.likelihood == "mean" else f"forecast_{args.likelihood}",
        {
            "window": args.window,
            "likelihood": args.likelihood,
            "max_iter": args.max_iter,
            "chosen": chosen,
            "results": results,
            "repeat": {"validation": repeat_val, "test": repeat_test},
            "paper": PAPER,
            "test_starts": [test_starts[0], test_starts[-1]],
            "seconds": seconds,
        },
    )


if __name__ == "__main__":
    main()
