"""The settings object and the estimator contract: one list of settings, scikit-learn's rules."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.base import clone
from synthetic import loop_sequence

import gpdm
from gpdm.kernels import TPAMI_ALPHA
from gpdm.settings import NAMES, Settings


def test_the_constructor_takes_exactly_the_settings():
    model = gpdm.GPDM()
    assert tuple(model.get_params()) == NAMES
    assert model.get_params() == {f: getattr(Settings(), f) for f in NAMES}
    assert gpdm.GPDM(2, "rbf").get_params()["dynamics"] == "rbf"  # positional, as before
    with pytest.raises(gpdm.InputError, match="unexpected keyword argument 'latent_dims'"):
        gpdm.GPDM(latent_dims=2)


def test_sklearn_clone_copies_settings_not_state():
    """clone() checks that the constructor stores each parameter as given (it raises if not)."""
    model = gpdm.GPDM(latent_dim=2, learning="balanced", hyper_bounds=(1e-5, 1e4), max_iter=7)
    model.fit(loop_sequence(20, 5))
    copy = clone(model)
    assert copy.get_params() == model.get_params()
    with pytest.raises(AttributeError, match="not fitted yet"):
        _ = copy.X_
    assert not hasattr(copy, "alpha_")


def test_set_params_checks_names_and_returns_the_model():
    model = gpdm.GPDM()
    assert model.set_params(latent_dim=2, learning="map") is model
    assert model.latent_dim == 2
    with pytest.raises(gpdm.InputError, match="unknown setting"):
        model.set_params(speed=3)


def test_fit_overrides_are_recorded_in_the_state():
    model = gpdm.GPDM(latent_dim=2, max_iter=50).fit(loop_sequence(20, 5), max_iter=4, seed=3)
    assert model.state_.settings.max_iter == 4 and model.state_.settings.seed == 3
    assert model.max_iter == 50 and model.n_iter_ <= 4


@pytest.mark.parametrize(
    "settings, max_iter, ftol",
    [
        ({}, 5000, 1e-8),
        ({"learning": "map"}, 1000, 1e-10),
        ({"learning": "fixed"}, 1000, 1e-10),
        ({"max_iter": 40, "ftol": 1e-6}, 40, 1e-6),
        ({"learning": "balanced", "max_iter": 7000}, 7000, 1e-10),
    ],
)
def test_iteration_budget_and_tolerance_follow_the_learning(settings, max_iter, ftol):
    """None means the learning's own: the well-posed learning stops at its optimum, so its
    budget is a guard; the others run to theirs. The file keeps None (the setting as given)."""
    s = Settings(**settings)
    assert s.max_iterations == max_iter
    assert (s.resolve(5).max_iter, s.resolve(5).ftol) == (max_iter, ftol)
    assert Settings.from_json(s.to_json()).max_iterations == max_iter


@pytest.mark.parametrize(
    "settings, method, balance, held",
    [
        ({}, "well_posed", 1.0, None),
        ({"balance": 1.0}, "well_posed", 1.0, None),
        ({"learning": "map"}, "map", 1.0, None),
        ({"balance": "auto"}, "balanced", 5 / 2, None),
        ({"learning": "balanced"}, "balanced", 5 / 2, None),
        ({"learning": "balanced", "balance": 3.0}, "balanced", 3.0, None),
        ({"learning": "fixed"}, "fixed", 1.0, TPAMI_ALPHA),
        ({"fix_dynamics": (1.0, 2.0, 3.0, 4.0)}, "fixed", 1.0, (1.0, 2.0, 3.0, 4.0)),
        ({"fix_dynamics": True, "alpha_init": (1, 2, 3, 4)}, "fixed", 1.0, (1, 2, 3, 4)),
    ],
)
def test_learning_follows_from_the_options(settings, method, balance, held):
    resolved = Settings(latent_dim=2, **settings).resolve(5)
    assert resolved.method == method and resolved.balance == balance
    assert resolved.free_alpha == (held is None)
    if held is not None:
        np.testing.assert_array_equal(resolved.alpha0, held)


@pytest.mark.parametrize(
    "settings, match",
    [
        ({"learning": "mapp"}, r"learning: expected one of 'map', 'balanced', 'fixed'"),
        ({"learning": "map", "fix_dynamics": TPAMI_ALPHA}, r"fix_dynamics belongs to .*fixed"),
        ({"learning": "map", "balance": "auto"}, r"balance='auto' belongs to .*balanced"),
        ({"learning": "fixed", "balance": 2.0}, r"balance=2.0 belongs to"),
        ({"learning": "fixed", "dynamics": "rbf"}, r"give fix_dynamics=\(rbf scale"),
        ({"learning": "fixed", "dynamics": None}, r"no dynamics hyperparameters to hold"),
        ({"hyper_bounds": (1.0,)}, r"hyper_bounds: expected \(low, high\)"),
        ({"max_iter": 2.5}, r"max_iter: expected an integer >= 1"),
        ({"velocity": "yes"}, r"velocity: expected True or False"),
        ({"two_stage_gaps": "sometimes"}, r"two_stage_gaps: expected True, False or 'auto'"),
    ],
)
def test_bad_settings_are_clear_errors_at_fit(settings, match):
    model = gpdm.GPDM(**settings)  # the constructor only stores them
    with pytest.raises(gpdm.InputError, match=match):
        model.fit(loop_sequence(12, 5))


def test_settings_round_trip_through_json():
    settings = Settings(
        latent_dim=2, learning="fixed", fix_dynamics=[1, 2, 3, 4], hyper_bounds=[1e-3, 1e3]
    )
    back = Settings.from_json(json.loads(json.dumps(settings.to_json())))
    assert back == settings and back.fix_dynamics == (1.0, 2.0, 3.0, 4.0)
    with pytest.raises(gpdm.InputError, match="unknown setting"):
        Settings.from_json({**settings.to_json(), "extra": 1})


@pytest.mark.parametrize(
    "settings, omits",
    [
        ({}, True),  # the default learning, well_posed
        ({"learning": "two_stage"}, True),
        ({"learning": "map"}, False),
        ({"learning": "balanced"}, False),
        ({"learning": "fixed"}, False),
        ({"learning": "map", "constant_channels": "omit"}, True),
        ({"constant_channels": "keep"}, False),
    ],
)
def test_constant_channels_follow_the_learning_and_files_without_them_kept_them(settings, omits):
    s = Settings(**settings)
    assert s.omits_constant == omits
    assert Settings.from_json(s.to_json()).omits_constant == omits
    old = {k: v for k, v in s.to_json().items() if k != "constant_channels"}
    assert not Settings.from_json(old).omits_constant  # written before the setting existed
