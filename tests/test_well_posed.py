"""The well-posed learning (`gpdm.priors`): a scale-free objective with a finite optimum."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from synthetic import loop_sequence

import gpdm
from gpdm.errors import InputError
from gpdm.kernels import DynamicsKernel
from gpdm.objective import neg_log_posterior_parts
from gpdm.priors import (
    SCALE_LOG_SD,
    WIDTH_LOG_SD,
    Priors,
    alpha_sd,
    prior_nll,
    unit_scale,
    well_posed_priors,
)

jax.config.update("jax_enable_x64", True)


def _rates(Ys, masks=None, n_pairs=29, velocity_dt=None):
    return well_posed_priors(
        Ys,
        masks,
        kernel=None,
        latent_dim=2,
        n_pairs=n_pairs,
        balance=1.0,
        velocity_dt=velocity_dt,
        floors=(0.1, 0.03),
    )


def _fit(Y, **settings):
    return gpdm.GPDM(latent_dim=2, learning="well_posed", **settings).fit(Y)


@pytest.fixture(scope="module")
def model():
    return _fit(loop_sequence(40, 8), max_iter=3000)


def test_unit_scale_maps_latents_and_inducing_inputs_alike():
    rng = np.random.default_rng(0)
    X = 3.0 + 0.2 * rng.standard_normal((20, 2))
    U = X[[0, 5, 9]]
    Z = np.concatenate([X[1:4], X[:3]], axis=1)  # stacked pairs, as second-order inputs
    X1, U1, Z1, none = unit_scale(jnp.asarray(X), jnp.asarray(U), jnp.asarray(Z), None)
    Xc = np.asarray(X1) - np.asarray(X1).mean(axis=0)
    assert np.sqrt(np.mean(Xc**2)) == pytest.approx(1.0)
    np.testing.assert_allclose(np.asarray(X1).mean(axis=0), X.mean(axis=0))
    np.testing.assert_allclose(U1, np.asarray(X1)[[0, 5, 9]])
    np.testing.assert_allclose(Z1, np.concatenate([X1[1:4], X1[:3]], axis=1))
    assert none is None


def test_unit_scale_is_measured_on_the_observed_frames():
    """With missing frames the scale and centre come from the observed frames' points alone;
    the free points of a gap cannot take the spread while the observed ones shrink."""
    rng = np.random.default_rng(4)
    X = rng.standard_normal((30, 2))
    seen = np.flatnonzero(np.arange(30) % 3 != 0)
    X[::3] *= 50.0  # the unseen points far out
    (X1,) = unit_scale(jnp.asarray(X), seen=seen)
    Xs = np.asarray(X1)[seen]
    np.testing.assert_allclose(Xs.mean(axis=0), X[seen].mean(axis=0), atol=1e-12)
    assert np.sqrt(np.mean((Xs - Xs.mean(axis=0)) ** 2)) == pytest.approx(1.0, rel=1e-12)
    (every,) = unit_scale(jnp.asarray(X), seen=np.arange(30))
    np.testing.assert_allclose(every, unit_scale(jnp.asarray(X))[0], rtol=1e-14)
    # a fit with a long gap: its observed frames' points hold the unit spread, and their
    # steps stay comparable to those through the gap
    Y = loop_sequence(48, 8)
    mask = np.zeros(48, bool)
    mask[14:34] = True
    fitted = gpdm.GPDM(latent_dim=2).fit(Y, missing=mask)
    X_seen = fitted.X_[0][~mask]
    assert np.sqrt(np.mean((X_seen - X_seen.mean(axis=0)) ** 2)) == pytest.approx(1.0, rel=1e-9)
    steps = np.linalg.norm(np.diff(fitted.X_[0], axis=0), axis=1)
    both_seen = ~mask[1:] & ~mask[:-1]
    assert np.median(steps[both_seen]) > 0.3 * np.median(steps[mask[1:] & mask[:-1]])


def test_prior_closed_form():
    alpha, beta = jnp.array([0.5, 2.0, 0.1, 300.0]), jnp.array([1.0, 4.0, 150.0])
    sd = alpha_sd(DynamicsKernel("linear+rbf"))
    assert sd == (SCALE_LOG_SD, WIDTH_LOG_SD, SCALE_LOG_SD)  # rbf scale, inverse width, linear
    priors = Priors(dynamics_rate=0.7, map_rate=2.5, alpha_sd=sd)
    by_hand = 0.7 * 300 + 2.5 * 150 + math.log(4.0) ** 2 / (2 * WIDTH_LOG_SD**2)
    by_hand += sum(math.log(v) ** 2 / (2 * s**2) for v, s in zip((0.5, 2.0, 0.1), sd))
    assert float(prior_nll(alpha, beta, priors)) == pytest.approx(by_hand, rel=1e-13)
    gplvm = float(prior_nll(jnp.ones(0), beta, Priors(0.0, 2.5)))
    assert gplvm == pytest.approx(2.5 * 150 + math.log(4.0) ** 2 / (2 * WIDTH_LOG_SD**2))


def test_rates_from_a_known_motion():
    """A circle of radius r walked in n equal steps: step 2r sin(π/n), spread r."""
    n, r = 50, 7.0
    t = 2 * np.pi * np.arange(n) / n
    Y = np.stack([r * np.cos(t), r * np.sin(t), np.zeros(n)], axis=1)
    p = _rates([Y], n_pairs=n - 1)
    step = 2 * math.sin(math.pi / n) * math.sqrt(2)  # unit-scale latents have norm sqrt(d)
    assert p.dynamics_rate == pytest.approx(2 * (n - 1) / 2 * (0.1 * step) ** 2, rel=1e-12)
    assert p.map_rate == pytest.approx(3 * n / 2 * 0.03**2, rel=1e-12)
    scaled = _rates([1e5 * Y], n_pairs=n - 1, velocity_dt=0.5)
    assert scaled.dynamics_rate == pytest.approx(4 * p.dynamics_rate, rel=1e-9)


def test_rates_skip_missing_frames():
    Y = loop_sequence(30, 5)
    mask = np.zeros(30, bool)
    mask[10:14] = True
    kept = np.concatenate([Y[:10], Y[14:]])
    a = _rates([Y], [mask])
    b = _rates([Y[:10], Y[14:]])
    assert a == b
    assert a.map_rate == pytest.approx(5 * len(kept) / 2 * 0.03**2)


def test_rates_need_a_motion():
    with pytest.raises(InputError, match="the same pose"):
        _rates([np.ones((10, 3))])
    every_other = np.arange(30) % 2 == 1
    with pytest.raises(InputError, match="no two consecutive frames are observed"):
        _rates([loop_sequence(30, 5)], [every_other])
    gplvm = _rates([loop_sequence(30, 5)], [every_other], n_pairs=0)  # no dynamics: no step
    assert gplvm.dynamics_rate == 0


def test_objective_does_not_see_the_latent_scale(model):
    """L(m + c(X - m)) = L(X) for every c > 0: the scale along which MAP diverges is gone."""
    s = model.state_.structure
    X = np.concatenate(model.X_)
    Y = np.concatenate(model.Y_)
    m = X.mean(axis=0)
    params = (model.alpha_, model.beta_, model.w_, Y, s)
    values = [
        float(neg_log_posterior_parts(m + c * (X - m), *params)["total"]) for c in (1e-3, 1.0, 7.0)
    ]
    np.testing.assert_allclose(values, values[1], rtol=1e-10)
    assert values[1] == pytest.approx(model.neg_log_posterior(), rel=1e-12)


def test_gradient_matches_finite_differences(model):
    s = model.state_.structure
    Y = np.concatenate(model.Y_)
    X0 = np.concatenate(model.X_) + 0.05 * np.random.default_rng(1).standard_normal((40, 2))

    def f(x, la, lb):
        beta = jnp.concatenate([jnp.ones(1), jnp.exp(lb)])
        return neg_log_posterior_parts(x, jnp.exp(la), beta, model.w_, Y, s)["total"]

    args = [X0, np.log(model.alpha_) + 0.1, np.log(model.beta_[1:]) - 0.1]
    grads = jax.grad(f, argnums=(0, 1, 2))(*args)
    rng = np.random.default_rng(2)
    for k, g in enumerate(grads):
        direction = rng.standard_normal(np.shape(args[k]))
        h = 1e-5
        plus = [a + h * direction if i == k else a for i, a in enumerate(args)]
        minus = [a - h * direction if i == k else a for i, a in enumerate(args)]
        fd = (float(f(*plus)) - float(f(*minus))) / (2 * h)
        assert float(np.sum(np.asarray(g) * direction)) == pytest.approx(fd, rel=1e-6, abs=1e-6)


def test_converges_inside_the_box_and_stays(model):
    """A finite optimum: the fit meets its tolerances with every hyperparameter off the box,
    and more iterations give the same model."""
    assert model.converged_, model.message_
    low, high = model.state_.settings.hyper_bounds
    for v in (*model.alpha_, *model.beta_[1:]):
        assert 1.01 * low < v < high / 1.01
    Xc = model.X_[0] - model.X_[0].mean(axis=0)
    assert np.sqrt(np.mean(Xc**2)) == pytest.approx(1.0, rel=1e-12)  # stored at unit scale
    # (refitted here: a process's first fit can differ in the last bits, as OpenBLAS's
    # threads start, and the fixture may have been that one)
    once, longer = (_fit(loop_sequence(40, 8), max_iter=n) for n in (3000, 6000))
    assert longer.n_iter_ == once.n_iter_ < 3000
    np.testing.assert_array_equal(longer.X_[0], once.X_[0])
    np.testing.assert_array_equal(longer.alpha_, once.alpha_)


def test_map_learning_of_the_same_data_does_not_converge():
    """The control: the paper's MAP ends at the box (no finite optimum), so the test above
    could fail."""
    Y = loop_sequence(40, 8)
    m = gpdm.GPDM(latent_dim=2, learning="map").fit(Y, max_iter=3000)
    low, high = m.state_.settings.hyper_bounds
    values = (*m.alpha_, *m.beta_[1:])
    assert not m.converged_ or any(v <= 1.01 * low or v >= high / 1.01 for v in values)


def test_floors_change_the_noise():
    Y = loop_sequence(40, 8)
    tight, loose = _fit(Y, map_floor=0.3), _fit(Y, map_floor=0.003)
    assert 1 / math.sqrt(tight.beta_[2]) > 1 / math.sqrt(loose.beta_[2])


def test_floors_belong_to_well_posed():
    with pytest.raises(InputError, match="belong to learning='well_posed'"):
        gpdm.GPDM(learning="map", dynamics_floor=0.2).settings()
    with pytest.raises(InputError, match="map_floor: expected a positive"):
        gpdm.GPDM(learning="well_posed", map_floor=-1).settings()
