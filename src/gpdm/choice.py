"""The well-posed learning's choice of its dynamics, per motion (``dynamics_choice="auto"``).

With α learned, the dynamics GP can explain much of a short or jittery motion's steps as
noise; its mean-prediction then contracts to a still pose or leaves the data. With α held
at a small dynamics noise (`gpdm.settings.HELD_ALPHA`: TPAMI's fixed values with a larger
noise, and TPAMI's own), the dynamics follow the training pairs, but on other walks lead off the
data (docs/default-learning.md). No one of them serves every motion, so the fit checks each
on the motion's own data, as the user's generation would be made: from each training
sequence's last ``order`` latent points it mean-predicts `N_STEPS` points, maps the last
`TAIL` to poses and scores them against the training poses (`gpdm.scores.near_and_pace` at
the data's frame rate, `gpdm.scores.DEFAULT_RATE` when not given; mean of the score
``generation`` over the sequences). It fits the candidates of `Settings.candidates` in order
(α learned first) and keeps the first whose score is at most 1 (issue 31's "good": near the
data and at its pace); when none is, the one with the lowest score (the earlier on a tie). The kept
state's settings name the candidate, and its `gpdm.state.FitInfo` holds the scores of those
fitted.

A candidate after the first whose fit fails numerically (a kernel matrix that cannot be
factorised) scores infinity and the others stand. A training sequence that rests at its end
(`gpdm.scores.rests_at_end`: its last 0.3 s move at under half its pace, as a golf swing that
ends standing) may rest there: a generation from it that comes to rest near the data is good.
A sequence too short for the check (no two frames 0.1 s apart) leaves α learned, with a
warning.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Sequence

import jax.numpy as jnp
import numpy as np

from .fit import learn
from .predict import reconstruct_jit, simulate_jit
from .runtime import compute
from .scores import NEAR_GOOD, PACE_GOOD, near_and_pace, rests_at_end, stride, training_poses
from .settings import Settings
from .state import FittedState
from .validate import check_frames

#: the check's generation: mean-predict this many points and score the last `TAIL` (issue 31)
N_STEPS, TAIL = 1000, 500


class ChoiceWarning(UserWarning):
    """The dynamics choice could not be made as asked, and a stated rule was applied."""


def learn_choosing(
    settings: Settings,
    Ys: list[np.ndarray],
    masks: list[np.ndarray] | None,
    X_init: Sequence[np.ndarray] | None = None,
    progress: bool = False,
    callback: Callable[[int, float], object] | None = None,
    rate: float | None = None,
) -> FittedState:
    """`gpdm.fit.learn` of each of ``settings.candidates``, the best kept (module docstring).

    Args and errors as `gpdm.fit.learn`; a single candidate is learned as it is. ``rate``:
    the data's frames per second, for the check's pace (None: `gpdm.scores.DEFAULT_RATE`).
    """
    min_frames = stride(rate) + 1
    candidates = settings.candidates
    check_frames(Ys, settings.order if settings.dynamics is not None else 0, "Y")
    if len(candidates) > 1 and min(len(Y) for Y in Ys) < min_frames:
        warnings.warn(
            f"dynamics_choice='auto': a sequence of {min(len(Y) for Y in Ys)} frames is too "
            f"short to check how its generation moves (at least {min_frames} needed); α is "
            "learned (dynamics_choice='learned'). Give longer sequences, or set "
            "dynamics_choice to silence this",
            ChoiceWarning,
            stacklevel=3,
        )
        candidates = ("learned",)
    tried: list[tuple[str, float]] = []
    kept = None
    for name in candidates:
        named = (
            settings.replace(dynamics_choice=name) if settings.method == "well_posed" else settings
        )
        try:
            state = learn(named, Ys, masks, X_init=X_init, progress=progress, callback=callback)
        except (ArithmeticError, np.linalg.LinAlgError):
            if not tried:  # the first candidate's failure is the fit's
                raise
            tried.append((name, np.inf))  # a numerical failure: not good, the others stand
            continue
        if len(candidates) == 1:
            return state
        tried.append((name, generation_score(state, rate)))
        if kept is None or tried[-1][1] < min(score for _, score in tried[:-1]):
            kept = state
        if tried[-1][1] <= 1:
            break
    return dataclasses.replace(kept, fit=dataclasses.replace(kept.fit, choice=tuple(tried)))


@compute
def generation_score(state: FittedState, rate: float | None = None) -> float:
    """The mean over ``state``'s training sequences of the score ``generation`` of
    `gpdm.scores.near_and_pace` (lower is better; infinite where it cannot be measured) of the
    poses of the last `TAIL` of `N_STEPS` points mean-predicted from the sequence's last
    ``order`` latent points, against the training poses (`gpdm.scores.training_poses`). A
    sequence that rests at its end (`gpdm.scores.rests_at_end`: a swing that ends standing)
    may rest: a generation from it that is not too fast scores ``near / 2`` alone."""
    reference = training_poses(state)
    values = []
    for X, y in zip(state.X, reference, strict=True):
        start = jnp.asarray(X[-state.order :])
        path = simulate_jit(state.predictor, state.dynamics, start, N_STEPS)
        generated = np.asarray(reconstruct_jit(state.predictor, path[-TAIL:])[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            figures = near_and_pace(generated, reference, rate)
            value = figures["generation"]
            if figures["pace"] <= PACE_GOOD and rests_at_end(y, rate):  # it may rest where y does
                value = figures["near"] / NEAR_GOOD
        values.append(value if np.isfinite(value) else np.inf)
    return float(np.mean(values))
