"""The objective against the original implementation, finite differences and its own parts."""

from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp
import jax.test_util
import naive
import numpy as np
import pytest
from reference import SETTINGS, alpha_to_paper, load, unpack_params

import gpdm
from gpdm.objective import Structure, neg_log_posterior_parts
from gpdm.validate import make_kernel


def _reference_case(ref, tag, after_wstep):
    init = ref / "init"
    dynamics, order, velocity = SETTINGS[tag]
    Y = load(init / "Y.csv")
    X, alpha, beta = unpack_params(load(init / f"params_{tag}.csv"), Y.shape[0], 3, dynamics)
    w = load(init / ("w_after_Wstep.csv" if after_wstep else "w.csv"))
    prefix = "after_Wstep_" if after_wstep else ""
    L = float(load(init / f"L_{prefix}{tag}.csv")[0])
    grad = load(init / f"grad_{prefix}{tag}.csv")
    settings = dict(dynamics=dynamics, order=order, velocity=velocity)
    return Y, X, alpha, beta, w, settings, L, grad


@pytest.mark.parametrize("after_wstep", [False, True], ids=["init", "after-Wstep"])
@pytest.mark.parametrize("tag", list(SETTINGS))
def test_value_matches_reference(reference_dir, tag, after_wstep):
    Y, X, alpha, beta, w, settings, L_ref, _ = _reference_case(reference_dir, tag, after_wstep)
    L = gpdm.neg_log_posterior(Y, X, alpha, beta, w, w_prior_variance=1e6, **settings)
    assert abs(L - L_ref) <= 1e-9 * abs(L_ref)


def _grad(X, alpha, beta, w, Y, s):
    with jax.enable_x64(True):

        def f(X, a, b, w):
            return neg_log_posterior_parts(X, a, b, w, jnp.asarray(Y), s)["total"]

        return [np.asarray(g) for g in jax.grad(f, argnums=(0, 1, 2, 3))(X, alpha, beta, w)]


@pytest.mark.parametrize("after_wstep", [False, True], ids=["init", "after-Wstep"])
@pytest.mark.parametrize("tag", list(SETTINGS))
def test_gradient_matches_reference(reference_dir, tag, after_wstep):
    Y, X, alpha, beta, w, settings, _, g_ref = _reference_case(reference_dir, tag, after_wstep)
    kernel = make_kernel(settings["dynamics"], settings["order"], False)
    s = Structure(lengths=(Y.shape[0],), kernel=kernel, velocity=settings["velocity"])
    gX, galpha, gbeta, _ = _grad(X, alpha, beta, w, Y, s)
    # reference vector: [X column-major, ln θ = ln(β2, β1, β3), ln θd]; θ2 = β1 is held fixed
    g_theta = np.array([beta[1] * gbeta[1], 0.0, beta[2] * gbeta[2]])
    g_thetad = alpha_to_paper(settings["dynamics"], alpha * galpha)
    g = np.concatenate([gX.T.ravel(), g_theta, g_thetad])
    assert g.shape == g_ref.shape
    np.testing.assert_allclose(g, g_ref, rtol=1e-7, atol=1e-7 * np.max(np.abs(g_ref)))


def _random_problem(rng, lengths, D=5, d=2):
    Ys = [rng.standard_normal((n, D)) for n in lengths]
    Xs = [np.cumsum(0.3 * rng.standard_normal((n, d)), axis=0) for n in lengths]
    return Ys, Xs


CASES = list(
    itertools.product(
        ["rbf", "linear", "linear+rbf"], [1, 2], [False, True], [False, True], [(9,), (7, 6)]
    )
)


@pytest.mark.parametrize(
    "dynamics,order,velocity,ard,lengths",
    [c for c in CASES if not (c[3] and c[1] == 1)],
    ids=lambda v: str(v),
)
def test_gradient_finite_differences(dynamics, order, velocity, ard, lengths):
    rng = np.random.default_rng(len(lengths) + 10 * order)
    Ys, Xs = _random_problem(rng, lengths)
    kernel = make_kernel(dynamics, order, ard)
    s = Structure(lengths=lengths, kernel=kernel, velocity=velocity, dt=0.5, balance=1.7)
    alpha = np.exp(rng.uniform(-0.5, 0.5, kernel.n_alpha))
    beta = np.exp(rng.uniform(-0.5, 0.5, 3))
    w = np.exp(rng.uniform(-0.5, 0.5, Ys[0].shape[1]))
    Y, X = np.concatenate(Ys), np.concatenate(Xs)
    with jax.enable_x64(True):

        def f(X, a, b, w):
            return neg_log_posterior_parts(X, a, b, w, jnp.asarray(Y), s)["total"]

        jax.test_util.check_grads(f, (X, alpha, beta, w), order=1, modes=["rev"], eps=1e-6)


def test_gradient_finite_at_coincident_latent_points():
    rng = np.random.default_rng(0)
    Ys, Xs = _random_problem(rng, (6,))
    X = Xs[0].copy()
    X[3] = X[1]  # two identical latent points: zero distance inside both kernels
    s = Structure(lengths=(6,), kernel=make_kernel("linear+rbf", 1, False))
    alpha, beta, w = np.array([0.1, 1.0, 0.9, np.e]), np.array([1.0, 1.0, np.e]), np.ones(5)
    gX = _grad(X, alpha, beta, w, Ys[0], s)[0]
    assert np.all(np.isfinite(gX))


def test_one_sequence_as_list_equals_array():
    rng = np.random.default_rng(1)
    Ys, Xs = _random_problem(rng, (10,))
    args = (np.array([0.2, 1.1, 0.8, 3.0]), np.array([1.0, 0.7, 20.0]), np.ones(5))
    a = gpdm.neg_log_posterior(Ys, Xs, *args)
    b = gpdm.neg_log_posterior(Ys[0], Xs[0], *args)
    assert a == b


@pytest.mark.parametrize(
    "dynamics,order,velocity,ard,lengths",
    [
        ("linear+rbf", 1, False, False, (8, 7)),
        ("rbf", 2, True, False, (6, 5, 7)),
        ("linear", 2, False, True, (6, 6)),
        ("linear+rbf", 2, True, True, (7, 5)),
    ],
)
def test_value_matches_naive_loops(dynamics, order, velocity, ard, lengths):
    """Several sequences: pairs never cross a boundary, K_X spans all pairs (naive loops)."""
    rng = np.random.default_rng(2)
    Ys, Xs = _random_problem(rng, lengths)
    kernel = make_kernel(dynamics, order, ard)
    alpha = np.exp(rng.uniform(-0.5, 0.5, kernel.n_alpha))
    beta, w = np.array([1.3, 0.7, 20.0]), rng.uniform(0.5, 2.0, 5)
    masks = [rng.random(n) < 0.3 for n in lengths]
    settings = dict(dynamics=dynamics, order=order, velocity=velocity, ard=ard)
    L = gpdm.neg_log_posterior(
        Ys, Xs, alpha, beta, w, dt=0.7, balance=1.9, w_prior_variance=3.0, missing=masks, **settings
    )
    expected = naive.neg_log_posterior(
        Ys, Xs, alpha, beta, w, dt=0.7, balance=1.9, kappa2=3.0, masks=masks, **settings
    )
    assert L == pytest.approx(expected, rel=1e-11)


@pytest.mark.parametrize("order", [1, 2])
def test_balance_auto_scales_only_the_dynamics_term(order):
    rng = np.random.default_rng(3)
    Ys, Xs = _random_problem(rng, (9, 8), D=7, d=2)
    kernel = make_kernel("rbf", order, False)
    args = (np.array([0.3, 1.2, 4.0]), np.array([1.0, 0.7, 20.0]), np.full(7, 1.3))
    with jax.enable_x64(True):
        Y, X = np.concatenate(Ys), np.concatenate(Xs)
        base = neg_log_posterior_parts(X, *args, Y, Structure((9, 8), kernel))
        bal = neg_log_posterior_parts(X, *args, Y, Structure((9, 8), kernel, balance=3.5))
    auto = gpdm.neg_log_posterior(Ys, Xs, *args, dynamics="rbf", order=order, balance="auto")
    plain = gpdm.neg_log_posterior(Ys, Xs, *args, dynamics="rbf", order=order)
    assert auto - plain == pytest.approx((3.5 - 1.0) * float(base["dynamics"]), rel=1e-10)
    for part in ("map", "w_prior", "hyper_prior", "dynamics"):
        assert float(bal[part]) == float(base[part])


def test_w_prior_is_the_half_normal_density():
    rng = np.random.default_rng(4)
    Ys, Xs = _random_problem(rng, (6,))
    alpha, beta, w = (
        np.array([0.2, 1.1, 0.8, 3.0]),
        np.array([1.0, 0.7, 20.0]),
        rng.uniform(1, 3, 5),
    )
    k2 = 2.5
    with_prior = gpdm.neg_log_posterior(Ys, Xs, alpha, beta, w, w_prior_variance=k2)
    without = gpdm.neg_log_posterior(Ys, Xs, alpha, beta, w, w_prior_variance=None)
    half_normal = np.sqrt(2 / (np.pi * k2)) * np.exp(-(w**2) / (2 * k2))
    assert with_prior - without == pytest.approx(-np.sum(np.log(half_normal)), rel=1e-12)


def test_single_pair_closed_form():
    """Two frames, linear dynamics in 1-D: every term by hand."""
    Y = np.array([[1.0, -2.0], [0.5, 0.25]])
    X = np.array([[0.3], [-0.4]])
    alpha, beta, w = np.array([0.9, 2.0]), np.array([1.5, 0.8, 4.0]), np.array([1.2, 0.7])
    L = gpdm.neg_log_posterior(Y, X, alpha, beta, w, dynamics="linear", w_prior_variance=None)
    ln2pi = math.log(2 * math.pi)
    r2 = (0.3 + 0.4) ** 2
    K = np.array([[1.5 + 0.25, 1.5 * math.exp(-0.4 * r2)], [1.5 * math.exp(-0.4 * r2), 1.75]])
    YW = Y * w
    L_Y = 2 * ln2pi + np.linalg.slogdet(K)[1] + 0.5 * np.trace(np.linalg.solve(K, YW @ YW.T))
    L_Y -= 2 * np.sum(np.log(w))
    kx = 0.9 * 0.3**2 + 0.5
    L_X = 0.5 * ln2pi + 0.5 * math.log(kx) + 0.5 * 0.4**2 / kx + 0.5 * ln2pi + 0.5 * 0.3**2
    expected = L_Y + L_X + np.sum(np.log(beta)) + np.sum(np.log(alpha))
    assert L == pytest.approx(expected, rel=1e-13)


def test_gplvm_has_no_dynamics_hyperparameters():
    rng = np.random.default_rng(5)
    Ys, Xs = _random_problem(rng, (6,))
    beta, w = np.array([1.0, 0.7, 20.0]), np.ones(5)
    a = gpdm.neg_log_posterior(Ys, Xs, None, beta, w, dynamics=None)
    b = gpdm.neg_log_posterior(Ys, Xs, [5.0, 5.0], beta, w, dynamics=None)
    assert a == b


@gpdm.runtime.compute
def test_vmapped_factorisations_equal_one_at_a_time():
    """Under vmap the host factorises the whole batch in one call
    (`linalg._logdet_inverse_upper`): the values, inverses and gradients equal those of each
    member alone, and a member that cannot be factorised is +inf / NaN without touching the
    others."""
    from gpdm import linalg

    rng = np.random.default_rng(0)
    B = rng.standard_normal((4, 6, 6))
    K = jnp.asarray(B @ B.transpose(0, 2, 1) + 0.5 * np.eye(6))
    K = K.at[2].set(-jnp.eye(6))  # not positive definite
    Z = jnp.asarray(rng.standard_normal((4, 6, 2)))

    def nll(K, Z):
        return linalg.gaussian_nll(K, Z)[0]

    values, (dK, dZ) = jax.jit(jax.vmap(jax.value_and_grad(nll, argnums=(0, 1))))(K, Z)
    logdets, inverses, _ = jax.jit(jax.vmap(linalg.logdet_inverse))(K)
    for i in range(4):
        value, (dK_i, dZ_i) = jax.value_and_grad(nll, argnums=(0, 1))(K[i], Z[i])
        logdet, inverse, _ = linalg.logdet_inverse(K[i])
        if i == 2:
            assert np.isinf(values[i]) and np.isinf(logdets[i]) and np.isnan(inverses[i]).all()
            continue
        np.testing.assert_allclose(values[i], value, rtol=1e-14)
        np.testing.assert_allclose(logdets[i], logdet, rtol=1e-14)
        np.testing.assert_allclose(inverses[i], inverse, rtol=1e-14)
        np.testing.assert_allclose(inverse, np.linalg.inv(K[i]), rtol=1e-10)
        np.testing.assert_allclose(dK[i], dK_i, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(dZ[i], dZ_i, rtol=1e-12, atol=1e-14)
