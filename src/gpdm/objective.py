"""The GPDM negative log posterior (Eqs. 11 and 15), with every normalising constant.

For latent points ``X (N, d)`` of all sequences, centred poses ``Y (N, D)``, map
hyperparameters ``β``, dynamics hyperparameters ``α`` and channel scales ``w``:

    L = L_Y + b·L_X + Σ ln β_i + Σ ln α_i + L_W

    L_Y = DN/2 ln 2π + D/2 ln|K_Y| + ½ tr(K_Y⁻¹ Y W² Yᵀ) - N Σ ln w_k            (Eq. 5)
    L_X = d M/2 ln 2π + d/2 ln|K_X| + ½ tr(K_X⁻¹ X_out X_outᵀ)                   (Eq. 9)
          + Σ_sequences (d/2 ln 2π + ½‖x_1‖²)       [order 2: + d/2 ln 2π + ½‖x_2 - x_1‖²]
    L_W = Σ_k (-ln 2 + ½ ln(2π κ²) + w_k² / (2κ²))  (half-normal prior, TPAMI Eq. 13; optional)

The well-posed learning (`gpdm.priors`) evaluates ``L`` at unit-scale latents and replaces
``Σ ln β_i + Σ ln α_i`` by its proper priors.

``b`` is the balance factor (TPAMI §4.2), ``M`` the number of dynamics pairs. Dynamics pairs
never cross a sequence boundary. Frames marked missing drop out of ``L_Y`` (N counts the
observed frames there) but keep their latent points in ``L_X``. Without dynamics (the GPLVM)
``L_X`` is an isotropic unit Gaussian on every latent point.

A sparse model (inducing inputs, `gpdm.sparse`) replaces the Gaussian terms of ``L_Y`` and
``L_X`` by Titsias's variational bounds, which equal them when the inducing inputs are the
GPs' inputs; everything else is unchanged.

The terms are named functions: :func:`map_nll` (L_Y), :func:`dynamics_nll` (L_X),
:func:`hyper_prior` (Σ ln β + Σ ln α) and :func:`w_prior` (L_W), composed by the pure JAX
:func:`neg_log_posterior_parts`; the checked public entry point is :func:`gpdm.neg_log_posterior`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from . import sparse
from .errors import InputError
from .kernels import DynamicsKernel, gemm_sq_dist, map_cross, map_gram
from .linalg import JITTER_MAX, LN2PI, CholeskyError, JitterWarning, cholesky, gaussian_nll
from .priors import Priors, prior_nll, unit_scale
from .runtime import compute
from .validate import (
    as_sequences,
    check_frames,
    check_w_prior,
    make_kernel,
    positive_float,
    positive_vector,
    resolve_balance,
    with_masks,
)

#: the inducing inputs of a sparse model: ``(U_Y (M, d), U_X (M, order·d) or None)``
Inducing = tuple[jnp.ndarray, "jnp.ndarray | None"]


@dataclass(frozen=True)
class Structure:
    """Everything static about an objective: sequence layout and model settings.

    Attributes:
        lengths: frames per sequence; the latent points are concatenated in this order.
        kernel: the dynamics kernel, or None for the GPLVM (no dynamics).
        velocity: the dynamics predict ``(x_t - x_{t-1}) / dt`` (Eq. 14) instead of ``x_t``.
        dt: the time step of velocity prediction.
        balance: the factor ``b`` on the dynamics term.
        w_prior_variance: ``κ²`` of the half-normal prior on each ``w_k``, or None for none.
        observed: indices (into the concatenated frames) of the frames whose poses enter
            ``L_Y``; None means all frames.
        sparse_method: the objective of a sparse model's GP terms, ``"vfe"`` or ``"dtc"``
            (`gpdm.sparse.sparse_nll`).
        priors: None for the paper's posterior; the well-posed learning's `gpdm.priors.Priors`
            otherwise (the latents enter at unit scale, and its priors replace ``Σ ln θ``).
        channels: the channels that enter the map term and the W prior (their poses and
            ``w_k``), or None for all; ``constant_channels="omit"`` leaves out those that are
            constant on every observed frame (`gpdm.state.moving_channels`).
    """

    lengths: tuple[int, ...]
    kernel: DynamicsKernel | None
    velocity: bool = False
    dt: float = 1.0
    balance: float = 1.0
    w_prior_variance: float | None = 1e6
    observed: tuple[int, ...] | None = None
    sparse_method: str = sparse.DEFAULT_SPARSE_METHOD
    priors: Priors | None = None
    channels: tuple[int, ...] | None = None

    @property
    def order(self) -> int:
        return 1 if self.kernel is None else self.kernel.order

    @property
    def n_frames(self) -> int:
        return sum(self.lengths)

    @property
    def offsets(self) -> np.ndarray:
        """Index of each sequence's first frame in the concatenation."""
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(int)

    def observed_index(self) -> np.ndarray:
        """Indices of the frames that enter the map term."""
        if self.observed is None:
            return np.arange(self.n_frames)
        return np.asarray(self.observed, dtype=int)

    def in_map(self, a: jnp.ndarray) -> jnp.ndarray:
        """``a[..., channels]``: the entries of the channels that enter the map term, for poses
        ``(n, D)`` or scales ``(D,)`` (``a`` itself for ``channels=None``)."""
        return a if self.channels is None else a[..., np.asarray(self.channels, dtype=int)]

    def with_map_w(self, w: jnp.ndarray, w_map: jnp.ndarray) -> jnp.ndarray:
        """``w (D,)`` with the scales of the channels in the map term replaced by ``w_map``;
        the others keep theirs (no term of the objective holds them)."""
        if self.channels is None:
            return w_map
        return w.at[np.asarray(self.channels, dtype=int)].set(w_map)

    def dynamics_index(self) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        """Index arrays of the dynamics pairs, none crossing a sequence boundary.

        Returns:
            ``(inputs, out, prev)``: ``inputs`` lists the frame index of each block of the
            dynamics input (``[t]`` for order 1, ``[t, t-1]`` for order 2); ``out`` the index
            ``t+1`` of the predicted frame and ``prev`` the index ``t`` it follows, each ``(M,)``.
        """
        order = self.order
        cur = np.concatenate(
            [o + np.arange(order - 1, n - 1) for o, n in zip(self.offsets, self.lengths)]
        ).astype(int)
        inputs = [cur - lag for lag in range(order)]
        return inputs, cur + 1, cur

    def sequence(self, n: int) -> Structure:
        """The structure of one new sequence of ``n`` latent points under the same dynamics."""
        return Structure((n,), self.kernel, self.velocity, self.dt)

    def dynamics_only(self) -> Structure:
        """The dynamics settings alone (no layout): the static key of the prediction functions."""
        return Structure((), self.kernel, self.velocity, self.dt)


def dynamics_data(X: jnp.ndarray, s: Structure) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Dynamics inputs ``Z (M, order·d)`` and targets ``X_out (M, d)`` of Eqs. 9, 13, 14."""
    inputs, out, prev = s.dynamics_index()
    Z = jnp.concatenate([X[i] for i in inputs], axis=1)
    X_out = (X[out] - X[prev]) / s.dt if s.velocity else X[out]
    return Z, X_out


def latent_prior(X: jnp.ndarray, s: Structure) -> jnp.ndarray:
    """The part of ``L_X`` outside the dynamics GP: the isotropic priors on the start points.

    ``Σ_sequences (d/2 ln 2π + ½‖x_1‖²)`` [order 2: ``+ d/2 ln 2π + ½‖x_2 - x_1‖²``]; without
    dynamics (the GPLVM) ``Σ_t (d/2 ln 2π + ½‖x_t‖²)`` over every latent point ``X (N, d)``.
    """
    if s.kernel is None:
        return 0.5 * X.size * LN2PI + 0.5 * jnp.sum(X * X)
    d = X.shape[1]
    first = X[s.offsets]
    value = len(s.lengths) * 0.5 * d * LN2PI + 0.5 * jnp.sum(first * first)
    if s.order == 2:
        step = X[s.offsets + 1] - first
        value = value + len(s.lengths) * 0.5 * d * LN2PI + 0.5 * jnp.sum(step * step)
    return value


def map_nll(
    X_obs: jnp.ndarray,
    beta: jnp.ndarray,
    w: jnp.ndarray,
    Y_obs: jnp.ndarray,
    U: jnp.ndarray | None = None,
    method: str = sparse.DEFAULT_SPARSE_METHOD,
):
    """``(L_Y, jitter)``: the map term of Eq. 5 (with Eq. 6's kernel) for the observed frames.

    ``L_Y = DN/2 ln 2π + D/2 ln|K_Y| + ½ tr(K_Y⁻¹ Y W² Yᵀ) - N Σ ln w_k`` with ``X_obs (N, d)``,
    centred poses ``Y_obs (N, D)`` and channel scales ``w (D,)``. With inducing inputs
    ``U (M, d)`` the Gaussian term is replaced by its sparse ``method`` (`gpdm.sparse`).
    """
    T = Y_obs * w
    if U is None:
        value, jitter = gaussian_nll(map_gram(X_obs, beta), T)
    else:
        trace = X_obs.shape[0] * beta[0]
        K_uu, K_uf = map_cross(U, U, beta), map_cross(U, X_obs, beta, gemm_sq_dist)
        value, jitter = sparse.sparse_nll(K_uu, K_uf, trace, 1.0 / beta[2], T, method)
    return value + scale_jacobian(Y_obs.shape[0], w), jitter


def scale_jacobian(n_frames: int, w: jnp.ndarray) -> jnp.ndarray:
    """``-n Σ_k ln |w_k|``: the change of variables from ``Y W`` back to ``Y`` for n frames."""
    return -n_frames * jnp.sum(jnp.log(jnp.abs(w)))


def dynamics_nll(X: jnp.ndarray, alpha: jnp.ndarray, s: Structure, U: jnp.ndarray | None = None):
    """``(L_X, jitter)``: the dynamics term of Eqs. 8-9 (13, 14) with the start-point priors.

    ``L_X = d M/2 ln 2π + d/2 ln|K_X| + ½ tr(K_X⁻¹ X_out X_outᵀ) + latent_prior(X)``; without
    dynamics (the GPLVM) only `latent_prior`, a unit Gaussian on every point. Before the
    balance factor. With inducing inputs ``U (M, order·d)`` (in the space of the dynamics
    inputs) the Gaussian term is replaced by its sparse objective ``s.sparse_method``
    (`gpdm.sparse`).
    """
    if s.kernel is None:
        return latent_prior(X, s), jnp.zeros(())
    Z, X_out = dynamics_data(X, s)
    if U is None:
        value, jitter = gaussian_nll(s.kernel.gram(Z, alpha), X_out)
    else:
        kernel = s.kernel
        trace = jnp.sum(kernel.diag(Z, alpha))
        K_uu, K_uf = kernel.cross(U, U, alpha), kernel.cross(U, Z, alpha, gemm_sq_dist)
        value, jitter = sparse.sparse_nll(
            K_uu, K_uf, trace, 1.0 / alpha[-1], X_out, s.sparse_method
        )
    return value + latent_prior(X, s), jitter


def hyper_prior(alpha: jnp.ndarray, beta: jnp.ndarray) -> jnp.ndarray:
    """``Σ ln β_i + Σ ln α_i``: the paper's improper priors ``p(θ) ∝ Π 1/θ_i``, negated."""
    return jnp.sum(jnp.log(beta)) + jnp.sum(jnp.log(alpha))


def w_prior(w: jnp.ndarray, kappa2: float | None) -> jnp.ndarray:
    """``L_W = Σ_k (-ln 2 + ½ ln(2π κ²) + w_k²/(2κ²))``: the half-normal prior of TPAMI Eq. 13.

    Zero for ``kappa2=None`` (no prior).
    """
    if kappa2 is None:
        return jnp.zeros(())
    D = w.shape[0]
    return D * (-math.log(2.0) + 0.5 * math.log(2 * math.pi * kappa2)) + jnp.sum(w * w) / (
        2 * kappa2
    )


@partial(jax.jit, static_argnames="s")
def w_closed_form(
    X_samples: jnp.ndarray, beta: jnp.ndarray, Y_obs: jnp.ndarray, s: Structure
) -> jnp.ndarray:
    """``w_k = sqrt(N / (y_kᵀ K̄⁻¹ y_k + 1/κ²))``, ``K̄⁻¹ = (1/R) Σ_r K_Y(X^(r))⁻¹``, for the
    channels in the map term (``s.channels``), shape ``(D_map,)``.

    The exact minimiser of ``F`` over W (its W terms are ``Σ_k [½ w_k² y_kᵀ K̄⁻¹ y_k - N ln w_k
    + w_k² / (2κ²)]``); ``N`` counts the observed frames, ``Y_obs (N, D)``, and ``X_samples
    (R, N_all, d)`` (R = 1 for one X: `gpdm.fit`'s alternating W step). ``y_kᵀ K̄⁻¹ y_k`` is
    the samples' average of ``‖L_r⁻¹ y_k‖²``, ``L_r`` the Cholesky factor of ``K_Y(X^(r))``
    (`gpdm.linalg.cholesky`), accumulated one sample at a time.
    """
    observed = s.observed_index()
    Y_map = s.in_map(Y_obs)

    def add(total, X):
        L, _ = cholesky(map_gram(X[observed], beta))
        B = jax.scipy.linalg.solve_triangular(L, Y_map, lower=True)
        return total + jnp.sum(B * B, axis=0), None

    quad, _ = jax.lax.scan(add, jnp.zeros(Y_map.shape[1]), X_samples)
    quad = quad / X_samples.shape[0]
    inv_kappa2 = 0.0 if s.w_prior_variance is None else 1.0 / s.w_prior_variance
    return jnp.sqrt(Y_map.shape[0] / (quad + inv_kappa2))


def neg_log_posterior_parts(
    X: jnp.ndarray,
    alpha: jnp.ndarray,
    beta: jnp.ndarray,
    w: jnp.ndarray,
    Y_obs: jnp.ndarray,
    s: Structure,
    inducing: Inducing | None = None,
) -> dict[str, jnp.ndarray]:
    """The terms of ``L`` (module docstring), composed from the named equations above.

    Args:
        X: latent points of all sequences, concatenated, ``(N, d)``.
        alpha: dynamics hyperparameters in the paper's order (empty without dynamics).
        beta: ``(β1, β2, β3)``.
        w: channel scales ``(D,)``.
        Y_obs: centred poses of the observed frames ``(N_obs, D)``, in ``s.observed`` order.
        s: the static structure.
        inducing: ``(U_Y (M, d), U_X (M', order·d) or None)``, the inducing inputs of the
            map and the dynamics GP of a sparse model; None for the exact model.

    Returns:
        ``{"map", "w_prior", "dynamics", "hyper_prior", "total", "jitter"}`` where ``dynamics``
        is ``L_X`` before the balance factor and ``jitter`` the largest diagonal jitter the
        Cholesky factorisations needed (0 normally).
    """
    U_Y, U_X = (None, None) if inducing is None else inducing
    if s.priors is None:
        L_hyper = hyper_prior(alpha, beta)
    else:  # the well-posed learning: unit-scale latents (and inducing inputs), proper priors
        seen = None if s.observed is None else s.observed_index()
        X, U_Y, U_X = unit_scale(X, U_Y, U_X, seen=seen)
        L_hyper = prior_nll(alpha, beta, s.priors)
    X_obs = X[s.observed_index()] if s.observed is not None else X
    Y_map, w_map = s.in_map(Y_obs), s.in_map(w)
    L_map, jit_y = map_nll(X_obs, beta, w_map, Y_map, U_Y, s.sparse_method)
    L_w = w_prior(w_map, s.w_prior_variance)
    L_dyn, jit_x = dynamics_nll(X, alpha, s, U_X)
    total = L_map + L_w + s.balance * L_dyn + L_hyper
    return {
        "map": L_map,
        "w_prior": L_w,
        "dynamics": L_dyn,
        "hyper_prior": L_hyper,
        "total": total,
        "jitter": jnp.maximum(jit_y, jit_x),
    }


parts_jit = jax.jit(neg_log_posterior_parts, static_argnums=5)


def structure(
    lengths: Sequence[int],
    kernel: DynamicsKernel | None,
    *,
    velocity: bool,
    dt: float,
    balance: float,
    w_prior_variance: float | None,
    masks: Sequence[np.ndarray] | None,
    sparse_method: str = sparse.DEFAULT_SPARSE_METHOD,
) -> Structure:
    """The :class:`Structure` of checked settings and sequence ``lengths`` (and their masks)."""
    observed = None
    if masks is not None and any(m.any() for m in masks):
        observed = tuple(int(i) for i in np.flatnonzero(~np.concatenate(masks)))
    return Structure(
        lengths=tuple(int(n) for n in lengths),
        kernel=kernel,
        velocity=bool(velocity),
        dt=float(dt),
        balance=float(balance),
        w_prior_variance=w_prior_variance,
        observed=observed,
        sparse_method=sparse_method,
    )


@compute
def neg_log_posterior(
    Y_list,
    X_list,
    alpha,
    beta,
    w,
    *,
    dynamics: str | None = "linear+rbf",
    order: int = 1,
    velocity: bool = False,
    dt: float = 1.0,
    ard: bool = False,
    balance: float | str = 1.0,
    w_prior_variance: float | None = 1e6,
    missing=None,
) -> float:
    """The full negative log posterior ``-ln p(X, ᾱ, β̄ | Y)`` of Eq. 15 (module docstring).

    Args:
        Y_list: centred poses, one ``(T_i, D)`` array or a list of them (one per sequence).
        X_list: latent points, ``(T_i, d)`` per sequence.
        alpha: dynamics hyperparameters in the paper's order (see :mod:`gpdm.kernels`);
            ignored (may be None) when ``dynamics=None``.
        beta: ``(β1, β2, β3)`` of the map kernel, Eq. 6.
        w: channel scales ``(D,)``.
        dynamics: ``"rbf"``, ``"linear"``, ``"linear+rbf"`` or None (GPLVM).
        order: 1 or 2 (Eq. 13).
        velocity: predict ``(x_t - x_{t-1}) / dt`` (Eq. 14).
        dt: time step for velocity prediction.
        ard: for order 2, Eq. 13's separate widths and linear scales.
        balance: factor on the dynamics term, or ``"auto"`` for ``D/d`` (TPAMI §4.2).
        w_prior_variance: κ² of the half-normal prior on ``w``, or None.
        missing: None, or a boolean mask per sequence (True = pose missing).

    Returns:
        ``L`` as a Python float, with every normalising constant.
    """
    kernel = make_kernel(dynamics, order, ard)
    Ys, masks = with_masks(Y_list, missing, "Y_list")
    Xs = as_sequences(X_list, "X_list")
    D, d = Ys[0].shape[1], Xs[0].shape[1]
    s = structure(
        [len(a) for a in Ys],
        kernel,
        velocity=velocity,
        dt=positive_float(dt, "dt", "a positive time step"),
        balance=resolve_balance(balance, D, d),
        w_prior_variance=check_w_prior(w_prior_variance),
        masks=masks,
    )
    return evaluate(Ys, Xs, alpha, beta, w, s)[0]


def evaluate(Ys, Xs, alpha, beta, w, s: Structure, inducing=None) -> tuple[float, float]:
    """``(L, jitter)`` at checked parameters: centred ``Ys`` and latents ``Xs`` per sequence
    (and the ``inducing`` inputs of a sparse model, `neg_log_posterior_parts`).

    Raises `InputError` for shapes or values that do not fit ``s``, `CholeskyError` when the
    kernel matrices cannot be factorised, and warns (`JitterWarning`) when jitter was needed.
    """
    if len(Xs) != len(Ys):
        raise InputError(
            f"X_list: expected one latent array per sequence ({len(Ys)}), got {len(Xs)}"
        )
    for i, (Yi, Xi) in enumerate(zip(Ys, Xs)):
        if Xi.shape[0] != Yi.shape[0]:
            raise InputError(
                f"X_list[{i}]: expected {Yi.shape[0]} latent points (one per frame of "
                f"Y_list[{i}]), got {Xi.shape[0]}"
            )
    D = Ys[0].shape[1]
    check_frames(Ys, s.order if s.kernel is not None else 0, "Y_list")
    beta = positive_vector(beta, 3, "beta", ("β1", "β2", "β3"))
    if s.kernel is None:
        alpha = np.ones(0)
    else:
        alpha = positive_vector(alpha, s.kernel.n_alpha, "alpha", s.kernel.param_names)
    w = np.array(w, dtype=np.float64).reshape(-1)
    if w.shape != (D,) or not np.all(np.isfinite(w)) or np.any(w == 0):
        raise InputError(f"w: expected {D} finite non-zero channel scales, got shape {w.shape}")
    Y = np.concatenate(Ys)[s.observed_index()]
    out = parts_jit(np.concatenate(Xs), alpha, beta, w, Y, s, inducing)
    value, jitter = float(out["total"]), float(out["jitter"])
    if not np.isfinite(value):
        raise CholeskyError(
            "the kernel matrices are not positive definite even with jitter "
            f"{JITTER_MAX:g} × their mean diagonal; check for non-finite or extreme "
            "hyperparameters (very large β1·β3 or α scales times precisions)"
        )
    if jitter > 0:
        warnings.warn(
            f"a kernel matrix needed a diagonal jitter of {jitter:.3g} to factorise; the value "
            "is that of the jittered model",
            JitterWarning,
            stacklevel=3,
        )
    return value, jitter
