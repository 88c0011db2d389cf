"""TPAMI Tables 1 and 2: every learning of the three-walker model, its kernels and its fills.

Training (TPAMI §5 without its fourth walker, CMU 10_04, which no public copy has): CMU 35_02
frames 55-338, 12_01 frames 22-328 and 16_15 frames 62-342 (1-based, inclusive), each
subsampled ×4 (30 Hz), ``wang50`` encoding (50 channels), three sequences of one 3-D latent
space, first-order linear+RBF dynamics, learned by every learning of `gpdm.settings.LEARNINGS`
with the constructor's defaults otherwise (the default learning is marked).

- **Table 1**: the signal-to-noise ratio and characteristic length scale of both kernels,
  SNR(α) = sqrt((α1 + α3) α4), CLS(α) = α2^(-1/2), SNR(β) = sqrt(β1 β3), CLS(β) = β2^(-1/2).
- **Table 2**: frames 1-200 of each test trial subsampled ×4 (50 frames); in each of 12
  windows frames k..k+30 (1-based, k = 5..16) are missing and filled by
  ``model.fill_missing`` (the trial is a new sequence: its latents are inferred with the
  model held). Error: the RMS over the missing frames of each frame's Euclidean error over
  the 50 channels, averaged over the 12 windows. Baselines in the same run: a cubic spline
  per channel, and k-NN-15 (the 15 training stretches whose 3 frames before and after best
  match the window's, averaged). Test trials here: 35_03, 12_02 (subjects seen in training),
  07_01, 07_02 (new subjects); TPAMI's other four (16_21, 12_03, 08_01, 08_02) come from
  `gpdm.datasets.cmu` where a network is available and are skipped with a note otherwise.

Writes ``docs/results/tpami.json`` and ``tpami.png`` (the latent trajectories of each learning).

    python experiments/tpami.py [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import time
import warnings

import common
import numpy as np
from matplotlib.figure import Figure

import gpdm
from gpdm.init import interpolate_in_time
from gpdm.scores import fill_error
from gpdm.settings import DEFAULT_LEARNING, LEARNINGS

#: training trials and their frames (1-based, inclusive)
TRAIN = {"35_02": (55, 338), "12_01": (22, 328), "16_15": (62, 342)}
TEST_HERE = ("35_03", "12_02", "07_01", "07_02")
TEST_ELSEWHERE = ("16_21", "12_03", "08_01", "08_02")
GAP, CONTEXT, K = 31, 3, 15


def motion(trial: str, download: bool = False) -> gpdm.mocap.Motion:
    return gpdm.datasets.cmu(trial, data_dir=common.CMU, download=download, progress=False)


def training_data(encoder: gpdm.mocap.PoseEncoder) -> list[np.ndarray]:
    """The three training walks at 30 Hz, encoded (the encoder is fitted on them)."""
    return encoder.fit_transform([motion(t)[a - 1 : b].subsample(4) for t, (a, b) in TRAIN.items()])


def test_data(encoder: gpdm.mocap.PoseEncoder) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Frames 1-200 at 30 Hz of each test trial that can be had, and why the others cannot."""
    tests, missing = {}, {}
    for trial in TEST_HERE + TEST_ELSEWHERE:
        try:
            tests[trial] = encoder.transform(motion(trial, trial in TEST_ELSEWHERE)[0:200:4])
        except (OSError, gpdm.InputError) as exc:
            missing[trial] = " ".join(str(exc).split())[:160]
    return tests, missing


def knn_fill(train: list[np.ndarray], Y: np.ndarray, mask: np.ndarray, k: int = K) -> np.ndarray:
    """k-NN in motion space: the mean of the ``k`` training stretches of the gap's length whose
    `CONTEXT` frames before and after match the gap's (least squares over those frames)."""
    a = int(np.flatnonzero(mask)[0])
    b = a + int(mask.sum())
    context = np.vstack([Y[a - CONTEXT : a], Y[b : b + CONTEXT]])
    scored = []
    for S in train:
        for s in range(CONTEXT, len(S) - (b - a) - CONTEXT + 1):
            around = np.vstack([S[s - CONTEXT : s], S[s + b - a : s + b - a + CONTEXT]])
            scored.append((float(np.sum((around - context) ** 2)), s, S))
    scored.sort(key=lambda c: c[0])
    out = Y.copy()
    out[a:b] = np.mean([S[s : s + b - a] for _, s, S in scored[:k]], axis=0)
    return out


def fill_errors(fill, tests: dict[str, np.ndarray]) -> dict[str, float]:
    """Table 2's error of ``fill(Y, mask)`` per test trial, and their average: on the 50
    frames of a trial, `gpdm.scores.fill_positions` places the 31-frame gap at frames
    k..k+30 for k = 5..16 (1-based), TPAMI's 12 windows."""
    out = {trial: fill_error(fill, Y, GAP) for trial, Y in tests.items()}
    out["average"] = float(np.mean([out[t] for t in tests]))
    return out


def kernel_table(model: gpdm.GPDM) -> dict[str, float]:
    """Table 1's SNR and CLS of both kernels (module docstring)."""
    a, b = model.alpha_, model.beta_
    return {
        "snr_alpha": math.sqrt((a[0] + a[2]) * a[3]),
        "cls_alpha": 1 / math.sqrt(a[1]),
        "snr_beta": math.sqrt(b[0] * b[2]),
        "cls_beta": 1 / math.sqrt(b[1]),
    }


def learn(train: list[np.ndarray], learning: str, max_iter: int | None) -> tuple[gpdm.GPDM, float]:
    settings = {"learning": learning} | ({} if max_iter is None else {"max_iter": max_iter})
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gpdm.JitterWarning)
        model = gpdm.GPDM(latent_dim=3, dynamics="linear+rbf", **settings).fit(train)
    return model, time.perf_counter() - start


def at_box(model: gpdm.GPDM) -> list[str]:
    low, high = model.state_.settings.hyper_bounds
    named = [(f"alpha{i + 1}", v) for i, v in enumerate(model.alpha_)]
    named += [(f"beta{i + 1}", v) for i, v in enumerate(model.beta_)]
    return [n for n, v in named if v <= low * 1.001 or v >= high / 1.001]


def figure(models: dict[str, gpdm.GPDM]) -> Figure:
    fig = Figure(figsize=(3.2 * len(models), 3.4), dpi=100)
    for i, (name, model) in enumerate(models.items(), start=1):
        ax = fig.add_subplot(1, len(models), i, projection="3d")
        gpdm.plots.latent_trajectories(model.X_, ax=ax)
        ax.set_title(name, fontsize=9)
    fig.tight_layout()
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 iterations, writes nothing")
    parser.add_argument(
        "--learnings",
        default=",".join(LEARNINGS),
        help="refit only these; the others' numbers are kept from docs/results/tpami.json "
        "(the figure is redrawn only when every learning is refitted)",
    )
    args = parser.parse_args()
    chosen = args.learnings.split(",")
    unknown = sorted(set(chosen) - set(LEARNINGS))
    if unknown:
        parser.error(f"--learnings: unknown {unknown}; expected some of {', '.join(LEARNINGS)}")
    kept, kept_seconds = {}, 0.0
    if set(chosen) != set(LEARNINGS):
        before = json.loads((common.OUT / "tpami.json").read_text())
        kept = before["learnings"]
        refitted = sum(n["seconds"] + n["fill_seconds"] for k, n in kept.items() if k in chosen)
        kept_seconds = before["seconds"] - refitted
    start = time.perf_counter()
    encoder = gpdm.mocap.PoseEncoder(preset="wang50")
    train = training_data(encoder)
    tests, unavailable = test_data(encoder)
    numbers = {
        "train": {t: len(Y) for t, Y in zip(TRAIN, train)},
        "test": list(tests),
        "unavailable": unavailable,
        "default": DEFAULT_LEARNING,
        "baselines": {
            "KNN-15": fill_errors(lambda Y, m: knn_fill(train, Y, m), tests),
            "spline": fill_errors(interpolate_in_time, tests),
        },
        "learnings": {},
    }
    models = {}
    for learning in LEARNINGS:
        if learning not in chosen:
            numbers["learnings"][learning] = kept[learning]
            continue
        model, seconds = learn(train, learning, 20 if args.quick else None)
        t = time.perf_counter()
        fills = fill_errors(lambda Y, m, model=model: model.fill_missing(Y, m), tests)
        numbers["learnings"][learning] = {
            **kernel_table(model),
            "fill": fills,
            "seconds": seconds,
            "fill_seconds": time.perf_counter() - t,
            "n_iter": model.n_iter_,
            "converged": bool(model.converged_),
            "at_box": at_box(model),
        }
        models[learning] = model
        print(f"{learning}: {seconds:.0f} s, fill average {fills['average']:.2f}", flush=True)
    numbers["seconds"] = time.perf_counter() - start
    if kept:  # the earlier run's time, with the refitted learnings' fits and fills replaced
        refits = (numbers["learnings"][n] for n in chosen)
        numbers["seconds"] = kept_seconds + sum(n["seconds"] + n["fill_seconds"] for n in refits)
    for name, base in numbers["baselines"].items():
        print(f"{name}: fill average {base['average']:.2f}")
    if unavailable:
        print("not available:", ", ".join(unavailable))
    if not args.quick:
        if len(models) == len(LEARNINGS):
            common.save_figure(figure(models), "tpami")
        common.save_numbers("tpami", numbers)


if __name__ == "__main__":
    main()
