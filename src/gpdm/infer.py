"""Inference with a learned model held: latents of new sequences, forecasts, fills, optimised paths.

Each function takes a `gpdm.state.FittedState` and checked arrays (the estimator `gpdm.GPDM`
checks what users pass) and minimises through `gpdm.optimize`:

- `new_sequence_nll`: ``-ln p(Ỹ, X̃ | training)`` of a new sequence, the objective of
  `infer_latents` (paper §2, "Multiple sequences"), built from the objective's named terms;
- `optimize_trajectory`: a trajectory of maximal density after a fixed history (§3.2);
- `forecast` (§3.3) and `fill_missing` (§3.4).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .errors import InputError
from .init import gaps, interpolate_in_time
from .kernels import map_cross, map_gram
from .objective import Structure, latent_prior, scale_jacobian
from .optimize import minimize_points
from .predict import (
    Predictor,
    conditional_nll,
    pairs_nll,
    reconstruct_jit,
    sample_paths_jit,
    simulate_jit,
    trajectory_nll,
)
from .state import FittedState

#: how `new_sequence_nll` scores the observed poses of a new sequence
LIKELIHOODS = ("mean", "joint")
#: the latent paths a forecast's poses are averaged over (`forecast`), when none is given
FORECAST_SAMPLES = 256


def check_likelihood(likelihood) -> None:
    """Raise an `InputError` unless ``likelihood`` is one of `LIKELIHOODS`."""
    if likelihood not in LIKELIHOODS:
        raise InputError(
            f"likelihood: expected one of {', '.join(map(repr, LIKELIHOODS))}, got {likelihood!r}"
        )


# ----------------------------------------------------------------- objectives of new points


def pose_misfit(
    X: jnp.ndarray, p: Predictor, Y_obs: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(½ Σ_t ‖(ỹ_t - μ_Y(x_t)) w‖², 0)``: how far the map's mean at ``X (T, d)`` misses poses.

    Minimised alone, the least-squares projection of poses onto the latent space, frame by
    frame (it starts `new_sequence_nll` near the data); times ``β3``, the data term of
    `new_sequence_nll`'s ``likelihood="mean"``. The second value is a zero jitter, for the
    calling convention of the densities.
    """
    R = map_residual(map_cross(X, p.map.inputs, p.beta), p, Y_obs)
    return 0.5 * jnp.sum(R * R), jnp.zeros(())


def map_residual(K_cross: jnp.ndarray, p: Predictor, Y_obs: jnp.ndarray) -> jnp.ndarray:
    """``(Ỹ - μ_Y) W`` on the channels in the map term (``p.channels``), ``(T, D_map)``, for
    centred poses ``Y_obs (T, D)`` and the cross kernel ``K_cross (T, N_obs)`` of their
    latent points with the training ones."""
    return (p.in_map(Y_obs) - K_cross @ p.in_map(p.map.weights)) * p.in_map(p.w)


def new_sequence_nll(
    X_new: jnp.ndarray,
    p: Predictor,
    s: Structure,
    Y_obs: jnp.ndarray,
    observed: tuple[int, ...] | None,
    balance: float,
    likelihood: str,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(-ln p(Ỹ, X̃ | training), jitter)`` for a new sequence, the model fixed.

    With ``X̃ = X_new (T, d)`` and its observed centred poses ``Ỹ = Y_obs``, the value is

        [map term] - T_obs Σ ln w_k
        + b [-ln p(pairs of X̃ | training pairs) + priors on the start of X̃]

    (without dynamics, ``b`` times the unit Gaussian prior on every point of ``X̃``): the
    objective's `scale_jacobian` and `latent_prior` with the dynamics term conditioned on the
    training pairs. The map term is, for ``likelihood="joint"``,
    ``-ln N(Ỹ W | k_Y(X̃) K_Y⁻¹ Y W, S_Y ⊗ I)`` with the map's full conditional covariance
    ``S_Y``: then the value is ``L(training + new) - L(training)`` for the objective ``L`` of
    Eq. 15 with full kernel matrices over both sequences (§2). For ``likelihood="mean"`` it is
    ``-ln N(Ỹ W | μ_Y(X̃) W, β3⁻¹ I)``: each pose scored against the map's mean with the map's
    noise variance only, so a pose the map explains poorly cannot be made cheap by moving its
    point to where ``σ²_Y`` is large. ``observed`` indexes the frames of ``Y_obs`` into
    ``X_new`` (None: all); ``s`` holds the dynamics settings.
    """
    check_likelihood(likelihood)
    X_obs = X_new if observed is None else X_new[np.asarray(observed)]
    if likelihood == "mean":
        misfit, jit_y = pose_misfit(X_obs, p, Y_obs)
        n_values = p.in_map(Y_obs).size
        L_map = p.beta[2] * misfit + 0.5 * n_values * jnp.log(2.0 * math.pi / p.beta[2])
    else:
        K_cross = map_cross(X_obs, p.map.inputs, p.beta)
        R = map_residual(K_cross, p, Y_obs)
        L_map, jit_y = conditional_nll(map_gram(X_obs, p.beta), K_cross, p.map.inverse, R)
    L_map = L_map + scale_jacobian(X_obs.shape[0], p.in_map(p.w))
    L_dyn, jit_x = latent_prior(X_new, s.sequence(X_new.shape[0])), jnp.zeros(())
    if s.kernel is not None:
        pairs, jit_x = pairs_nll(p, s, X_new)
        L_dyn = L_dyn + pairs
    return L_map + balance * L_dyn, jnp.maximum(jit_y, jit_x)


#: ``((value, jitter), ∂value/∂X_new)`` of `new_sequence_nll`
new_sequence_value_and_grad = jax.jit(
    jax.value_and_grad(new_sequence_nll, has_aux=True),
    static_argnames=("s", "observed", "balance", "likelihood"),
)
#: ``((value, 0), ∂value/∂X)`` of `pose_misfit`
pose_misfit_value_and_grad = jax.jit(jax.value_and_grad(pose_misfit, has_aux=True))
#: ``((value, jitter), ∂value/∂X_new)`` of `gpdm.predict.trajectory_nll`
trajectory_value_and_grad = jax.jit(
    jax.value_and_grad(trajectory_nll, has_aux=True), static_argnames="s"
)


# ----------------------------------------------------------------- algorithms


def nearest_latents(
    Y_new: np.ndarray,
    missing: np.ndarray | None,
    Y_train: np.ndarray,
    X_train: np.ndarray,
    w: np.ndarray,
) -> np.ndarray:
    """Initial latents of a new sequence: the latent point of the nearest training pose.

    Each observed frame of ``Y_new (T, D)`` (centred) takes the latent point of the training
    pose ``Y_train (N_obs, D)`` nearest in the ``W``-scaled distance ``‖(y - y') w‖`` (the
    metric of the map GP's likelihood). Returns ``(n_observed, d)`` for the observed frames
    (``missing (T,)`` False, or all frames).
    """
    seen = slice(None) if missing is None else ~missing
    A, B = Y_new[seen] * w, Y_train * w
    dist = np.sum(A * A, 1)[:, None] - 2.0 * A @ B.T + np.sum(B * B, 1)[None, :]
    return X_train[np.argmin(dist, axis=1)]


def gap_paths(state: FittedState, X: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """``X (T, d)`` with each gap's points the dynamics' mean path from the points before it.

    Gaps (the runs of ``mask`` True) are taken in time order; each one that has ``order``
    frames before it is filled by mean-prediction (`gpdm.predict.simulate`, §3.1) from those
    frames' points (observed ones, or an earlier gap's path). A gap at the very start keeps
    its rows of ``X``. None when the model has no dynamics or no gap can be filled so.
    """
    if state.structure.kernel is None:
        return None
    out, order, filled = np.array(X, dtype=np.float64), state.order, False
    for a, b in gaps(mask):
        if a >= order:
            start = jnp.asarray(out[a - order : a])
            out[a:b] = np.asarray(simulate_jit(state.predictor, state.dynamics, start, b - a))
            filled = True
    return out if filled else None


def optimize_trajectory(
    state: FittedState, history: np.ndarray, X0: np.ndarray, max_iter: int
) -> np.ndarray:
    """The points after ``history (h, d)`` maximising the trajectory density, from ``X0 (n, d)``.

    The training latents and hyperparameters stay fixed (§3.2); the result's density is never
    below that of ``X0``.
    """
    fixed = jnp.asarray(history)
    p, s = state.predictor, state.dynamics
    return minimize_points(
        lambda X: trajectory_value_and_grad(X, p, s, fixed), X0, max_iter=max_iter
    ).X


def new_sequence_starts(
    state: FittedState, Yc: np.ndarray, mask: np.ndarray | None, max_iter: int
) -> list[np.ndarray]:
    """Starts ``(T, d)`` for the latent points of a new sequence of centred poses ``Yc (T, D)``.

    Each observed frame starts at the latent point of the nearest training pose
    (`nearest_latents`), refined by least squares on the map's mean (`pose_misfit`). Missing
    frames (``mask`` True) have two starts: a cubic spline in time through those points, and
    the dynamics' mean path through each gap from the points before it (`gap_paths`; left
    out when there is none). Across a gap in a cycle the spline cuts through the inside of the
    loop and can end in a worse optimum than the path along it.
    """
    p = state.predictor
    Y_obs = jnp.asarray(Yc if mask is None else Yc[~mask])
    X_train, Y_train = state.observed_frames()
    in_map = state.structure.in_map  # the channels the map's likelihood counts
    X_seen = nearest_latents(in_map(Yc), mask, in_map(Y_train), X_train, in_map(state.w))
    X_seen = minimize_points(
        lambda X: pose_misfit_value_and_grad(X, p, Y_obs), X_seen, max_iter=max_iter
    ).X
    if mask is None:
        return [X_seen]
    X0 = np.zeros((len(Yc), state.latent_dim))
    X0[~mask] = X_seen
    X0 = interpolate_in_time(X0, mask)
    paths = gap_paths(state, X0, mask)
    return [X0] if paths is None else [X0, paths]


def infer_latents(
    state: FittedState,
    Yc: np.ndarray,
    mask: np.ndarray | None,
    X0: np.ndarray | None,
    likelihood: str,
    max_iter: int,
) -> np.ndarray:
    """Latent points ``(T, d)`` of a new sequence of centred poses ``Yc (T, D)``.

    Minimises `new_sequence_nll` with the model held, from ``X0`` or, with ``X0=None``, from
    each of `new_sequence_starts`; of several optima the one with the lowest objective.
    """
    p, s = state.predictor, state.dynamics
    observed = None if mask is None else tuple(int(i) for i in np.flatnonzero(~mask))
    Y_obs = jnp.asarray(Yc if mask is None else Yc[~mask])
    starts = new_sequence_starts(state, Yc, mask, max_iter) if X0 is None else [X0]
    balance = state.structure.balance
    optima = [
        minimize_points(
            lambda X: new_sequence_value_and_grad(X, p, s, Y_obs, observed, balance, likelihood),
            X,
            max_iter=max_iter,
        )
        for X in starts
    ]
    return min(optima, key=lambda o: o.value).X


def forecast(
    state: FittedState,
    Yc: np.ndarray,
    mask: np.ndarray | None,
    horizon: int,
    optimize: bool,
    likelihood: str,
    max_iter: int,
    samples: int,
    seed: int,
) -> np.ndarray:
    """Poses ``(horizon, D)`` in data units after the centred observed poses ``Yc (T, D)``.

    Infers the observed frames' latents (`infer_latents`), then from the last ``order`` of
    them either mean-predicts ``horizon`` points (``samples=0``), optionally optimising that
    prediction with all inferred latents as the fixed history (`optimize_trajectory`), or
    draws ``samples`` latent paths (`gpdm.predict.sample_paths`, random key ``seed``). The
    points are mapped by the map's mean given the training and the observed poses
    (`FittedState.predictor_given`); over drawn paths the poses are averaged, a Monte Carlo
    estimate of each future frame's expected pose ``E[μ_Y(x_{t+h})]``.
    """
    history = infer_latents(state, Yc, mask, None, likelihood, max_iter)
    start = history[-state.order :]
    p = state.predictor_given(history, Yc, mask)
    if optimize or not samples:
        X = np.asarray(simulate_jit(state.predictor, state.dynamics, start, horizon))
        if optimize:
            X = optimize_trajectory(state, history, X, max_iter)
        return np.asarray(reconstruct_jit(p, X)[0])
    key = jax.random.key(seed)
    paths = sample_paths_jit(state.predictor, state.dynamics, start, horizon, key, samples)
    poses = reconstruct_jit(p, paths.reshape(samples * horizon, -1))[0]
    return np.asarray(poses.reshape(samples, horizon, -1).mean(axis=0))


def fill_missing(
    state: FittedState, Y: np.ndarray, mask: np.ndarray, likelihood: str, max_iter: int
) -> np.ndarray:
    """``Y (T, D)`` (data units) with the frames where ``mask`` is True estimated as ``μ_Y(x)``.

    A training sequence (the same observed values and mask) uses its learned latents, and the
    map's mean given the training data, its own observed frames among them. Any other sequence
    first gets latents from `infer_latents`, and its missing frames are the map's mean given
    the training poses and its observed ones (`FittedState.predictor_given`). Observed frames
    are returned as they are.
    """
    filled = np.array(Y, dtype=np.float64)
    if not mask.any():
        return filled
    Yc = np.where(mask[:, None], 0.0, Y - state.mean)
    X, p = state.training_latents(Yc, mask), state.predictor
    if X is None:
        X = infer_latents(state, Yc, mask, None, likelihood, max_iter)
        p = state.predictor_given(X, Yc, mask)
    filled[mask] = np.asarray(reconstruct_jit(p, X[mask])[0])
    return filled
