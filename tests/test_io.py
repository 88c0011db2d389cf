"""Model files: exact round trips, no pickle, clear errors for bad files, atomic writes."""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest
from synthetic import loop_sequence

import gpdm
from gpdm.atomic import atomic_path
from gpdm.io import FORMAT_VERSION, ModelFileError, load_model, save_model


@pytest.fixture(scope="module")
def walk_model():
    """A small GPDM fitted to 40 frames of the synthetic walk, and its encoder."""
    motion = gpdm.datasets.synthetic_walk(n_frames=40, fps=60.0, seed=1)
    encoder = gpdm.mocap.PoseEncoder(preset="wang50")
    Y = encoder.fit_transform(motion)
    return gpdm.GPDM(latent_dim=3).fit(Y, max_iter=10), encoder


def _random_state(rng, lengths, D=6, d=2):
    Y = [rng.normal(size=(n, D)) + 3.0 for n in lengths]
    X = [rng.normal(size=(n, d)) for n in lengths]
    return Y, X


def test_round_trip_of_a_fitted_model_is_exact(tmp_path, walk_model):
    model, encoder = walk_model
    path = tmp_path / "walk.gpdm"
    save_model(path, model, encoder)
    loaded = load_model(path)
    m = gpdm.GPDM.from_fitted(loaded.state)
    assert m.neg_log_posterior() == model.neg_log_posterior()
    assert m.value_ == model.value_
    for name in ("alpha_", "beta_", "w_", "mean_", "history_"):
        np.testing.assert_array_equal(getattr(m, name), getattr(model, name))
    for a, b in zip(m.X_ + m.Y_, model.X_ + model.Y_, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (m.n_iter_, m.converged_, m.message_) == (10, model.converged_, model.message_)
    assert m.latent_dim == 3 and m.dynamics == "linear+rbf"
    # The encoder decodes the same motion on the same skeleton.
    Y = model.Y_[0] + model.mean_
    a, b = encoder.inverse_transform(Y), loaded.encoder.inverse_transform(Y)
    assert b.channels == a.channels and b.fps == a.fps
    np.testing.assert_array_equal(b.frames, a.frames)
    np.testing.assert_allclose(b.positions(), a.positions(), rtol=0, atol=1e-12)
    assert loaded.channels == encoder.channels_
    assert loaded.encoder.preset == "wang50"


@pytest.mark.parametrize(
    "settings",
    [
        dict(dynamics="rbf", order=2, ard=True, velocity=True, dt=0.5),
        dict(dynamics=None, w_prior_variance=None),
        dict(dynamics="linear", learning="fixed", fix_dynamics=(0.5, 100.0), fix_beta1=False),
        dict(dynamics="linear", balance="auto", hyper_bounds=(1e-3, 1e3), max_iter=7),
    ],
    ids=["rbf-order2-ard-velocity", "gplvm", "linear-fixed", "linear-balanced"],
)
def test_round_trip_keeps_every_setting(tmp_path, settings):
    rng = np.random.default_rng(0)
    Y, X = _random_state(rng, [9, 7])
    kernel = gpdm.kernels.DynamicsKernel(settings["dynamics"], settings.get("order", 1), True)
    alpha = rng.uniform(0.5, 2.0, kernel.n_alpha) if settings["dynamics"] else np.ones(0)
    if "fix_dynamics" in settings:
        alpha = np.array(settings["fix_dynamics"])
    model = gpdm.GPDM.from_state(Y, X, alpha, [1.5, 0.7, 20.0], rng.uniform(0.5, 2, 6), **settings)
    save_model(tmp_path / "m.gpdm", model, channels=[f"c{i}" for i in range(6)])
    loaded = load_model(tmp_path / "m.gpdm")
    assert gpdm.GPDM.from_fitted(loaded.state).neg_log_posterior() == model.neg_log_posterior()
    for name, value in settings.items():
        got = getattr(gpdm.GPDM.from_fitted(loaded.state), name)
        assert (tuple(got) if isinstance(value, tuple) else got) == value, name
    assert loaded.encoder is None and loaded.channels == tuple(f"c{i}" for i in range(6))
    assert [x.shape for x in gpdm.GPDM.from_fitted(loaded.state).X_] == [(9, 2), (7, 2)]


def test_missing_masks_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    Y, X = _random_state(rng, [10])
    mask = np.zeros(10, dtype=bool)
    mask[3:6] = True
    model = gpdm.GPDM.from_state(
        Y, X, [0.1, 1.0, 0.9, 5.0], [1.0, 1.0, 10.0], np.ones(6), missing=[mask]
    )
    save_model(tmp_path / "m.gpdm", model)
    loaded = gpdm.GPDM.load(tmp_path / "m.gpdm")
    np.testing.assert_array_equal(loaded.missing_[0], mask)
    assert loaded.neg_log_posterior() == model.neg_log_posterior()


def test_file_is_a_zip_of_json_and_plain_npy_arrays(tmp_path, walk_model):
    path = tmp_path / "walk.gpdm"
    save_model(path, *walk_model)
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        meta = json.loads(archive.read("gpdm.json"))
        for name in names:
            if name.endswith(".npy"):
                with archive.open(name) as f:
                    array = np.lib.format.read_array(f, allow_pickle=False)
                assert array.dtype in (np.float64, np.bool_), name
    assert {"alpha.npy", "beta.npy", "w.npy", "Y/0.npy", "X/0.npy", "encoder/mean.npy"} <= set(
        names
    )
    assert meta["format"] == "gpdm-model" and meta["format_version"] == FORMAT_VERSION == 3
    assert meta["gpdm_version"] == gpdm.__version__
    assert meta["settings"]["dynamics"] == "linear+rbf"
    assert meta["encoder"]["preset"] == "wang50" and meta["encoder"]["root_rotation"] == "euler"
    assert len(meta["encoder"]["skeleton"]["joints"]) == 31
    assert "encoder/root_reference.npy" not in names


def test_written_files_have_ordinary_permissions(tmp_path, walk_model):
    path = tmp_path / "walk.gpdm"
    save_model(path, *walk_model)
    motion = gpdm.datasets.synthetic_walk(n_frames=5, fps=60.0, seed=0)
    gpdm.mocap.save_bvh(tmp_path / "walk.bvh", motion)
    gpdm.mocap.save_amc(tmp_path / "walk.amc", motion)
    mask = os.umask(0)
    os.umask(mask)
    for name in ("walk.gpdm", "walk.bvh", "walk.amc"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~mask


def _rewrite(path, out, change_meta=None, drop=()):
    """Copy the archive ``path`` to ``out`` with edited metadata and without ``drop`` entries."""
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            if name in drop:
                continue
            data = src.read(name)
            if name == "gpdm.json" and change_meta:
                meta = json.loads(data)
                change_meta(meta)
                data = json.dumps(meta)
            dst.writestr(name, data)


@pytest.fixture
def saved(tmp_path, walk_model):
    path = tmp_path / "walk.gpdm"
    save_model(path, *walk_model)
    return path


def test_truncated_file(tmp_path, saved):
    data = saved.read_bytes()
    bad = tmp_path / "cut.gpdm"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="not one; it may be truncated"):
        load_model(bad)


def test_corrupt_entry(tmp_path, saved):
    data = bytearray(saved.read_bytes())
    with zipfile.ZipFile(saved) as archive:
        info = archive.getinfo("Y/0.npy")
    middle = info.header_offset + 30 + len(info.filename) + info.compress_size // 2
    data[middle : middle + 8] = b"\xff" * 8
    bad = tmp_path / "corrupt.gpdm"
    bad.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match=r"'Y/0\.npy' is corrupt"):
        load_model(bad)


def test_foreign_files(tmp_path):
    text = tmp_path / "notes.gpdm"
    text.write_text("hello\n")
    with pytest.raises(ModelFileError, match="expected a gpdm model file"):
        load_model(text)
    npz = tmp_path / "arrays.npz"
    np.savez(npz, a=np.ones(3))
    with pytest.raises(ModelFileError, match="zip archive of another kind"):
        load_model(npz)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as archive:
        archive.writestr("gpdm.json", json.dumps({"format": "something-else"}))
    with pytest.raises(ModelFileError, match="zip archive of another kind"):
        load_model(other)
    with pytest.raises(FileNotFoundError, match="no such model file"):
        load_model(tmp_path / "absent.gpdm")


def test_newer_format_version(tmp_path, saved):
    newer = tmp_path / "newer.gpdm"
    _rewrite(saved, newer, lambda m: m.update(format_version=FORMAT_VERSION + 1, gpdm_version="9"))
    message = rf"gpdm 9 in model format version {FORMAT_VERSION + 1}.*Upgrade gpdm"
    with pytest.raises(ModelFileError, match=message):
        load_model(newer)


@pytest.mark.parametrize(
    ("edit", "drop", "message"),
    [
        (None, ("w.npy",), "lacks its entry 'w.npy'"),
        (lambda m: m["shape"].update(D=5), (), r"array 'Y/0': expected float64 of shape \(40, 5\)"),
        (lambda m: m.pop("settings"), (), "metadata is incomplete"),
        (lambda m: m["settings"].update(latent_dim=2), (), "latent_dim = 2, but X has 3"),
    ],
    ids=["missing-array", "wrong-shape", "no-settings", "inconsistent"],
)
def test_incomplete_or_inconsistent_files(tmp_path, saved, edit, drop, message):
    bad = tmp_path / "bad.gpdm"
    _rewrite(saved, bad, edit, drop)
    with pytest.raises(ModelFileError, match=message):
        load_model(bad)


@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_failed_write_leaves_the_old_file_and_no_temporary(
    tmp_path, walk_model, monkeypatch, error
):
    path = tmp_path / "walk.gpdm"
    path.write_bytes(b"the previous model")
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise error
        return original(*args, **kwargs)

    original = np.lib.format.write_array
    monkeypatch.setattr(np.lib.format, "write_array", failing)
    with pytest.raises(type(error)):
        save_model(path, *walk_model)
    assert len(calls) == 3
    assert path.read_bytes() == b"the previous model"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.gpdm"]


def test_atomic_path_needs_an_existing_folder(tmp_path):
    with (
        pytest.raises(FileNotFoundError, match="does not exist"),
        atomic_path(tmp_path / "a" / "b"),
    ):
        pass


def test_saving_needs_a_fitted_model_and_matching_channels(tmp_path, walk_model):
    with pytest.raises(ValueError, match="not fitted"):
        save_model(tmp_path / "m.gpdm", gpdm.GPDM())
    model, _ = walk_model
    with pytest.raises(ValueError, match="channels: expected 50 names"):
        save_model(tmp_path / "m.gpdm", model, channels=["a", "b"])
    assert not (tmp_path / "m.gpdm").exists()


def test_loop_sequence_model_round_trip(tmp_path):
    Y = loop_sequence(n_frames=30, D=5)
    model = gpdm.GPDM(latent_dim=2, order=2).fit(Y, max_iter=5)
    save_model(tmp_path / "loop.gpdm", model)
    loaded = load_model(tmp_path / "loop.gpdm")
    assert gpdm.GPDM.from_fitted(loaded.state).neg_log_posterior() == model.neg_log_posterior()
    assert gpdm.GPDM.from_fitted(loaded.state).order == 2 and loaded.channels is None


def test_loaded_model_predicts_as_the_saved_one(tmp_path, walk_model):
    model, encoder = walk_model
    save_model(tmp_path / "walk.gpdm", model, encoder)
    loaded = gpdm.GPDM.load(tmp_path / "walk.gpdm")
    X = model.simulate(model.X_[0][-1], 5)
    np.testing.assert_array_equal(loaded.simulate(model.X_[0][-1], 5), X)
    for a, b in zip(loaded.reconstruct(X), model.reconstruct(X), strict=True):
        np.testing.assert_array_equal(a, b)


def test_gpdm_save_and_load_methods(tmp_path, walk_model):
    model, encoder = walk_model
    path = tmp_path / "m.gpdm"
    model.save(path, encoder)
    loaded = gpdm.GPDM.load(path)
    assert loaded.neg_log_posterior() == model.neg_log_posterior()
    np.testing.assert_array_equal(loaded.X_[0], model.X_[0])
    assert load_model(path).encoder.channels_ == encoder.channels_


# ----------------------------------------------------------------- rotvec encoders


@pytest.fixture(scope="module")
def turning_walk():
    """The synthetic walk turned 80 degrees about y, near the Euler singularity of its root."""
    walk = gpdm.datasets.synthetic_walk(n_frames=30, fps=60.0, seed=4)
    frames = walk.frames.copy()
    frames[:, walk.channels.index("root.ry")] += 80.0
    return gpdm.mocap.Motion(frames, walk.channels, walk.fps, walk.skeleton)


def _encoded_model(motion, root_rotation):
    encoder = gpdm.mocap.PoseEncoder(preset="wang50", root_rotation=root_rotation)
    return gpdm.GPDM(latent_dim=3).fit(encoder.fit_transform(motion), max_iter=3), encoder


def test_rotvec_encoder_round_trips(tmp_path, turning_walk):
    model, encoder = _encoded_model(turning_walk, "rotvec")
    path = tmp_path / "turn.gpdm"
    save_model(path, model, encoder)
    with zipfile.ZipFile(path) as archive:
        meta = json.loads(archive.read("gpdm.json"))
    assert meta["format_version"] == 3 == FORMAT_VERSION
    assert meta["encoder"]["root_rotation"] == "rotvec"
    loaded = load_model(path).encoder
    assert loaded.root_rotation == "rotvec"
    np.testing.assert_array_equal(loaded.root_reference_, encoder.root_reference_)
    np.testing.assert_array_equal(loaded.transform(turning_walk), encoder.transform(turning_walk))
    Y = model.Y_[0] + model.mean_
    a, b = encoder.inverse_transform(Y), loaded.inverse_transform(Y)
    np.testing.assert_array_equal(b.frames, a.frames)
    euler = gpdm.mocap.PoseEncoder(preset="wang50").fit(turning_walk)
    assert np.abs(euler.inverse_transform(Y).frames - a.frames).max() > 10.0


#: the model settings a format-1 or -2 file stored (gpdm 0.1 before the settings object)
OLD_SETTINGS = dict(
    latent_dim=3,
    dynamics="linear+rbf",
    order=1,
    velocity=False,
    dt=1.0,
    ard=False,
    balance=1.0,
    w_prior_variance=1e6,
    fix_beta1=True,
    fix_dynamics=False,
    w_update="gradient",
    alpha_init=None,
    beta_init=None,
)


def _as_version_1(meta, **settings):
    meta["encoder"].pop("root_rotation")
    meta.update(format_version=1, settings={**OLD_SETTINGS, **settings})


def test_format_1_files_load(tmp_path, saved, walk_model):
    """Version-1 files: an Euler encoder, the model settings of their time, today's defaults."""
    old = tmp_path / "old.gpdm"
    _rewrite(saved, old, _as_version_1)
    loaded = load_model(old)
    assert loaded.metadata["format_version"] == 1
    assert loaded.encoder.root_rotation == "euler" and loaded.encoder.root_reference_ is None
    settings = loaded.state.settings
    assert settings.method == "map" and settings.hyper_bounds == (1e-6, 1e6)
    assert gpdm.GPDM.from_fitted(loaded.state).neg_log_posterior() == pytest.approx(
        walk_model[0].neg_log_posterior(), rel=1e-12
    )
    fixed = tmp_path / "fixed.gpdm"
    _rewrite(saved, fixed, lambda m: _as_version_1(m, fix_dynamics=list(walk_model[0].alpha_)))
    assert load_model(fixed).state.settings.method == "fixed"
    balanced = tmp_path / "balanced.gpdm"
    _rewrite(saved, balanced, lambda m: _as_version_1(m, balance="auto"))
    assert load_model(balanced).state.settings.method == "balanced"
    model, encoder = walk_model
    Y = model.Y_[0] + model.mean_
    np.testing.assert_array_equal(
        loaded.encoder.inverse_transform(Y).frames, encoder.inverse_transform(Y).frames
    )


def test_bad_rotvec_files(tmp_path, turning_walk):
    path = tmp_path / "turn.gpdm"
    save_model(path, *_encoded_model(turning_walk, "rotvec"))
    bad = tmp_path / "bad.gpdm"
    _rewrite(path, bad, drop=("encoder/root_reference.npy",))
    with pytest.raises(ModelFileError, match=r"lacks its entry 'encoder/root_reference\.npy'"):
        load_model(bad)
    _rewrite(path, bad, lambda m: m["encoder"].update(root_rotation="quat"))
    with pytest.raises(ModelFileError, match=r"encoder settings are invalid.*'quat'"):
        load_model(bad)
