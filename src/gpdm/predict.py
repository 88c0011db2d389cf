"""Using a learned GPDM: mean-prediction, reconstruction and densities of new latent points.

Both mappings of a GPDM are GP regressions through training pairs: the map from the latent
points ``X`` to the centred poses ``Y`` (kernel ``k_Y``, Eq. 6) and the dynamics from the inputs
``z_t`` (``x_t``, or ``[x_t, x_{t-1}]`` for order 2) to the outputs ``x_{t+1}`` (or the velocity
``(x_{t+1} - x_t)/Δt``, Eq. 14) with kernel ``k_X``. For a GP with training inputs ``Z (M, ·)``,
targets ``T (M, m)`` and kernel matrix ``K`` (noise included), the prediction at a new input is

    μ(z)  = Tᵀ K⁻¹ k(z)                         (Eq. 17)
    σ²(z) = k(z, z) - k(z)ᵀ K⁻¹ k(z)            (Eq. 18; k(z, z) includes the noise 1/α_last)

with ``k(z)`` the vector of ``k(z, z_i)``. ``K⁻¹`` and ``K⁻¹ T`` are computed once per model
(:func:`build_predictor`, a :class:`Predictor`); nothing here rebuilds or inverts a training
kernel matrix.

Several new points at once (a new trajectory, or the latents of a new sequence) are jointly
Gaussian with the training targets, so their density given the training data is the
conditional Gaussian

    -ln p(T̃ | T) = -ln N(T̃ | K̃ₓ K⁻¹ T, (K̃ - K̃ₓ K⁻¹ K̃ₓᵀ) ⊗ I)          (:func:`conditional_nll`)

with ``K̃`` the kernel matrix of the new inputs (noise included) and ``K̃ₓ`` their cross-kernel
with the training inputs. This equals the GPDM objective of the training and new points
together, with full kernel matrices over both (paper §2, "Multiple sequences"), minus that of
the training points alone. For the dynamics the new inputs contain the new points themselves,
so the density is not a product of one-step Gaussians.

The map's mean does not depend on ``W`` (the GP of channel ``k`` has targets ``w_k y_k``; the
scale cancels in ``y_k``); its variance per point is returned before the ``W`` scaling, as the
reference implementation does (channel ``k``'s variance is ``σ²_Y / w_k²``).
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import sparse
from .kernels import map_cross, map_gram
from .linalg import CholeskyError, JitterWarning, gaussian_nll, logdet_inverse
from .objective import Structure, dynamics_data

#: rows per block when reconstructing many latent points (bounds the memory of k(x))
RECONSTRUCT_BLOCK = 4096


class GPCache(NamedTuple):
    """A GP regression with its training kernel factorised once.

    Attributes:
        inputs: training inputs ``(M, w)`` (a sparse model's inducing inputs).
        inverse: ``K⁻¹ (M, M)``, noise included (a sparse model's ``C``, `gpdm.sparse`).
        weights: ``K⁻¹ T (M, m)`` for the training targets ``T`` (a sparse model's ``a``).
    """

    inputs: jnp.ndarray
    inverse: jnp.ndarray
    weights: jnp.ndarray


class Predictor(NamedTuple):
    """Everything prediction needs from a learned model (a JAX pytree of arrays).

    Attributes:
        map: the map GP; inputs the latent points of the observed frames ``(N_obs, d)``,
            weights ``K_Y⁻¹ Y`` for the centred poses (no ``W``).
        beta: ``(β1, β2, β3)``.
        w: channel scales ``(D,)``.
        mean: the centring vector ``(D,)`` (added back to the predicted poses).
        dynamics: the dynamics GP (inputs ``Z (M, order·d)``, weights ``K_X⁻¹ X_out``), or
            None for a model without dynamics.
        alpha: dynamics hyperparameters, paper order (empty without dynamics).
        channels: indices of the channels in the map term (`gpdm.objective.Structure`), the
            ones a new pose's likelihood counts; None for all.
    """

    map: GPCache
    beta: jnp.ndarray
    w: jnp.ndarray
    mean: jnp.ndarray
    dynamics: GPCache | None
    alpha: jnp.ndarray
    channels: jnp.ndarray | None

    def in_map(self, a: jnp.ndarray) -> jnp.ndarray:
        """``a[..., channels]``, as `gpdm.objective.Structure.in_map` (``a`` for all)."""
        return a if self.channels is None else a[..., self.channels]


# ----------------------------------------------------------------- factorising once


@jax.jit
def _factorise(K: jnp.ndarray, T: jnp.ndarray):
    _, inverse, jitter = logdet_inverse(K)
    return inverse, inverse @ T, jitter


_sparse_posterior = jax.jit(sparse.posterior)


def _cache(K, inputs, T, what: str, K_uf=None, noise=None) -> GPCache:
    """The `GPCache` of an exact GP with kernel matrix ``K`` (noise included) through
    ``inputs``; or, given ``K_uf`` and ``noise``, of the sparse GP with inducing ``inputs``
    whose noise-free kernel is ``K`` (`gpdm.sparse.posterior`)."""
    if K_uf is None:
        inverse, weights, jitter = _factorise(K, T)
    else:
        inverse, weights, jitter = _sparse_posterior(K, K_uf, noise, T)
    if not np.all(np.isfinite(np.asarray(weights))):
        raise CholeskyError(
            f"{what}: the training kernel matrix is not positive definite even with jitter; "
            "the model's hyperparameters are extreme (check alpha_, beta_)"
        )
    if float(jitter) > 0:
        warnings.warn(
            f"{what}: the training kernel matrix needed a diagonal jitter of {float(jitter):.3g}"
            " to factorise; predictions are those of the jittered model",
            JitterWarning,
            stacklevel=4,
        )
    return GPCache(jnp.asarray(inputs), inverse, weights)


def build_predictor(
    X: np.ndarray,
    Y_obs: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    w: np.ndarray,
    mean: np.ndarray,
    s: Structure,
    inducing=None,
) -> Predictor:
    """Factorise the training kernels of a learned model once.

    Args:
        X: latent points of all training sequences, concatenated, ``(N, d)``.
        Y_obs: centred poses of the observed frames ``(N_obs, D)``, in ``s.observed`` order.
        alpha, beta, w, mean: the learned hyperparameters (paper order), scales, centring.
        s: the training structure (sequence lengths, dynamics settings, observed frames).
        inducing: the inducing inputs ``(U_Y, U_X)`` of a sparse model (`gpdm.sparse`; the
            caches then hold its ``C`` and ``a``), or None.

    Returns:
        the `Predictor`; the prediction functions below take it with ``s.dynamics_only()``.
    """
    X = jnp.asarray(X)
    beta = jnp.asarray(beta)
    alpha = jnp.asarray(alpha)
    Z, X_out = (None, None) if s.kernel is None else dynamics_data(X, s)
    U_Y, U_X = (None, None) if inducing is None else inducing
    map_gp = map_cache(X[s.observed_index()], Y_obs, beta, U_Y)
    dyn = None
    if Z is not None and inducing is None:
        dyn = _cache(s.kernel.gram(Z, alpha), Z, X_out, "the dynamics K_X")
    elif Z is not None:
        U_X = jnp.asarray(U_X)
        K_uu, K_uf = s.kernel.cross(U_X, U_X, alpha), s.kernel.cross(U_X, Z, alpha)
        dyn = _cache(K_uu, U_X, X_out, "the dynamics K_uu", K_uf, 1.0 / alpha[-1])
    channels = None if s.channels is None else jnp.asarray(s.channels)
    return Predictor(map_gp, beta, jnp.asarray(w), jnp.asarray(mean), dyn, alpha, channels)


def map_cache(X_obs, Y_obs, beta, U_Y=None) -> GPCache:
    """The map GP's `GPCache` through latent points ``X_obs (N_obs, d)`` with centred poses
    ``Y_obs (N_obs, D)``: exact, or sparse with inducing inputs ``U_Y (M, d)``."""
    X_obs, Y_obs, beta = jnp.asarray(X_obs), jnp.asarray(Y_obs), jnp.asarray(beta)
    if U_Y is None:
        return _cache(map_gram(X_obs, beta), X_obs, Y_obs, "the map K_Y")
    U_Y = jnp.asarray(U_Y)
    K_uu, K_uf = map_cross(U_Y, U_Y, beta), map_cross(U_Y, X_obs, beta)
    return _cache(K_uu, U_Y, Y_obs, "the map K_uu", K_uf, 1.0 / beta[2])


# ----------------------------------------------------------------- one-point predictions


def _explained(cache: GPCache, k: jnp.ndarray) -> jnp.ndarray:
    """``k(z)ᵀ K⁻¹ k(z)`` for each row of ``k (n, M)``: the variance the data explain."""
    return jnp.sum((k @ cache.inverse) * k, axis=1)


def reconstruct(p: Predictor, X: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Poses at latent points ``X (n, d)``: ``(μ_Y + mean (n, D), σ²_Y (n,))``, Eq. 17 for the map.

    ``μ_Y(x) = Yᵀ K_Y⁻¹ k_Y(x)`` (data units after adding ``mean``) and
    ``σ²_Y(x) = β1 + 1/β3 - k_Y(x)ᵀ K_Y⁻¹ k_Y(x)`` (before the ``W`` scaling). Computed in
    blocks of :data:`RECONSTRUCT_BLOCK` rows so dense grids fit in memory.
    """
    n, d = X.shape
    if n <= RECONSTRUCT_BLOCK:
        return _reconstruct_block(p, X)
    blocks = -(-n // RECONSTRUCT_BLOCK)
    padded = jnp.zeros((blocks * RECONSTRUCT_BLOCK, d)).at[:n].set(X)
    mean, var = jax.lax.map(
        lambda B: _reconstruct_block(p, B), padded.reshape(blocks, RECONSTRUCT_BLOCK, d)
    )
    return mean.reshape(-1, mean.shape[-1])[:n], var.reshape(-1)[:n]


def _reconstruct_block(p: Predictor, X: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    k = map_cross(X, p.map.inputs, p.beta)
    var = p.beta[0] + 1.0 / p.beta[2] - _explained(p.map, k)
    return k @ p.map.weights + p.mean, var


def dynamics_moments(p: Predictor, s: Structure, Z: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(μ_X (n, d), σ²_X (n,))`` of the dynamics output at inputs ``Z (n, order·d)``.

    Eqs. 17–18: the output is ``x_{t+1}``, or the velocity ``(x_{t+1} - x_t)/Δt`` for a velocity
    model; the variance is isotropic (the same for each latent coordinate) and includes the
    process noise ``1/α_last``.
    """
    kernel, alpha = s.kernel, p.alpha
    k = kernel.cross(Z, p.dynamics.inputs, alpha)
    prior = kernel.diag(Z, alpha) + 1.0 / alpha[-1]
    return k @ p.dynamics.weights, prior - _explained(p.dynamics, k)


def next_point(p: Predictor, s: Structure, window: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean ``(n, d)`` and isotropic variance ``(n,)`` of the latent point after each window.

    ``window (n, order, d)`` holds the last ``order`` points in time order,
    ``[x_{t-1}, x_t]`` for order 2. For velocity output the mean is ``x_t + Δt μ_X`` and the
    variance ``Δt² σ²_X``.
    """
    n = window.shape[0]
    Z = window[:, ::-1, :].reshape(n, -1)  # [x_t, x_{t-1}]: the dynamics input order
    mu, var = dynamics_moments(p, s, Z)
    if s.velocity:
        return window[:, -1, :] + s.dt * mu, s.dt**2 * var
    return mu, var


def simulate(p: Predictor, s: Structure, start: jnp.ndarray, n_steps: int) -> jnp.ndarray:
    """Mean-prediction (§3.1): ``x̃_t = μ(x̃_{t-1})`` for ``n_steps`` steps, ``(n_steps, d)``.

    ``start (order, d)`` holds the last ``order`` points before the first prediction, in time
    order. One ``lax.scan`` step per point, each costing one cross-kernel row with the ``M``
    training inputs.
    """

    def step(window, _):
        x = next_point(p, s, window[None])[0][0]
        return jnp.concatenate([window[1:], x[None]]), x

    return jax.lax.scan(step, start, None, length=n_steps)[1]


def sample_paths(
    p: Predictor, s: Structure, start: jnp.ndarray, n_steps: int, key: jax.Array, n_samples: int
) -> jnp.ndarray:
    """``n_samples`` latent paths ``(n_samples, n_steps, d)`` from ``start (order, d)``, each
    point drawn from the dynamics' one-step predictive ``N(μ_X, σ²_X I)`` (Eqs. 17–18, via
    `next_point`) after the path's previous points; ``key`` a JAX random key.

    Each step is conditioned on the training pairs alone (the drawn points do not join the
    dynamics' data), so the steps' draws are independent given those: cheaper than the joint
    density's fair samples (`gpdm.sample`, HMC), and a little wider than them.
    """

    def step(windows, k):
        mean, var = next_point(p, s, windows)
        x = mean + jnp.sqrt(var)[:, None] * jax.random.normal(k, mean.shape, mean.dtype)
        return jnp.concatenate([windows[:, 1:], x[:, None]], axis=1), x

    windows = jnp.broadcast_to(start, (n_samples, *start.shape))
    return jax.lax.scan(step, windows, jax.random.split(key, n_steps))[1].transpose(1, 0, 2)


# ----------------------------------------------------------------- joint densities


def conditional_nll(
    K_new: jnp.ndarray, K_cross: jnp.ndarray, inverse: jnp.ndarray, R: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(-ln N(R | 0, S ⊗ I_m), jitter)``, ``S = K_new - K_cross K⁻¹ K_crossᵀ``.

    Args:
        K_new: kernel matrix of the new inputs ``(n, n)``, noise included.
        K_cross: their cross-kernel with the training inputs ``(n, M)``.
        inverse: the training ``K⁻¹ (M, M)``.
        R: residuals of the new targets from the GP mean, ``T̃ - K_cross K⁻¹ T``, ``(n, m)``.
    """
    S = K_new - (K_cross @ inverse) @ K_cross.T
    return gaussian_nll(0.5 * (S + S.T), R)


def pairs_nll(p: Predictor, s: Structure, S: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(-ln p(new outputs | training pairs), jitter)`` for the dynamics pairs of ``S (L, d)``.

    ``S`` is one sequence of latent points in time order; its ``L - order`` dynamics pairs
    (input ``z_t``, output ``x_{t+1}`` or the velocity) are scored jointly with the training
    pairs: the conditional Gaussian of the module docstring, whose mean and covariance depend
    on ``S`` through the inputs. Needs ``L > order``.
    """
    kernel = s.kernel
    Z, out = dynamics_data(S, s.sequence(S.shape[0]))
    K_cross = kernel.cross(Z, p.dynamics.inputs, p.alpha)
    R = out - K_cross @ p.dynamics.weights
    return conditional_nll(kernel.gram(Z, p.alpha), K_cross, p.dynamics.inverse, R)


def trajectory_nll(
    X_new: jnp.ndarray, p: Predictor, s: Structure, history: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``-ln p(X̃ | history, X, ᾱ)`` up to a constant, for a continuation ``X_new (n, d)``.

    All dynamics pairs of ``[history; X_new]`` enter jointly with the training pairs; the
    pairs inside ``history`` alone contribute a constant (see :func:`trajectory_log_density`
    for the normalised value). This is the target of HMC (:mod:`gpdm.sample`) and of
    trajectory optimisation (§3.2).
    """
    return pairs_nll(p, s, jnp.concatenate([history, X_new]))


def trajectory_log_density(
    p: Predictor, s: Structure, history: jnp.ndarray, X_new: jnp.ndarray
) -> jnp.ndarray:
    """The normalised ``ln p(X̃ | history, X, ᾱ)`` of a continuation ``X_new (n, d)``.

    ``= ln p(pairs of [history; X̃], training pairs) - ln p(pairs of history, training pairs)``
    (each a GP density over all their inputs), minus ``n d ln Δt`` for a velocity model (the
    Jacobian from velocities to points).
    """
    value = -trajectory_nll(X_new, p, s, history)[0]
    if history.shape[0] > s.order:
        value = value + pairs_nll(p, s, history)[0]
    if s.velocity:
        value = value - X_new.size * math.log(s.dt)
    return value


# ----------------------------------------------------------------- jitted entry points

simulate_jit = jax.jit(simulate, static_argnames=("s", "n_steps"))
sample_paths_jit = jax.jit(sample_paths, static_argnames=("s", "n_steps", "n_samples"))
reconstruct_jit = jax.jit(reconstruct)
next_point_jit = jax.jit(next_point, static_argnames="s")
trajectory_log_density_jit = jax.jit(trajectory_log_density, static_argnames="s")
