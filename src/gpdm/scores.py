"""Held-out scores of a fitted GPDM: forecast, fill and generation (lower is better).

- `forecast_error` (the §3.3 protocol): from each start t, the model sees the ``window``
  frames ending at t, infers their latents with the model held (`GPDM.forecast`) and
  mean-predicts ``horizon`` frames; the error is the Euclidean norm over the channels of the
  pose predicted for t + horizon, RMS over the starts.
- `fill_error` (the §3.4 / TPAMI Table 2 protocol): in a held-out segment, a gap of ``gap``
  frames is missing at each of several positions and filled (by `GPDM.fill_missing`, the
  segment a new sequence, or by any other fill such as a baseline's); the error is the RMS
  over the gap's frames of each frame's Euclidean norm, averaged over the positions.
- `generation_measure` (issue 11's measure): mean-predict ``n_steps`` from a sequence's last
  latent point and map the last ``tail`` points to poses. ``near`` is the median distance of
  those poses to the nearest training pose over the median training frame-to-frame distance,
  ``motion`` the mean generated frame-to-frame distance over the mean training one, and
  ``generation = max(near / 2, |ln motion| / ln(4/3))``: at most 1 exactly when
  ``near <= 2`` and ``3/4 <= motion <= 4/3`` (near the data, neither frozen nor racing).
  A motion below `FROZEN` counts as `FROZEN` (frozen: the score is then about 48 whatever
  the rounding left of the motion).

Distances are in data units over all channels.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from .errors import InputError
from .linalg import JitterWarning
from .validate import as_sequences

#: the scores `gpdm.search` knows by name
SCORES = ("forecast", "fill", "generation")
#: TPAMI Table 2's margins: observed frames kept on each side of a fill gap
FILL_MARGIN = 4
#: TPAMI Table 2's count of gap positions per segment
FILL_POSITIONS = 12
#: the ``motion`` below which a generation is frozen (`near_and_motion`)
FROZEN = 1e-6
#: issue 11's "good" generation: ``near`` at most `NEAR_GOOD`, ``motion`` within
#: ``[1/MOTION_GOOD, MOTION_GOOD]`` (`near_and_motion`'s ``generation`` is then at most 1)
NEAR_GOOD, MOTION_GOOD = 2.0, 4 / 3


def frame_errors(predicted: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """Euclidean norm over the channels of each frame's error ``(T,)``."""
    return np.linalg.norm(np.asarray(predicted) - np.asarray(actual), axis=-1)


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def forecast_error(
    model,
    Y: np.ndarray,
    starts: Sequence[int],
    horizon: int = 8,
    window: int = 10,
    optimize: bool = False,
    samples: int | None = None,
) -> float:
    """RMS over ``starts`` of the error of the pose forecast ``horizon`` frames after each
    (``model.forecast``: averaged over ``samples`` latent paths, its default when None;
    mean-prediction with ``samples=0``; with ``optimize`` the mean-prediction optimised).

    ``Y (T, D)`` holds the frames the forecasts see (from ``max(0, t - window + 1)`` to t) and
    their targets ``Y[t + horizon]``; every ``t + horizon < T``.
    """
    errors = []
    for t in starts:
        observed = Y[max(0, t - window + 1) : t + 1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", JitterWarning)
            predicted = model.forecast(observed, horizon, optimize, samples=samples)[-1]
        errors.append(frame_errors(predicted, Y[t + horizon]))
    return rms(errors)


def forecast_starts(T: int, first: int, horizon: int, window: int) -> list[int]:
    """Starts ``first .. T - horizon - 1`` (each with ``window`` frames before it, counted
    from 0); an error if there are none."""
    starts = list(range(max(first, window - 1), T - horizon))
    if not starts:
        raise InputError(
            f"forecast: a held-out part of {T - first} frames leaves no start with a target "
            f"{horizon} frames ahead (and {window} frames to see); give longer held-out data, "
            "a smaller horizon or window, or another score"
        )
    return starts


def fill_positions(T: int, gap: int) -> list[int]:
    """First missing frame of each gap of ``gap`` frames in a segment of ``T`` frames: up to
    `FILL_POSITIONS` evenly spread, `FILL_MARGIN` observed frames kept on each side."""
    last = T - FILL_MARGIN - gap
    if gap < 1 or last < FILL_MARGIN:
        raise InputError(
            f"fill: a gap of {gap} frames needs segments of at least {gap + 2 * FILL_MARGIN} "
            f"frames ({FILL_MARGIN} observed on each side), got {T}; give a smaller gap or "
            "longer held-out data"
        )
    return sorted({round(k) for k in np.linspace(FILL_MARGIN, last, FILL_POSITIONS)})


def fill_error(fill, Y: np.ndarray, gap: int) -> float:
    """Mean over the gap positions (`fill_positions`) of the RMS error of the filled frames
    of segment ``Y (T, D)``. ``fill(Y, mask)`` returns ``Y`` with the frames where ``mask``
    is True estimated (it must not read them), e.g. ``model.fill_missing``, which takes the
    segment as a new sequence; its JitterWarnings are silenced."""
    errors = []
    for k in fill_positions(len(Y), gap):
        mask = np.zeros(len(Y), dtype=bool)
        mask[k : k + gap] = True
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", JitterWarning)
            filled = fill(Y, mask)
        errors.append(rms(frame_errors(filled[mask], Y[mask])))
    return float(np.mean(errors))


def frame_steps(P: np.ndarray) -> np.ndarray:
    """Frame-to-frame distances ``(T - 1,)`` of poses ``P (T, D)``."""
    return np.linalg.norm(np.diff(P, axis=0), axis=1)


#: entries of the generated-by-training distance matrix `near_and_motion` holds at a time
DISTANCE_BLOCK = 1 << 22


def nearest_distances(P: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """The distance ``(n,)`` of each pose of ``P (n, D)`` to its nearest pose of ``Y (T, D)``,
    in blocks of rows that hold at most `DISTANCE_BLOCK` distances at a time."""
    rows = max(1, DISTANCE_BLOCK // len(Y))
    y2 = np.sum(Y**2, axis=1)
    out = []
    for a in range(0, len(P), rows):
        B = P[a : a + rows]
        sq = np.sum(B**2, axis=1)[:, None] - 2 * B @ Y.T + y2[None]
        out.append(np.sqrt(np.maximum(sq, 0.0)).min(axis=1))
    return np.concatenate(out)


def near_and_motion(
    generated: np.ndarray, Y: np.ndarray | Sequence[np.ndarray]
) -> dict[str, float]:
    """``near``, ``motion`` and ``generation`` (module docstring) of poses ``generated (n, D)``
    against training poses ``Y (T, D)``, or a list of training sequences (their frame-to-frame
    distances taken within each, none across the joins)."""
    sequences = as_sequences(Y, "Y", finite=False)
    steps = np.concatenate([frame_steps(y) for y in sequences])
    nearest = nearest_distances(np.asarray(generated), np.concatenate(sequences))
    near = float(np.median(nearest) / np.median(steps))
    motion = float(np.mean(frame_steps(generated)) / np.mean(steps))
    spread = abs(math.log(max(motion, FROZEN))) / math.log(MOTION_GOOD)
    return {"near": near, "motion": motion, "generation": max(near / NEAR_GOOD, spread)}


def reconstructed_training(model) -> list[np.ndarray]:
    """The map's mean at each training sequence's latents, ``(T_i, D)`` each: the model's own
    reconstruction of its training motion (the reference of ``own``)."""
    return [np.asarray(model.reconstruct(X)[0]) for X in model.X_]


def mean_generation(model, x_start: np.ndarray, n_steps: int = 1000, tail: int = 500) -> np.ndarray:
    """The poses (the map's mean) of the last ``tail`` of ``n_steps`` mean-predicted latent
    points from ``x_start`` (the last ``order`` latents of a training sequence)."""
    X = model.simulate(x_start, n_steps)
    return model.reconstruct(X[-tail:])[0]


def generation_measure(
    model,
    Y: np.ndarray | Sequence[np.ndarray],
    x_start: np.ndarray,
    n_steps: int = 1000,
    tail: int = 500,
) -> dict[str, float]:
    """`near_and_motion` of `mean_generation` against poses ``Y`` (one array or a list)."""
    return near_and_motion(mean_generation(model, x_start, n_steps, tail), Y)
