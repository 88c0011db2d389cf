"""Motion and pose files for the ``gpdm`` command, chosen by extension.

Input (`read_input`): ``.amc`` (needs its ``.asf`` skeleton), ``.bvh`` (a `Motion`), ``.csv``
(a pose matrix ``(T, D)``, comma-separated, an optional first row of column names) and
``.npy`` (a 2-D float array). Output (`write_poses`): ``.bvh``, ``.amc`` (with the skeleton
written next to it as ``.asf``), ``.csv`` (with a header row when the channels are known)
and ``.npy``. Every output is written atomically; the outputs of one command all at once
(`write_outputs`: all to temporary files, then all replaced, so one failure replaces none),
long ones in chunks. `check_outputs` is the one rule every command applies to its outputs
before any work.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .atomic import atomic_paths, resolved
from .errors import InputError
from .mocap import Motion, PoseEncoder, format_asf, load_amc, load_bvh, to_bvh_motion
from .mocap.amc import amc_frames, amc_header
from .mocap.bvh import bvh_frames, bvh_header
from .mocap.textfile import format_number
from .validate import human_bytes

MOTION_INPUTS = (".amc", ".bvh")
ARRAY_INPUTS = (".csv", ".npy")
OUTPUTS = (".bvh", ".amc", ".csv", ".npy")
#: the largest magnitude accepted in an input file (larger values overflow the kernels)
MAX_MAGNITUDE = 1e8
#: bytes one value takes in a text output at most (``repr`` of a float64 and a separator)
TEXT_BYTES = 24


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
    """Read a motion (``.amc`` with ``asf``, ``.bvh``) or a pose matrix (``.csv``, ``.npy``);
    every value must be at most `MAX_MAGNITUDE` in magnitude."""
    source = _read(Path(path), asf)
    if source.motion is not None:
        _check_magnitude(source.motion.frames, source.motion.channels, source.path)
    else:
        _check_magnitude(source.Y, source.channels, source.path)
    return source


def _check_magnitude(values: np.ndarray, channels, path: Path) -> None:
    big = np.abs(values) > MAX_MAGNITUDE
    if big.any():
        t, k = np.argwhere(big)[0]
        name = f"channel {channels[k]}" if channels is not None else f"column {k}"
        raise InputError(
            f"{path}: frame {t} (0-based), {name} is {values[t, k]:g}; expected values of at "
            f"most {MAX_MAGNITUDE:g} in magnitude ({int(big.sum())} value(s) are larger)"
        )


def _read(path: Path, asf: str | Path | None) -> Source:
    """The `Source` of ``path`` by its extension."""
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


def check_suffix(path: str | Path, allowed: tuple[str, ...], what: str) -> Path:
    """``path``, whose extension must be one of ``allowed`` (``what`` names the kind of file)."""
    _suffix(Path(path), allowed, what)
    return Path(path)


def motion_files(path: str | Path) -> list[Path]:
    """The files writing poses to ``path`` replaces: ``path``, and its ``.asf`` for an AMC."""
    path = Path(path)
    return [path, path.with_suffix(".asf")] if output_kind(path) == ".amc" else [path]


def check_outputs(outputs: Sequence[str | Path], inputs: Sequence[str | Path | None]) -> None:
    """The one rule for output files, applied before any work.

    Each output (symbolic links followed: a link is written through) must not be one of the
    ``inputs`` nor another output, must not be a folder, must be in an existing folder this
    process may write in, and must not be a read-only file (no write permission bit set:
    gpdm refuses to replace it, though `os.replace` could).
    """
    sources = [Path(p) for p in inputs if p is not None]
    seen: dict[Path, Path] = {}
    for output in map(Path, outputs):
        target = resolved(output)
        for source in sources:
            if target == resolved(source) or _same_file(target, source):
                raise InputError(f"{output}: is also an input ({source}); choose another output")
        if target in seen:
            raise InputError(f"{output}: written twice (also as {seen[target]}); rename one")
        seen[target] = output
        folder = target.parent
        if target.is_dir():
            raise InputError(f"{output}: is a folder; expected a file name in it")
        if not folder.is_dir():
            raise InputError(f"{output}: the folder {folder} does not exist")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise InputError(f"{output}: cannot write in the folder {folder} (permission denied)")
        if target.is_file() and not target.stat().st_mode & 0o222:
            raise InputError(
                f"{output}: the file exists and is read-only; gpdm does not replace it (make it "
                "writable, or choose another output)"
            )


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_room(path: str | Path, n_frames: int, width: int, name: str) -> None:
    """``n_frames`` frames of ``width`` values must fit in the free space of ``path``'s folder
    (an estimate: 8 bytes a value in ``.npy``, `TEXT_BYTES` in text); ``name`` is the option."""
    per_value = 8 if Path(path).suffix.lower() == ".npy" else TEXT_BYTES
    need = float(n_frames) * width * per_value
    free = shutil.disk_usage(resolved(path).parent).free
    if need > free:
        raise InputError(
            f"{name} {n_frames}: {path} would take about {human_bytes(need)}, more than the "
            f"{human_bytes(free)} free in its folder; use a smaller value"
        )


class Output(NamedTuple):
    """One pose output: ``n_frames`` frames written to ``path`` from ``chunks`` of poses.

    ``chunks`` yields arrays ``(t, D)`` (data units) in time order; the first ``skip`` frames
    of them are decoded (to integrate the root from ``start``) but not written.
    """

    path: Path
    n_frames: int
    chunks: Iterable[np.ndarray]
    start: np.ndarray | None = None
    skip: int = 0


def write_poses(
    path: str | Path,
    Y: np.ndarray,
    encoder: PoseEncoder | None,
    channels: tuple[str, ...] | None = None,
    start: np.ndarray | None = None,
    skip: int = 0,
    fps: float | None = None,
) -> list[Path]:
    """Write poses ``Y (T, D)`` (data units) from frame ``skip`` on to ``path`` by its extension.

    BVH and AMC decode ``Y`` with ``encoder`` (the root integrated from ``start``, default the
    training start, so skipped frames still move the root) at ``fps`` (default the encoder's);
    AMC also writes the skeleton as ``<stem>.asf``. Returns the paths written.
    """
    output = Output(Path(path), len(Y) - skip, [Y], start, skip)
    return write_outputs([output], encoder, channels, fps)


def write_outputs(
    outputs: Sequence[Output],
    encoder: PoseEncoder | None,
    channels: tuple[str, ...] | None = None,
    fps: float | None = None,
) -> list[Path]:
    """Write every output to a temporary file, then replace them all; returns the paths."""
    plan = [(output, motion_files(output.path)) for output in outputs]
    for output, _ in plan:
        if output_kind(output.path) in (".bvh", ".amc") and encoder is None:
            raise InputError(
                f"{output.path}: writing {output.path.suffix} needs a model trained on motion "
                "files (AMC or BVH); this one was trained on a pose matrix, so write .csv or .npy"
            )
    with atomic_paths([f for _, paths in plan for f in paths]) as temps:
        taken = 0
        for output, paths in plan:
            _write_one(output, temps[taken : taken + len(paths)], encoder, channels, fps)
            taken += len(paths)
    return [f for _, paths in plan for f in paths]


def _write_one(output: Output, temps: list[Path], encoder, channels, fps) -> None:
    """Write ``output`` into its temporary file(s) ``temps``, chunk by chunk."""
    suffix = output_kind(output.path)
    if suffix == ".npy":
        written = _write_npy(temps[0], output)
    else:
        with open(temps[0], "w", encoding="utf-8", newline="\n") as file:
            if suffix == ".csv":
                written = _write_csv(file, output, channels)
            else:
                written = _write_motion(file, temps, output, encoder, fps)
    if written != output.n_frames:
        raise RuntimeError(f"{output.path}: wrote {written} frames, expected {output.n_frames}")


def _write_csv(file, output: Output, channels) -> int:
    """CSV rows (after a header of ``channels`` when known); returns the rows written."""
    if channels is not None:
        file.write(",".join(channels) + "\n")
    written = 0
    for Y in _kept(output):
        file.writelines(",".join(format_number(v) for v in row) + "\n" for row in Y)
        written += len(Y)
    return written


def _write_motion(file, temps: list[Path], output: Output, encoder, fps) -> int:
    """BVH, or AMC with its ASF in ``temps[1]``; returns the frames written."""
    written = 0
    for motion in _decoded(output, encoder, fps):
        if output_kind(output.path) == ".bvh":
            motion = to_bvh_motion(motion)
            if not written:
                file.write(bvh_header(motion, output.n_frames))
            file.write(bvh_frames(motion))
        else:
            if not written:
                temps[1].write_text(format_asf(motion.skeleton), encoding="utf-8", newline="\n")
                file.write(amc_header(motion))
            file.write(amc_frames(motion, first=written + 1))
        written += len(motion)
    return written


def _write_npy(tmp: Path, output: Output) -> int:
    """An ``.npy`` file filled chunk by chunk (its header holds the final shape); returns the
    rows written."""
    array = None
    written = 0
    for Y in _kept(output):
        if array is None:
            shape = (output.n_frames, Y.shape[1])
            array = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.float64, shape=shape)
        array[written : written + len(Y)] = Y
        written += len(Y)
    if array is not None:
        array.flush()
    return written


def _kept(output: Output) -> Iterator[np.ndarray]:
    """The chunks of ``output`` as float64, less its first ``skip`` frames."""
    skip = output.skip
    for Y in output.chunks:
        Y = np.asarray(Y, dtype=np.float64)
        if skip < len(Y):
            yield Y[skip:]
        skip = max(0, skip - len(Y))


def _decoded(output: Output, encoder: PoseEncoder, fps: float | None) -> Iterator[Motion]:
    """The chunks of ``output`` decoded into motions (at ``fps``), the root integrated across
    chunks from ``output.start`` (default the encoder's first training start)."""
    start = encoder.start_[0] if output.start is None else np.asarray(output.start, float)
    skip = output.skip
    for Y in output.chunks:
        Y = np.asarray(Y, dtype=np.float64)
        motion = encoder.inverse_transform(Y, start=start)
        start = start + Y[:, encoder.velocity_columns_].sum(axis=0)
        if skip < len(Y):
            motion = motion[skip:]
            yield motion if fps is None else dataclasses.replace(motion, fps=fps)
        skip = max(0, skip - len(Y))


def numbered(path: str | Path, k: int, n: int) -> Path:
    """``path`` itself for ``n == 1``, else ``<stem>-<k>`` with the same suffix (k from 1)."""
    path = Path(path)
    return path if n == 1 else path.with_name(f"{path.stem}-{k}{path.suffix}")
