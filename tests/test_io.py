"""Model files: exact round trips, no pickle, clear errors for bad files, atomic writes."""

from __future__ import annotations

import io
import json
import os
import re
import warnings
import zipfile

import numpy as np
import pytest
from synthetic import loop_sequence

import gpdm
from gpdm.atomic import atomic_path
from gpdm.errors import InputError
from gpdm.io import FORMAT_VERSION, ModelFileError, load_model, save_model


@pytest.fixture(scope="module")
def walk_model():
    """A small GPDM fitted to 40 frames of the synthetic walk, and its encoder."""
    motion = gpdm.datasets.synthetic_walk(n_frames=40, fps=60.0, seed=1)
    encoder = gpdm.mocap.PoseEncoder(preset="wang50")
    Y = encoder.fit_transform(motion)
    return gpdm.GPDM(latent_dim=3).fit(Y, max_iter=10), encoder


@pytest.fixture(scope="module")
def map_walk_model(walk_model):
    """The same walk learned by the paper's MAP, the learning of version-1 and 2 files."""
    model, encoder = walk_model
    return gpdm.GPDM(latent_dim=3, learning="map").fit(
        model.Y_[0] + model.mean_, max_iter=10
    ), encoder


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
    assert meta["format"] == "gpdm-model" and meta["format_version"] == FORMAT_VERSION == 5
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


def read_archive(path):
    """``(metadata, arrays)`` of a model file: its JSON and its arrays by name (no ``.npy``)."""
    with zipfile.ZipFile(path) as archive:
        meta = json.loads(archive.read("gpdm.json"))
        arrays = {
            name.removesuffix(".npy"): np.lib.format.read_array(
                io.BytesIO(archive.read(name)), allow_pickle=False
            )
            for name in archive.namelist()
            if name.endswith(".npy")
        }
    return meta, arrays


def write_archive(out, meta, arrays):
    """A model file of ``meta`` (any JSON value, or the text of ``gpdm.json`` as ``str``) and
    ``arrays`` (by name without ``.npy``; ``bytes`` are written as they are)."""
    with zipfile.ZipFile(out, "w") as archive:
        archive.writestr("gpdm.json", meta if isinstance(meta, str) else json.dumps(meta))
        for name, value in arrays.items():
            if not isinstance(value, bytes):
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, value, allow_pickle=False)
                value = buffer.getvalue()
            archive.writestr(f"{name}.npy", value)


class Replaced:
    """A metadata edit that gives what replaces the metadata: ``Replaced(lambda meta: ...)``."""

    def __init__(self, change):
        self.change = change


def _rewrite(path, out, change_meta=None, drop=(), change_arrays=None):
    """Copy the model file ``path`` to ``out`` with ``change_meta(metadata)`` (which edits it
    in place, or is a `Replaced`), ``change_arrays(arrays)`` (which edits the dict of arrays by
    name, without ``.npy``) and without the ``drop`` entries."""
    meta, arrays = read_archive(path)
    if isinstance(change_meta, Replaced):
        meta = change_meta.change(meta)
    elif change_meta:
        change_meta(meta)
    if change_arrays:
        change_arrays(arrays)
    for name in drop:
        del arrays[name.removesuffix(".npy")]
    write_archive(out, meta, arrays)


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


def test_a_version_4_file_loads_and_predicts_as_it_did(tmp_path, saved):
    """Written before the dynamics choice: no ``dynamics_choice`` setting and no
    ``fit.choice``; a well-posed one learned α, and loads as that."""
    old = tmp_path / "v4.gpdm"

    def as_version_4(meta):
        meta["format_version"] = 4
        del meta["settings"]["dynamics_choice"], meta["fit"]["choice"]

    _rewrite(saved, old, as_version_4)
    now, then = load_model(saved).state, load_model(old).state
    assert then.settings.dynamics_choice == (
        "learned" if then.settings.method == "well_posed" else None
    )
    assert then.fit.choice is None
    assert then.neg_log_posterior() == now.neg_log_posterior()
    X = now.X[0][-1:]
    a, b = (gpdm.GPDM.from_fitted(s) for s in (now, then))
    np.testing.assert_array_equal(a.simulate(X, 20), b.simulate(X, 20))
    np.testing.assert_array_equal(a.reconstruct(X)[0], b.reconstruct(X)[0])
    with_choice = tmp_path / "v4-choice.gpdm"
    _rewrite(saved, with_choice, lambda m: m.update(format_version=4))
    with pytest.raises(ModelFileError, match=r'unknown field "fit\.choice"'):
        load_model(with_choice)


@pytest.mark.parametrize(
    ("edit", "drop", "message"),
    [
        (None, ("w.npy",), "lacks its entry 'w.npy'"),
        (lambda m: m["shape"].update(D=5), (), r'field "channels": expected .* 5 strings'),
        (lambda m: m.pop("settings"), (), r'field "settings": expected a JSON object, got nothing'),
        (
            lambda m: m["settings"].update(latent_dim=2),
            (),
            r'field "settings.latent_dim": expected 3 \(the latent dimension of "shape.d"\), got 2',
        ),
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
    assert meta["format_version"] == 5 == FORMAT_VERSION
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
    meta["fit"].pop("scale")
    meta["fit"].pop("choice")
    meta.update(format_version=1, settings={**OLD_SETTINGS, **settings})


def test_format_1_files_load(tmp_path, map_walk_model):
    """Version-1 files: an Euler encoder, the model settings of their time, today's defaults."""
    walk_model = map_walk_model
    saved = tmp_path / "walk.gpdm"
    save_model(saved, *walk_model)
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
    with pytest.raises(
        ModelFileError, match=r'field "encoder.root_rotation": expected one of .*, got \'quat\''
    ):
        load_model(bad)


# ----------------------------------------------------------------- files that must not load


@pytest.fixture(scope="module")
def walk_file(tmp_path_factory, walk_model):
    """The walk model (wang50 encoder, D = 50, d = 3, 40 frames) as a file."""
    path = tmp_path_factory.mktemp("walk") / "walk.gpdm"
    save_model(path, *walk_model)
    return path


@pytest.fixture(scope="module")
def loop_file(tmp_path_factory):
    """A model without an encoder: two loop sequences (D = 5, d = 2), frames 3-5 of the first
    missing, with channel names."""
    Ys = [loop_sequence(12, 5), loop_sequence(10, 5, seed=1, phase=1.0)]
    masks = [np.zeros(12, bool), np.zeros(10, bool)]
    masks[0][3:6] = True
    model = gpdm.GPDM(latent_dim=2, max_iter=3).fit(Ys, missing=masks)
    path = tmp_path_factory.mktemp("loop") / "loop.gpdm"
    save_model(path, model, channels=[f"c{i}" for i in range(5)])
    return path


_DELETE = object()


def _set(where, value=_DELETE):
    """An edit of the metadata: the field at the dotted path ``where`` set (or deleted)."""

    def edit(meta):
        *keys, last = (int(k) if k.isdigit() else k for k in where.split("."))
        for key in keys:
            meta = meta[key]
        if value is _DELETE:
            del meta[last]
        else:
            meta[last] = value

    return edit


def _put(name, index, value):
    """An edit of the arrays: ``arrays[name][index] = value``."""

    def edit(arrays):
        arrays[name] = arrays[name].copy()
        arrays[name][index] = value

    return edit


def _change(name, change):
    """An edit of the arrays: ``arrays[name] = change(arrays[name])``."""

    def edit(arrays):
        arrays[name] = change(arrays[name])

    return edit


def _forged_header(arrays):
    """``w.npy`` with a header that promises a billion values."""
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, arrays["w"], allow_pickle=False)
    forged = buffer.getvalue().replace(b"(50,), }       ", b"(999999999,), }")
    assert forged != buffer.getvalue()
    arrays["w"] = forged


#: (file, metadata edit, arrays edit, the message), one per kind of bad file
BAD_FILES = {
    # values: signs and finiteness
    "negative-w": (
        "walk_file",
        None,
        _change("w", lambda w: np.where(np.arange(50) == 3, -w, w)),
        r'field "w": expected 50 positive finite channel scales, got a negative value at '
        r"channel 3$",
    ),
    "zero-w": ("walk_file", None, _put("w", 0, 0.0), r'"w": .*, got zero at channel 0$'),
    "nan-mean": (
        "walk_file",
        None,
        _put("mean", 7, np.nan),
        r'field "mean": expected 50 finite channel means, got NaN at channel 7$',
    ),
    "inf-alpha": (
        "walk_file",
        None,
        _put("alpha", 1, np.inf),
        r'field "alpha": expected 4 positive finite dynamics hyperparameters \(rbf scale, .*\) '
        r"for dynamics 'linear\+rbf' of order 1, got inf at index 1 \(rbf inverse width\)$",
    ),
    "negative-alpha": (
        "walk_file",
        None,
        _put("alpha", 0, -1.0),
        r'"alpha": .*, got a negative value at index 0 \(rbf scale\)$',
    ),
    "nan-beta": ("walk_file", None, _put("beta", 2, np.nan), r'"beta": .*, got NaN at index 2'),
    "zero-beta": ("walk_file", None, _put("beta", 0, 0.0), r'"beta": .*, got zero at index 0'),
    "inf-X": (
        "walk_file",
        None,
        _put("X/0", (5, 1), -np.inf),
        r'field "X/0": expected 40 finite latent points of 3 coordinates, one per frame of '
        r'"Y/0", got -inf at frame 5, coordinate 1$',
    ),
    "nan-Y": (
        "walk_file",
        None,
        _put("Y/0", (2, 4), np.nan),
        r'field "Y/0": expected 40 centred poses of 50 channels, finite in observed frames, '
        r"got NaN at frame 2, channel 4$",
    ),
    "nan-Y-observed": (
        "loop_file",
        None,
        _put("Y/0", (6, 0), np.nan),  # frames 3-5 are missing, frame 6 is not
        r'field "Y/0": .*, got NaN at frame 6, channel 0$',
    ),
    "nan-history": ("walk_file", None, _put("history", 0, np.nan), r'field "history": .* NaN'),
    "huge-X": (
        "walk_file",
        None,
        _put("X/0", (0, 0), 1e200),  # finite, but the dynamics kernel overflows
        r"its model does not hold together \(the dynamics K_X: .*not positive definite",
    ),
    # shapes against each other
    "duplicated-latent-row": (
        "walk_file",
        None,
        _change("X/0", lambda X: np.vstack([X[:1], X])),
        r'field "X/0": expected 40 finite latent points .*: float64 of shape \(40, 3\), got '
        r"float64 of shape \(41, 3\)$",
    ),
    "shorter-Y": (
        "loop_file",
        None,
        _change("Y/1", lambda Y: Y[:-1]),
        r'field "Y/1": expected 10 centred poses of 5 channels.*got float64 of shape \(9, 5\)$',
    ),
    "frames-not-the-arrays": (
        "walk_file",
        _set("shape.frames", [39]),
        None,
        r'field "Y/0": expected 39 centred poses .*, got float64 of shape \(40, 50\)$',
    ),
    "frames-too-short": (
        "walk_file",
        _set("shape.frames", [1]),
        None,
        r'field "shape.frames\[0\]": expected at least 2 frames for dynamics of order 1, got 1$',
    ),
    "frames-not-integers": (
        "walk_file",
        _set("shape.frames", [40.0]),
        None,
        r'field "shape.frames\[0\]": expected a positive integer, got 40.0$',
    ),
    "more-sequences-than-lengths": (
        "walk_file",
        _set("sequences", 2),
        None,
        r'field "shape.frames": expected 2 sequence lengths .*, got 1$',
    ),
    "sequences-without-arrays": (
        "walk_file",
        lambda m: m.update(sequences=2, shape={**m["shape"], "frames": [40, 40]}),
        None,
        r"lacks its entry 'Y/1\.npy'",
    ),
    "fewer-sequences-than-arrays": (
        "loop_file",
        lambda m: m.update(sequences=1, shape={**m["shape"], "frames": [12]}),
        None,
        r"it holds the entry 'Y/1\.npy', which its metadata \(\"sequences\": 1, .*does not list",
    ),
    "zero-sequences": ("walk_file", _set("sequences", 0), None, r'"sequences": expected a pos'),
    "wrong-dtype": (
        "walk_file",
        None,
        _change("w", lambda w: w.astype(np.float32)),
        r'field "w": expected .*: float64 of shape \(50,\), got float32 of shape \(50,\)$',
    ),
    "forged-npy-header": (
        "walk_file",
        None,
        _forged_header,
        r"entry 'w\.npy' is not a valid array \(its header promises 7999999992 bytes",
    ),
    "alpha-length": (
        "walk_file",
        None,
        _change("alpha", lambda a: a[:3]),
        r'field "alpha": expected 4 positive finite dynamics hyperparameters .*: float64 of '
        r"shape \(4,\), got float64 of shape \(3,\)$",
    ),
    "alpha-length-of-another-kernel": (
        "walk_file",
        _set("settings.dynamics", "linear"),
        None,
        r'field "alpha": expected 2 positive finite dynamics hyperparameters \(linear scale, '
        r"noise precision\) .*shape \(2,\), got float64 of shape \(4,\)$",
    ),
    # missing frames
    "all-frames-missing": (
        "loop_file",
        None,
        lambda a: a.update({"missing/0": np.ones(12, bool), "missing/1": np.ones(10, bool)}),
        r'field "missing": every frame is marked missing',
    ),
    "mask-not-boolean": (
        "loop_file",
        None,
        _change("missing/0", lambda m: m.astype(float)),
        r'field "missing/0": expected a mask of 12 frames: bool of shape \(12,\), got float64',
    ),
    "has-missing-without-masks": (
        "walk_file",
        _set("has_missing", True),
        None,
        r"lacks its entry 'missing/0\.npy'",
    ),
    # channel names
    "one-channel-name": (
        "walk_file",
        _set("channels", ["root.tx"]),
        None,
        r'field "channels": expected null or a list of 50 strings \(a name per channel\), got '
        r'\["root.tx"\]$',
    ),
    "channels-not-strings": (
        "loop_file",
        _set("channels", [0, 1, 2, 3, 4]),
        None,
        r'field "channels": expected null or a list of 5 strings .*, got \[0, 1, 2, 3, 4\]$',
    ),
    "channels-not-the-encoders": (
        "walk_file",
        _set("channels.0", "root.ty"),
        None,
        r'field "channels": expected the 50 channel names of the encoder \(preset \'wang50\'\)',
    ),
    # settings
    "unknown-setting": (
        "walk_file",
        _set("settings.speed", 2),
        None,
        r'field "settings": unknown setting\(s\) \'speed\'; expected some of latent_dim, ',
    ),
    "setting-of-a-wrong-type": (
        "walk_file",
        _set("settings.latent_dim", "3"),
        None,
        r'field "settings.latent_dim": expected an integer, got "3"$',
    ),
    "bool-setting-as-number": (
        "walk_file",
        _set("settings.velocity", 1),
        None,
        r'field "settings.velocity": expected true or false, got 1$',
    ),
    "fix-dynamics-as-number": (
        "walk_file",
        _set("settings.fix_dynamics", 1),
        None,
        r'field "settings.fix_dynamics": expected true or false or a list of finite numbers '
        r"or null, got 1$",
    ),
    "setting-out-of-range": (
        "walk_file",
        _set("settings.order", 3),
        None,
        r'field "settings.order": expected 1 or 2, got 3$',
    ),
    "settings-that-conflict": (
        "walk_file",
        lambda m: m["settings"].update(learning="map", balance=2.0),
        None,
        r'field "settings": balance=2.0 belongs to learning=\'balanced\', not \'map\'',
    ),
    "latent-dim-not-below-D": (
        "loop_file",
        lambda m: m["settings"].update(latent_dim=5) or m["shape"].update(d=5),
        None,
        r'field "settings.latent_dim": expected 1 <= latent_dim < D = 5',
    ),
    "settings-null": ("walk_file", _set("settings", None), None, r'"settings": expected a JSON'),
    # extra
    "subsample-zero": (
        "walk_file",
        _set("extra", {"subsample": 0}),
        None,
        r'field "extra.subsample": expected a positive integer, got 0$',
    ),
    "subsample-string": (
        "walk_file",
        _set("extra", {"subsample": "2"}),
        None,
        r'field "extra.subsample": expected a positive integer, got "2"$',
    ),
    "extra-a-list": (
        "walk_file",
        _set("extra", [1]),
        None,
        r'field "extra": expected a JSON object, got \[1\]$',
    ),
    # the fit summary and the metadata itself
    "fit-null": ("walk_file", _set("fit", None), None, r'field "fit": expected a JSON object'),
    "fit-value-string": (
        "walk_file",
        _set("fit.value", "small"),
        None,
        r'field "fit.value": expected a finite number, got "small"$',
    ),
    "fit-n-iter-negative": (
        "walk_file",
        _set("fit.n_iter", -1),
        None,
        r'field "fit.n_iter": expected null or an integer >= 0, got -1$',
    ),
    "metadata-not-an-object": (
        "walk_file",
        Replaced(lambda m: [m]),
        None,
        r"its metadata 'gpdm.json': expected a JSON object, got \[\{",
    ),
    "metadata-with-nan": (
        "walk_file",
        Replaced(lambda m: json.dumps({**m, "fit": {**m["fit"], "value": float("nan")}})),
        None,
        r"its metadata 'gpdm.json' is not valid JSON \(NaN is not a JSON number\)$",
    ),
    "unknown-field": (
        "walk_file",
        _set("comment", "hi"),
        None,
        r'unknown field "comment"; gpdm.json has only the fields format, ',
    ),
    "format-version-true": (
        "walk_file",
        _set("format_version", True),
        None,
        r'field "format_version": expected a positive integer, got true$',
    ),
    "gpdm-version-missing": (
        "walk_file",
        _set("gpdm_version"),
        None,
        r'field "gpdm_version": expected a string, got nothing \(the field is missing\)$',
    ),
    # the encoder and its skeleton
    "encoder-a-string": (
        "walk_file",
        _set("encoder", "wang50"),
        None,
        r'field "encoder": expected null or a JSON object, got "wang50"$',
    ),
    "skeleton-null": (
        "walk_file",
        _set("encoder.skeleton", None),
        None,
        r'field "encoder.skeleton": expected a JSON object, got null$',
    ),
    "joint-without-dofs": (
        "walk_file",
        _set("encoder.skeleton.joints.3.dofs"),
        None,
        r'field "encoder.skeleton.joints\[3\].dofs": expected a list of strings, got nothing',
    ),
    "joint-offset-of-two-numbers": (
        "walk_file",
        _set("encoder.skeleton.joints.2.offset", [1.0, 2.0]),
        None,
        r'field "encoder.skeleton.joints\[2\].offset": expected a list of 3 finite numbers, '
        r"got \[1.0, 2.0\]$",
    ),
    "joint-unknown-dof": (
        "walk_file",
        _set("encoder.skeleton.joints.1.dofs", ["rx", "rq"]),
        None,
        r'field "encoder.skeleton.joints\[1\]": joint \'lhipjoint\': expected distinct dofs',
    ),
    "joint-rotation-order-lower-case": (
        "walk_file",
        _set("encoder.skeleton.joints.0.rotation_order", "zyx"),
        None,
        r'field "encoder.skeleton.joints\[0\].rotation_order": expected distinct letters',
    ),
    "joint-axis-order": (
        "walk_file",
        _set("encoder.skeleton.joints.4.axis_order", "XXY"),
        None,
        r'field "encoder.skeleton.joints\[4\].axis_order": expected "XYZ" in some order',
    ),
    "joint-parent-after-it": (
        "walk_file",
        _set("encoder.skeleton.joints.2.parent", 7),
        None,
        r'field "encoder.skeleton.joints": joint \'lfemur\': parent index 7 must come before',
    ),
    "joint-parent-bool": (
        "walk_file",
        _set("encoder.skeleton.joints.2.parent", True),
        None,
        r'field "encoder.skeleton.joints\[2\].parent": expected an integer, got true$',
    ),
    "skeleton-units-angle": (
        "walk_file",
        _set("encoder.skeleton.units.angle", "grad"),
        None,
        r'field "encoder.skeleton.units.angle": expected "deg" or "rad", got "grad"$',
    ),
    "encoder-fps-zero": (
        "walk_file",
        _set("encoder.fps", 0),
        None,
        r'field "encoder.fps": expected a positive finite number, got 0$',
    ),
    "encoder-preset-of-other-width": (
        "walk_file",
        _set("encoder.preset", "nips62"),
        None,
        r'field "encoder.preset": expected a preset that gives the model\'s 50 channels',
    ),
    "encoder-preset-unknown": (
        "walk_file",
        _set("encoder.preset", "wang51"),
        None,
        r'field "encoder.preset": expected one of .*, got \'wang51\'$',
    ),
    "motion-channels-short": (
        "walk_file",
        lambda m: m["encoder"]["motion_channels"].pop(),
        _change("encoder/mean", lambda a: a[:-1]),
        r'field "encoder.motion_channels": channels must be the skeleton\'s channels',
    ),
    "empty-start": (
        "walk_file",
        None,
        _change("encoder/start", lambda a: a[:0]),
        r'field "encoder/start": expected finite root start positions of 3 values, one or more, '
        r"got none \(shape \(0, 3\)\)$",
    ),
    "nan-encoder-mean": (
        "walk_file",
        None,
        _put("encoder/mean", 10, np.nan),
        r'field "encoder/mean": expected 62 finite means, one per motion channel, got NaN at '
        r"channel 10$",
    ),
}


@pytest.mark.parametrize(
    ("file", "edit_meta", "edit_arrays", "message"), BAD_FILES.values(), ids=BAD_FILES.keys()
)
def test_bad_files_are_one_clear_error(request, tmp_path, file, edit_meta, edit_arrays, message):
    bad = tmp_path / "bad.gpdm"
    _rewrite(request.getfixturevalue(file), bad, edit_meta, change_arrays=edit_arrays)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no warnings on the way
        with pytest.raises(ModelFileError) as info:
            load_model(bad)
    text = str(info.value)
    assert text.startswith(f"{bad}: ") and "\n" not in text
    assert re.search(message, text.removeprefix(f"{bad}: ")), text


def test_missing_frames_may_hold_anything(tmp_path, loop_file):
    """The fit stores zeros in missing frames; their values are never used, NaN included."""
    _, arrays = read_archive(loop_file)
    assert np.all(arrays["Y/0"][3:6] == 0) and arrays["missing/0"][3:6].all()
    edited = tmp_path / "nan.gpdm"
    _rewrite(loop_file, edited, change_arrays=_put("Y/0", (4, 2), np.nan))
    model = gpdm.GPDM.from_fitted(load_model(edited).state)
    original = gpdm.GPDM.load(loop_file)
    np.testing.assert_array_equal(
        model.reconstruct(model.X_[1])[0], original.reconstruct(original.X_[1])[0]
    )
    assert np.isfinite(model.simulate(model.X_[0][-1], 5)).all()


def test_subsample_is_kept_as_a_model_file_field(tmp_path, walk_file):
    kept = tmp_path / "kept.gpdm"
    _rewrite(walk_file, kept, _set("extra", {"subsample": 2, "note": ["any", {"json": 1}]}))
    assert load_model(kept).metadata["extra"] == {"subsample": 2, "note": ["any", {"json": 1}]}


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("name", ["mean", "alpha", "beta", "w", "X/0", "Y/0", "encoder/start"])
def test_non_finite_values_anywhere(tmp_path, walk_file, name, value):
    bad = tmp_path / "bad.gpdm"
    _rewrite(walk_file, bad, change_arrays=lambda a: a[name].flat.__setitem__(-1, value))
    got = {"nan": "NaN", "inf": "inf", "-inf": "-inf"}[str(value)]
    with pytest.raises(ModelFileError, match=rf'^{bad}: field "{name}": expected .*, got {got} at'):
        load_model(bad)


def test_saving_refuses_what_loading_rejects(tmp_path):
    rng = np.random.default_rng(2)
    Y, X = _random_state(rng, [8])
    w = np.ones(6)
    w[2] = -0.5  # the objective uses |w|, so a state may hold it
    model = gpdm.GPDM.from_state(Y, X, [0.1, 1.0, 0.9, 5.0], [1.0, 1.0, 10.0], w)
    with pytest.raises(InputError, match=r"w: model files hold positive channel scales, got -0.5 "):
        save_model(tmp_path / "m.gpdm", model)
    with pytest.raises(InputError, match=r"channels: expected names \(strings\)"):
        save_model(tmp_path / "m.gpdm", model, channels=list(range(6)))
    assert not (tmp_path / "m.gpdm").exists()


def test_a_standardised_fit_round_trips(tmp_path):
    """Learnings other than "map" fit the data over a scale; the file keeps it exactly."""
    model = gpdm.GPDM(latent_dim=2, learning="balanced").fit(40 * loop_sequence(20, 5), max_iter=5)
    assert model.state_.scale != 1.0
    model.save(tmp_path / "b.gpdm")
    loaded = gpdm.GPDM.load(tmp_path / "b.gpdm")
    assert loaded.state_.scale == model.state_.scale
    assert loaded.neg_log_posterior() == model.neg_log_posterior() == pytest.approx(model.value_)
