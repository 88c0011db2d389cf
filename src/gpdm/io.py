"""Model files: a fitted state (and its `PoseEncoder`) in one file, without pickle.

A model file (``.gpdm`` by convention) is a zip archive of

* ``gpdm.json``: UTF-8 JSON metadata: ``"format": "gpdm-model"``, ``"format_version"``, the
  writing package's ``"gpdm_version"``, the ``"settings"`` (every field of
  `gpdm.settings.Settings`), the ``"fit"`` summary (value, iterations, convergence message), the
  training ``"sequences"`` count and ``"shape"``, ``"channels"`` (names of Y's columns, or null),
  the ``"encoder"`` (null, or its preset, root rotation encoding, channel order, frame rate and
  skeleton as a JSON joint list with every `Joint` field) and ``"extra"`` (the caller's notes,
  e.g. ``subsample``);
* one ``.npy`` entry (NumPy's array format, float64 or bool, read with ``allow_pickle=False``)
  per array: ``alpha``, ``beta``, ``w``, ``mean`` ``(D,)``, ``history``, ``Y/<i>`` (the centred
  training poses ``(T_i, D)``), ``X/<i>`` (their latent points ``(T_i, d)``), ``missing/<i>``
  (``(T_i,)`` masks, only when the model has them) and, with an encoder, ``encoder/mean``
  (training mean of every motion channel), ``encoder/start`` (``(n, 3)`` root starts) and, for
  ``root_rotation="rotvec"``, ``encoder/root_reference`` (``(3,)`` mean root orientation).

Format versions: 1 is the original; 2 adds the encoder's ``"root_rotation"`` and
``encoder/root_reference``; 3 stores every setting of `gpdm.settings.Settings` (the learning,
its bounds, initialisation and tolerances; 1 and 2 kept only the model settings of their
time). Files are written in version 3. Versions 1 and 2 still load: their missing settings
take today's defaults and their learning follows from their ``balance`` and ``fix_dynamics``
(`Settings.from_json`); a version-1 file's encoder is ``"euler"``.

Arrays are stored bit for bit, so a loaded model's `GPDM.neg_log_posterior` equals the saved
one's exactly. Saving and loading work on `gpdm.state.FittedState` (``GPDM.save`` and
``GPDM.load`` wrap them). Writing goes through a temporary file in the target folder and
`os.replace`: an error or Ctrl-C never leaves a half-written file. Reading checks the archive,
the format name and version, and every array's presence, dtype and shape, and raises
`ModelFileError`.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .errors import InputError
from .mocap import Joint, Motion, PoseEncoder, Skeleton
from .settings import Settings
from .state import FitInfo, FittedState, frozen
from .version import __version__

FORMAT = "gpdm-model"
FORMAT_VERSION = 3  # the version written, and the newest read (module docstring)
METADATA = "gpdm.json"


class ModelFileError(InputError):
    """A model file is missing, truncated, corrupt, foreign or from a newer gpdm."""

    def __init__(self, path: str | Path, message: str):
        self.path = str(path)
        super().__init__(f"{self.path}: {message}")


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


def _skeleton_from_json(data: dict) -> Skeleton:
    joints = tuple(
        Joint(
            name=j["name"],
            parent=int(j["parent"]),
            offset=np.array(j["offset"], dtype=np.float64),
            dofs=tuple(j["dofs"]),
            rotation_order=j["rotation_order"],
            axis=np.array(j["axis"], dtype=np.float64),
            axis_order=j["axis_order"],
            end=None if j["end"] is None else np.array(j["end"], dtype=np.float64),
        )
        for j in data["joints"]
    )
    return Skeleton(joints, name=data["name"], units=dict(data["units"]))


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
        },
    }
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(METADATA, json.dumps(metadata, indent=1, allow_nan=False))
            for name, array in arrays.items():
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.ascontiguousarray(array), allow_pickle=False)
                archive.writestr(f"{name}.npy", buffer.getvalue())


# ----------------------------------------------------------------- loading


class _Reader:
    """Checked access to the entries of an open model archive."""

    def __init__(self, path: Path, archive: zipfile.ZipFile):
        self.path = path
        self.archive = archive
        self.names = set(archive.namelist())

    def error(self, message: str) -> ModelFileError:
        return ModelFileError(self.path, message)

    def bytes(self, name: str) -> bytes:
        if name not in self.names:
            raise self.error(f"the model file lacks its entry {name!r}; it is incomplete")
        try:
            return self.archive.read(name)
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise self.error(
                f"entry {name!r} is corrupt ({exc}); the file is damaged, save the model again"
            ) from None

    def array(self, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
        """Array ``name`` with ``shape`` (None entries match any length) and ``dtype``."""
        try:
            value = np.lib.format.read_array(
                io.BytesIO(self.bytes(f"{name}.npy")), allow_pickle=False
            )
        except ValueError as exc:
            if isinstance(exc, ModelFileError):
                raise
            raise self.error(f"entry {name!r} is not a valid array ({exc})") from None
        fits = value.ndim == len(shape) and all(
            s is None or s == n for s, n in zip(shape, value.shape, strict=True)
        )
        if value.dtype != dtype or not fits:
            want = tuple("any" if s is None else s for s in shape)
            raise self.error(
                f"array {name!r}: expected {np.dtype(dtype).name} of shape {want}, "
                f"got {value.dtype.name} of shape {value.shape}"
            )
        return value


def _open_metadata(reader: _Reader) -> dict:
    if METADATA not in reader.names:
        raise reader.error(
            f"expected a gpdm model file (a zip archive with {METADATA!r}), got a zip archive "
            "of another kind"
        )
    try:
        metadata = json.loads(reader.bytes(METADATA).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise reader.error(f"its metadata {METADATA!r} is not valid JSON ({exc})") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise reader.error(
            f"expected a gpdm model file (format {FORMAT!r}), got a zip archive of another kind"
        )
    version = metadata.get("format_version")
    if not isinstance(version, int) or version < 1:
        raise reader.error(f"expected a positive integer format_version, got {version!r}")
    if version > FORMAT_VERSION:
        raise reader.error(
            f"written by gpdm {metadata.get('gpdm_version', '?')} in model format version "
            f"{version}; this gpdm ({__version__}) reads format versions up to "
            f"{FORMAT_VERSION}. Upgrade gpdm to load it"
        )
    return metadata


def _load_encoder(reader: _Reader, meta: dict, D: int) -> PoseEncoder:
    skeleton = _skeleton_from_json(meta["skeleton"])
    channels = tuple(meta["motion_channels"])
    mean = reader.array("encoder/mean", (len(channels),))
    start = reader.array("encoder/start", (None, None))
    template = Motion(mean[None, :], channels, float(meta["fps"]), skeleton)
    root_rotation = meta.get("root_rotation", "euler")
    try:
        encoder = PoseEncoder(preset=meta["preset"], root_rotation=root_rotation).fit(template)
    except ValueError as exc:
        raise reader.error(f"its encoder settings are invalid ({exc})") from None
    if len(encoder.channels_) != D:
        raise reader.error(
            f"its encoder gives {len(encoder.channels_)} channels, but the model has D = {D}"
        )
    encoder.start_ = start
    if root_rotation == "rotvec":
        encoder.root_reference_ = reader.array("encoder/root_reference", (3,))
    return encoder


def _read(reader: _Reader) -> ModelFile:
    metadata = _open_metadata(reader)
    try:
        n_seq = int(metadata["sequences"])
        shape = metadata["shape"]
        D, d, frames = int(shape["D"]), int(shape["d"]), [int(t) for t in shape["frames"]]
        fit_meta = metadata["fit"]
        encoder_meta = metadata["encoder"]
        channels = metadata["channels"]
        has_missing = bool(metadata["has_missing"])
        stored = metadata["settings"]
    except (KeyError, TypeError, ValueError) as exc:
        raise reader.error(f"its metadata is incomplete or malformed ({exc!r})") from None
    try:
        settings = Settings.from_json(stored)
    except InputError as exc:
        raise reader.error(f"its settings are invalid ({exc})") from None
    if len(frames) != n_seq:
        raise reader.error(f"metadata lists {len(frames)} sequence lengths for {n_seq} sequences")
    Y = [reader.array(f"Y/{i}", (frames[i], D)) for i in range(n_seq)]
    X = [reader.array(f"X/{i}", (frames[i], d)) for i in range(n_seq)]
    missing = (
        [reader.array(f"missing/{i}", (frames[i],), dtype=bool) for i in range(n_seq)]
        if has_missing
        else None
    )
    alpha = reader.array("alpha", (None,))
    beta = reader.array("beta", (3,))
    w = reader.array("w", (D,))
    mean = reader.array("mean", (D,))
    history = reader.array("history", (None,))
    if settings.latent_dim != d:
        raise reader.error(
            f"settings say latent_dim = {settings.latent_dim}, but X has {d} columns"
        )
    fit = FitInfo(
        value=float(fit_meta["value"]),
        history=frozen(history),
        n_iter=fit_meta.get("n_iter"),
        n_eval=fit_meta.get("n_eval"),
        converged=fit_meta.get("converged"),
        message=fit_meta.get("message"),
    )
    try:
        state = FittedState.build(settings, Y, X, alpha, beta, w, mean, missing, fit)
    except (InputError, np.linalg.LinAlgError) as exc:
        raise reader.error(f"its model does not hold together ({exc})") from None
    encoder = None if encoder_meta is None else _load_encoder(reader, encoder_meta, D)
    return ModelFile(state, encoder, None if channels is None else tuple(channels), metadata)


def load_model(path: str | Path) -> ModelFile:
    """Read a model file written by `save_model`.

    Returns:
        a `ModelFile` with the fitted ``state`` (its ``neg_log_posterior()`` equals the saved
        one's exactly), the ``encoder`` or None, the ``channels`` and the ``metadata``.

    Raises:
        ModelFileError: the file is not a zip archive, is truncated or corrupt, is not a gpdm
            model, lacks an entry, or was written in a newer format version.
        FileNotFoundError: there is no file at ``path``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such model file")
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        size = path.stat().st_size
        raise ModelFileError(
            path,
            f"expected a gpdm model file (a zip archive), got {size} bytes that are not one; "
            "it may be truncated or another kind of file (write models with `gpdm fit -o`)",
        ) from None
    with archive:
        return _read(_Reader(path, archive))
