"""Motion and pose files for the ``gpdm`` command, chosen by extension.

Input (`read_input`): ``.amc`` (needs its ``.asf`` skeleton), ``.bvh`` (a `Motion`), ``.csv``
(a pose matrix ``(T, D)``, comma-separated, an optional first row of column names) and
``.npy`` (a 2-D float array). Output (`write_poses`): ``.bvh``, ``.amc`` (with the skeleton
written next to it as ``.asf``), ``.csv`` (with a header row when the channels are known)
and ``.npy``. Every output is written atomically.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_path, atomic_write
from .errors import InputError
from .mocap import Motion, PoseEncoder, load_amc, load_bvh, save_amc, save_asf, save_bvh
from .mocap.textfile import format_number

MOTION_INPUTS = (".amc", ".bvh")
ARRAY_INPUTS = (".csv", ".npy")
OUTPUTS = (".bvh", ".amc", ".csv", ".npy")


@dataclass
class Source:
    """One input file: a ``motion`` (AMC, BVH) or a pose matrix ``Y (T, D)`` (CSV, NPY).

    ``channels`` names the columns of ``Y`` (a CSV header) or is None.
    """

    path: Path
    motion: Motion | None = None
    Y: np.ndarray | None = None
    channels: tuple[str, ...] | None = None

    def subsample(self, k: int) -> Source:
        """Every ``k``-th frame."""
        if self.motion is not None:
            return Source(self.path, motion=self.motion.subsample(k))
        return Source(self.path, Y=self.Y[::k], channels=self.channels)


def _suffix(path: Path, allowed: tuple[str, ...], what: str) -> str:
    suffix = path.suffix.lower()
    if suffix not in allowed:
        raise InputError(
            f"{path}: unknown {what} file type {suffix or '(no extension)'!r}; "
            f"expected one of {', '.join(allowed)}"
        )
    return suffix


def read_input(path: str | Path, asf: str | Path | None = None) -> Source:
    """Read a motion (``.amc`` with ``asf``, ``.bvh``) or a pose matrix (``.csv``, ``.npy``)."""
    path = Path(path)
    suffix = _suffix(path, MOTION_INPUTS + ARRAY_INPUTS, "motion")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if suffix == ".amc":
        if asf is None:
            raise InputError(f"{path}: an AMC file needs its skeleton; pass --asf SKELETON.asf")
        return Source(path, motion=load_amc(asf, path))
    if suffix == ".bvh":
        return Source(path, motion=load_bvh(path))
    if suffix == ".npy":
        return Source(path, Y=_checked_matrix(_load_npy(path), path))
    return _read_csv(path)


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: expected a NumPy .npy array file ({exc})") from None


def _checked_matrix(Y: np.ndarray, path: Path) -> np.ndarray:
    if Y.ndim != 2 or Y.shape[0] < 2 or not np.issubdtype(Y.dtype, np.number):
        raise InputError(
            f"{path}: expected a numeric 2-D array (frames, channels) with at least 2 frames, "
            f"got {Y.dtype} of shape {Y.shape}"
        )
    Y = Y.astype(np.float64)
    if not np.all(np.isfinite(Y)):
        raise InputError(f"{path}: expected finite numbers, found NaN or inf")
    return Y


def _read_csv(path: Path) -> Source:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path}: expected a CSV text file, got undecodable bytes") from None
    lines = [line for line in lines if line.strip()]
    if not lines:
        raise InputError(f"{path}: the CSV file is empty")
    first = [c.strip() for c in lines[0].split(",")]
    channels = None
    try:
        [float(c) for c in first]
    except ValueError:
        channels, lines = tuple(first), lines[1:]
    rows = []
    for number, line in enumerate(lines, start=2 if channels else 1):
        try:
            rows.append([float(c) for c in line.split(",")])
        except ValueError:
            raise InputError(f"{path}, line {number}: expected comma-separated numbers") from None
        if len(rows[-1]) != len(rows[0]):
            raise InputError(
                f"{path}, line {number}: expected {len(rows[0])} values, got {len(rows[-1])}"
            )
    Y = _checked_matrix(np.array(rows, dtype=np.float64).reshape(len(rows), -1), path)
    if channels is not None and len(channels) != Y.shape[1]:
        raise InputError(
            f"{path}: the header names {len(channels)} columns, rows have {Y.shape[1]}"
        )
    return Source(path, Y=Y, channels=channels)


def output_kind(path: str | Path) -> str:
    """The checked extension of an output path (``.bvh``, ``.amc``, ``.csv``, ``.npy``)."""
    return _suffix(Path(path), OUTPUTS, "output")


def write_poses(
    path: str | Path,
    Y: np.ndarray,
    encoder: PoseEncoder | None,
    channels: tuple[str, ...] | None = None,
    start: np.ndarray | None = None,
    skip: int = 0,
) -> list[Path]:
    """Write poses ``Y (T, D)`` (data units) from frame ``skip`` on to ``path`` by its extension.

    BVH and AMC decode ``Y`` with ``encoder`` (the root integrated from ``start``, default the
    training start, so skipped frames still move the root); AMC also writes the skeleton as
    ``<stem>.asf``. Returns the paths written.
    """
    path = Path(path)
    suffix = output_kind(path)
    if suffix in (".csv", ".npy"):
        Y = np.asarray(Y, dtype=np.float64)[skip:]
        if suffix == ".npy":
            with atomic_path(path) as tmp:
                np.save(tmp, Y, allow_pickle=False)
        else:
            header = [",".join(channels)] if channels is not None else []
            rows = [",".join(format_number(v) for v in row) for row in Y]
            atomic_write(path, "\n".join(header + rows) + "\n")
        return [path]
    if encoder is None:
        raise InputError(
            f"{path}: writing {suffix} needs a model trained on motion files (AMC or BVH); "
            "this one was trained on a pose matrix, so write .csv or .npy"
        )
    motion = encoder.inverse_transform(np.asarray(Y, dtype=np.float64), start=start)[skip:]
    if suffix == ".bvh":
        save_bvh(path, motion)
        return [path]
    skeleton_path = path.with_suffix(".asf")
    save_asf(skeleton_path, motion.skeleton)
    save_amc(path, motion)
    return [path, skeleton_path]


def numbered(path: str | Path, k: int, n: int) -> Path:
    """``path`` itself for ``n == 1``, else ``<stem>-<k>`` with the same suffix (k from 1)."""
    path = Path(path)
    return path if n == 1 else path.with_name(f"{path.stem}-{k}{path.suffix}")
