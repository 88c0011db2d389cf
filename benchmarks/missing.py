"""Quality of filling missing frames: GPDM against cubic splines and k nearest neighbours.

On CMU 07_01 at 60 Hz (158 frames, ``nips62``), removes consecutive frames, learns a GPDM
with the gap and prints the RMS error of the filled frames (per-frame Euclidean norm over the
62 channels, degrees for angles; RMS over the missing frames) beside a cubic spline in time
and k-NN (see ``baselines.py``) on the same gap. Four GPDMs, each with gpdm's default
two-stage learning for gaps over 15 frames:

- ``default``: the constructor's defaults (the well-posed learning, linear+RBF dynamics, its
  own ``max_iter`` whatever ``--max-iter`` says: it stops at its optimum);
- ``MAP lin+RBF`` and ``MAP linear``: the paper's MAP learning with linear+RBF and linear
  dynamics (hyperparameters in the reference's box [1e-6, 1e6]);
- ``bal lin+RBF``: TPAMI's balanced GPDM (``balance="auto"``) with linear+RBF dynamics and the
  hyperparameters kept in [1e-6, 1e4] (noise standard deviations of at least 1% of the
  latent and scaled-pose spreads).

Cases:

- the paper's case: 50 missing frames, frames 54-103 (0-based, half-open [54, 104)), the middle
  of the walk;
- gaps of 10, 20 and 35 frames, each at three positions (starting at 25%, 45% and 65% of
  the sequence).

Writes ``fig4_missing.png`` (a few channels over time: ground truth, GPDM estimates, spline)
into the output folder (default ``benchmarks/out``).

    python benchmarks/missing.py [--out DIR] [--max-iter 500] [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from baselines import knn_fill, rms_error, spline_fill

import gpdm
from gpdm.atomic import atomic_path

CMU = Path(
    os.environ.get("GPDM_CMU_DIR", Path(__file__).resolve().parents[2] / "shared/data/cmu-mocap")
)


MODELS = {
    # the constructor's defaults (the well-posed learning), with its own max_iter
    "default": (dict(max_iter=None), (1e-6, 1e6)),
    "MAP lin+RBF": (dict(learning="map", dynamics="linear+rbf"), (1e-6, 1e6)),
    "MAP linear": (dict(learning="map", dynamics="linear"), (1e-6, 1e6)),
    "bal lin+RBF": (dict(learning="balanced", dynamics="linear+rbf"), (1e-6, 1e4)),
}


def load_walk() -> tuple[np.ndarray, tuple[str, ...]]:
    """CMU 07_01 at 60 Hz encoded as ``nips62``: ``(Y (158, 62), channel names)``."""
    motion = gpdm.datasets.cmu("07_01", data_dir=CMU, download=False).subsample(2)
    encoder = gpdm.mocap.PoseEncoder(preset="nips62")
    return encoder.fit_transform(motion), encoder.channels_


def run_gap(Y, start, length, max_iter, two_stage_gaps="auto"):
    missing = np.zeros(len(Y), bool)
    missing[start : start + length] = True
    Y_obs = np.where(missing[:, None], np.nan, Y)  # the missing frames' values are never used
    row = {"gap": f"[{start}, {start + length})", "length": length, "seconds": 0.0}
    fills = {}
    for name, (settings, bounds) in MODELS.items():
        t = time.perf_counter()
        given = {"max_iter": max_iter, "hyper_bounds": bounds, "two_stage_gaps": two_stage_gaps}
        model = gpdm.GPDM(latent_dim=3, **{**given, **settings}).fit(Y_obs, missing=missing)
        fills[name] = model.fill_missing(Y_obs, missing)
        row[name] = rms_error(fills[name], Y, missing)
        row["seconds"] += time.perf_counter() - t
    fills["spline"] = spline_fill(Y_obs, missing)
    fills["k-NN"], row["k"] = knn_fill(np.where(missing[:, None], 0.0, Y), missing)
    for name in ("spline", "k-NN"):
        row[name] = rms_error(fills[name], Y, missing)
    return row, fills, missing


STYLES = {
    "MAP lin+RBF": dict(marker="o", ls="", ms=3, color="tab:green"),
    "bal lin+RBF": dict(marker="s", ls="", ms=3, color="tab:red"),
    # drawn over the balanced squares, which it nearly coincides with on the 50-frame gap
    "MAP linear": dict(marker="x", ls="", ms=5, color="black"),
    "spline": dict(ls=":", color="gray"),
}


def figure(Y, channels, fills, missing, path):
    from matplotlib.figure import Figure

    shown = ["upperback.rx", "rhumerus.rx", "rfemur.rx", "rtibia.rx"]
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(len(shown), 1, sharex=True)
    t = np.arange(len(Y))
    for ax, name in zip(axes, shown):
        k = channels.index(name)
        ax.plot(t, Y[:, k], color="tab:blue", label="ground truth")
        for method, style in STYLES.items():
            ax.plot(t[missing], fills[method][missing, k], label=method, **style)
        ax.axvspan(t[missing][0], t[missing][-1], color="0.93")
        ax.set_ylabel(f"{name} (deg)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("frame (60 Hz)")
    fig.suptitle("CMU 07_01, 50 missing frames: estimates vs ground truth (cf. paper Fig. 4)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "out")
    parser.add_argument("--max-iter", type=int, default=500)
    parser.add_argument("--quick", action="store_true", help="only the 50-frame gap")
    args = parser.parse_args()
    Y, channels = load_walk()
    T = len(Y)
    cases = [(54, 50)]
    if not args.quick:
        cases += [(int(f * T), L) for L in (10, 20, 35) for f in (0.25, 0.45, 0.65)]
    methods = [*MODELS, "spline", "k-NN"]
    print(
        f"CMU 07_01, 60 Hz, nips62: {T} frames x {Y.shape[1]} channels; RMS error of the "
        "missing frames (per-frame norm over the channels)"
    )
    print(f"{'gap':>12} {'len':>4} " + " ".join(f"{m:>12}" for m in methods) + "   k")
    for i, (start, length) in enumerate(cases):
        row, fills, missing = run_gap(Y, start, length, args.max_iter)
        print(
            f"{row['gap']:>12} {length:>4} "
            + " ".join(f"{row[m]:12.2f}" for m in methods)
            + f"  {row['k']:>2}   (GPDM fits {row['seconds']:.0f} s)",
            flush=True,
        )
        if i == 0:
            args.out.mkdir(parents=True, exist_ok=True)
            figure(Y, channels, fills, missing, args.out / "fig4_missing.png")
    print(f"figure: {args.out / 'fig4_missing.png'}")


if __name__ == "__main__":
    main()
