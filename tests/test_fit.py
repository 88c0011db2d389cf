"""MAP learning: it lowers the objective, converges, holds fixed parameters, matches reference."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import beta_to_paper, fitted_model, load
from synthetic import loop_sequence

import gpdm
from gpdm.init import pca_latents
from gpdm.kernels import DynamicsKernel
from gpdm.objective import Structure, neg_log_posterior_parts, w_closed_form


def _free_gradient(model):
    """Gradient of L w.r.t. the learned variables (X, ln α if learned, ln β2, ln β3, ln w)."""
    s = model.state_.structure
    Y = np.concatenate(model.Y_)

    def f(X, la, lb, lw):
        beta = jnp.concatenate([jnp.ones(1), jnp.exp(lb)])
        return neg_log_posterior_parts(X, jnp.exp(la), beta, jnp.exp(lw), Y, s)["total"]

    with jax.enable_x64(True):
        args = (
            np.concatenate(model.X_),
            np.log(model.alpha_),
            np.log(model.beta_[1:]),
            np.log(model.w_),
        )
        grads = jax.grad(f, argnums=(0, 1, 2, 3))(*args)
    if model.fix_dynamics is not None:
        grads = grads[:1] + grads[2:]
    return np.concatenate([np.ravel(g) for g in grads])


def test_fit_lowers_objective_monotonically():
    Y = loop_sequence(40, 8)
    model = gpdm.GPDM(latent_dim=3).fit(Y, max_iter=60)  # it converges in about 100
    h = model.history_
    assert len(h) == model.n_iter_ == 60
    assert np.all(np.diff(h) <= 1e-9 * np.abs(h[:-1]))
    assert model.value_ < h[0]
    assert model.value_ == pytest.approx(model.neg_log_posterior(), rel=1e-12)
    assert model.X_[0].shape == (40, 3) and model.w_.shape == (8,)
    np.testing.assert_allclose(model.mean_, Y.mean(axis=0))


@pytest.mark.parametrize(
    "settings",
    # free latents: the gradient over every X vanishes (test_back_constraint checks the
    # back-constrained stationary point)
    [dict(dynamics=None, back_constraint="none"), dict(fix_dynamics=(0.2, 1.0, 0.5, 10.0))],
    ids=["gplvm", "fixed-dynamics"],
)
def test_fit_converges_to_a_stationary_point(settings):
    """Where the MAP problem has a finite optimum, the fit stops there with a small gradient."""
    Y = loop_sequence(12, 5, seed=5) + 0.3 * np.random.default_rng(0).standard_normal((12, 5))
    model = gpdm.GPDM(latent_dim=2, **settings).fit(Y, max_iter=3000)
    assert model.converged_, model.message_
    g0 = _free_gradient(gpdm.GPDM(latent_dim=2, **settings).fit(Y, max_iter=1))
    g = _free_gradient(model)
    assert np.max(np.abs(g)) < 1e-3 * np.max(np.abs(g0))


def test_fixed_parameters_do_not_move():
    Y = loop_sequence(30, 6)
    fixed = (0.009, 0.2, 0.001, 1e6)
    model = gpdm.GPDM(fix_dynamics=fixed, fix_beta1=True).fit(Y, max_iter=50)
    np.testing.assert_array_equal(model.alpha_, fixed)
    assert model.beta_[0] == 1.0
    held = gpdm.GPDM(fix_dynamics=True, alpha_init=(0.2, 1.5, 0.5, 10.0)).fit(Y, max_iter=20)
    np.testing.assert_array_equal(held.alpha_, (0.2, 1.5, 0.5, 10.0))
    free = gpdm.GPDM(fix_beta1=False).fit(Y, max_iter=50)
    assert free.beta_[0] != 1.0


def test_closed_form_w_step_matches_reference(reference_dir):
    init = reference_dir / "init"
    Y, X = load(init / "Y.csv"), load(init / "X_init.csv")
    beta = beta_to_paper(load(init / "theta.csv"))
    with jax.enable_x64(True):
        s = Structure(lengths=(len(Y),), kernel=DynamicsKernel("linear+rbf"), w_prior_variance=1e6)
        w = np.asarray(w_closed_form(X[None], beta, Y, s))
    np.testing.assert_allclose(w, load(init / "w_after_Wstep.csv"), rtol=1e-10)


def test_closed_form_w_update_lowers_objective():
    Y = loop_sequence(30, 6)
    model = gpdm.GPDM(w_update="closed_form", w_every=10).fit(Y, max_iter=60)
    assert model.value_ < model.history_[0]
    assert model.n_iter_ <= 60


def test_pca_init_matches_reference_up_to_sign(reference_dir):
    init = reference_dir / "init"
    X, X_ref = pca_latents(load(init / "Y.csv"), 3), load(init / "X_init.csv")
    signs = np.sign(np.sum(X * X_ref, axis=0))
    np.testing.assert_allclose(X * signs, X_ref, atol=1e-12)


@pytest.mark.parametrize("tag", ["205", "015"])
def test_from_state_reproduces_reference_fit(reference_dir, tag):
    model = fitted_model(reference_dir, tag)
    L_ref = float(load(reference_dir / f"fit-{tag}" / "L_final.csv")[0])
    assert model.neg_log_posterior() == pytest.approx(L_ref, rel=1e-9)


def test_one_sequence_as_list_fits_the_same():
    Y = loop_sequence(25, 6)
    a = gpdm.GPDM().fit(Y, max_iter=30)
    b = gpdm.GPDM().fit([Y], max_iter=30)
    np.testing.assert_array_equal(a.X_[0], b.X_[0])
    assert a.value_ == b.value_


def test_several_sequences_and_gplvm():
    Ys = [loop_sequence(20, 6, seed=1), loop_sequence(24, 6, seed=2, phase=1.0)]
    model = gpdm.GPDM(dynamics="rbf", order=2, velocity=True).fit(Ys, max_iter=80)
    assert [x.shape for x in model.X_] == [(20, 3), (24, 3)]
    assert model.value_ < model.history_[0]
    gplvm = gpdm.GPDM(dynamics=None).fit(Ys, max_iter=80)
    assert gplvm.alpha_.size == 0 and gplvm.value_ < gplvm.history_[0]


def test_balanced_fit_uses_d_over_D():
    Y = loop_sequence(25, 9)
    model = gpdm.GPDM(balance="auto").fit(Y, max_iter=40)
    # balanced learning works on Y over a scale σ: its W prior's κ² is 1e6 in units of σ⁻²
    kappa2 = 1e6 / model.state_.scale**2
    expected = gpdm.neg_log_posterior(
        model.Y_,
        model.X_,
        model.alpha_,
        model.beta_,
        model.w_,
        balance=9 / 3,
        w_prior_variance=kappa2,
    )
    assert model.neg_log_posterior() == pytest.approx(expected, rel=1e-12)


def test_progress_and_callback_stop(capsys):
    Y = loop_sequence(25, 6)
    seen = []
    model = gpdm.GPDM().fit(
        Y, max_iter=10, progress=True, callback=lambda i, v: seen.append(v) or i >= 5
    )
    assert len(seen) == 5 and model.n_iter_ == 5 and not model.converged_
    assert "stopped by the callback" in model.message_
    err = capsys.readouterr().err
    assert "gpdm fit [##" in err and " 5/10  objective" in err


def test_random_init_is_seeded():
    Y = loop_sequence(20, 6)
    a = gpdm.GPDM(init="random").fit(Y, seed=3, max_iter=5)
    b = gpdm.GPDM(init="random", seed=3).fit(Y, max_iter=5)
    c = gpdm.GPDM(init="random").fit(Y, seed=4, max_iter=5)
    np.testing.assert_array_equal(a.X_[0], b.X_[0])
    assert not np.array_equal(a.X_[0], c.X_[0])


@pytest.mark.parametrize("learning", ["balanced", "fixed", "well_posed"])
def test_units_do_not_matter(learning):
    """Every learning but "map" works on the data over one scale: Y·s gives the same model."""
    Y = 20 * loop_sequence(30, 6)
    models = {
        s: gpdm.GPDM(latent_dim=2, learning=learning).fit(Y * s, max_iter=40)
        for s in (1e-6, 1.0, 1e6)
    }
    one = models[1.0]
    for s, m in models.items():
        np.testing.assert_allclose(m.X_[0], one.X_[0], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(m.alpha_, one.alpha_, rtol=1e-6)
        np.testing.assert_allclose(m.beta_, one.beta_, rtol=1e-6)
        np.testing.assert_allclose(m.w_ * s, one.w_, rtol=1e-6)
        np.testing.assert_allclose(
            m.reconstruct(m.X_[0])[0], s * one.reconstruct(one.X_[0])[0], rtol=1e-6, atol=1e-9 * s
        )
        assert m.value_ == pytest.approx(m.neg_log_posterior(), rel=1e-12)
    assert models[1e6].state_.scale == pytest.approx(1e6 * one.state_.scale)


# the fill's latent search on the 60-iteration fixed-α model ends 1e-4 apart for poses 1e-11
# apart (measured), so there the filled frames can only agree to that
@pytest.mark.parametrize(("learning", "fill_tol"), [("well_posed", 1e-7), ("fixed", 1e-3)])
def test_constant_channels_left_out_change_nothing(learning, fill_tol):
    """With ``constant_channels="omit"`` a fit of Y with constant channels inserted is the fit
    of Y: the same latents, hyperparameters, scales of the moving channels, objective value,
    reconstruction and filled frames, and the constant channels are predicted as their value.
    Counted (``"keep"``), the same channels change the model."""
    Y = 20 * loop_sequence(30, 6)
    Y_c = np.insert(Y, [1, 4, 4], [3.5, -2.0, 0.0], axis=1)  # channels 1, 5, 6 constant
    moving = np.array([0, 2, 3, 4, 7, 8])
    missing = np.zeros(30, bool)
    missing[12:16] = True

    def fit(data, omit):
        settings = {"learning": learning, "constant_channels": omit}
        return gpdm.GPDM(latent_dim=2, **settings).fit(data, max_iter=60)

    plain, padded = fit(Y, "omit"), fit(Y_c, "omit")
    assert padded.state_.structure.channels == tuple(moving)
    np.testing.assert_allclose(padded.X_[0], plain.X_[0], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(padded.alpha_, plain.alpha_, rtol=1e-6)
    np.testing.assert_allclose(padded.beta_, plain.beta_, rtol=1e-6)
    np.testing.assert_allclose(padded.w_[moving], plain.w_, rtol=1e-6)
    assert padded.value_ == pytest.approx(plain.value_, rel=1e-9)
    poses = padded.reconstruct(padded.X_[0])[0]
    np.testing.assert_allclose(poses[:, moving], plain.reconstruct(plain.X_[0])[0], rtol=1e-6)
    np.testing.assert_array_equal(poses[:, [1, 5, 6]], np.broadcast_to([3.5, -2.0, 0.0], (30, 3)))
    filled = padded.fill_missing(Y_c, missing)
    # the fill infers new latents by L-BFGS from the two fits, which agree to 1e-6; under fixed
    # α its ill-conditioned optimum moves by more, so the fill is compared in the data's scale
    atol = fill_tol * np.abs(Y).max()
    np.testing.assert_allclose(filled[:, moving], plain.fill_missing(Y, missing), rtol=0, atol=atol)
    kept = fit(Y_c, "keep")
    assert kept.state_.structure.channels is None
    assert abs(np.log(kept.beta_[2] / plain.beta_[2])) > 0.01
