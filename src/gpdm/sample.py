"""Fair samples of whole latent trajectories by Hamiltonian Monte Carlo (blackjax).

A GPDM marginalises the dynamics weights, so the latent points of a new trajectory
``X̃ = [x̃_1, ..., x̃_n]`` after a start ``x_0`` are not a Markov chain of one-step Gaussians:
every new dynamics pair enters the dynamics kernel jointly with the training pairs. The
target density (paper §3, Fig. 2d) is

    p(X̃ | x_0, X, Y, ᾱ, β̄) ∝ N([X_out; X̃_out] | 0, K_X([Z; Z̃]) ⊗ I) / N(X_out | 0, K_X(Z) ⊗ I)

the joint GP density of the training and new dynamics outputs over all their inputs
``[Z; Z̃]``, divided by the (constant) training part: the conditional Gaussian of the new
outputs given the training ones, whose mean and covariance depend on ``X̃`` itself through the
inputs ``Z̃`` (:func:`gpdm.predict.trajectory_nll`).

Sampling is blackjax's HMC: Stan-style window adaptation of the step size (dual averaging to a
target acceptance rate) and of a dense mass matrix (successive points of a trajectory are
strongly correlated), started at the mean-prediction trajectory (the paper: "by initializing
HMC with mean-prediction, we find that the sampler reaches equilibrium in a small number of
iterations"), then one chain with thinning. Every transition, in the adaptation and after it,
draws its number of leapfrog steps uniformly from ``1 … 2L - 1`` (mean ``L``,
``num_integration_steps``; Neal 2011, §5.4.3, `JitteredHMC`): with a fixed trajectory length
and a well-adapted mass matrix the trajectory time of a near-Gaussian target can sit near a
multiple of its period, and the chain then hardly moves in some directions while its draws
look independent (a resonance; a one-step target drifted 6 Monte Carlo errors from its mean).
The result reports the mean acceptance probability, the number of divergent transitions and
the effective sample size of every coordinate (``blackjax.diagnostics.effective_sample_size``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import blackjax
import jax
import jax.numpy as jnp
import numpy as np

from .objective import Structure
from .predict import Predictor, simulate_jit, trajectory_nll
from .runtime import compute


@dataclass(frozen=True)
class SampleResult:
    """Draws from one adapted HMC chain and their diagnostics.

    For NumPy the result is its draws: ``np.asarray(result)`` is ``samples``, and
    ``result.shape``, ``len(result)`` and ``result[i]`` are those of ``samples``.

    Attributes:
        samples: the draws, ``(n_samples, *shape)`` (trajectories: ``(n_samples, n_steps, d)``).
        acceptance_rate: mean Metropolis acceptance probability over the sampling transitions
            (the adaptation aims at ``target_accept``).
        n_divergent: divergent transitions while sampling (energy error above 1000).
        ess: effective sample size of each coordinate of ``samples``, shape ``shape``.
        step_size: the adapted leapfrog step size.
        num_integration_steps: the mean number of leapfrog steps per transition (each
            transition draws its own, uniformly from 1 … 2L - 1).
        n_warmup: adaptation transitions; thin: transitions per kept draw.
        poses: for trajectories, the mean poses ``μ_Y`` of every sample point in data units,
            ``(n_samples, n_steps, D)``, when requested; else None.
    """

    samples: np.ndarray
    acceptance_rate: float
    n_divergent: int
    ess: np.ndarray
    step_size: float
    num_integration_steps: int
    n_warmup: int
    thin: int
    poses: np.ndarray | None = None

    @property
    def min_ess(self) -> float:
        """The smallest effective sample size over all coordinates."""
        return float(np.min(self.ess))

    # the result stands for its draws in NumPy: np.asarray(result), result.shape, result[i]

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        return np.asarray(self.samples, dtype=dtype)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.samples.shape

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index) -> np.ndarray:
        return self.samples[index]


class JitteredHMC:
    """blackjax's HMC with a random number of leapfrog steps per transition, uniform on
    ``1 … 2L - 1`` for ``num_integration_steps = L``, drawn from the transition's key (module
    docstring). Has the ``init`` / ``build_kernel`` of a blackjax algorithm, so that
    ``blackjax.window_adaptation`` adapts it like ``blackjax.hmc``."""

    init = staticmethod(blackjax.hmc.init)

    @staticmethod
    def build_kernel(integrator=blackjax.mcmc.integrators.velocity_verlet):
        fixed = blackjax.hmc.build_kernel(integrator)

        def kernel(
            key, state, logdensity_fn, step_size, inverse_mass_matrix, num_integration_steps
        ):
            length_key, key = jax.random.split(key)
            n = jax.random.randint(length_key, (), 1, 2 * num_integration_steps)
            return fixed(key, state, logdensity_fn, step_size, inverse_mass_matrix, n)

        return kernel


@partial(
    jax.jit,
    static_argnames=(
        "logdensity",
        "n_samples",
        "n_warmup",
        "thin",
        "num_integration_steps",
        "target_accept",
        "dense_mass",
    ),
)
def _run_hmc(
    logdensity,
    data,
    init,
    key,
    *,
    n_samples: int,
    n_warmup: int,
    thin: int,
    num_integration_steps: int,
    target_accept: float,
    dense_mass: bool,
):
    def density(x):
        return logdensity(x, data)

    warm_key, run_key = jax.random.split(key)
    warmup = blackjax.window_adaptation(
        JitteredHMC,
        density,
        is_mass_matrix_diagonal=not dense_mass,
        target_acceptance_rate=target_accept,
        num_integration_steps=num_integration_steps,
        adaptation_info_fn=lambda state, info, adaptation_state: None,
    )
    (state, params), _ = warmup.run(warm_key, init, num_steps=n_warmup)
    kernel = JitteredHMC.build_kernel()

    def transition(state, key):
        state, info = kernel(
            key,
            state,
            density,
            params["step_size"],
            params["inverse_mass_matrix"],
            num_integration_steps=num_integration_steps,
        )
        return state, (info.acceptance_rate, info.is_divergent)

    def draw(state, key):
        state, (acc, div) = jax.lax.scan(transition, state, jax.random.split(key, thin))
        return state, (state.position, jnp.mean(acc), jnp.sum(div))

    _, (draws, acc, div) = jax.lax.scan(draw, state, jax.random.split(run_key, n_samples))
    ess = blackjax.diagnostics.effective_sample_size(draws[None], chain_axis=0, sample_axis=1)
    ess = ess.reshape(draws.shape[1:])  # blackjax drops axes of length 1 (one-step trajectories)
    return draws, jnp.mean(acc), jnp.sum(div), ess, params["step_size"]


@compute
def hmc(
    logdensity: Callable[[jnp.ndarray, object], jnp.ndarray],
    data,
    init: np.ndarray,
    n_samples: int,
    seed: int,
    *,
    n_warmup: int,
    thin: int,
    num_integration_steps: int,
    target_accept: float,
    dense_mass: bool = True,
) -> SampleResult:
    """Adapt and run one HMC chain on ``logdensity(x, data)`` from ``init``.

    Args:
        logdensity: ``(x, data) → ln p(x) + const``, a JAX function; it must be hashable and
            stable across calls (a module-level function or a frozen dataclass), as it is a
            static argument of the compiled sampler.
        data: a pytree of arrays the density depends on (traced, so new values do not
            recompile).
        init: the starting point, any shape; the chain's positions have this shape.
        n_samples: draws kept (at least 2).
        seed: the random seed; the same seed gives the same draws.
        n_warmup: window-adaptation transitions (discarded).
        thin: transitions per kept draw.
        num_integration_steps: the mean number of leapfrog steps per transition, L (each
            transition draws its own from 1 … 2L - 1: `JitteredHMC`).
        target_accept: the acceptance rate the step size adapts to.
        dense_mass: adapt a dense mass matrix (else diagonal). Successive points of a
            trajectory are strongly correlated; a dense matrix captures that and mixes
            several times faster per gradient on the walk models.
    """
    draws, acc, div, ess, step_size = _run_hmc(
        logdensity,
        data,
        jnp.asarray(init, dtype=jnp.float64),
        jax.random.key(seed),
        n_samples=n_samples,
        n_warmup=n_warmup,
        thin=thin,
        num_integration_steps=num_integration_steps,
        target_accept=float(target_accept),
        dense_mass=bool(dense_mass),
    )
    return SampleResult(
        samples=np.asarray(draws),
        acceptance_rate=float(acc),
        n_divergent=int(div),
        ess=np.asarray(ess),
        step_size=float(step_size),
        num_integration_steps=num_integration_steps,
        n_warmup=n_warmup,
        thin=thin,
    )


@dataclass(frozen=True)
class TrajectoryTarget:
    """``ln p(X̃ | history, X, ᾱ) + const`` (module docstring) as a hashable density.

    Called as ``target(X_new (n, d), (predictor, history (h, d)))``.
    """

    s: Structure

    def __call__(self, X_new: jnp.ndarray, data: tuple[Predictor, jnp.ndarray]) -> jnp.ndarray:
        p, history = data
        return -trajectory_nll(X_new, p, self.s, history)[0]


def sample_trajectories(
    p: Predictor,
    s: Structure,
    history: np.ndarray,
    n_steps: int,
    n_samples: int,
    seed: int,
    **options,
) -> SampleResult:
    """Fair samples ``(n_samples, n_steps, d)`` of the trajectory after ``history (h, d)``.

    The chain starts at the mean-prediction from the last ``order`` points of ``history``;
    ``options`` go to :func:`hmc`.
    """
    history = jnp.asarray(history, dtype=jnp.float64)
    init = simulate_jit(p, s, history[-s.order :], n_steps)
    return hmc(TrajectoryTarget(s), (p, history), init, n_samples, seed, **options)
