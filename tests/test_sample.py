"""HMC: closed-form Gaussian targets, Eqs. 17–18 for one step, the paper's "tube", seeds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from blackjax.diagnostics import effective_sample_size
from synthetic import loop_sequence

import gpdm
from gpdm import sample

_ess = jax.jit(effective_sample_size)


def _gaussian(x, data):
    """``ln N(x | Λ⁻¹ b, Λ⁻¹) + const`` for ``data = (Λ, b)``."""
    precision, shift = data
    return -0.5 * x @ precision @ x + shift @ x


def _check_moments(draws, ess, mean, cov, z=4.5):
    """Draws ``(N, k)`` have mean ``mean`` and covariance ``cov`` within ``z`` Monte Carlo errors.

    The Monte Carlo variance of the mean of coordinate ``i`` is ``Σ_ii / ESS_i`` (``ess``, the
    sampler's own estimate); that of the mean of ``(x_i - μ_i)(x_j - μ_j)`` is
    ``(Σ_ii Σ_jj + Σ_ij²) / ESS_ij`` for Gaussian draws, with ``ESS_ij`` estimated for that
    product (its autocorrelation differs from that of ``x_i``).
    """
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(draws.mean(0) - mean) <= z * sd / np.sqrt(ess))
    centred = draws - mean
    products = centred[:, :, None] * centred[:, None, :]
    ess_products = np.asarray(_ess(jnp.asarray(products)[None]))
    err = np.sqrt((np.outer(sd**2, sd**2) + cov**2) / ess_products)
    assert np.all(np.abs(products.mean(0) - cov) <= z * err)


def test_hmc_recovers_a_linear_gaussian_posterior():
    """Smoothing posterior of x_t = 0.9 x_{t-1} + N(0, 0.5²), y_t = x_t + N(0, 0.3²), x_0 = 0."""
    n, a, q, r = 12, 0.9, 0.5**2, 0.3**2
    y = np.sin(np.arange(1, n + 1) / 2.0)
    D = np.eye(n) - a * np.eye(n, k=-1)  # x_t - a x_{t-1}
    precision = D.T @ D / q + np.eye(n) / r
    cov = np.linalg.inv(precision)
    mean = cov @ (y / r)
    result = sample.hmc(
        _gaussian,
        (jnp.asarray(precision), jnp.asarray(y / r)),
        np.zeros(n),
        2000,
        seed=0,
        n_warmup=300,
        thin=1,
        num_integration_steps=4,
        target_accept=0.8,
    )
    assert result.samples.shape == (2000, n) and result.ess.shape == (n,)
    assert 0.6 < result.acceptance_rate < 1.0 and result.n_divergent == 0
    assert result.min_ess > 300
    _check_moments(result.samples, result.ess, mean, cov)


def test_random_walk_model_samples_brownian_trajectories():
    """A velocity GPDM whose dynamics kernel is (numerically) the noise 1/α2 alone: the steps
    x̃_t - x̃_{t-1} are independent N(0, Δt²/α2), so Cov(x̃_s, x̃_t) = min(s, t) Δt²/α2 I."""
    rng = np.random.default_rng(0)
    X = np.cumsum(0.3 * rng.standard_normal((12, 2)), axis=0)
    Y = np.sin(X @ rng.standard_normal((2, 5)))
    alpha, dt = np.array([1e-12, 4.0]), 0.5
    model = gpdm.GPDM.from_state(
        Y, X, alpha, [1.0, 1.0, 100.0], np.ones(5), dynamics="linear", velocity=True, dt=dt
    )
    x0 = np.array([0.3, -0.2])
    n = 5
    result = model.sample(x0, n, 600, seed=2, n_warmup=200, thin=2, num_integration_steps=8)
    t = np.arange(1, n + 1)
    cov_1d = np.minimum.outer(t, t) * dt**2 / alpha[1]
    for j in range(2):  # the coordinates are independent
        _check_moments(result.samples[:, :, j], result.ess[:, j], np.full(n, x0[j]), cov_1d)
    cross = np.corrcoef(result.samples[:, -1, 0], result.samples[:, -1, 1])[0, 1]
    assert abs(cross) < 4.5 / np.sqrt(result.min_ess)


@pytest.fixture(scope="module")
def loop_model():
    """The paper's MAP model: its small dynamics noise keeps samples in a narrow tube."""
    return gpdm.GPDM(latent_dim=3, learning="map").fit(loop_sequence(40, 8), max_iter=200)


@pytest.mark.parametrize("seed", range(6))
def test_one_step_samples_follow_eqs_17_18(loop_model, seed):
    """For one step the target is the Gaussian N(μ_X(x_0), σ²_X(x_0) I) of Eqs. 17–18. With
    the adapted mass matrix, the draws (two transitions apart) are nearly independent; with a
    fixed trajectory length they resonated on this target (the first coordinate's ESS 22–239
    of 600 over these seeds, and the mean of seed 4 six Monte Carlo errors off)."""
    x0 = loop_model.X_[0][7]
    result = loop_model.sample(x0, 1, 600, seed=seed, n_warmup=500, thin=2, num_integration_steps=8)
    assert result.ess.shape == (1, 3)
    assert result.min_ess > 300
    mu, var = loop_model.dynamics_mean(x0)
    _check_moments(result.samples[:, 0], result.ess[0], mu, var * np.eye(3))


def test_trajectory_samples_stay_in_the_tube(loop_model):
    """Paper §3: fair samples stay near the training data and average to the mean-prediction."""
    X = loop_model.X_[0]
    x0 = X[-1]
    spacing = np.median(np.linalg.norm(np.diff(X, axis=0), axis=1))  # one training step
    result = loop_model.sample(x0, 20, 30, seed=0, n_warmup=300, thin=10)
    assert result.samples.shape == (30, 20, 3) and result.ess.shape == (20, 3)
    assert result.n_divergent == 0 and 0.6 < result.acceptance_rate < 1.0
    gap = np.sqrt(((result.samples[:, :, None] - X[None, None]) ** 2).sum(-1)).min(-1)
    assert gap.max() < 0.5 * spacing
    assert np.median(gap) < 0.1 * spacing
    mean_pred = loop_model.simulate(x0, 20)
    assert np.max(np.linalg.norm(result.samples.mean(0) - mean_pred, axis=1)) < 0.1 * spacing
    assert result.samples.std(0).mean() > 0.01 * spacing  # the draws do move


def test_samples_are_seeded_and_map_to_poses(loop_model):
    x0 = loop_model.X_[0][3]
    kw = dict(n_warmup=30, thin=1, num_integration_steps=4)
    a = loop_model.sample(x0, 4, 3, seed=5, poses=True, **kw)
    b = loop_model.sample(x0, 4, 3, seed=5, **kw)
    c = loop_model.sample(x0, 4, 3, seed=6, **kw)
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(np.asarray(a), a.samples)  # the result is its draws
    assert a.shape == (3, 4, 3) and len(a) == 3
    np.testing.assert_array_equal(a[1], a.samples[1])
    assert not np.allclose(a.samples, c.samples)
    assert b.poses is None and a.poses.shape == (3, 4, 8)
    for i in range(3):
        np.testing.assert_allclose(a.poses[i], loop_model.reconstruct(a.samples[i])[0])
