"""Bad input: a clear ValueError naming the argument, raised before any JAX work."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from synthetic import loop_sequence

import gpdm
import gpdm.fit
import gpdm.objective
from gpdm.fit import fit_map
from gpdm.objective import Structure
from gpdm.validate import make_kernel


@pytest.fixture
def no_jax(monkeypatch):
    """Fail loudly if the objective or the optimiser is reached."""

    def boom(*args, **kwargs):
        raise AssertionError("JAX work started before the input was checked")

    monkeypatch.setattr(gpdm.objective, "parts_jit", boom)
    monkeypatch.setattr(gpdm.fit, "fit_map", boom)


Y = loop_sequence(12, 5)
GOOD = dict(alpha=[0.1, 1.0, 0.9, np.e], beta=[1.0, 1.0, np.e], w=np.ones(5))


def _nlp(Y_list=Y, X_list=None, **kw):
    X_list = np.zeros((len(Y), 2)) if X_list is None else X_list
    args = {**GOOD, **kw}
    settings = {k: args.pop(k) for k in list(args) if k not in ("alpha", "beta", "w")}
    return gpdm.neg_log_posterior(
        Y_list, X_list, args["alpha"], args["beta"], args["w"], **settings
    )


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: gpdm.GPDM().fit(Y[:, 0]), r"Y: expected a 2-D array .* got shape \(12,\)"),
        (lambda: gpdm.GPDM().fit(Y[None]), r"Y: expected a 2-D array"),
        (lambda: gpdm.GPDM(order=2).fit(Y[:2]), r"Y\[0\]: .* order 2 needs at least 3 frames"),
        (lambda: gpdm.GPDM().fit(Y[:1]), r"order 1 needs at least 2 frames per sequence, got 1"),
        (
            lambda: gpdm.GPDM().fit(np.where(np.arange(5) == 2, np.nan, Y)),
            r"Y: expected finite values, got 12 NaN/inf .* channel 2",
        ),
        (lambda: gpdm.GPDM().fit([Y, Y * np.inf]), r"Y\[1\]: expected finite values"),
        (lambda: gpdm.GPDM(latent_dim=5).fit(Y), r"latent_dim: expected 1 <= latent_dim < D = 5"),
        (lambda: gpdm.GPDM(latent_dim=0).fit(Y), r"latent_dim"),
        (lambda: gpdm.GPDM(latent_dim=2.5).fit(Y), r"latent_dim: expected an integer >= 1"),
        (lambda: gpdm.GPDM(dynamics="gaussian").fit(Y), r"dynamics: expected one of 'rbf'"),
        (lambda: gpdm.GPDM(order=3).fit(Y), r"order: expected 1 or 2, got 3"),
        (lambda: gpdm.GPDM().fit([Y, Y[:, :4]]), r"Y: all sequences need the same number"),
        (lambda: gpdm.GPDM().fit([]), r"Y: expected a \(T, D\) array or a non-empty list"),
        (lambda: gpdm.GPDM(balance="big").fit(Y), r"balance: expected a positive number or 'auto'"),
        (lambda: gpdm.GPDM(balance=-1).fit(Y), r"balance"),
        (lambda: gpdm.GPDM(w_prior_variance=0).fit(Y), r"w_prior_variance"),
        (lambda: gpdm.GPDM(dt=0).fit(Y), r"dt: expected a positive time step"),
        (lambda: gpdm.GPDM(w_update="newton").fit(Y), r"w_update: expected one of"),
        (lambda: gpdm.GPDM(fix_dynamics=(1.0, 2.0)).fit(Y), r"fix_dynamics: expected 4 values"),
        (lambda: gpdm.GPDM(alpha_init=(1, 1, -1, 1)).fit(Y), r"alpha_init: expected positive"),
        (lambda: gpdm.GPDM(beta_init=(1, 1)).fit(Y), r"beta_init: expected 3 values"),
        (lambda: gpdm.GPDM().fit(Y, max_iter=0), r"max_iter: expected an integer >= 1, got 0"),
        (lambda: gpdm.GPDM(init="spectral").fit(Y), r"init: expected one of 'pca', 'random'"),
        (lambda: gpdm.GPDM().fit(Y, X_init=[np.zeros((11, 3))]), r"X_init: expected latent arrays"),
        (lambda: gpdm.GPDM(hyper_bounds=(1.0, 0.5)).fit(Y), r"hyper_bounds"),
        (
            lambda: gpdm.GPDM(constant_channels="drop").fit(Y),
            r"constant_channels: expected one of 'omit', 'keep', got 'drop'",
        ),
        (
            lambda: gpdm.GPDM(w_prior_variance=None, constant_channels="keep").fit(
                np.c_[Y, np.ones(12)]
            ),
            r"Y: channels \[5\] are constant",
        ),
        (lambda: _nlp(X_list=[np.zeros((12, 2))] * 2), r"X_list: expected one latent array per"),
        (lambda: _nlp(X_list=np.zeros((11, 2))), r"X_list\[0\]: expected 12 latent points"),
        (lambda: _nlp(alpha=[1.0, 1.0]), r"alpha: expected 4 values \(rbf scale"),
        (lambda: _nlp(beta=[1.0, 0.0, 1.0]), r"beta: expected positive finite values"),
        (lambda: _nlp(w=np.ones(4)), r"w: expected 5 finite non-zero channel scales"),
        (lambda: _nlp(dynamics="RBF"), r"dynamics: expected one of"),
        (lambda: _nlp(missing=[np.zeros(12, bool)] * 2), r"missing: expected one mask per seq"),
        (lambda: _nlp(missing=np.zeros(11, bool)), r"missing\[0\]: expected a boolean mask"),
        (lambda: _nlp(missing=np.ones(12, bool)), r"missing: every frame is marked missing"),
    ],
)
def test_bad_input_raises_clear_error(no_jax, call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_unfitted_model_says_so():
    with pytest.raises(ValueError, match="not fitted yet: call fit"):
        gpdm.GPDM().neg_log_posterior()


def test_ill_conditioned_kernel_gets_bounded_jitter_with_warning():
    X = np.zeros((12, 2))  # identical latent points: K_Y is rank one but for tiny noise
    with pytest.warns(gpdm.JitterWarning, match="diagonal jitter of 0.0001"):
        value = _nlp(X_list=X, beta=[1e6, 1.0, 1e300])
    assert np.isfinite(value)


def test_cholesky_failure_is_a_clear_error(monkeypatch):
    indefinite = np.array([[1.0, 2.0], [2.0, 1.0]])
    assert np.isinf(gpdm.linalg._host_inverse(indefinite)[0][0])
    host = gpdm.linalg._host_inverse
    monkeypatch.setattr(gpdm.linalg, "_host_inverse", lambda K: host(-np.eye(len(K))))
    with pytest.raises(gpdm.CholeskyError, match="not positive definite even with jitter"):
        _nlp(X_list=np.random.default_rng(0).standard_normal((12, 2)))


@pytest.mark.parametrize("order", ["2", 2.0, True])
def test_order_must_be_the_integer_1_or_2(order):
    with pytest.raises(ValueError, match="order: expected 1 or 2"):
        gpdm.GPDM(order=order).fit(Y)
    with pytest.raises(ValueError, match="order: expected 1 or 2"):
        _nlp(order=order)


def test_gplvm_needs_no_dynamics_pairs():
    two = Y[:2]
    value = gpdm.neg_log_posterior(
        two, np.zeros((2, 2)), None, GOOD["beta"], GOOD["w"], dynamics=None, order=2
    )
    assert np.isfinite(value)


def test_fit_map_rejects_a_non_finite_start_and_unknown_w_update():
    s = Structure((12,), make_kernel("linear+rbf", 1, False))
    X0 = np.full((12, 2), np.nan)
    args = (Y - Y.mean(0), X0, np.array(GOOD["alpha"]), np.array(GOOD["beta"]), np.ones(5), s)
    with jax.enable_x64(True):  # fit_map is internal: GPDM.fit provides this context
        with pytest.raises(gpdm.CholeskyError, match="not finite at the initial point"):
            fit_map(*args)
        with pytest.raises(ValueError, match="w_update: expected one of 'gradient', 'closed_form'"):
            fit_map(*args, w_update="closed-form")
