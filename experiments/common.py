"""Shared helpers for the paper-reproduction experiments: data, output paths, metrics, figures.

Every experiment script imports this module first; it limits OpenBLAS to one thread (as the
benchmarks do) before NumPy is loaded.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json
import warnings
from pathlib import Path

import numpy as np

import gpdm
from gpdm.atomic import atomic_path, atomic_write
from gpdm.kernels import TPAMI_ALPHA
from gpdm.scores import frame_errors, rms  # noqa: F401 (the experiments use common.rms)

ROOT = Path(__file__).resolve().parents[1]
CMU = Path(os.environ.get("GPDM_CMU_DIR", ROOT.parent / "shared/data/cmu-mocap"))
OUT = ROOT / "docs" / "results"


#: how the experiments learn a model: name -> (GPDM keyword arguments, hyper_bounds)
LEARNING = {
    # the paper's MAP learning, in the reference implementation's box
    "MAP": ({"learning": "map"}, (1e-6, 1e6)),
    # TPAMI's balanced GPDM (dynamics term weighted by D/d), in a box that keeps the noise
    # standard deviations at 1% or more of the latent and scaled-pose spreads
    "balanced": ({"learning": "balanced"}, (1e-6, 1e4)),
    # TPAMI's fixed dynamics hyperparameters (linear+RBF), the rest MAP
    "fixed alpha": ({"learning": "fixed", "fix_dynamics": TPAMI_ALPHA}, (1e-6, 1e6)),
}


def fit(Y, learning: str, max_iter: int, *, bounds=None, **settings) -> gpdm.GPDM:
    """A 3-D GPDM of ``Y`` (an array or a list of sequences) learned as ``LEARNING[learning]``.

    ``settings`` are further (or overriding) constructor arguments, ``bounds`` overrides the
    box. JitterWarnings are silenced: the experiments report results, not each jitter.
    """
    kwargs, box = LEARNING[learning]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gpdm.JitterWarning)
        return gpdm.GPDM(
            latent_dim=3, max_iter=max_iter, hyper_bounds=bounds or box, **{**kwargs, **settings}
        ).fit(Y)


def load_trial(trial: str = "07_01", rate_divisor: int = 2):
    """A CMU trial at 120/``rate_divisor`` Hz, encoded as ``nips62``: ``(motion, encoder, Y)``.

    The paper's 60 Hz data are ``rate_divisor=2``.
    """
    motion = gpdm.datasets.cmu(trial, data_dir=CMU, download=False).subsample(rate_divisor)
    encoder = gpdm.mocap.PoseEncoder(preset="nips62")
    return motion, encoder, encoder.fit_transform(motion)


def save_figure(fig, name: str) -> Path:
    """Write a matplotlib ``Figure`` as ``docs/results/<name>.png``; returns the path."""
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, bbox_inches="tight")
    return path


def save_numbers(name: str, numbers: dict) -> Path:
    """Write an experiment's numbers as ``docs/results/<name>.json`` (read by ``run_all``)."""
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.json"
    atomic_write(path, json.dumps(numbers, indent=1) + "\n")
    return path


def spread(X: np.ndarray) -> float:
    """RMS distance of the points ``X (n, d)`` to their mean: the scale of a latent space."""
    return float(np.sqrt(np.mean(np.sum((X - X.mean(0)) ** 2, axis=1))))


def nearest_distances(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Distance of each point of ``P (n, d)`` to the nearest row of ``X (m, d)``, ``(n,)``."""
    return np.min(np.linalg.norm(P[:, None] - X[None], axis=2), axis=1)


def smoothness(X: np.ndarray) -> dict:
    """Smoothness of one latent trajectory ``(T, d)``.

    ``step_over_spread``: mean distance between consecutive points divided by the spread
    (the RMS distance of the points to their mean); ``large_jumps``: steps longer than three
    times the median step; ``max_over_median``: the longest step over the median step.
    """
    steps = np.linalg.norm(np.diff(X, axis=0), axis=1)
    median = np.median(steps)
    return {
        "step_over_spread": float(steps.mean() / spread(X)),
        "large_jumps": int(np.sum(steps > 3 * median)),
        "max_over_median": float(steps.max() / median),
    }
