"""Held-out scores of a fitted GPDM: forecast, fill and generation (lower is better).

- `forecast_error` (the §3.3 protocol): from each start t, the model sees the ``window``
  frames ending at t, infers their latents with the model held (`GPDM.forecast`) and
  mean-predicts ``horizon`` frames; the error is the Euclidean norm over the channels of the
  pose predicted for t + horizon, RMS over the starts.
- `fill_error` (the §3.4 / TPAMI Table 2 protocol): in a held-out segment, a gap of ``gap``
  frames is missing at each of several positions and filled (by `GPDM.fill_missing`, the
  segment a new sequence, or by any other fill such as a baseline's); the error is the RMS
  over the gap's frames of each frame's Euclidean norm, averaged over the positions.
- `generation_measure` (issue 31's measure): mean-predict ``n_steps`` from a sequence's last
  latent point and map the last ``tail`` points to poses. ``pace`` (`pace`) is the mean
  distance between poses `stride` frames apart (0.1 s: 6 frames at 60 Hz) over the same mean
  within the training sequences, ``near`` (`near`) the median distance to the nearest
  training pose over the median training frame-to-frame distance, and
  ``generation = max(near / 2, |ln pace| / ln(4/3))``: at most 1 exactly when ``near <= 2``
  and ``3/4 <= pace <= 4/3`` (`good`: near the data, neither slowed nor racing). A pace
  below `AT_REST` counts as `AT_REST` (the score is then about 48).

Distances are in data units over all channels.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from .errors import InputError
from .linalg import JitterWarning
from .predict import reconstruct_jit
from .runtime import compute
from .validate import as_sequences

#: the scores `gpdm.search` knows by name
SCORES = ("forecast", "fill", "generation")
#: TPAMI Table 2's margins: observed frames kept on each side of a fill gap
FILL_MARGIN = 4
#: TPAMI Table 2's count of gap positions per segment
FILL_POSITIONS = 12
#: the time between the poses `pace` compares, in seconds (issue 31: 6 frames at 60 Hz)
PACE_SECONDS = 0.1
#: the frame rate assumed where a model's is not known (a pose matrix): CMU's at 60 Hz
DEFAULT_RATE = 60.0
#: the ``pace`` counted as motion come to rest in `near_and_pace`'s score
AT_REST = 1e-6
#: a ``pace`` below this is frozen (issue 31)
FROZEN = 0.25
#: issue 31's "good" generation: ``near`` at most `NEAR_GOOD`, ``pace`` within
#: ``[1/PACE_GOOD, PACE_GOOD]`` (`near_and_pace`'s ``generation`` is then at most 1)
NEAR_GOOD, PACE_GOOD = 2.0, 4 / 3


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


def frame_steps(P: np.ndarray, stride: int = 1) -> np.ndarray:
    """Distances ``(T - stride,)`` between the poses of ``P (T, D)`` ``stride`` frames apart."""
    P = np.asarray(P)
    n = max(len(P) - stride, 0)
    return np.linalg.norm(P[stride : stride + n] - P[:n], axis=1)


def frames(seconds: float, rate: float | None = None) -> int:
    """``round(seconds x rate)``: the frames in ``seconds`` at ``rate`` frames per second
    (`DEFAULT_RATE` when None)."""
    rate = DEFAULT_RATE if rate is None else float(rate)
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"rate: expected a positive frame rate in frames per second, got {rate}")
    return round(seconds * rate)


def stride(rate: float | None = None) -> int:
    """The frames `pace` looks across at ``rate`` frames per second: ``round(0.1 s x rate)``,
    at least 1 (`DEFAULT_RATE` when None)."""
    return max(1, frames(PACE_SECONDS, rate))


#: entries of the generated-by-training distance matrix `nearest_distances` holds at a time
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


def pace(
    generated: np.ndarray, Y: np.ndarray | Sequence[np.ndarray], rate: float | None = None
) -> float:
    """How fast poses ``generated (n, D)`` move against training poses ``Y (T, D)`` (or a list
    of training sequences): the mean distance between generated poses `stride` frames apart
    (0.1 s at ``rate``, `DEFAULT_RATE` when None) over the same mean within each training
    sequence (none across their joins). 1: the training motion's pace; 0: at rest."""
    k = stride(rate)
    sequences = as_sequences(Y, "Y", finite=False)
    training = np.concatenate([frame_steps(y, k) for y in sequences])
    moved = frame_steps(generated, k)
    if not len(training) or not len(moved):
        raise InputError(
            f"pace: compares poses {k} frames apart; got {len(generated)} generated frames and "
            f"training sequences of {', '.join(str(len(y)) for y in sequences)}: give more frames"
        )
    return float(np.mean(moved) / np.mean(training))


def near(generated: np.ndarray, Y: np.ndarray | Sequence[np.ndarray]) -> float:
    """How close poses ``generated (n, D)`` stay to training poses ``Y (T, D)`` (or a list of
    training sequences): the median distance to the nearest training pose over the median
    training frame-to-frame distance (taken within each sequence). 0: on the data."""
    sequences = as_sequences(Y, "Y", finite=False)
    steps = np.concatenate([frame_steps(y) for y in sequences])
    nearest = nearest_distances(np.asarray(generated), np.concatenate(sequences))
    return float(np.median(nearest) / np.median(steps))


def near_and_pace(
    generated: np.ndarray, Y: np.ndarray | Sequence[np.ndarray], rate: float | None = None
) -> dict[str, float]:
    """`near`, `pace` and their score ``generation`` (module docstring) of poses
    ``generated (n, D)`` against training poses ``Y`` (one array or a list of sequences)."""
    n, p = near(generated, Y), pace(generated, Y, rate)
    spread = abs(math.log(max(p, AT_REST))) / math.log(PACE_GOOD)
    return {"near": n, "pace": p, "generation": max(n / NEAR_GOOD, spread)}


def good(figures: dict[str, float]) -> bool:
    """Issue 31's good generation: `near_and_pace`'s ``near`` at most `NEAR_GOOD` and
    ``pace`` within ``[1/PACE_GOOD, PACE_GOOD]``."""
    return figures["near"] <= NEAR_GOOD and 1 / PACE_GOOD <= figures["pace"] <= PACE_GOOD


@compute
def training_poses(state) -> list[np.ndarray]:
    """The training poses of a `gpdm.state.FittedState` in data units, ``(T_i, D)`` per
    sequence, a missing frame's pose the map's mean at its latent point: what a generation
    is measured against."""
    out = []
    for j, (Y, X) in enumerate(zip(state.Y, state.X, strict=True)):
        poses = np.asarray(Y) + state.mean
        if state.missing is not None and state.missing[j].any():
            filled = np.asarray(reconstruct_jit(state.predictor, np.asarray(X))[0])
            poses = np.where(state.missing[j][:, None], filled, poses)
        out.append(poses)
    return out


#: issue 31's motion that rests at its end: over its last `REST_SECONDS` it moves at under
#: `REST_PACE` of its own pace (`local_pace`)
REST_SECONDS, REST_PACE = 0.3, 0.5


def local_pace(y: np.ndarray, t: int, rate: float | None = None) -> float:
    """How fast the training poses ``y (T, D)`` move around frame ``t``: the mean distance
    between poses `stride` frames apart within the `REST_SECONDS` of frames around ``t`` (the
    window kept inside the sequence at its ends), over that mean over all of ``y``. A motion
    rests at its end when this is under `REST_PACE` at its last frame (a golf swing ends
    standing)."""
    k = stride(rate)
    width = max(k + 1, frames(REST_SECONDS, rate))
    low = min(max(t - width // 2, 0), max(len(y) - width, 0))
    return float(np.mean(frame_steps(y[low : low + width], k)) / np.mean(frame_steps(y, k)))


def rests_at_end(y: np.ndarray, rate: float | None = None) -> bool:
    """Whether the training poses ``y (T, D)`` come to rest at their end (issue 31): over the
    last `REST_SECONDS` they move at under `REST_PACE` of their pace (`local_pace`)."""
    return local_pace(y, len(y) - 1, rate) < REST_PACE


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
    rate: float | None = None,
) -> dict[str, float]:
    """`near_and_pace` of `mean_generation` against poses ``Y`` (one array or a list) at
    ``rate`` frames per second."""
    return near_and_pace(mean_generation(model, x_start, n_steps, tail), Y, rate)
