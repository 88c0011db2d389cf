"""Two-stage MAP's Monte Carlo EM: the closed-form W, the batched M-step objective, the E-step's
HMC against quadrature, the EM ascent of p(Y, Θ) by quadrature, stopping, interrupting, seeds.

Everything runs on one tiny problem (3 frames, d = 1, D = 2, so X is 3-D and p(X | Y, Θ) can
be integrated on a grid), with settings that compile two HMC chain lengths (25 transitions,
and the tuning block's one at a time).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from synthetic import loop_sequence

import gpdm
from gpdm import two_stage
from gpdm.kernels import DEFAULT_BETA, DynamicsKernel
from gpdm.objective import Structure, neg_log_posterior_parts, w_closed_form
from gpdm.runtime import compute

N = 3
Y = loop_sequence(N, D=2) - loop_sequence(N, D=2).mean(axis=0)
S = Structure(lengths=(N,), kernel=DynamicsKernel("linear+rbf"))
# a posterior with only the mirror pair of modes (x ↦ -x) and light tails (mass beyond
# |x| = 5 about 1e-6), so that second moments are exact on the grid and HMC can find them
ALPHA = np.array([0.2, 1.0, 0.05, 10.0])
BETA = np.array([1.0, 0.3, 3.0])
W = np.ones(2)
X_START = np.full((N, 1), 0.1)
# burn-in, tuning block and remaining samples are all 25 transitions: one compiled chain
CHAIN = dict(n_samples=50, n_burnin=two_stage.TUNE_BLOCK, n_leapfrog=4)
RUN = dict(free_beta=(False, True, True), n_m_iter=6, seed=0, **CHAIN)
GRID = np.linspace(-6.0, 6.0, 73)
MESH = np.stack(np.meshgrid(GRID, GRID, GRID, indexing="ij"), axis=-1).reshape(-1, N)

parts_jit = jax.jit(neg_log_posterior_parts, static_argnums=5)


def _gaussian_terms(K, B):
    """``(ln|K|, tr(Bᵀ K⁻¹ B))`` for ``K (M, n, n)``, ``B (M, n, m)``: an unrolled Cholesky."""
    n = K.shape[1]
    L = [[None] * n for _ in range(n)]
    logdet = 0.0
    for j in range(n):
        pivot = K[:, j, j] - sum(L[j][k] ** 2 for k in range(j))
        L[j][j] = np.sqrt(pivot)
        logdet = logdet + np.log(pivot)
        for i in range(j + 1, n):
            L[i][j] = (K[:, i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    quad, V = 0.0, []
    for i in range(n):
        V.append((B[:, i] - sum(L[i][k][:, None] * V[k] for k in range(i))) / L[i][i][:, None])
        quad = quad + np.sum(V[i] ** 2, axis=1)
    return logdet, quad


def _naive_L(G, alpha, beta, w):
    """``L`` up to a constant at many latent trajectories ``G (M, N)`` (d = 1), from Eqs. 5-9."""
    KY = (
        beta[0] * np.exp(-0.5 * beta[1] * (G[:, :, None] - G[:, None, :]) ** 2)
        + np.eye(N) / beta[2]
    )
    logdet_y, quad_y = _gaussian_terms(KY, np.broadcast_to(Y * w, (len(G), N, 2)))
    Z, X_out = G[:, :-1], G[:, 1:]
    KX = (
        alpha[0] * np.exp(-0.5 * alpha[1] * (Z[:, :, None] - Z[:, None, :]) ** 2)
        + alpha[2] * Z[:, :, None] * Z[:, None, :]
        + np.eye(N - 1) / alpha[3]
    )
    logdet_x, quad_x = _gaussian_terms(KX, X_out[:, :, None])
    return logdet_y + 0.5 * quad_y + 0.5 * logdet_x + 0.5 * quad_x + 0.5 * G[:, 0] ** 2


@compute
def _L(X, alpha, beta, w) -> float:
    return float(parts_jit(jnp.asarray(X), alpha, beta, w, Y, S)["total"])


def _grid_posterior(alpha, beta, w):
    """``(weights over MESH summing to 1, ln ∫ exp(-L) dX)``, with L's exact constant."""
    L = _naive_L(MESH, alpha, beta, w)
    best = int(np.argmin(L))
    shift = _L(MESH[best][:, None], alpha, beta, w) - L[best]  # the constants _naive_L omits
    p = np.exp(-(L - L[best]))
    h = GRID[1] - GRID[0]
    return p / p.sum(), -(L[best] + shift) + math.log(p.sum() * h**N)


def test_naive_reference_is_the_objective_up_to_a_constant():
    X = np.random.default_rng(0).standard_normal((5, N))
    diff = [_L(x[:, None], ALPHA, BETA, W) for x in X] - _naive_L(X, ALPHA, BETA, W)
    np.testing.assert_allclose(diff, diff[0], rtol=0, atol=1e-9)


@compute
def _mean_F(X_samples, w):
    return float(two_stage.mean_objective(X_samples, ALPHA, BETA, w, Y, S))


def test_closed_form_w_minimises_the_sample_average_objective():
    """Brent's line search along each ln w_k from w* stays at w*; every nearby w is worse."""
    rng = np.random.default_rng(1)
    X_samples = rng.standard_normal((CHAIN["n_samples"], N, 1))
    w_star = np.asarray(compute(w_closed_form)(X_samples, BETA, Y, S))
    for k in range(2):

        def along(t, k=k):
            return _mean_F(X_samples, w_star * np.exp(t * (np.arange(2) == k)))

        line = minimize_scalar(along, bracket=(-0.5, 0.5), options={"xtol": 1e-10})
        assert abs(line.x) < 1e-6
    best = _mean_F(X_samples, w_star)
    for step in 1e-3 * rng.standard_normal((4, 2)):
        assert _mean_F(X_samples, w_star * np.exp(step)) > best


def test_batched_objective_is_exact():
    rng = np.random.default_rng(2)
    X = rng.standard_normal((N, 1))
    R = CHAIN["n_samples"]
    assert _mean_F(np.broadcast_to(X, (R, N, 1)), W) == pytest.approx(
        _L(X, ALPHA, BETA, W), rel=1e-13
    )
    X_samples = rng.standard_normal((R, N, 1))
    F = _mean_F(X_samples, W)
    assert F == pytest.approx(np.mean([_L(x, ALPHA, BETA, W) for x in X_samples]), rel=1e-12)
    # the M-step's two blocks hold all of F's dependence on β (and W) and on α
    free = (False, True, True)
    map_block = compute(
        lambda b: float(
            two_stage.map_block(np.log(b), X_samples, ALPHA, jnp.asarray(BETA), W, Y, S, free)
        )
    )
    dyn_block = compute(
        lambda a: float(two_stage._dynamics_block_vg(np.log(a), X_samples, BETA, W, Y, S)[0])
    )
    hyper = np.sum(np.log(ALPHA)) + np.sum(np.log(BETA))
    assert map_block(BETA[1:]) + dyn_block(ALPHA) - hyper == pytest.approx(F, rel=1e-12)
    beta2, alpha2 = BETA * [1, 1.7, 0.6], ALPHA * [1.3, 0.8, 2.0, 0.5]
    F_beta = compute(two_stage.mean_objective)(X_samples, ALPHA, beta2, W, Y, S)
    F_alpha = compute(two_stage.mean_objective)(X_samples, alpha2, BETA, W, Y, S)
    assert float(F_beta) - F == pytest.approx(map_block(beta2[1:]) - map_block(BETA[1:]))
    assert float(F_alpha) - F == pytest.approx(dyn_block(alpha2) - dyn_block(ALPHA))


def test_profiled_map_block_is_the_minimum_over_w_and_its_gradient_is_exact():
    """G(β) = min_W map_block: equal to map_block at w*(β), below it at any other W, and its
    gradient (∂F/∂β at w*, the envelope theorem) matches central differences of G."""
    rng = np.random.default_rng(3)
    X_samples = rng.standard_normal((CHAIN["n_samples"], N, 1))
    free = (False, True, True)

    @compute
    def G(ln_b):
        value, grad = two_stage._map_block_vg(ln_b, X_samples, ALPHA, BETA, W, Y, S, free)
        return float(value), np.asarray(grad)

    @compute
    def block(ln_b, w):
        return float(two_stage.map_block(ln_b, X_samples, ALPHA, jnp.asarray(BETA), w, Y, S, free))

    ln_b = np.log(BETA[1:]) + np.array([0.3, -0.2])
    beta = np.concatenate([[BETA[0]], np.exp(ln_b)])
    w_star = np.asarray(compute(w_closed_form)(X_samples, beta, Y, S))
    value, grad = G(ln_b)
    assert value == pytest.approx(block(ln_b, w_star), rel=1e-13)
    for step in 1e-2 * rng.standard_normal((4, 2)):
        assert block(ln_b, w_star * np.exp(step)) > value
    h = 1e-5
    numeric = [(G(ln_b + h * e)[0] - G(ln_b - h * e)[0]) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-8)


def test_m_step_reaches_a_stationary_point_of_F():
    """After the M-step, ∂F/∂(ln α, ln β2, ln β3, ln w) is zero inside the box and points out
    of it at a bound (the box problem's optimality conditions)."""
    rng = np.random.default_rng(4)
    X_samples = 0.5 * rng.standard_normal((CHAIN["n_samples"], N, 1))
    args = dict(free_alpha=True, free_beta=(False, True, True), bounds=(1e-6, 1e6), n_iter=200)
    alpha, beta, w, before, after = two_stage.m_step(X_samples, ALPHA, BETA, W, Y, S, **args)
    assert after < before

    @compute
    def F(theta):
        a, b, v = np.exp(theta[:4]), np.exp(np.concatenate([[0.0], theta[4:6]])), np.exp(theta[6:])
        return float(two_stage.mean_objective(X_samples, a, b, v, Y, S))

    theta = np.log(np.concatenate([alpha, beta[1:], w]))
    h = 1e-5
    grad = np.array([(F(theta + h * e) - F(theta - h * e)) / (2 * h) for e in np.eye(theta.size)])
    low = np.isclose(theta, np.log(1e-6)) & (np.arange(theta.size) < 6)
    high = np.isclose(theta, np.log(1e6)) & (np.arange(theta.size) < 6)
    inside = ~(low | high)
    assert inside.sum() >= 4  # the two w_k and at least two of α, β are inside the box
    np.testing.assert_allclose(grad[inside], 0.0, atol=1e-4)
    assert np.all(grad[low] > 0) and np.all(grad[high] < 0)  # the box holds them there


def _e_step(seed):
    key = jax.random.key(seed)
    return two_stage.e_step(X_START, ALPHA, BETA, W, Y, S, step_size=0.4, key=key, **CHAIN)


def test_e_step_draws_the_posterior_of_x():
    """Second moments of the draws against quadrature of exp(-L) on a 73³ grid.

    The posterior is symmetric under x ↦ -x (so E[x] = 0 whichever mode a chain is in); the
    second moments do not depend on the mode. Each E-step is independent (its own seed, from
    the same start), so the spread of the per-E-step means gives the Monte Carlo error.
    """
    p, _ = _grid_posterior(ALPHA, BETA, W)
    reference = np.einsum("m,mi,mj->ij", p, MESH, MESH)
    means, rates = [], []
    for seed in range(12):
        e = _e_step(seed)
        X = e.X_samples[:, :, 0]
        means.append(X.T @ X / len(X))
        rates.append(e.acceptance)
        assert e.X_samples.shape == (CHAIN["n_samples"], N, 1) and e.step_size > 0
    means = np.array(means)
    error = means.std(axis=0, ddof=1) / np.sqrt(len(means))
    assert np.all(np.abs(means.mean(axis=0) - reference) <= 4.5 * error)
    assert 0.5 < np.mean(rates) < 1.0


@pytest.mark.parametrize(
    ("acceptances", "drawn"),
    [
        ([0.02] * 25, 11),  # collapsed: sure to fail once 11 of 25 are drawn (0.22 + 14 < 15)
        ([1.0] * 10 + [0.0] * 15, 21),  # at the 20th, 10 + 5 could still reach 15; the 21st not
        ([0.9] * 25, 25),  # kept
        ([0.99] * 25, 25),  # rejected as too high, known only at the end
    ],
)
@compute
def test_a_tuning_block_stops_once_it_is_sure_to_be_rejected(acceptances, drawn):
    """`_tuning_block` draws one transition at a time and stops exactly when even accepting
    every remaining one could not bring the block's mean up to the range's low end."""
    calls = []

    def chain(state, key, eps, n):
        assert n == 1
        calls.append(key)
        acc = acceptances[len(calls) - 1]
        return state + 1, eps, jnp.full((1, 2, 1), state), jnp.array([acc]), jnp.array([False])

    state, X, acc, div = two_stage._tuning_block(chain, 0, jax.random.key(0), 0.1, 25, 0.6)
    assert len(calls) == drawn == state == len(acc) == len(X) == len(div)
    np.testing.assert_array_equal(acc, acceptances[:drawn])
    np.testing.assert_array_equal(X[:, 0, 0], np.arange(drawn))  # the chain goes on
    assert len({str(jax.random.key_data(k)) for k in calls}) == drawn  # a fresh key each
    calls.clear()  # the last block allowed is drawn whole, whatever its acceptance
    assert len(two_stage._tuning_block(chain, 0, jax.random.key(0), 0.1, 25, None)[2]) == 25


def test_e_step_is_seeded():
    a, b, c = _e_step(3), _e_step(3), _e_step(4)
    np.testing.assert_array_equal(a.X_samples, b.X_samples)
    assert a.step_size == b.step_size
    assert not np.array_equal(a.X_samples, c.X_samples)


def _estimate(**settings):
    return two_stage.estimate_hyperparameters(Y, X_START, ALPHA, BETA, W, S, **settings)


def test_em_raises_the_marginal_posterior_of_theta():
    """ln p(Y, Θ) = ln ∫ exp(-L(X, Θ)) dX by quadrature rises with every outer iteration."""
    bounds = (1e-2, 1e2)
    result = _estimate(free_alpha=False, hyper_bounds=bounds, n_outer=3, **RUN)
    # the exact M-step takes β to its lower bound at once here; Θ then stops moving
    assert result.n_outer >= 2 and ("n_outer" in result.message or result.converged)
    values = [_grid_posterior(ALPHA, BETA, W)[1]]
    for h in result.history:
        theta = (np.array(h[name]) for name in ("alpha", "beta", "w"))
        values.append(_grid_posterior(*theta)[1])
        assert h["objective"] <= h["objective_before"] + 1e-9  # the M-step lowers F
        assert h["seconds"] > 0 and 0 < h["acceptance"] <= 1
    assert values[1] > values[0] and np.all(np.diff(values) > -1e-9), values
    np.testing.assert_array_equal(result.alpha, ALPHA)  # held
    assert result.beta[0] == 1.0 and np.all((result.beta >= bounds[0]) & (result.beta <= bounds[1]))
    assert np.all(np.isfinite(result.w)) and np.all(result.w > 0)
    np.testing.assert_array_equal(result.w, result.history[-1]["w"])


def test_stopping_and_interrupting_return_the_last_completed_iteration(monkeypatch):
    """A callback's True, a KeyboardInterrupt from the callback and one inside the next outer
    iteration all return outer iteration 1, identical for the same seed."""
    bounds = (1e-3, 1e3)
    settings = dict(free_alpha=True, hyper_bounds=bounds, n_outer=3, **RUN)
    calls = []
    stopped = _estimate(callback=lambda i, r: calls.append((i, r)) or True, **settings)
    assert stopped.n_outer == 1 and "stopped by the callback" in stopped.message
    assert [i for i, _ in calls] == [1] and calls[0][1].n_outer == 1
    for theta in (stopped.alpha, stopped.beta, stopped.w):
        assert np.all(np.isfinite(theta))
    assert np.all((stopped.alpha >= bounds[0]) & (stopped.alpha <= bounds[1]))
    assert not np.allclose(stopped.alpha, ALPHA)  # α was learned

    def interrupt(i, result):
        raise KeyboardInterrupt

    from_callback = _estimate(callback=interrupt, **settings)
    real_m_step, m_calls = two_stage.m_step, []

    def m_step_then_interrupt(*args, **kwargs):
        out = real_m_step(*args, **kwargs)
        m_calls.append(1)
        if len(m_calls) == 2:  # the second M-step finishes, then Ctrl-C arrives
            raise KeyboardInterrupt
        return out

    monkeypatch.setattr(two_stage, "m_step", m_step_then_interrupt)
    inside = _estimate(**settings)
    for result in (from_callback, inside):
        assert result.n_outer == 1 and "interrupted" in result.message
        for name in ("alpha", "beta", "w", "X_mode"):
            np.testing.assert_array_equal(getattr(result, name), getattr(stopped, name))
        timings = ("seconds", "seconds_e_step", "seconds_m_step")
        for h, h_stopped in zip(result.history, stopped.history, strict=True):
            assert {k: v for k, v in h.items() if k not in timings} == {
                k: v for k, v in h_stopped.items() if k not in timings
            }
    assert "in the callback after outer iteration 1" in from_callback.message
    assert "during outer iteration 2" in inside.message


def test_two_stage_learning_of_the_model_reports_its_em(capsys):
    """GPDM(learning="two_stage") end to end: the EM stage learns β2, β3 and α (β1 held, as
    TPAMI), a progress line per outer iteration, then the X stage; its Θ moves with the
    number of outer iterations."""
    Y = 3.0 * loop_sequence(12, D=3)
    settings = dict(latent_dim=1, learning="two_stage", two_stage_samples=4, max_iter=30)
    model = gpdm.GPDM(two_stage_iterations=2, **settings).fit(Y, progress=True)
    err = capsys.readouterr().err
    assert "gpdm fit, EM [" in err and " 2/2  F " in err and "gpdm fit [" in err
    assert "EM stage" in model.message_ and "X stage" in model.message_
    assert model.beta_[0] == 1.0  # TPAMI holds β1
    assert not np.allclose(model.beta_[1:], DEFAULT_BETA[1:])  # β2, β3 learned by the EM
    one = gpdm.GPDM(two_stage_iterations=1, **settings).fit(Y)
    assert not np.allclose(one.alpha_, model.alpha_)  # each outer iteration moves Θ
