"""Property-based: a model file with random edits loads into a usable model or raises
ModelFileError, and nothing else.

Edits start from valid small files (with and without an encoder) and replace, delete or
retype values at random places of the metadata (nested encoder and skeleton fields included)
and change the arrays' shapes, dtypes and values or drop and add entries.
"""

from __future__ import annotations

import collections
import copy
import io
import re
import warnings

import numpy as np
import pytest
from synthetic import loop_sequence
from test_io import read_archive, write_archive

import gpdm
from gpdm.io import ModelFileError, load_model, save_model
from gpdm.linalg import JitterWarning

hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies

SETTINGS = hypothesis.settings(max_examples=150, deadline=None, derandomize=True)

#: JSON values an edit may put anywhere
VALUES = [
    None,
    True,
    False,
    0,
    1,
    -1,
    2,
    3,
    12,
    0.5,
    -2.5,
    1e300,
    -1e300,
    "",
    "x",
    "euler",
    "rotvec",
    "all",
    "XYZ",
    "rx",
    [],
    [0],
    [1.0, 2.0],
    [1, 2, 3],
    ["a"],
    {},
    {"a": 1},
]
#: what an array edit does
ARRAY_EDITS = (
    "nan",
    "inf",
    "-inf",
    "negative",
    "zero",
    "huge",
    "tiny",
    "drop",
    "float32",
    "int64",
    "bool",
    "complex",
    "str",
    "one-row-less",
    "one-row-more",
    "transpose",
    "flatten",
    "add-axis",
    "empty",
    "garbage",
    "cut-bytes",
    "add-entry",
)


@pytest.fixture(scope="module")
def bases(tmp_path_factory):
    """Valid model files as ``(metadata, arrays)``: raw poses with channel names, two
    sequences with missing frames and second-order RBF dynamics, and a rotvec-encoded walk."""
    Y = loop_sequence(12, 5)
    plain = gpdm.GPDM(latent_dim=2, max_iter=3).fit(Y)
    mask = np.zeros(10, bool)
    mask[4:6] = True
    two = gpdm.GPDM(latent_dim=2, dynamics="rbf", order=2, max_iter=3).fit(
        [Y, loop_sequence(10, 5, seed=1, phase=1.0)], missing=[np.zeros(12, bool), mask]
    )
    walk = gpdm.datasets.synthetic_walk(n_frames=12, fps=60.0, seed=1)
    encoder = gpdm.mocap.PoseEncoder(preset="wang50", root_rotation="rotvec")
    encoded = gpdm.GPDM(latent_dim=2, max_iter=3).fit(encoder.fit_transform(walk))
    folder = tmp_path_factory.mktemp("bases")
    out = {}
    for name, args in {
        "plain": (plain, None, [f"c{i}" for i in range(5)]),
        "missing": (two, None, None),
        "encoded": (encoded, encoder, None),
    }.items():
        save_model(folder / f"{name}.gpdm", *args, extra={"subsample": 1})
        out[name] = read_archive(folder / f"{name}.gpdm")
    return out


def _retyped(value):
    """``value`` as another JSON type (or another number)."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int):
        return float(value) if value % 2 else str(value)
    if isinstance(value, float):
        return [value]
    if isinstance(value, str):
        return {"value": value}
    if isinstance(value, list):
        return value[0] if value else None
    return [value]


def _paths(node, prefix=()):
    """The paths (key tuples) of every value inside the JSON ``node``."""
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        yield (*prefix, key)
        if isinstance(value, dict | list):
            yield from _paths(value, (*prefix, key))


#: how often each part of the metadata is edited, against 1 for the others
WEIGHTS = {"joints": 3, "skeleton": 2, "encoder": 2, "settings": 2}


def _part(path) -> str:
    """The part of the metadata a path is in, so that each part is edited as often."""
    if path[0] == "encoder" and len(path) > 2 and path[1] == "skeleton":
        return "joints" if path[2] == "joints" and len(path) > 3 else "skeleton"
    return str(path[0]) if len(path) > 1 or path[0] in ("encoder", "settings", "fit") else "top"


def _edit_json(draw, meta):
    """``meta`` with one value replaced, deleted, retyped or duplicated at a random place."""
    meta = copy.deepcopy(meta)
    if not (isinstance(meta, dict | list) and meta) or draw(st.integers(0, 40)) == 0:
        return draw(st.sampled_from(VALUES))  # the whole metadata
    parts = collections.defaultdict(list)
    for path in _paths(meta):
        parts[_part(path)].append(path)
    names = [n for n in sorted(parts) for _ in range(WEIGHTS.get(n, 1))]
    *route, key = draw(st.sampled_from(parts[draw(st.sampled_from(names))]))
    parent = meta
    for step in route:
        parent = parent[step]
    node = parent[key]
    op = draw(st.sampled_from(["replace", "delete", "retype", "copy", "duplicate"]))
    if op == "delete":
        del parent[key]
    elif op == "replace":
        parent[key] = copy.deepcopy(draw(st.sampled_from(VALUES)))
    elif op == "retype":
        parent[key] = _retyped(node)
    elif op == "copy":  # the value of another field of the same object or list
        others = sorted(parent) if isinstance(parent, dict) else range(len(parent))
        parent[key] = copy.deepcopy(parent[draw(st.sampled_from(list(others)))])
    elif isinstance(node, list) and node:
        node.append(copy.deepcopy(node[draw(st.integers(0, len(node) - 1))]))
    else:
        parent[key] = [node, node]
    return meta


def _npy(array) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _edit_arrays(draw, arrays):
    """``arrays`` with one entry's values, shape or dtype changed, or dropped, or one added."""
    arrays = dict(arrays)
    if not arrays:
        return {"w": np.ones(3)}
    name = draw(st.sampled_from(sorted(arrays)))
    a = arrays[name]
    if isinstance(a, bytes):  # garbage from an earlier edit
        a = np.ones(3)
    op = draw(st.sampled_from(ARRAY_EDITS))
    values = {
        "nan": np.nan,
        "inf": np.inf,
        "-inf": -np.inf,
        "negative": -1.0,
        "zero": 0.0,
        "huge": 1e300,
        "tiny": 1e-300,
    }
    if op in values:
        if a.size and a.dtype == np.float64:
            a = a.copy()
            a.flat[draw(st.integers(0, a.size - 1))] = values[op]
        else:
            a = np.full(3, values[op])
    elif op == "drop":
        del arrays[name]
        return arrays
    elif op in ("float32", "int64", "bool", "complex", "str"):
        dtype = {"float32": np.float32, "str": "<U4"}.get(op, op)
        try:
            with np.errstate(all="ignore"):
                a = a.astype(dtype)
        except ValueError:  # strings from an earlier edit
            a = np.ones(3, dtype)
    elif op == "one-row-less":
        a = a[:-1]
    elif op == "one-row-more":
        a = np.concatenate([a, a[-1:]]) if len(a) else np.zeros((1, *a.shape[1:]))
    elif op == "transpose":
        a = a.T.copy()
    elif op == "flatten":
        a = a.ravel()
    elif op == "add-axis":
        a = a[None]
    elif op == "empty":
        a = a[:0]
    elif op == "garbage":
        arrays[name] = b"not an array"
        return arrays
    elif op == "cut-bytes":
        data = _npy(a)
        arrays[name] = data[: draw(st.integers(0, len(data) - 1))]
        return arrays
    else:  # add-entry
        arrays[draw(st.sampled_from(["Y/7", "X/2", "missing/0", "encoder/extra", "notes"]))] = a
        return arrays
    arrays[name] = a
    return arrays


def _edited_file(draw, bases):
    """``(base, metadata, arrays)``: a base file with one to three random edits."""
    base = draw(st.sampled_from(["encoded", *sorted(bases)]))  # the richest one twice
    meta, arrays = bases[base]
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):
            meta = _edit_json(draw, meta)
        else:
            arrays = _edit_arrays(draw, arrays)
    return base, meta, arrays


def _usable(loaded) -> None:
    """A loaded model predicts finite poses and latents, and decodes them with its encoder."""
    model = gpdm.GPDM.from_fitted(loaded.state)
    poses, variance = model.reconstruct(np.concatenate(model.X_))
    assert np.all(np.isfinite(poses)) and np.all(np.isfinite(variance))
    if model.dynamics is not None:
        assert np.all(np.isfinite(model.simulate(model.X_[0][-model.order :], 5)))
    if loaded.encoder is not None:
        assert np.all(np.isfinite(loaded.encoder.inverse_transform(poses).positions()))
    subsample = loaded.metadata["extra"].get("subsample", 1)
    assert isinstance(subsample, int) and not isinstance(subsample, bool) and subsample >= 1


def _case(message: str) -> str:
    """A rejection's kind: its message without numbers."""
    return re.sub(r"-?\d+(\.\d+)?(e[+-]?\d+)?", "#", message)[:90]


def test_edited_model_files_load_or_raise_model_file_error(tmp_path_factory, bases):
    folder = tmp_path_factory.mktemp("fuzz")
    outcomes = collections.Counter()
    rejected = collections.Counter()

    @SETTINGS
    @hypothesis.given(st.data())
    def check(data):
        base, meta, arrays = _edited_file(data.draw, bases)
        path = folder / f"{base}.gpdm"
        write_archive(path, meta, arrays)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                loaded = load_model(path)
            except ModelFileError as err:
                text = str(err)
                assert text.startswith(f"{path}: ") and "\n" not in text, text
                rejected[_case(text.removeprefix(f"{path}: "))] += 1
                outcomes["rejected"] += 1
            else:
                _usable(loaded)
                outcomes["loaded"] += 1
        others = [str(w.message) for w in caught if not issubclass(w.category, JitterWarning)]
        assert not others

    check()
    print(f"\n{dict(outcomes)}; {len(rejected)} distinct rejections:")
    for case, n in rejected.most_common():
        print(f"  {n:3d}  {case}")
    assert sum(outcomes.values()) >= 150
    assert outcomes["loaded"] >= 5 and len(rejected) >= 40
