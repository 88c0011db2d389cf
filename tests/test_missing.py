"""Missing frames: the objective, its gradient, latent initialisation, learning and filling."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.test_util
import numpy as np
import pytest
from synthetic import loop_sequence

import gpdm
from gpdm.fit import initial_latents
from gpdm.init import interpolate_in_time, pca_latents
from gpdm.objective import Structure, neg_log_posterior_parts
from gpdm.validate import make_kernel


@pytest.mark.parametrize("dynamics,order,velocity", [("linear+rbf", 1, False), ("rbf", 2, True)])
def test_gradient_with_missing_frames_finite_differences(dynamics, order, velocity):
    rng = np.random.default_rng(7)
    lengths = (9, 8)
    X = np.cumsum(0.3 * rng.standard_normal((17, 2)), axis=0)
    missing = np.zeros(17, bool)
    missing[[2, 3, 4, 12]] = True
    Y = rng.standard_normal((17, 4))[~missing]
    kernel = make_kernel(dynamics, order, False)
    s = Structure(lengths, kernel, velocity=velocity, observed=tuple(np.flatnonzero(~missing)))
    alpha = np.exp(rng.uniform(-0.5, 0.5, kernel.n_alpha))
    beta, w = np.array([1.2, 0.8, 15.0]), rng.uniform(0.5, 2.0, 4)

    def f(X, a, b, w):
        return neg_log_posterior_parts(X, a, b, w, jnp.asarray(Y), s)["total"]

    with jax.enable_x64(True):
        jax.test_util.check_grads(f, (X, alpha, beta, w), order=1, modes=["rev"], eps=1e-6)
        grad_X = np.asarray(jax.grad(f)(X, alpha, beta, w))
    # a missing frame's latent point still feels the dynamics
    assert np.all(np.abs(grad_X[missing]) > 0)


def test_interpolate_in_time_follows_a_cubic_and_holds_the_edges():
    t = np.arange(30.0)
    X = np.stack([0.01 * t**3 - 0.2 * t**2 + t, np.full(30, 2.0)], axis=1)
    missing = np.zeros(30, bool)
    missing[[0, 1, 10, 11, 12, 13, 29]] = True
    filled = interpolate_in_time(np.where(missing[:, None], np.nan, X), missing)
    np.testing.assert_allclose(filled[10:14], X[10:14], atol=1e-10)  # a cubic is reproduced
    np.testing.assert_array_equal(filled[:2], np.tile(X[2], (2, 1)))
    np.testing.assert_array_equal(filled[29], X[28])
    np.testing.assert_array_equal(filled[~missing], X[~missing])


def _walk(n_frames=120, seed=0):
    motion = gpdm.datasets.synthetic_walk(n_frames=n_frames, fps=60.0, seed=seed)
    return gpdm.mocap.PoseEncoder(preset="nips62").fit_transform(motion)


def _gap(T, start, length):
    mask = np.zeros(T, bool)
    mask[start : start + length] = True
    return mask


def test_no_missing_frames_fits_exactly_as_without_a_mask():
    Y = loop_sequence(30, 6)
    a = gpdm.GPDM().fit(Y, max_iter=40)
    b = gpdm.GPDM().fit(Y, missing=np.zeros(30, bool), max_iter=40)
    np.testing.assert_array_equal(a.X_[0], b.X_[0])
    np.testing.assert_array_equal(a.alpha_, b.alpha_)
    assert a.value_ == b.value_


def test_missing_latents_start_on_a_spline_through_the_pca_of_observed_frames():
    Y = loop_sequence(30, 6)
    mask = _gap(30, 10, 6)
    X0 = initial_latents(gpdm.Settings(), Y - Y[~mask].mean(0), [30], [mask], None)
    np.testing.assert_allclose(X0[~mask], pca_latents(Y[~mask] - Y[~mask].mean(0), 3))
    np.testing.assert_allclose(X0, interpolate_in_time(X0, mask))


def test_fill_beats_spline_on_a_20_frame_gap_and_keeps_observed_frames():
    Y = _walk()
    mask = _gap(len(Y), 50, 20)
    Y_lost = np.where(mask[:, None], np.nan, Y)  # NaN is fine in missing frames
    model = gpdm.GPDM(learning="balanced", hyper_bounds=(1e-6, 1e4)).fit(
        Y_lost, missing=mask, max_iter=150
    )
    filled = model.fill_missing(Y_lost, mask)
    np.testing.assert_array_equal(filled[~mask], Y[~mask])
    spline = interpolate_in_time(Y_lost, mask)

    def rms(F):
        return np.sqrt(np.mean(np.sum((F[mask] - Y[mask]) ** 2, axis=1)))

    assert rms(filled) < 0.5 * rms(spline)
    assert np.all(np.isfinite(filled))


def test_two_stage_learning_holds_the_first_stages_hyperparameters():
    Y = loop_sequence(40, 6)
    mask = _gap(40, 12, 18)  # longer than TWO_STAGE_GAP: two stages by default
    learn_alpha = {"dynamics_choice": "learned"}  # α learned in every fit, so the stages decide it
    model = gpdm.GPDM(**learn_alpha).fit(Y, missing=mask, max_iter=60)
    first = gpdm.GPDM(two_stage_gaps=False, **learn_alpha).fit(
        Y[::2], missing=mask[::2], max_iter=60
    )
    for held, learned in [(model.alpha_, first.alpha_), (model.beta_, first.beta_)]:
        np.testing.assert_array_equal(held, learned)
    np.testing.assert_allclose(model.w_, first.w_, rtol=1e-14)  # through the units: rounding
    one = gpdm.GPDM(two_stage_gaps=False, **learn_alpha).fit(Y, missing=mask, max_iter=60)
    assert not np.array_equal(one.alpha_, model.alpha_)


def test_several_sequences_each_with_its_own_mask():
    Ys = [loop_sequence(24, 6, seed=1), loop_sequence(20, 6, seed=2, phase=0.5)]
    masks = [_gap(24, 5, 4), np.zeros(20, bool)]
    model = gpdm.GPDM().fit(Ys, missing=masks, max_iter=60)
    filled = model.fill_missing(Ys, masks)
    np.testing.assert_array_equal(filled[0][~masks[0]], Ys[0][~masks[0]])
    np.testing.assert_array_equal(filled[1], Ys[1])
    assert model.value_ == pytest.approx(model.neg_log_posterior(), rel=1e-12)


def test_fill_a_new_sequence_under_a_learned_model():
    Y = _walk(100)
    model = gpdm.GPDM().fit(Y, max_iter=150)
    new = _walk(60, seed=1)
    mask = _gap(60, 20, 8)
    filled = model.fill_missing(new, mask)
    np.testing.assert_array_equal(filled[~mask], new[~mask])
    err = np.sqrt(np.mean(np.sum((filled[mask] - new[mask]) ** 2, axis=1)))
    assert err < np.sqrt(np.mean(np.sum((new[mask] - new.mean(0)) ** 2, axis=1)))


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda Y: gpdm.GPDM().fit(Y, missing=np.zeros(29, bool)), r"missing\[0\]: expected a boo"),
        (lambda Y: gpdm.GPDM().fit(Y, missing=np.ones(30, bool)), r"every frame is marked missing"),
        (lambda Y: gpdm.GPDM().fit(Y, missing=np.arange(30) > 2), r"only 3 frames are observed"),
        (lambda Y: gpdm.GPDM().fit(Y, missing=list(np.zeros(30))), r"one mask per sequence"),
        (
            lambda Y: gpdm.GPDM().fit(np.where(_gap(30, 0, 2)[:, None], np.nan, Y)),
            r"NaN/inf entries in observed frames",
        ),
        (
            lambda Y: gpdm.GPDM(two_stage_gaps="yes").fit(Y, missing=_gap(30, 3, 20)),
            r"two_stage_gaps",
        ),
        (lambda Y: gpdm.GPDM().fit(Y, max_iter=5).fill_missing(Y, None), r"missing: expected a"),
    ],
)
def test_bad_masks_give_clear_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call(loop_sequence(30, 6))


def test_from_state_accepts_nan_in_missing_frames_and_centres_on_observed_ones():
    Y = loop_sequence(30, 6)
    mask = _gap(30, 10, 6)
    model = gpdm.GPDM().fit(Y, missing=mask, max_iter=20)
    Y_lost = np.where(mask[:, None], np.nan, Y)
    again = gpdm.GPDM.from_state(
        Y_lost, model.X_, model.alpha_, model.beta_, model.w_, missing=[mask]
    )
    np.testing.assert_allclose(again.mean_, Y[~mask].mean(0))
    assert again.neg_log_posterior() == pytest.approx(model.neg_log_posterior(), rel=1e-12)
