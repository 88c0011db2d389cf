"""The linear back-constraint (``back_constraint="linear"``, the well-posed default): observed
latent points are linear functions of their poses; missing frames' points stay free."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from synthetic import loop_sequence

import gpdm
from gpdm.fit import Packing
from gpdm.init import span_basis
from gpdm.objective import neg_log_posterior_parts
from gpdm.settings import Settings

jax.config.update("jax_enable_x64", True)


def _span_residual(Y: np.ndarray, X: np.ndarray) -> float:
    """How far ``X - mean`` is from every linear function ``(Y - mean) B`` of the poses."""
    Yc, Xc = Y - Y.mean(axis=0), X - X.mean(axis=0)
    B = np.linalg.lstsq(Yc, Xc, rcond=None)[0]
    return float(np.abs(Yc @ B - Xc).max() / np.abs(Xc).max())


@pytest.fixture(scope="module")
def walk():
    """40 frames of a loop in 8 channels: the span of the poses (8-D) is a real constraint on
    40 latent points."""
    return loop_sequence(40, 8) + 0.05 * np.random.default_rng(3).standard_normal((40, 8))


def test_span_basis_is_orthonormal_and_spans_the_poses(walk):
    Yc = walk - walk.mean(axis=0)
    U = span_basis(Yc)
    assert U.shape == (40, 8)
    np.testing.assert_allclose(U.T @ U, np.eye(8), atol=1e-12)
    np.testing.assert_allclose(U @ (U.T @ Yc), Yc, atol=1e-12)
    assert span_basis(np.column_stack([Yc[:, 0], 2 * Yc[:, 0]])).shape == (40, 1)  # rank 1


def test_packing_round_trips_latents_in_the_span():
    rng = np.random.default_rng(0)
    U = np.linalg.qr(rng.standard_normal((7, 3)))[0]  # 7 observed frames of 9
    observed, missing = np.array([0, 1, 2, 4, 5, 6, 8]), np.array([3, 7])
    X = rng.standard_normal((9, 2))
    X[observed] = U @ rng.standard_normal((3, 2))
    p = Packing(9, 2, 4, 0, False, (False, True, True), False, n_basis=3, n_missing=2)
    theta = p.pack(X, np.ones(0), np.ones(3), np.ones(4), basis=U, rows=(observed, missing))
    assert theta.shape == ((3 + 2) * 2 + 2,)
    back = p.unpack(jnp.asarray(theta), np.ones(0), jnp.ones(3), np.ones(4), U, (observed, missing))
    np.testing.assert_allclose(np.asarray(back[0]), X, atol=1e-12)


def test_observed_latents_are_linear_in_the_poses(walk):
    linear = gpdm.GPDM(latent_dim=2).fit(walk)
    free = gpdm.GPDM(latent_dim=2, back_constraint="none").fit(walk)
    assert linear.state_.settings.latent_constraint == "linear"
    assert linear.converged_ and free.converged_
    assert _span_residual(walk, linear.X_[0]) < 1e-9
    assert _span_residual(walk, free.X_[0]) > 1e-3  # the control: the constraint acts


def test_fit_is_stationary_within_the_span(walk):
    """At the end of a fit the gradient over X, projected onto the span of the poses, vanishes
    (the gradient over every X need not: the constraint holds the points). A tight ``ftol``:
    the default stops on the relative decrease of L, not on the gradient."""
    model = gpdm.GPDM(latent_dim=2, ftol=1e-13).fit(walk, max_iter=3000)
    start = gpdm.GPDM(latent_dim=2).fit(walk, max_iter=1)
    U = span_basis(walk - walk.mean(axis=0))

    def projected(m):
        s, Y = m.state_.structure, np.concatenate(m.Y_)

        def objective(X):
            return neg_log_posterior_parts(X, m.alpha_, m.beta_, m.w_, Y, s)["total"]

        g = jax.grad(objective)(np.concatenate(m.X_))
        return np.abs(U.T @ np.asarray(g)).max(), np.abs(np.asarray(g)).max()

    (end, end_full), (begin, _) = projected(model), projected(start)
    assert model.converged_, model.message_
    assert end < 1e-3 * begin
    assert end_full > 10 * end


def test_missing_frames_keep_free_latents(walk):
    missing = np.zeros(40, bool)
    missing[[5, 6, 20]] = True
    model = gpdm.GPDM(latent_dim=2).fit(walk, missing=missing)
    X = model.X_[0]
    assert np.all(np.isfinite(X)) and model.converged_
    assert _span_residual(walk[~missing], X[~missing]) < 1e-9
    filled = model.fill_missing(walk, missing)
    assert np.all(np.isfinite(filled)) and filled.shape == walk.shape


@pytest.mark.parametrize(
    "settings, used",
    [
        ({}, "linear"),
        ({"learning": "map"}, "none"),
        ({"learning": "two_stage"}, "none"),
        ({"learning": "map", "back_constraint": "linear"}, "linear"),
        ({"back_constraint": "none"}, "none"),
    ],
)
def test_default_follows_the_learning(settings, used):
    s = Settings(**settings)
    assert s.latent_constraint == used == s.resolve(5).back_constraint
    assert Settings.from_json(s.to_json()).latent_constraint == used


def test_files_without_the_setting_learned_free_latents():
    old = {k: v for k, v in Settings().to_json().items() if k != "back_constraint"}
    assert Settings.from_json(old).latent_constraint == "none"


@pytest.mark.parametrize(
    "settings, match",
    [
        ({"back_constraint": "kernel"}, r"back_constraint: expected one of"),
        (
            {"learning": "two_stage", "back_constraint": "linear"},
            r"back_constraint='linear' does not go with learning='two_stage'",
        ),
    ],
)
def test_bad_back_constraints_are_errors(settings, match):
    with pytest.raises(gpdm.InputError, match=match):
        Settings(**settings).resolve(5)
