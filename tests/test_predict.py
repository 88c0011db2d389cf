"""Using a learned model: reference predictions, naive GP formulas, joint densities, inference."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from naive import gauss_nll, k_dyn
from reference import fitted_model, load
from synthetic import loop_sequence

import gpdm
import gpdm.model
import gpdm.state
from gpdm import infer, predict
from gpdm.kernels import DynamicsKernel
from gpdm.optimize import minimize_points


def _close(actual, ref, rel):
    """Agreement to ``rel`` relative to the reference's largest magnitude."""
    np.testing.assert_allclose(actual, ref, rtol=rel, atol=rel * np.max(np.abs(ref)))


@pytest.mark.parametrize("tag", ["205", "015"])
def test_mean_prediction_and_reconstruction_match_reference(reference_dir, tag):
    """fit-205: first order; fit-015: second order, velocity output (both linear+RBF)."""
    model = fitted_model(reference_dir, tag)
    fit, order = reference_dir / f"fit-{tag}", model.order
    X = model.X_[0]
    ref_X = load(fit / "meanpred_X.csv")
    np.testing.assert_array_equal(ref_X[:order], X[-order:])  # the reference starts there
    _close(model.simulate(X[-order:], len(ref_X) - order), ref_X[order:], 1e-8)

    mean, var = model.reconstruct(ref_X)
    _close(mean, load(fit / "meanpred_Y.csv"), 1e-8)
    _close(var, load(fit / "meanpred_Yvar.csv").reshape(-1), 1e-6)
    _close(model.reconstruct(X)[0], load(fit / "recon_Y_at_X.csv"), 1e-8)

    # one step of dynamics_mean is one step of the simulation
    window = ref_X[:order] if order == 1 else ref_X[:2]
    step = model.dynamics_mean(window[0] if order == 1 else window)[0]
    _close(step, ref_X[order], 1e-8)


def test_forecast_of_the_walk_with_the_second_order_model(reference_dir):
    """fit-015 (order 2, velocity): infer 20 walk frames, forecast 8; far better than holding."""
    model = fitted_model(reference_dir, "015")
    Y = model.Y_[0] + model.mean_
    observed, future = Y[60:80], Y[80:88]
    guess = model.forecast(observed, 8)
    hold = np.sqrt(np.mean((future - observed[-1]) ** 2))
    assert np.sqrt(np.mean((guess - future) ** 2)) < 0.3 * hold


def test_minimize_points_reports_its_optimum():
    target = np.array([[1.0, -2.0], [0.5, 3.0]])

    def value_and_grad(X):
        R = X - target
        return (jnp.sum(R**2 * jnp.array([1.0, 10.0])), 0.0), 2 * R * jnp.array([1.0, 10.0])

    with jax.enable_x64(True):
        opt = minimize_points(value_and_grad, np.zeros((2, 2)), max_iter=100)
    np.testing.assert_allclose(opt.X, target, atol=1e-6)
    assert opt.converged and 1 <= opt.n_iter <= 100
    assert opt.value < 1e-10 < opt.start_value == pytest.approx(1 + 40 + 0.25 + 90)


def _random_model(
    rng, dynamics, order, velocity, ard=False, missing=None, N=14, D=4, d=2, balance=None
):
    X = np.cumsum(0.4 * rng.standard_normal((N, d)), axis=0)
    Y = np.tanh(X @ rng.standard_normal((d, D))) + 0.1 * rng.standard_normal((N, D))
    kernel = DynamicsKernel(dynamics, order, ard)
    alpha = np.exp(rng.uniform(-0.5, 0.5, kernel.n_alpha))
    alpha[-1] = 50.0
    beta = np.array([1.3, 0.8, 40.0])
    w = np.exp(rng.uniform(-0.3, 0.3, D))
    model = gpdm.GPDM.from_state(
        Y,
        X,
        alpha,
        beta,
        w,
        missing=missing,
        dynamics=dynamics,
        order=order,
        velocity=velocity,
        ard=ard,
        dt=0.5,
        balance=balance,
    )
    return model, kernel


def _naive_dynamics_gp(model, kernel):
    """Training inputs, outputs and kernel matrix of the dynamics GP, by loops."""
    X, a, d, order = model.X_[0], model.alpha_, model.latent_dim, model.order
    Z = [np.concatenate([X[t - lag] for lag in range(order)]) for t in range(order - 1, len(X) - 1)]
    out = [
        (X[t + 1] - X[t]) / model.dt if model.velocity else X[t + 1]
        for t in range(order - 1, len(X) - 1)
    ]
    K = np.array([[k_dyn(kernel.name, model.ard, zi, zj, a, d) for zj in Z] for zi in Z])
    return np.array(Z), np.array(out), K + np.eye(len(Z)) / a[-1]


@pytest.mark.parametrize(
    "dynamics,order,velocity,ard",
    [("rbf", 1, False, False), ("linear", 1, True, False), ("linear+rbf", 2, True, True)],
)
def test_dynamics_mean_is_the_gp_prediction(dynamics, order, velocity, ard):
    """Eqs. 17–18 written out with explicit kernels and a dense solve."""
    rng = np.random.default_rng(order + 3 * velocity)
    model, kernel = _random_model(rng, dynamics, order, velocity, ard)
    Z, out, K = _naive_dynamics_gp(model, kernel)
    a, d, dt = model.alpha_, model.latent_dim, model.dt
    windows = rng.standard_normal((5, order, d))  # [x_{t-1}, x_t] for order 2
    mean, var = model.dynamics_mean(windows if order == 2 else windows[:, 0])
    for i, win in enumerate(windows):
        z = np.concatenate(win[::-1])
        k = np.array([k_dyn(dynamics, ard, z, zj, a, d) for zj in Z])
        mu = out.T @ np.linalg.solve(K, k)
        s2 = k_dyn(dynamics, ard, z, z, a, d) + 1 / a[-1] - k @ np.linalg.solve(K, k)
        if velocity:
            mu, s2 = win[-1] + dt * mu, dt**2 * s2
        np.testing.assert_allclose(mean[i], mu, rtol=1e-10, atol=1e-12)
        assert var[i] == pytest.approx(s2, rel=1e-9)
    one_mean, one_var = model.dynamics_mean(windows[0] if order == 2 else windows[0, 0])
    np.testing.assert_allclose(one_mean, mean[0], rtol=1e-12)
    assert one_var == pytest.approx(var[0], rel=1e-12)


@pytest.mark.parametrize("velocity", [False, True])
def test_simulate_is_repeated_dynamics_mean(velocity):
    rng = np.random.default_rng(7)
    model, _ = _random_model(rng, "linear+rbf", 2, velocity)
    X = model.X_[0]
    window = X[-2:].copy()
    expected = []
    for _ in range(12):
        x = model.dynamics_mean(window)[0]
        expected.append(x)
        window = np.stack([window[1], x])
    history = np.concatenate([np.zeros((3, 2)), X[-2:]])  # only the last two rows matter
    np.testing.assert_allclose(model.simulate(history, 12), expected, rtol=1e-12, atol=1e-13)


def test_reconstruct_is_the_map_gp_with_missing_frames(monkeypatch):
    """Only observed frames enter K_Y; W cancels in the mean; blocks give the same answer."""
    rng = np.random.default_rng(3)
    missing = np.zeros(14, bool)
    missing[[2, 3, 9]] = True
    model, _ = _random_model(rng, "rbf", 1, False, missing=missing)
    X = model.X_[0][~missing]
    Y = model.Y_[0][~missing]
    b = model.beta_

    def k(p, q):
        return b[0] * math.exp(-0.5 * b[1] * np.sum((p - q) ** 2))

    K = np.array([[k(p, q) for q in X] for p in X]) + np.eye(len(X)) / b[2]
    points = rng.standard_normal((9, 2))
    monkeypatch.setattr(predict, "RECONSTRUCT_BLOCK", 4)  # 9 points: three blocks
    mean, var = model.reconstruct(points)
    for i, x in enumerate(points):
        kx = np.array([k(x, q) for q in X])
        np.testing.assert_allclose(mean[i], Y.T @ np.linalg.solve(K, kx) + model.mean_, rtol=1e-10)
        assert var[i] == pytest.approx(b[0] + 1 / b[2] - kx @ np.linalg.solve(K, kx), rel=1e-9)
    one_mean, one_var = model.reconstruct(points[0])
    assert one_mean.shape == (4,) and isinstance(one_var, float)


def test_trajectory_density_is_joint_minus_training():
    """ln p(X̃ | history) = ln N(all pairs) - ln N(training and history pairs) - n d ln Δt."""
    rng = np.random.default_rng(11)
    model, kernel = _random_model(rng, "linear+rbf", 2, True, ard=True)
    a, d, dt = model.alpha_, model.latent_dim, model.dt
    Z_train, out_train, _ = _naive_dynamics_gp(model, kernel)
    history = model.X_[0][-1] + 0.1 * rng.standard_normal((4, d))
    X_new = history[-1] + np.cumsum(0.2 * rng.standard_normal((6, d)), axis=0)

    def pairs(S):
        idx = range(1, len(S) - 1)
        return [np.concatenate([S[t], S[t - 1]]) for t in idx], [
            (S[t + 1] - S[t]) / dt for t in idx
        ]

    def nll(Z, out):
        K = np.array([[k_dyn("linear+rbf", True, zi, zj, a, d) for zj in Z] for zi in Z])
        return gauss_nll(K + np.eye(len(Z)) / a[-1], np.array(out))

    Zh, oh = pairs(history)
    Za, oa = pairs(np.concatenate([history, X_new]))
    joint = nll([*Z_train, *Za], [*out_train, *oa])
    known = nll([*Z_train, *Zh], [*out_train, *oh])
    expected = -(joint - known) - X_new.size * math.log(dt)
    assert model.trajectory_log_density(X_new, history) == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("velocity", [False, True])
def test_one_step_density_is_the_eq_17_18_gaussian(velocity):
    rng = np.random.default_rng(5)
    model, _ = _random_model(rng, "rbf", 1, velocity)
    x0, x1 = rng.standard_normal(2), rng.standard_normal(2)
    mu, s2 = model.dynamics_mean(x0)
    expected = -0.5 * np.sum((x1 - mu) ** 2) / s2 - 0.5 * x1.size * math.log(2 * math.pi * s2)
    assert model.trajectory_log_density(x1[None], x0) == pytest.approx(expected, rel=1e-10)


def _new_sequence_objective(model, X_new, Y_new, mask=None, likelihood="joint"):
    """``infer.new_sequence_nll`` for a model's learned state (asserting no jitter)."""
    p, spec, s = model.state_.predictor, model.state_.dynamics, model.state_.structure
    Yc = Y_new - model.mean_
    observed = None if mask is None else tuple(int(i) for i in np.flatnonzero(~mask))
    with jax.enable_x64(True):
        (value, jitter), _ = infer.new_sequence_value_and_grad(
            X_new, p, spec, Yc if mask is None else Yc[~mask], observed, s.balance, likelihood
        )
    assert float(jitter) == 0
    return float(value)


@pytest.mark.parametrize("order,balance", [(1, 1.0), (2, 2.5)])
def test_new_sequence_objective_is_the_joint_objective(order, balance):
    """infer_latents' objective = L(training + new, full kernel matrices) - L(training)."""
    rng = np.random.default_rng(order)
    model, _ = _random_model(rng, "linear+rbf", order, order == 2, balance=balance)
    Y_new = model.Y_[0][:9] + model.mean_ + 0.05 * rng.standard_normal((9, 4))
    X_new = model.X_[0][:9] + 0.1 * rng.standard_normal((9, 2))
    mask = np.zeros(9, bool)
    mask[[1, 6]] = True
    settings = dict(
        dynamics="linear+rbf", order=order, velocity=order == 2, dt=0.5, balance=balance
    )
    both = gpdm.neg_log_posterior(
        [model.Y_[0], Y_new - model.mean_],
        [model.X_[0], X_new],
        model.alpha_,
        model.beta_,
        model.w_,
        missing=[np.zeros(14, bool), mask],
        **settings,
    )
    alone = gpdm.neg_log_posterior(
        model.Y_, model.X_, model.alpha_, model.beta_, model.w_, **settings
    )
    assert _new_sequence_objective(model, X_new, Y_new, mask) == pytest.approx(
        both - alone, rel=1e-10
    )


def test_predictor_given_new_poses_is_the_map_gp_over_both():
    """A new sequence's observed poses join the map's training poses (a dense solve over
    both); the dynamics GP stays the training data's."""
    rng = np.random.default_rng(11)
    missing = np.zeros(14, bool)
    missing[[4, 5]] = True
    model, _ = _random_model(rng, "linear+rbf", 2, True, missing=missing)
    X_new = np.cumsum(0.4 * rng.standard_normal((9, 2)), axis=0)
    Y_new = rng.standard_normal((9, 4))
    mask = np.zeros(9, bool)
    mask[[1, 6, 7]] = True
    points = rng.standard_normal((6, 2))
    with jax.enable_x64(True):
        q = model.state_.predictor_given(X_new, Y_new, mask)
        mean, var = (np.asarray(a) for a in predict.reconstruct_jit(q, jnp.asarray(points)))
    b = model.beta_
    X_obs = np.concatenate([model.X_[0][~missing], X_new[~mask]])
    Y_obs = np.concatenate([model.Y_[0][~missing], Y_new[~mask]])
    K = b[0] * np.exp(-0.5 * b[1] * np.sum((X_obs[:, None] - X_obs[None]) ** 2, -1))
    k = b[0] * np.exp(-0.5 * b[1] * np.sum((points[:, None] - X_obs[None]) ** 2, -1))
    K = K + np.eye(len(X_obs)) / b[2]
    expected = k @ np.linalg.solve(K, Y_obs) + model.mean_
    np.testing.assert_allclose(mean, expected, rtol=1e-9, atol=1e-11)
    explained = np.sum(k * np.linalg.solve(K, k.T).T, axis=1)
    np.testing.assert_allclose(var, b[0] + 1 / b[2] - explained, rtol=1e-9)
    assert q.dynamics is model.state_.predictor.dynamics


# ----------------------------------------------------------------- fitted synthetic model


@pytest.fixture(scope="module")
def loop_model():
    """The paper's MAP model (its small dynamics noise gives optimisation room to gain)."""
    return gpdm.GPDM(latent_dim=3, learning="map").fit(loop_sequence(40, 8), max_iter=200)


def _rebuilt(m, alpha="same", **settings):
    """The learned state of ``m`` as a new model (``from_state``), with other settings."""
    alpha = m.alpha_ if isinstance(alpha, str) else alpha
    return gpdm.GPDM.from_state(
        m.Y_[0] + m.mean_, m.X_[0], alpha, m.beta_, m.w_, mean=m.mean_, **settings
    )


def test_optimize_trajectory_never_lowers_the_density(loop_model):
    m = loop_model
    x0 = m.X_[0][-1]
    mean_pred = m.simulate(x0, 15)
    start = m.trajectory_log_density(mean_pred, x0)
    opt = m.optimize_trajectory(x_start=x0, n_steps=15)
    assert m.trajectory_log_density(opt, x0) >= start
    # from a trajectory pushed off the data the optimum is much more likely, the start fixed
    rough = np.concatenate([x0[None], mean_pred + 0.2])
    opt2 = m.optimize_trajectory(rough, max_iter=300)
    np.testing.assert_array_equal(opt2[0], x0)
    assert m.trajectory_log_density(opt2[1:], x0) > m.trajectory_log_density(rough[1:], x0) + 100
    # a single iteration still never goes below its start
    one = m.optimize_trajectory(rough, max_iter=1)
    assert m.trajectory_log_density(one[1:], x0) >= m.trajectory_log_density(rough[1:], x0)


def test_infer_latents_of_a_training_sequence(loop_model):
    m = loop_model
    X, Y = m.X_[0], m.Y_[0] + m.mean_
    spread = np.ptp(X, axis=0).max()
    rng = np.random.default_rng(0)
    inferred = m.infer_latents(Y, init=X + 0.05 * spread * rng.standard_normal(X.shape))
    assert np.max(np.abs(inferred - X)) < 0.02 * spread
    # with missing frames, the dynamics place them near the learned points too
    mask = np.zeros(len(Y), bool)
    mask[[10, 11, 25]] = True
    gappy = m.infer_latents(Y, missing=mask)
    assert np.max(np.abs(gappy - X)) < 0.05 * spread
    # the default start (nearest training latents) is the learned latents themselves
    np.testing.assert_array_equal(infer.nearest_latents(m.Y_[0], None, m.Y_[0], X, m.w_), X)


def test_gap_paths_follow_the_mean_dynamics(loop_model):
    m = loop_model
    X = m.X_[0]
    mask = np.zeros(len(X), bool)
    mask[:3] = mask[10:16] = mask[30:33] = True
    with jax.enable_x64(True):
        paths = infer.gap_paths(m.state_, X, mask)
        only_start = infer.gap_paths(m.state_, X, np.arange(len(X)) < 5)
        gplvm = infer.gap_paths(_rebuilt(m, None, dynamics=None).state_, X, mask)
    np.testing.assert_array_equal(paths[~mask], X[~mask])
    np.testing.assert_array_equal(paths[:3], X[:3])  # no frame before it: kept
    np.testing.assert_allclose(paths[10:16], m.simulate(X[9], 6), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(paths[30:33], m.simulate(X[29], 3), rtol=1e-10, atol=1e-12)
    assert only_start is None and gplvm is None


def test_infer_latents_keeps_the_better_of_its_two_starts(loop_model):
    m = loop_model
    Y_new = loop_sequence(40, 8, seed=5, phase=0.7)
    mask = np.zeros(len(Y_new), bool)
    mask[6:24] = True  # most of a cycle (20 frames)
    with jax.enable_x64(True):
        starts = infer.new_sequence_starts(m.state_, Y_new - m.mean_, mask, 500)
        (single,) = infer.new_sequence_starts(m.state_, Y_new - m.mean_, None, 500)
    spline, path = starts
    np.testing.assert_array_equal(spline[~mask], path[~mask])
    assert np.max(np.abs(spline[mask] - path[mask])) > 0.1
    assert single.shape == spline.shape

    def value(X):
        return _new_sequence_objective(m, X, Y_new, mask, "mean")

    each = [value(m.infer_latents(Y_new, missing=mask, init=X0)) for X0 in starts]
    chosen = value(m.infer_latents(Y_new, missing=mask))
    assert chosen == pytest.approx(min(each), rel=1e-12, abs=1e-9)
    # across most of a cycle the spline cuts through the loop: the path's optimum is far better
    assert each[1] < each[0] - 100


def test_infer_latents_lowers_the_joint_objective(loop_model):
    m = loop_model
    Y_new = loop_sequence(40, 8, seed=4, phase=0.3)[:24]  # the training speed, a new phase
    X0 = infer.nearest_latents(Y_new - m.mean_, None, m.Y_[0], m.X_[0], m.w_)
    X = m.infer_latents(Y_new, likelihood="joint")
    assert _new_sequence_objective(m, X, Y_new) < _new_sequence_objective(m, X0, Y_new) - 1.0
    err_init = np.sqrt(np.mean((m.reconstruct(X0)[0] - Y_new) ** 2))
    err = np.sqrt(np.mean((m.reconstruct(X)[0] - Y_new) ** 2))
    assert err < err_init


def test_mean_likelihood_is_its_closed_form(loop_model):
    """likelihood="mean": -ln N(Ỹ W | μ_Y(X̃) W, β3⁻¹ I) - T Σ ln w + b · (unit prior), GPLVM."""
    m = _rebuilt(loop_model, None, dynamics=None, balance=1.7)
    rng = np.random.default_rng(3)
    X_new = m.X_[0][:7] + 0.1 * rng.standard_normal((7, 3))
    Yc = m.Y_[0][:7] + 0.05 * rng.standard_normal((7, 8))
    X, b1, b2, b3 = m.X_[0], *m.beta_
    K = b1 * np.exp(-0.5 * b2 * ((X[:, None] - X[None]) ** 2).sum(-1)) + np.eye(len(X)) / b3
    k = b1 * np.exp(-0.5 * b2 * ((X_new[:, None] - X[None]) ** 2).sum(-1))
    R = (Yc - k @ np.linalg.solve(K, m.Y_[0])) * m.w_
    expected = (
        0.5 * b3 * np.sum(R**2)
        + 0.5 * R.size * math.log(2 * math.pi / b3)
        - 7 * np.sum(np.log(m.w_))
        + 1.7 * (0.5 * np.sum(X_new**2) + 0.5 * X_new.size * math.log(2 * math.pi))
    )
    p, spec, s = m.state_.predictor, m.state_.dynamics, m.state_.structure
    with jax.enable_x64(True):
        (value, _), _ = infer.new_sequence_value_and_grad(
            X_new, p, spec, Yc, None, s.balance, "mean"
        )
    assert float(value) == pytest.approx(expected, rel=1e-8)  # K_Y is ill-conditioned
    bad = r"likelihood: expected one of 'mean', 'joint', got 'Mean'"
    with pytest.raises(ValueError, match=bad):
        infer.new_sequence_nll(X_new, p, spec, Yc, None, s.balance, "Mean")


def test_mean_likelihood_keeps_unfamiliar_poses_where_the_map_explains_them(loop_model):
    """Poses 1.5× the training amplitude: the joint likelihood moves their latents to where
    σ²_Y is large and reconstructs them worse; the mean likelihood does not. On poses like
    the training ones the two reconstruct equally well."""
    m = loop_model
    Y_like = loop_sequence(40, 8, seed=4, phase=0.3)[:24]
    for scale in (1.0, 1.5):
        Y = m.mean_ + scale * (Y_like - m.mean_)
        err, var = {}, {}
        for likelihood in ("mean", "joint"):
            mu, s2 = m.reconstruct(m.infer_latents(Y, likelihood=likelihood))
            err[likelihood], var[likelihood] = np.sqrt(np.mean((mu - Y) ** 2)), np.mean(s2)
        if scale == 1.0:
            assert err["mean"] == pytest.approx(err["joint"], rel=0.1)
        else:
            assert err["mean"] < 0.8 * err["joint"]
            assert var["mean"] < 0.5 * var["joint"]


def _joined(m, Y_new, X_new, mask):
    """The learned state of ``m`` with ``Y_new`` (its ``mask``) at latents ``X_new`` as a
    second training sequence (``from_state``, the values held)."""
    return gpdm.GPDM.from_state(
        [m.Y_[0] + m.mean_, Y_new],
        [m.X_[0], X_new],
        m.alpha_,
        m.beta_,
        m.w_,
        mean=m.mean_,
        missing=[np.zeros(len(m.X_[0]), bool), mask],
        learning="map",
    )


def test_fill_and_forecast_of_a_new_sequence_map_given_its_observed_poses(
    loop_model,
):
    """With its latents inferred, a new sequence's poses are those of the map given the
    training poses and its observed ones, as if it had been a training sequence."""
    m = loop_model
    Y_new = loop_sequence(40, 8, seed=5, phase=0.7)
    mask = np.zeros(len(Y_new), bool)
    mask[12:22] = True
    X_new = m.infer_latents(Y_new, missing=mask)
    joined = _joined(m, Y_new, X_new, mask)
    filled = m.fill_missing(Y_new, mask)
    np.testing.assert_allclose(filled, joined.fill_missing(Y_new, mask), rtol=1e-9, atol=1e-10)
    alone = m.reconstruct(X_new[mask])[0]  # the training data's map only
    error = {
        "joined": np.sqrt(np.mean((filled[mask] - Y_new[mask]) ** 2)),
        "alone": np.sqrt(np.mean((alone - Y_new[mask]) ** 2)),
    }
    assert error["joined"] < error["alone"]

    # a forecast: the training dynamics' mean-prediction, mapped given the window's poses too
    window = Y_new[:12]
    history = m.infer_latents(window)
    joined = _joined(m, window, history, np.zeros(len(window), bool))
    expected = joined.reconstruct(m.simulate(history[-1], 6))[0]
    np.testing.assert_allclose(m.forecast(window, 6, samples=0), expected, rtol=1e-9, atol=1e-10)
    # by default, that map's mean averaged over the latent paths sample_paths draws
    with jax.enable_x64(True):
        key, state = jax.random.key(3), m.state_
        paths = predict.sample_paths(state.predictor, state.dynamics, history[-1:], 6, key, 40)
    expected = np.mean([joined.reconstruct(np.asarray(path))[0] for path in paths], axis=0)
    averaged = m.forecast(window, 6, samples=40, seed=3)
    np.testing.assert_allclose(averaged, expected, rtol=1e-9, atol=1e-10)
    assert not np.allclose(averaged, m.forecast(window, 6, samples=40, seed=4))


def test_sample_paths_draw_each_point_from_the_one_step_predictive(loop_model):
    """Each drawn point, standardised by `next_point`'s mean and variance at the path's point
    before it, is a standard normal draw (20000 paths, two steps; order 1 and 2)."""
    order2 = _rebuilt(loop_model, [0.1, 1, 0.9, np.e], order=2)
    for m in (loop_model, order2):
        state, n = m.state_, 20_000
        start = m.X_[0][-m.order :]
        with jax.enable_x64(True):
            paths = predict.sample_paths_jit(
                state.predictor, state.dynamics, jnp.asarray(start), 2, jax.random.key(0), n
            )
            windows = [np.broadcast_to(start, (n, *start.shape))]
            windows.append(np.concatenate([windows[0][:, 1:], paths[:, :1]], axis=1))
            z = []
            for step, W in enumerate(windows):
                mean, var = predict.next_point(state.predictor, state.dynamics, jnp.asarray(W))
                z.append((paths[:, step] - mean) / jnp.sqrt(var)[:, None])
        assert paths.shape == (n, 2, m.latent_dim)
        z = np.asarray(jnp.stack(z))  # (2 steps, n, d)
        np.testing.assert_allclose(z.mean(axis=1), 0, atol=4 / math.sqrt(n))
        np.testing.assert_allclose(z.var(axis=1), 1, atol=6 * math.sqrt(2 / n))
        assert np.std(np.asarray(paths[:, 1]), axis=0).min() > 0  # the second point varies


def test_forecast_beats_repeating_the_last_pose(loop_model):
    Y = loop_sequence(40, 8, seed=9, phase=0.7)
    observed, future = Y[:20], Y[20:28]
    repeat = np.sqrt(np.mean((future - observed[-1]) ** 2))
    for optimize in (False, True):
        guess = loop_model.forecast(observed, 8, optimize=optimize)
        assert guess.shape == (8, 8)
        assert np.sqrt(np.mean((guess - future) ** 2)) < 0.1 * repeat


def test_factorisations_are_computed_once_per_state(loop_model, monkeypatch):
    calls = []
    original = predict._factorise

    def counting(K, T):
        calls.append(K.shape)
        return original(K, T)

    monkeypatch.setattr(predict, "_factorise", counting)
    m = _rebuilt(loop_model)
    x0 = m.X_[0][-1]
    m.simulate(x0, 5)
    m.reconstruct(m.X_[0])
    m.dynamics_mean(x0)
    m.optimize_trajectory(x_start=x0, n_steps=4, max_iter=3)
    assert calls == [(40, 40), (39, 39)]  # K_Y and K_X, once
    m.fit(loop_model.Y_[0] + 1.0, max_iter=2)  # new state: factorised again
    m.simulate(m.X_[0][-1], 5)
    assert len(calls) == 4


# ----------------------------------------------------------------- bad input


def _forbid_work(monkeypatch):
    """Make every JAX computation of a prediction or inference fail loudly."""

    def boom(*args, **kwargs):
        raise AssertionError("JAX work started before the input was checked")

    monkeypatch.setattr(gpdm.state, "build_predictor", boom)
    for name in ("simulate_jit", "reconstruct_jit", "next_point_jit", "trajectory_log_density_jit"):
        monkeypatch.setattr(gpdm.model, name, boom)
    monkeypatch.setattr(gpdm.infer, "minimize_points", boom)


def _bad_calls(m, gplvm, order2):
    x0 = m.X_[0][-1]
    Y = m.Y_[0] + m.mean_
    nan_Y = Y.copy()
    nan_Y[3, 2] = np.nan
    return [
        (lambda: gpdm.GPDM().simulate(np.zeros(3), 5), r"not fitted yet"),
        (lambda: gpdm.GPDM().reconstruct(np.zeros((2, 3))), r"not fitted yet"),
        (lambda: gpdm.GPDM().infer_latents(Y), r"not fitted yet"),
        (lambda: m.simulate(np.zeros(2), 5), r"x_start: expected one latent point \(3,\)"),
        (lambda: m.simulate(np.zeros((2, 4)), 5), r"x_start: .* got shape \(2, 4\)"),
        (lambda: order2.simulate(np.zeros(3), 5), r"x_start: expected the last 2 latent"),
        (lambda: m.simulate(np.full(3, np.nan), 5), r"x_start: expected finite values"),
        (lambda: m.simulate(x0, 0), r"n_steps: expected an integer >= 1, got 0"),
        (lambda: m.simulate(x0, 2.5), r"n_steps: expected an integer >= 1, got 2.5"),
        (lambda: m.sample(x0, -1, 5), r"n_steps: expected an integer >= 1, got -1"),
        (lambda: m.sample(x0, 5, 0), r"n_samples: expected an integer >= 2, got 0"),
        (lambda: m.sample(x0, 5, 1), r"n_samples: expected an integer >= 2, got 1"),
        (lambda: m.sample(x0, 5, 3, thin=0), r"thin: expected an integer >= 1"),
        (lambda: m.sample(x0, 5, 3, target_accept=1.5), r"target_accept: expected a number in"),
        (lambda: m.sample(x0, 5, 3, seed=None), r"seed: expected an integer"),
        (lambda: m.dynamics_mean(np.zeros(4)), r"x_prev: expected shape \(3,\) or \(n, 3\)"),
        (lambda: order2.dynamics_mean(np.zeros(3)), r"x_prev: expected shape \(2, 3\)"),
        (lambda: m.reconstruct(np.zeros((5, 2))), r"X: expected shape \(3,\) or \(n, 3\)"),
        (lambda: m.reconstruct([[0, 0, np.inf]]), r"X: expected finite values"),
        (lambda: m.infer_latents(nan_Y), r"Y_new: expected finite values, got 1 NaN/inf"),
        (lambda: m.infer_latents(Y[:, :5]), r"Y_new: expected one sequence of poses \(T, 8\)"),
        (lambda: m.infer_latents(Y[:1]), r"Y_new\[0\]: .* needs at least 2 frames"),
        (lambda: m.infer_latents(Y, init="pca"), r"init: expected 'nearest' or a \(40, d\)"),
        (lambda: m.infer_latents(Y, init=np.zeros((39, 3))), r"init: expected 40 latent"),
        (lambda: m.infer_latents(Y, likelihood="full"), r"likelihood: expected one of 'mean'"),
        (lambda: m.forecast(Y, 3, likelihood=None), r"likelihood: expected one of"),
        (lambda: m.fill_missing(Y, np.eye(40)[3] > 0, likelihood=1), r"likelihood: expected"),
        (lambda: m.infer_latents(Y, missing=np.ones(40, bool)), r"every frame is marked"),
        (lambda: m.infer_latents(Y, missing=np.ones(3, bool)), r"missing\[0\]: expected a"),
        (lambda: m.forecast(nan_Y, 5), r"Y_observed: expected finite values"),
        (lambda: m.forecast(Y, 0), r"horizon: expected an integer >= 1, got 0"),
        (lambda: m.forecast(Y, 3, True, samples=8), r"samples: 8 belongs to the averaged forecast"),
        (lambda: m.forecast(Y, 3, samples=-1), r"samples: expected an integer >= 0, got -1"),
        (lambda: m.forecast(Y, 3, seed=1.5), r"seed: expected an integer >= 0, got 1.5"),
        (lambda: m.optimize_trajectory(), r"give X_init, or x_start and n_steps"),
        (lambda: m.optimize_trajectory(np.zeros((1, 3))), r"X_init: with x_start=None .* got 1"),
        (lambda: m.optimize_trajectory(np.zeros((4, 3)), n_steps=4), r"n_steps: only used"),
        (lambda: m.optimize_trajectory(np.zeros((4, 2)), x0), r"X_init: expected shape \(3,\)"),
        (lambda: gplvm.simulate(np.zeros(3), 5), r"simulate: this model has no dynamics"),
        (lambda: gplvm.sample(np.zeros(3), 5, 3), r"sample: this model has no dynamics"),
        (lambda: gplvm.forecast(Y, 5), r"forecast: this model has no dynamics"),
    ]


def test_bad_input_fails_before_any_work(loop_model, monkeypatch):
    gplvm = _rebuilt(loop_model, None, dynamics=None)
    order2 = _rebuilt(loop_model, [0.1, 1, 0.9, np.e], order=2)
    _forbid_work(monkeypatch)
    for call, match in _bad_calls(loop_model, gplvm, order2):
        with pytest.raises(ValueError, match=match):
            call()


def test_gplvm_reconstructs_and_infers(loop_model):
    """Without dynamics the map still predicts, and inference uses the unit prior."""
    m = _rebuilt(loop_model, None, dynamics=None)
    np.testing.assert_allclose(m.reconstruct(m.X_[0])[0], loop_model.reconstruct(m.X_[0])[0])
    X = m.infer_latents(m.Y_[0][:10] + m.mean_)
    assert X.shape == (10, 3) and np.max(np.abs(X - m.X_[0][:10])) < 0.1


def test_learned_state_is_frozen_and_predictions_follow_it():
    """A fitted model answers from its state: settings changed later and writes into the
    learned arrays cannot give stale or mixed answers."""
    from synthetic import loop_sequence

    model = gpdm.GPDM().fit(loop_sequence(30, 6), max_iter=20)
    x0 = model.X_[0][-1]
    before = model.simulate(x0, 5)
    for array in (model.X_[0], model.Y_[0], model.alpha_, model.beta_, model.w_, model.mean_):
        with pytest.raises(ValueError, match="read-only"):
            array[...] *= 1.5
    model.X_.append(np.zeros((3, 3)))  # a list the caller owns: the state is untouched
    model.velocity = True  # a setting for the next fit, not for this state
    np.testing.assert_array_equal(model.simulate(x0, 5), before)
    assert len(model.X_) == 1 and model.state_.settings.velocity is False
    fresh = gpdm.GPDM.from_state(
        [y + model.mean_ for y in model.Y_],
        model.X_,
        model.alpha_,
        model.beta_,
        model.w_,
        mean=model.mean_,
        velocity=True,
    )
    assert not np.allclose(before, fresh.simulate(x0, 5))
    refit = model.fit(loop_sequence(30, 6), max_iter=20)
    assert refit.state_.settings.velocity is True
