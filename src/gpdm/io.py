"""Model files: a fitted state (and its `PoseEncoder`) in one file, without pickle.

A model file (``.gpdm`` by convention) is a zip archive of

* ``gpdm.json``: UTF-8 JSON metadata: ``"format": "gpdm-model"``, ``"format_version"``, the
  writing package's ``"gpdm_version"``, the ``"settings"`` (every field of
  `gpdm.settings.Settings`), the ``"fit"`` summary (value, iterations, convergence message, the
  data scale σ of a standardised fit, `gpdm.state.FittedState.scale`), the
  training ``"sequences"`` count and ``"shape"``, ``"channels"`` (names of Y's columns, or null),
  the ``"encoder"`` (null, or its preset, root rotation encoding, channel order, frame rate and
  skeleton as a JSON joint list with every `Joint` field) and ``"extra"`` (the caller's notes,
  e.g. ``subsample``);
* one ``.npy`` entry (NumPy's array format, float64 or bool, read with ``allow_pickle=False``)
  per array: ``alpha``, ``beta``, ``w``, ``mean`` ``(D,)``, ``history``, ``Y/<i>`` (the centred
  training poses ``(T_i, D)``), ``X/<i>`` (their latent points ``(T_i, d)``), ``missing/<i>``
  (``(T_i,)`` masks, only when the model has them) and, with an encoder, ``encoder/mean``
  (training mean of every motion channel), ``encoder/start`` (``(n, 3)`` root starts) and, for
  ``root_rotation="rotvec"``, ``encoder/root_reference`` (``(3,)`` mean root orientation);
  a sparse model (setting ``inducing = M``) adds its inducing inputs ``inducing/map``
  ``(M, d)`` and, with dynamics, ``inducing/dynamics`` ``(M, order·d)``.

Format versions: 1 is the original; 2 adds the encoder's ``"root_rotation"`` and
``encoder/root_reference``; 3 stores every setting of `gpdm.settings.Settings` (the learning,
its bounds, initialisation and tolerances; 1 and 2 kept only the model settings of their
time); 4 adds the setting ``inducing`` and the inducing inputs of a sparse model (`gpdm.sparse`);
5 adds the setting ``dynamics_choice`` and the ``"fit"`` field ``"choice"``, the candidates'
generation scores (`gpdm.choice`; ``[[name, score or null], ...]``, null for an infinite
score, or null when no choice was made). Files are written in version 5; a reader of version
4 or older refuses them with a request to upgrade. Versions 1 to 4 still load (1 to 3 as
exact models): their missing settings take today's defaults and their learning follows from
their ``balance`` and ``fix_dynamics`` (`Settings.from_json`); a version-1 file's encoder is
``"euler"``.

Arrays are stored bit for bit, so a loaded model's `GPDM.neg_log_posterior` equals the saved
one's exactly. Saving and loading work on `gpdm.state.FittedState` (``GPDM.save`` and
``GPDM.load`` wrap them). Writing goes through a temporary file in the target folder and
`os.replace`: an error or Ctrl-C never leaves a half-written file.

A model file is outside data, so reading checks all of it before anything uses it, and
rejects a bad file with one `ModelFileError` whose one-line message names the file and the
field (``walk.gpdm: field "w": expected 50 positive finite channel scales, got a negative
value at channel 3``):

* the archive: a zip of the entries the metadata lists, each once and no others, every array a
  plain ``.npy`` whose header matches its data;
* the metadata (`_check_metadata`): a JSON object (no ``NaN``) of exactly the fields above,
  each of its JSON type; ``"sequences"``, ``"shape"`` and the arrays agree; ``"channels"`` has
  ``D`` strings; ``"extra"`` is an object whose ``subsample`` (which the ``gpdm`` command
  reads) is a positive integer; ``"fit"`` has its fields (``scale`` from version 3 on);
* the settings (`_read_settings`): known names, each of the JSON type of its `Settings` field,
  values that `Settings` accepts, ``latent_dim`` equal to ``d`` and below ``D``, and sequences
  long enough for the dynamics' order;
* the arrays (`_read_arrays`): float64 (bool for masks) of the shapes the metadata and the
  settings give (``alpha`` has the dynamics kernel's number of hyperparameters), finite, and
  positive for ``alpha``, ``beta`` and ``w``; ``Y`` may hold anything in missing frames (the fit
  stores zeros there), and some frame is observed;
* the encoder (`_load_encoder`): its fields, every joint field of its skeleton (`Joint` and
  `Skeleton` check the tree), channels that are the skeleton's, a preset that gives ``D``
  channels, ``"channels"`` equal to its channels, finite arrays of their shapes, and training
  poses that decode into motions of finite joint positions (`_check_decoding`);
* the model (`FittedState.build`): its kernel matrices factorise into finite weights.

`save_model` refuses what loading would reject and a state can hold: channel scales that are
not positive (the objective uses only ``|w|``) and channel names that are not strings.
"""

from __future__ import annotations

import functools
import io
import json
import math
import operator
import types
import typing
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .errors import InputError
from .mocap import PRESETS, ROOT_ROTATIONS, Joint, Motion, PoseEncoder, Skeleton
from .settings import NAMES, Settings
from .state import FitInfo, FittedState, frozen
from .validate import as_masks, check_choice
from .version import __version__

FORMAT = "gpdm-model"
FORMAT_VERSION = 5  # the version written, and the newest read (module docstring)
METADATA = "gpdm.json"


class ModelFileError(InputError):
    """A model file is missing, truncated, corrupt, foreign or from a newer gpdm."""

    def __init__(self, path: str | Path, message: str):
        self.path = str(path)
        super().__init__(f"{self.path}: {' '.join(message.splitlines())}")  # one line


@dataclass
class ModelFile:
    """What `load_model` returns: the fitted state, its encoder (or None) and the metadata.

    ``channels`` names Y's columns (the encoder's channels, a CSV header, or None).
    """

    state: FittedState
    encoder: PoseEncoder | None
    channels: tuple[str, ...] | None
    metadata: dict


# ----------------------------------------------------------------- JSON helpers


def _skeleton_json(skeleton: Skeleton) -> dict:
    joints = [
        {
            "name": j.name,
            "parent": j.parent,
            "offset": j.offset.tolist(),
            "dofs": list(j.dofs),
            "rotation_order": j.rotation_order,
            "axis": np.asarray(j.axis).tolist(),
            "axis_order": j.axis_order,
            "end": None if j.end is None else np.asarray(j.end).tolist(),
        }
        for j in skeleton.joints
    ]
    return {"name": skeleton.name, "units": dict(skeleton.units), "joints": joints}


def _template(encoder: PoseEncoder) -> Motion:
    """A one-frame Motion on the encoder's training skeleton, channel order and frame rate."""
    return encoder.inverse_transform(np.zeros((1, len(encoder.channels_))))


# ----------------------------------------------------------------- saving


def save_model(
    path: str | Path,
    state,
    encoder: PoseEncoder | None = None,
    channels: tuple[str, ...] | list[str] | None = None,
    extra: dict | None = None,
) -> None:
    """Write a fitted ``state`` (and the ``encoder`` that made its Y) to ``path`` atomically.

    Args:
        path: the model file to write (``.gpdm`` by convention); replaced if it exists.
        state: a `FittedState`, or a fitted `gpdm.GPDM` (its ``state_``).
        encoder: the fitted `PoseEncoder` of the training motions, or None for raw arrays.
        channels: names of Y's ``D`` columns when there is no encoder (e.g. a CSV header).
        extra: more JSON-serialisable metadata, stored under ``"extra"`` (the ``gpdm``
            command keeps its ``subsample`` step there, to treat later inputs alike).
    """
    if not isinstance(state, FittedState):
        state = state.state_  # a GPDM; raises NotFittedError when it is not fitted
    D = state.n_channels
    if encoder is not None:
        channels = encoder.channels_
    if channels is not None and len(channels) != D:
        raise InputError(f"channels: expected {D} names (one per column of Y), got {len(channels)}")
    if channels is not None and not all(isinstance(c, str) for c in channels):
        raise InputError(f"channels: expected names (strings), got {list(channels)[:5]}...")
    if not np.all(state.w > 0):  # what `load_model` accepts; the sign of a scale is immaterial
        k = int(np.flatnonzero(~(state.w > 0))[0])
        raise InputError(
            f"w: model files hold positive channel scales, got {state.w[k]} at channel {k}; "
            "a scale's sign does not change the model, so build it with abs(w)"
        )
    arrays: dict[str, np.ndarray] = {
        "alpha": state.alpha,
        "beta": state.beta,
        "w": state.w,
        "mean": state.mean,
        "history": state.fit.history,
    }
    for i, (Y, X) in enumerate(zip(state.Y, state.X, strict=True)):
        arrays[f"Y/{i}"] = Y
        arrays[f"X/{i}"] = X
    for i, mask in enumerate(state.missing or ()):
        arrays[f"missing/{i}"] = mask
    for name, U in zip(INDUCING, state.inducing or ()):
        if U is not None:
            arrays[name] = U
    encoder_meta = None
    if encoder is not None:
        template = _template(encoder)
        encoder_meta = {
            "preset": encoder.preset,
            "root_rotation": encoder.root_rotation,
            "motion_channels": list(template.channels),
            "fps": template.fps,
            "skeleton": _skeleton_json(template.skeleton),
        }
        arrays["encoder/mean"] = encoder.mean_
        arrays["encoder/start"] = encoder.start_
        if encoder.root_reference_ is not None:
            arrays["encoder/root_reference"] = encoder.root_reference_
    metadata = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "gpdm_version": __version__,
        "settings": state.settings.to_json(),
        "sequences": len(state.X),
        "shape": {"D": D, "d": state.latent_dim, "frames": [len(x) for x in state.X]},
        "has_missing": state.missing is not None,
        "channels": None if channels is None else list(channels),
        "encoder": encoder_meta,
        "extra": dict(extra or {}),
        "fit": {
            "value": float(state.fit.value),
            "n_iter": state.fit.n_iter,
            "n_eval": state.fit.n_eval,
            "converged": state.fit.converged,
            "message": state.fit.message,
            "scale": state.scale,
            "choice": None
            if state.fit.choice is None
            else [
                [name, score if math.isfinite(score) else None] for name, score in state.fit.choice
            ],
        },
    }
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(METADATA, json.dumps(metadata, indent=1, allow_nan=False))
            for name, array in arrays.items():
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.ascontiguousarray(array), allow_pickle=False)
                archive.writestr(f"{name}.npy", buffer.getvalue())


# ----------------------------------------------------------------- loading: the archive

_ABSENT = object()  # a field the metadata lacks


def _show(value) -> str:
    """A short JSON rendering of a metadata value, for messages."""
    if value is _ABSENT:
        return "nothing (the field is missing)"
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    """A finite JSON number (an integer too large for a float is not one)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


@dataclass(frozen=True)
class _Kind:
    """What a metadata field must hold: a test of its JSON value and its name in messages."""

    text: str
    test: Callable[[object], bool]

    def __or__(self, other: _Kind) -> _Kind:
        return _Kind(f"{self.text} or {other.text}", lambda v: self.test(v) or other.test(v))


NULL = _Kind("null", lambda v: v is None)
BOOL = _Kind("true or false", lambda v: isinstance(v, bool))
STRING = _Kind("a string", lambda v: isinstance(v, str))
NAME = _Kind("a non-empty string", lambda v: isinstance(v, str) and v != "")
INTEGER = _Kind("an integer", _is_int)
COUNT = _Kind("an integer >= 0", lambda v: _is_int(v) and v >= 0)
POSITIVE_INT = _Kind("a positive integer", lambda v: _is_int(v) and v >= 1)
NUMBER = _Kind("a finite number", _is_number)
POSITIVE = _Kind("a positive finite number", lambda v: _is_number(v) and v > 0)
OBJECT = _Kind("a JSON object", lambda v: isinstance(v, dict))
LIST = _Kind("a list", lambda v: isinstance(v, list))
STRINGS = _Kind(
    "a list of strings", lambda v: isinstance(v, list) and all(isinstance(s, str) for s in v)
)
AXIS_ORDER = _Kind('"XYZ" in some order', lambda v: isinstance(v, str) and sorted(v) == list("XYZ"))
ROTATION_ORDER = _Kind(
    'distinct letters of "XYZ" (upper case; "" for none)',
    lambda v: isinstance(v, str) and set(v) <= set("XYZ") and len(set(v)) == len(v),
)
ANGLE_UNIT = _Kind('"deg" or "rad"', lambda v: v in ("deg", "rad"))


def _numbers(n: int | None = None) -> _Kind:
    """A list of finite numbers (``n`` of them, or any number)."""
    return _Kind(
        "a list of finite numbers" if n is None else f"a list of {n} finite numbers",
        lambda v: isinstance(v, list) and (n is None or len(v) == n) and all(map(_is_number, v)),
    )


def _kind_of(hint) -> _Kind:
    """The JSON values of a `Settings` field's type (as `Settings.to_json` writes them)."""
    if hint is type(None):
        return NULL
    simple = {bool: BOOL, int: INTEGER, float: NUMBER, str: STRING}
    if hint in simple:
        return simple[hint]
    args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple and set(args) <= {float, Ellipsis}:
        return _numbers(None if args[-1] is Ellipsis else len(args))
    if isinstance(hint, types.UnionType):
        return functools.reduce(operator.or_, map(_kind_of, args))
    raise TypeError(f"no JSON kind for the settings type {hint!r}")


#: the JSON kind of each setting, from the fields of `Settings`
SETTING_KINDS = {name: _kind_of(hint) for name, hint in typing.get_type_hints(Settings).items()}


class _Reader:
    """Checked access to the entries of an open model archive, and its error messages."""

    def __init__(self, path: Path, archive: zipfile.ZipFile):
        self.path = path
        self.archive = archive
        self.names = [n for n in archive.namelist() if not n.endswith("/")]  # not folders

    def error(self, message: str) -> ModelFileError:
        return ModelFileError(self.path, message)

    def invalid(self, field: str, message: str) -> ModelFileError:
        return self.error(f'field "{field}": {message}')

    def expected(self, field: str, expected: str, value=_ABSENT) -> ModelFileError:
        return self.invalid(field, f"expected {expected}, got {_show(value)}")

    def wrap(self, field: str, exc: Exception, names=()) -> ModelFileError:
        """A check's `InputError` as an error of ``field`` (of ``field.<name>`` where its message
        starts with ``<name>: `` for one of ``names``)."""
        head, sep, rest = str(exc).partition(": ")
        if sep and head in names:
            return self.invalid(f"{field}.{head}", rest)
        return self.invalid(field, rest if sep and head == field else str(exc))

    def get(self, obj: dict, parent: str, key: str, kind: _Kind):
        """Field ``key`` of the JSON object ``obj`` (at ``parent``), of ``kind``."""
        value = obj.get(key, _ABSENT)
        if value is _ABSENT or not kind.test(value):
            raise self.expected(f"{parent}.{key}" if parent else key, kind.text, value)
        return value

    def object(self, value, field: str, keys: tuple[str, ...]) -> dict:
        """``value`` as a JSON object with no fields but ``keys`` (`get` checks each)."""
        if not isinstance(value, dict):
            raise self.expected(field, "a JSON object", value)
        unknown = [k for k in value if k not in keys]
        if unknown:
            where = f'"{field}"' if field else METADATA
            raise self.error(
                f'unknown field "{f"{field}." if field else ""}{unknown[0]}"; {where} has only '
                f"the fields {', '.join(keys)}"
            )
        return value

    def bytes(self, name: str) -> bytes:
        if name not in self.names:
            raise self.error(f"the model file lacks its entry {name!r}; it is incomplete")
        try:
            return self.archive.read(name)
        except (
            zipfile.BadZipFile,
            zlib.error,
            EOFError,
            OSError,
            ValueError,
            NotImplementedError,  # an unknown compression method
            RuntimeError,  # an encrypted entry
        ) as exc:
            raise self.error(
                f"entry {name!r} is corrupt ({exc}); the file is damaged, save the model again"
            ) from None

    def array(self, name: str) -> np.ndarray:
        """Entry ``name.npy`` as stored (any dtype and shape), read without pickle."""
        data = self.bytes(f"{name}.npy")
        buffer = io.BytesIO(data)
        try:
            version = np.lib.format.read_magic(buffer)
            if version not in ((1, 0), (2, 0)):
                raise ValueError(f"unsupported .npy format version {version}")
            read_header = (
                np.lib.format.read_array_header_1_0
                if version == (1, 0)
                else np.lib.format.read_array_header_2_0
            )
            shape, _, dtype = read_header(buffer)
            if dtype.hasobject:
                raise ValueError("it holds Python objects")
            size, held = math.prod(shape) * dtype.itemsize, len(data) - buffer.tell()
            if size != held:  # checked before reading: a forged header allocates nothing
                raise ValueError(f"its header promises {size} bytes of values, it holds {held}")
            buffer.seek(0)
            return np.lib.format.read_array(buffer, allow_pickle=False)
        except (ValueError, TypeError, SyntaxError) as exc:
            raise self.error(f"entry '{name}.npy' is not a valid array ({exc})") from None


def _dtype_name(dtype: np.dtype) -> str:
    return dtype.name if dtype.isnative else dtype.str


def _array(
    reader: _Reader, name: str, shape: tuple, what: str, dtype=np.float64, rows: int = 0
) -> np.ndarray:
    """Array ``name`` of ``dtype`` and ``shape`` (None: any length) with at least ``rows``
    rows; ``what`` says what it holds."""
    value = reader.array(name)
    fits = value.ndim == len(shape) and all(
        s is None or s == n for s, n in zip(shape, value.shape, strict=True)
    )
    if value.dtype != dtype or not fits:
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape)
        want += ",)" if len(shape) == 1 else ")"
        raise reader.invalid(
            name,
            f"expected {what}: {np.dtype(dtype).name} of shape {want}, got "
            f"{_dtype_name(value.dtype)} of shape {value.shape}",
        )
    if len(value) < rows:
        raise reader.invalid(name, f"expected {what}, got none (shape {value.shape})")
    return value


def _name_of(v: float) -> str:
    """How a value that is not positive and finite is named in messages."""
    if np.isnan(v):
        return "NaN"
    if np.isinf(v):
        return "inf" if v > 0 else "-inf"
    return "zero" if v == 0 else "a negative value"


def _values(
    reader: _Reader,
    name: str,
    shape: tuple,
    what: str,
    axes: tuple[str, ...],
    positive: bool = False,
    skip: np.ndarray | None = None,
    labels: tuple[str, ...] = (),
    rows: int = 0,
) -> np.ndarray:
    """`_array` of float64 values that are finite (and, with ``positive``, positive), except in
    the rows ``skip`` marks. ``axes`` names the axes in messages, ``labels`` the entries of a
    vector."""
    value = _array(reader, name, shape, what, rows=rows)
    bad = ~np.isfinite(value)
    if positive:
        bad |= ~(value > 0)
    if skip is not None:
        bad[skip] = False
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = ", ".join(f"{axis} {i}" for axis, i in zip(axes, index))
        if labels:
            where += f" ({labels[index[0]]})"
        raise reader.invalid(name, f"expected {what}, got {_name_of(value[index])} at {where}")
    return value


# ----------------------------------------------------------------- loading: the parts


def _open_metadata(reader: _Reader) -> dict:
    """The metadata, checked to be a gpdm model's of a format version this gpdm reads."""
    if METADATA not in reader.names:
        raise reader.error(
            f"expected a gpdm model file (a zip archive with {METADATA!r}), got a zip archive "
            "of another kind"
        )

    def no_constant(name: str):
        raise ValueError(f"{name} is not a JSON number")

    try:
        metadata = json.loads(reader.bytes(METADATA).decode("utf-8"), parse_constant=no_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise reader.error(f"its metadata {METADATA!r} is not valid JSON ({exc})") from None
    if not isinstance(metadata, dict):
        raise reader.error(
            f"its metadata {METADATA!r}: expected a JSON object, got {_show(metadata)}"
        )
    if metadata.get("format") != FORMAT:
        raise reader.error(
            f"expected a gpdm model file (format {FORMAT!r}), got a zip archive of another kind"
        )
    version = metadata.get("format_version")
    if not _is_int(version) or version < 1:
        raise reader.expected("format_version", "a positive integer", version)
    if version > FORMAT_VERSION:
        raise reader.error(
            f"written by gpdm {metadata.get('gpdm_version', '?')} in model format version "
            f"{version}; this gpdm ({__version__}) reads format versions up to "
            f"{FORMAT_VERSION}. Upgrade gpdm to load it"
        )
    return metadata


#: the entries of a sparse model's inducing inputs: the map's and the dynamics'
INDUCING = ("inducing/map", "inducing/dynamics")

#: the fields of the metadata, in the order `save_model` writes them
FIELDS = (
    "format",
    "format_version",
    "gpdm_version",
    "settings",
    "sequences",
    "shape",
    "has_missing",
    "channels",
    "encoder",
    "extra",
    "fit",
)


def _check_metadata(reader: _Reader, meta: dict) -> tuple[int, int, list[int]]:
    """Check the metadata's own fields (settings, encoder and fit have their checks);
    returns ``(D, d, frames)``."""
    reader.object(meta, "", FIELDS)
    reader.get(meta, "", "gpdm_version", STRING)
    reader.get(meta, "", "settings", OBJECT)
    n_seq = reader.get(meta, "", "sequences", POSITIVE_INT)
    shape = reader.object(reader.get(meta, "", "shape", OBJECT), "shape", ("D", "d", "frames"))
    D = reader.get(shape, "shape", "D", POSITIVE_INT)
    d = reader.get(shape, "shape", "d", POSITIVE_INT)
    frames = reader.get(shape, "shape", "frames", LIST)
    if len(frames) != n_seq:
        raise reader.invalid(
            "shape.frames",
            f'expected {n_seq} sequence lengths (one per sequence, as "sequences" says), '
            f"got {len(frames)}",
        )
    for i, T in enumerate(frames):
        if not POSITIVE_INT.test(T):
            raise reader.expected(f"shape.frames[{i}]", POSITIVE_INT.text, T)
    reader.get(meta, "", "has_missing", BOOL)
    names = _Kind(
        f"null or a list of {D} strings (a name per channel)",
        lambda v: v is None or (STRINGS.test(v) and len(v) == D),
    )
    reader.get(meta, "", "channels", names)
    reader.get(meta, "", "encoder", NULL | OBJECT)
    extra = reader.get(meta, "", "extra", OBJECT)
    if "subsample" in extra:  # the frame step of the `gpdm` command's inputs
        reader.get(extra, "extra", "subsample", POSITIVE_INT)
    reader.get(meta, "", "fit", OBJECT)
    return D, d, frames


def _read_settings(reader: _Reader, stored: dict, D: int, d: int, frames: list[int]) -> Settings:
    """The settings, of the right JSON types and values, and fitting the shape of the data."""
    for name, value in stored.items():
        kind = SETTING_KINDS.get(name)  # unknown names: Settings.from_json says which
        if kind is not None and not kind.test(value):
            raise reader.expected(f"settings.{name}", kind.text, value)
    try:
        settings = Settings.from_json(stored)
        settings.resolve(D)  # latent_dim < D
    except (TypeError, ValueError) as exc:  # InputError, or a check that did not foresee a value
        raise reader.wrap("settings", exc, NAMES) from None
    if settings.latent_dim != d:
        raise reader.expected(
            "settings.latent_dim", f'{d} (the latent dimension of "shape.d")', settings.latent_dim
        )
    least = 1 if settings.kernel is None else settings.order + 1
    for i, T in enumerate(frames):
        if T < least:
            raise reader.invalid(
                f"shape.frames[{i}]",
                f"expected at least {least} frames for dynamics of order {settings.order}, got {T}",
            )
    return settings


#: the fields of a skeleton's joint in the metadata (every field of `Joint`)
JOINT_FIELDS = ("name", "parent", "offset", "dofs", "rotation_order", "axis", "axis_order", "end")


def _skeleton_from_json(reader: _Reader, data, field: str) -> Skeleton:
    """The skeleton of an encoder, every joint field checked."""
    data = reader.object(data, field, ("name", "units", "joints"))
    name = reader.get(data, field, "name", STRING)
    units = reader.get(data, field, "units", OBJECT)
    for key in units:
        reader.get(units, f"{field}.units", key, ANGLE_UNIT if key == "angle" else NUMBER)
    joints = []
    for i, item in enumerate(reader.get(data, field, "joints", LIST)):
        at = f"{field}.joints[{i}]"
        item = reader.object(item, at, JOINT_FIELDS)
        end = reader.get(item, at, "end", NULL | _numbers(3))
        values = dict(
            name=reader.get(item, at, "name", NAME),
            parent=reader.get(item, at, "parent", INTEGER),
            offset=np.array(reader.get(item, at, "offset", _numbers(3)), dtype=np.float64),
            dofs=tuple(reader.get(item, at, "dofs", STRINGS)),
            rotation_order=reader.get(item, at, "rotation_order", ROTATION_ORDER),
            axis=np.array(reader.get(item, at, "axis", _numbers(3)), dtype=np.float64),
            axis_order=reader.get(item, at, "axis_order", AXIS_ORDER),
            end=None if end is None else np.array(end, dtype=np.float64),
        )
        try:
            joints.append(Joint(**values))
        except InputError as exc:
            raise reader.wrap(at, exc) from None
    try:
        return Skeleton(tuple(joints), name=name, units=dict(units))
    except InputError as exc:
        raise reader.wrap(f"{field}.joints", exc) from None


def _load_encoder(reader: _Reader, meta: dict, D: int, version: int) -> PoseEncoder:
    """The encoder: its metadata, skeleton and arrays checked, and checked to decode poses."""
    keys = ("preset", "root_rotation", "motion_channels", "fps", "skeleton")
    meta = reader.object(meta, "encoder", keys)
    preset = reader.get(meta, "encoder", "preset", STRING)
    root_rotation = "euler"  # format 1 had no other
    if version > 1 or "root_rotation" in meta:
        root_rotation = reader.get(meta, "encoder", "root_rotation", STRING)
    for name, value, choices in (
        ("preset", preset, tuple(PRESETS)),
        ("root_rotation", root_rotation, ROOT_ROTATIONS),
    ):
        try:
            check_choice(value, choices, name)
        except InputError as exc:
            raise reader.wrap("encoder", exc, (name,)) from None
    channels = tuple(reader.get(meta, "encoder", "motion_channels", STRINGS))
    fps = reader.get(meta, "encoder", "fps", POSITIVE)
    skeleton = _skeleton_from_json(reader, meta.get("skeleton", _ABSENT), "encoder.skeleton")
    C = len(channels)
    mean = _values(
        reader, "encoder/mean", (C,), f"{C} finite means, one per motion channel", ("channel",)
    )
    try:
        template = Motion(mean[None, :], channels, float(fps), skeleton)
    except InputError as exc:
        raise reader.wrap("encoder.motion_channels", exc) from None
    encoder = PoseEncoder(preset=preset, root_rotation=root_rotation)
    try:
        encoder.fit(template)
    except InputError as exc:
        raise reader.wrap("encoder", exc) from None
    if len(encoder.channels_) != D:
        raise reader.invalid(
            "encoder.preset",
            f'expected a preset that gives the model\'s {D} channels ("shape.D"), got '
            f"{preset!r}, which gives {len(encoder.channels_)}",
        )
    n = len(encoder.velocity_columns_)
    what = f"finite root start positions of {n} values, one or more"
    encoder.start_ = _values(reader, "encoder/start", (None, n), what, ("row", "value"), rows=1)
    if root_rotation == "rotvec":
        what = "a finite mean root orientation (a rotation vector of 3 values)"
        encoder.root_reference_ = _values(reader, "encoder/root_reference", (3,), what, ("value",))
    return encoder


def _check_decoding(reader: _Reader, encoder: PoseEncoder, Y, masks, mean: np.ndarray) -> None:
    """The training poses decode with the encoder into motions of finite joint positions."""
    for i, Yi in enumerate(Y):
        poses = Yi if masks is None else np.where(masks[i][:, None], 0.0, Yi)  # as the fit
        try:
            with np.errstate(all="ignore"):
                positions = encoder.inverse_transform(poses + mean).positions()
            if not np.all(np.isfinite(positions)):
                raise ValueError("some joint positions are not finite")
        except ValueError as exc:  # InputError, or scipy's rotations of absurd angles
            raise reader.invalid(
                f"Y/{i}",
                f'expected poses that (with "mean") decode with the encoder into a motion, '
                f"got poses that do not ({exc})",
            ) from None


def _read_arrays(reader: _Reader, settings: Settings, meta: dict, D: int, d: int, frames):
    """``(Y, X, masks, alpha, beta, w, mean, history)``, each checked (module docstring)."""
    masks = None
    if meta["has_missing"]:
        masks = [
            _array(reader, f"missing/{i}", (T,), f"a mask of {T} frames", dtype=bool)
            for i, T in enumerate(frames)
        ]
        try:
            as_masks(masks, frames)  # some frame observed
        except InputError as exc:
            raise reader.wrap("missing", exc) from None
    Y, X = [], []
    for i, T in enumerate(frames):
        what = f"{T} centred poses of {D} channels, finite in observed frames"
        skip = None if masks is None else masks[i]
        Y.append(_values(reader, f"Y/{i}", (T, D), what, ("frame", "channel"), skip=skip))
        what = f'{T} finite latent points of {d} coordinates, one per frame of "Y/{i}"'
        X.append(_values(reader, f"X/{i}", (T, d), what, ("frame", "coordinate")))
    kernel = settings.kernel
    labels = () if kernel is None else kernel.param_names
    what = (
        "no dynamics hyperparameters (the model has no dynamics)"
        if kernel is None
        else f"{len(labels)} positive finite dynamics hyperparameters ({', '.join(labels)}) "
        f"for dynamics {kernel.name!r} of order {kernel.order}"
    )
    alpha = _values(reader, "alpha", (len(labels),), what, ("index",), True, labels=labels)
    what = "3 positive finite map hyperparameters (β1, β2, β3)"
    beta = _values(reader, "beta", (3,), what, ("index",), True, labels=("β1", "β2", "β3"))
    w = _values(reader, "w", (D,), f"{D} positive finite channel scales", ("channel",), True)
    mean = _values(reader, "mean", (D,), f"{D} finite channel means", ("channel",))
    what = "finite objective values, one per iteration"
    history = _values(reader, "history", (None,), what, ("iteration",))
    inducing = None
    if settings.inducing is not None:
        M = settings.inducing
        widths = {INDUCING[0]: d, INDUCING[1]: None if kernel is None else kernel.order * d}
        inducing = tuple(
            None
            if width is None
            else _values(
                reader, name, (M, width), f"{M} finite inducing inputs", ("point", "coordinate")
            )
            for name, width in widths.items()
        )
    return Y, X, masks, alpha, beta, w, mean, history, inducing


def _check_entries(
    reader: _Reader, meta: dict, encoder: PoseEncoder | None, settings: Settings
) -> None:
    """The archive holds the entries the metadata lists, each once, and no others."""
    n_seq = meta["sequences"]
    kinds = ("Y", "X", "missing") if meta["has_missing"] else ("Y", "X")
    expected = {METADATA} | {f"{n}.npy" for n in ("alpha", "beta", "w", "mean", "history")}
    expected |= {f"{kind}/{i}.npy" for kind in kinds for i in range(n_seq)}
    if settings.inducing is not None:
        expected |= {f"{n}.npy" for n in INDUCING[: 1 if settings.kernel is None else 2]}
    if encoder is not None:
        expected |= {"encoder/mean.npy", "encoder/start.npy"}
        if encoder.root_reference_ is not None:
            expected.add("encoder/root_reference.npy")
    seen = set()
    for name in reader.names:
        if name in seen:
            raise reader.error(f"it holds the entry {name!r} twice; the file is damaged")
        seen.add(name)
        if name not in expected:
            raise reader.error(
                f'it holds the entry {name!r}, which its metadata ("sequences": {n_seq}, '
                f'"has_missing": {json.dumps(meta["has_missing"])}, "encoder", '
                f'"settings.inducing") does not list'
            )


def _fit_info(reader: _Reader, fit, history: np.ndarray, version: int) -> tuple[FitInfo, float]:
    """The ``fit`` summary, checked, and the data scale of the fit (1 before version 3)."""
    keys = ("value", "n_iter", "n_eval", "converged", "message")
    keys = (*keys, "scale") if version >= 3 else keys
    fit = reader.object(fit, "fit", (*keys, "choice") if version >= 5 else keys)
    scale = float(reader.get(fit, "fit", "scale", POSITIVE)) if version >= 3 else 1.0
    info = FitInfo(
        value=float(reader.get(fit, "fit", "value", NUMBER)),
        history=frozen(history),
        n_iter=reader.get(fit, "fit", "n_iter", NULL | COUNT),
        n_eval=reader.get(fit, "fit", "n_eval", NULL | COUNT),
        converged=reader.get(fit, "fit", "converged", NULL | BOOL),
        message=reader.get(fit, "fit", "message", NULL | STRING),
        choice=_choice(reader, fit) if version >= 5 else None,
    )
    return info, scale


def _choice(reader: _Reader, fit: dict) -> tuple[tuple[str, float], ...] | None:
    """The ``fit.choice`` field: null, or ``[[name, score or null], ...]``."""
    entries = reader.get(fit, "fit", "choice", NULL | LIST)
    if entries is None:
        return None
    out = []
    for entry in entries:
        if not (
            isinstance(entry, list)
            and len(entry) == 2
            and isinstance(entry[0], str)
            and (entry[1] is None or _is_number(entry[1]))
        ):
            raise reader.expected("fit.choice", "a list of [name, score or null] pairs", entries)
        out.append((entry[0], math.inf if entry[1] is None else float(entry[1])))
    return tuple(out)


def _read(reader: _Reader) -> ModelFile:
    metadata = _open_metadata(reader)
    D, d, frames = _check_metadata(reader, metadata)
    settings = _read_settings(reader, metadata["settings"], D, d, frames)
    encoder = None
    if metadata["encoder"] is not None:
        encoder = _load_encoder(reader, metadata["encoder"], D, metadata["format_version"])
    channels = metadata["channels"]
    if encoder is not None and channels != list(encoder.channels_):
        want = f"the {D} channel names of the encoder (preset {encoder.preset!r})"
        raise reader.expected("channels", want, channels)
    Y, X, masks, alpha, beta, w, mean, history, inducing = _read_arrays(
        reader, settings, metadata, D, d, frames
    )
    if encoder is not None:
        _check_decoding(reader, encoder, Y, masks, mean)
    _check_entries(reader, metadata, encoder, settings)
    fit, scale = _fit_info(reader, metadata["fit"], history, metadata["format_version"])
    try:
        state = FittedState.build(settings, Y, X, alpha, beta, w, mean, masks, fit, scale, inducing)
    except (InputError, np.linalg.LinAlgError) as exc:
        raise reader.error(f"its model does not hold together ({exc})") from None
    return ModelFile(state, encoder, None if channels is None else tuple(channels), metadata)


def load_model(path: str | Path) -> ModelFile:
    """Read a model file written by `save_model`, checking all of it (module docstring).

    Returns:
        a `ModelFile` with the fitted ``state`` (its ``neg_log_posterior()`` equals the saved
        one's exactly), the ``encoder`` or None, the ``channels`` and the ``metadata``.

    Raises:
        ModelFileError: the file is not a zip archive, is truncated or corrupt, is not a gpdm
            model, was written in a newer format version, or any of its fields or arrays is
            missing, of the wrong type or shape, not finite, out of range or inconsistent with
            the others; its one-line message names the file and the field.
        FileNotFoundError: there is no file at ``path``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such model file")
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, EOFError, ValueError, NotImplementedError):
        size = path.stat().st_size
        raise ModelFileError(
            path,
            f"expected a gpdm model file (a zip archive), got {size} bytes that are not one; "
            "it may be truncated or another kind of file (write models with `gpdm fit -o`)",
        ) from None
    with archive:
        return _read(_Reader(path, archive))
