"""The well-posed learning's dynamics choice (`gpdm.choice`): which candidates, which is kept."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

import gpdm
from gpdm import choice, scores
from gpdm.cli import load_file
from gpdm.errors import InputError
from gpdm.linalg import CholeskyError
from gpdm.report import fit_summary, format_info
from gpdm.settings import HELD_ALPHA, Settings


@pytest.fixture(scope="module")
def Y() -> np.ndarray:
    encoder = gpdm.mocap.PoseEncoder(preset="nips62")
    return encoder.fit_transform(gpdm.datasets.synthetic_walk(60, seed=4))


def test_candidates_follow_the_learning_and_the_kernel():
    assert Settings().candidates == ("learned", "held", "tpami")
    assert Settings(dynamics_choice="tpami").candidates == ("tpami",)
    assert Settings(dynamics="rbf").candidates == ("learned",)  # no held values for it
    assert Settings(learning="map").candidates == ("learned",)
    assert Settings(dynamics_choice="held").resolve(62).alpha0.tolist() == list(HELD_ALPHA["held"])
    assert not Settings(dynamics_choice="held").resolve(62).free_alpha
    assert Settings(dynamics_choice="learned").resolve(62).free_alpha
    with pytest.raises(InputError, match="dynamics_choice belongs to learning='well_posed'"):
        Settings(learning="fixed", dynamics_choice="held")
    with pytest.raises(InputError, match="defined for first-order linear\\+RBF"):
        Settings(dynamics="rbf", dynamics_choice="tpami")
    with pytest.raises(InputError, match="dynamics_choice"):
        Settings(dynamics_choice="sometimes")


def test_the_generation_score_is_the_measure_of_the_users_generation(Y):
    model = gpdm.GPDM(dynamics_choice="held", max_iter=40).fit(Y)
    X = model.simulate(model.X_[0][-1], choice.N_STEPS)
    poses = model.reconstruct(X[-choice.TAIL :])[0]
    expected = scores.near_and_pace(poses, Y)["generation"]
    assert choice.generation_score(model.state_) == pytest.approx(expected, rel=1e-9)
    assert model.state_.fit.choice is None  # one candidate named: no choice made


def test_a_motion_that_rests_at_its_end_may_rest(Y, monkeypatch):
    """A generation that comes to rest near the data is good where the training motion itself
    rests at its end (its last 0.3 s at under half its pace), and frozen elsewhere."""
    held_end = np.vstack([Y, np.repeat(Y[-1:], 30, axis=0)])
    assert scores.rests_at_end(held_end) and not scores.rests_at_end(Y)
    for data, rests in [(held_end, True), (Y, False)]:
        model = gpdm.GPDM(dynamics_choice="learned", max_iter=30).fit(data)
        last = model.X_[0][-1]
        monkeypatch.setattr(
            choice, "simulate_jit", lambda p, s, start, n, last=last: np.tile(last, (n, 1))
        )
        still = np.repeat(model.reconstruct(last)[0][None], choice.TAIL, axis=0)
        figures = scores.near_and_pace(still, data)
        assert figures["pace"] == 0
        expected = figures["near"] / 2 if rests else figures["generation"]
        assert choice.generation_score(model.state_) == pytest.approx(expected)
        monkeypatch.undo()


@pytest.mark.parametrize(
    ("figures", "tried", "kept"),
    [
        ([0.4], ["learned"], "learned"),  # good at once: the others are not fitted
        ([3.0, 0.9], ["learned", "held"], "held"),  # the first good one
        ([3.0, 2.0, 5.0], ["learned", "held", "tpami"], "held"),  # none good: the lowest
        ([2.0, 2.0, 2.0], ["learned", "held", "tpami"], "learned"),  # a tie: the earlier
    ],
)
def test_auto_keeps_the_first_good_candidate_else_the_best(Y, monkeypatch, figures, tried, kept):
    given = iter(figures)
    monkeypatch.setattr(choice, "generation_score", lambda state, rate: next(given))
    model = gpdm.GPDM(max_iter=20).fit(Y)
    assert [name for name, _ in model.state_.fit.choice] == tried
    assert [score for _, score in model.state_.fit.choice] == figures[: len(tried)]
    assert model.state_.settings.dynamics_choice == kept
    direct = gpdm.GPDM(max_iter=20, dynamics_choice=kept).fit(Y)  # the same fit, named
    np.testing.assert_allclose(model.X_[0], direct.X_[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(model.alpha_, direct.alpha_)
    assert model.get_params()["dynamics_choice"] is None  # the constructor's setting stays


def test_a_candidate_that_fails_numerically_leaves_the_others(Y, monkeypatch):
    real = choice.learn

    def failing(settings, *args, **kwargs):
        if settings.dynamics_choice == "held":
            raise CholeskyError("not positive definite")
        return real(settings, *args, **kwargs)

    given = iter([3.0, 0.5])
    monkeypatch.setattr(choice, "learn", failing)
    monkeypatch.setattr(choice, "generation_score", lambda state, rate: next(given))
    model = gpdm.GPDM(max_iter=15).fit(Y)
    assert model.state_.fit.choice == (("learned", 3.0), ("held", np.inf), ("tpami", 0.5))
    assert model.state_.settings.dynamics_choice == "tpami"


def test_a_sequence_too_short_for_the_check_learns_alpha_with_a_warning(Y):
    short = Y[:6]  # no two frames 0.1 s apart at 60 Hz
    with pytest.warns(choice.ChoiceWarning, match=r"6 frames is too short .*at least 7 needed"):
        model = gpdm.GPDM(max_iter=10).fit([Y, short])
    assert model.state_.settings.dynamics_choice == "learned"
    assert model.state_.fit.choice is None
    at_30_hz = gpdm.GPDM(max_iter=10).fit([Y, short], rate=30.0)  # 3 frames apart: no warning
    assert at_30_hz.state_.fit.choice is not None


def test_the_choice_is_saved_and_shown(Y, tmp_path, monkeypatch):
    given = iter([np.inf, 1.5, 0.7])
    monkeypatch.setattr(choice, "generation_score", lambda state, rate: next(given))
    model = gpdm.GPDM(max_iter=15).fit(Y)
    path = tmp_path / "m.gpdm"
    model.save(path)
    loaded = gpdm.GPDM.load(path)
    assert loaded.state_.fit.choice == (("learned", np.inf), ("held", 1.5), ("tpami", 0.7))
    assert loaded.state_.settings.dynamics_choice == "tpami"
    text = format_info(load_file(str(path)), str(path))
    assert "dynamics: α held at (0.009, 0.2, 0.001, 1000000.0) (dynamics_choice='tpami')" in text
    assert "scores: learned inf, held 1.5, tpami 0.7" in text
    summary = fit_summary(model, [Y], 1.0)
    assert summary.endswith(
        "dynamics_choice 'tpami' kept of learned, held, tpami (gpdm info shows their scores)"
    )
    with zipfile.ZipFile(path) as archive:
        meta = json.loads(archive.read("gpdm.json"))
    assert meta["format_version"] == 5 and meta["fit"]["choice"][0] == ["learned", None]


def test_well_posed_files_written_before_the_choice_learned_alpha():
    data = Settings(learning="well_posed").to_json()
    del data["dynamics_choice"]
    assert Settings.from_json(data).dynamics_choice == "learned"
    assert Settings.from_json(Settings(learning="map").to_json()).dynamics_choice is None
