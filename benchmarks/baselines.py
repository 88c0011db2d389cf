"""Baselines for filling missing frames (benchmarks only, not the library API).

- `spline_fill`: each channel interpolated in time by a cubic spline through the observed
  frames (the paper's comparison).
- `knn_fill`: nearest neighbours in motion space. For each gap of L frames, every fully
  observed stretch of the data that could stand in for it is a candidate: its ``context``
  frames before (and after, where the gap has observed frames after it) are compared with the
  frames around the gap, and the gap is filled with the mean of the k best candidates' L
  frames. k is chosen on the data: for each k in 1..5 the same procedure fills artificial gaps
  of the same length cut from the observed frames, and the k with the lowest error wins.
"""

from __future__ import annotations

import numpy as np

from gpdm.init import gaps, interpolate_in_time
from gpdm.scores import frame_errors, rms


def spline_fill(Y: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Cubic-spline interpolation of every channel of ``Y (T, D)`` over the missing frames."""
    return interpolate_in_time(Y, missing)


def _candidates(Y, missing, a, b, context):
    """Candidate fills for gap [a, b), best context match first.

    Context frames after the gap are used where some candidate has them; otherwise only the
    frames before it are compared.
    """
    T = len(Y)
    after = np.arange(b, min(T, b + context))
    after = after[~missing[after]] if after.size else after
    return _ranked(Y, missing, a, b, context, after) or _ranked(
        Y, missing, a, b, context, after[:0]
    )


def _ranked(Y, missing, a, b, context, after):
    T, L = len(Y), b - a
    before = np.arange(max(0, a - context), a)
    found = []
    for s in range(T - L + 1):
        span = np.arange(s - len(before), s + L + len(after))
        if span[0] < 0 or span[-1] >= T or missing[span].any():
            continue
        if s < b and s + L > a:  # overlaps the gap itself
            continue
        dist = np.sum((Y[s - len(before) : s] - Y[before]) ** 2)
        dist += np.sum((Y[s + L : s + L + len(after)] - Y[after]) ** 2)
        found.append((dist, s))
    found.sort()
    return [Y[s : s + L] for _, s in found]


def _fill_with_k(Y, missing, k, context):
    out = np.array(Y, dtype=np.float64)
    for a, b in gaps(missing):
        cands = _candidates(Y, missing, a, b, context)
        out[a:b] = np.mean(cands[:k], axis=0) if cands else spline_fill(Y, missing)[a:b]
    return out


def choose_k(Y: np.ndarray, missing: np.ndarray, context: int = 4, k_max: int = 5) -> int:
    """The k with the lowest error on artificial gaps cut from the observed frames."""
    rng = np.random.default_rng(0)
    lengths = [b - a for a, b in gaps(missing)]
    errors = np.zeros(k_max)
    trials = 0
    for L in lengths:
        starts = [s for s in range(len(Y) - L) if not missing[s : s + L].any()]
        for s in rng.permutation(starts)[:10]:
            test = missing.copy()
            test[s : s + L] = True
            for k in range(1, k_max + 1):
                filled = _fill_with_k(Y, test, k, context)
                errors[k - 1] += np.sum((filled[s : s + L] - Y[s : s + L]) ** 2)
            trials += 1
    return int(np.argmin(errors)) + 1 if trials else 1


def knn_fill(Y: np.ndarray, missing: np.ndarray, context: int = 4) -> tuple[np.ndarray, int]:
    """``(filled Y, k)``: the k-NN fill with k chosen on the data."""
    k = choose_k(Y, missing, context)
    return _fill_with_k(Y, missing, k, context), k


def rms_error(Y_est: np.ndarray, Y_true: np.ndarray, missing: np.ndarray) -> float:
    """RMS over the missing frames of the per-frame Euclidean error (data units)."""
    return rms(frame_errors(Y_est[missing], Y_true[missing]))
