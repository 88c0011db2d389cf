"""AMC motion files (Acclaim Motion Capture): one block per frame, one line per bone.

Frames are numbered consecutively; each frame lists every bone that has dofs once, in any
order, with as many values as its ASF ``dof`` line. A `Motion` read from an AMC keeps the bone
order of the file's first frame, so reading and writing gives the same numbers in the same
order. The CMU files state no frame rate; it is 120 Hz, the default here. gpdm writes the rate
in its first comment line (``# AMC written by gpdm for skeleton S, fps: 30``), and reads
``fps: RATE`` back from any comment line before the frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from .asf import load_asf
from .motion import Motion
from .skeleton import ROTATIONS, Skeleton
from .textfile import MocapFormatError, format_numbers, read_lines

CMU_FPS = 120.0
_HEADERS = (":FULLY-SPECIFIED", ":DEGREES", ":RADIANS")


def _frame_number(token: str, expected: int | None, path: Path, line: int) -> int:
    number = int(token)
    if expected is not None and number != expected:
        raise MocapFormatError(path, line, f"expected frame number {expected}, got {number}")
    return number


def read_amc(path: str | Path, skeleton: Skeleton, fps: float | None = None) -> Motion:
    """Read an AMC file for ``skeleton``; `MocapFormatError` when it is corrupt or mismatched.

    ``fps``: the frame rate; None: ``fps: RATE`` in a comment before the frames, else `CMU_FPS`.
    """
    path = Path(path)
    width = {j.name: len(j.dofs) for j in skeleton.joints if j.dofs}
    order: list[str] | None = None  # bone order of the first frame
    rows: list[dict[str, list[float]]] = []
    starts: list[int] = []
    headers: set[str] = set()
    current: dict[str, list[float]] | None = None
    last_number: int | None = None

    def close_frame(line: int) -> None:
        nonlocal order
        if current is None:
            return
        missing = [b for b in width if b not in current]
        if missing:
            raise MocapFormatError(
                path, line, f"frame {len(rows)} (from line {starts[-1]}) lacks bones {missing}"
            )
        if order is None:
            order = list(current)

    for number, line in enumerate(read_lines(path, "AMC"), start=1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            if not rows and "fps:" in tokens and fps is None:
                fps = _rate(tokens[tokens.index("fps:") + 1 :], path, number)
            continue
        if tokens[0].startswith(":"):
            if rows or tokens[0].upper() not in _HEADERS:
                raise MocapFormatError(
                    path, number, f"expected a header {_HEADERS} before the frames, got {line!r}"
                )
            headers.add(tokens[0].upper())
        elif len(tokens) == 1 and tokens[0].isdigit():
            close_frame(number)
            expected = None if last_number is None else last_number + 1
            last_number = _frame_number(tokens[0], expected, path, number)
            current = {}
            rows.append(current)
            starts.append(number)
        else:
            bone, values = tokens[0], tokens[1:]
            if current is None:
                raise MocapFormatError(path, number, f"expected a frame number, got {line!r}")
            if bone not in width:
                raise MocapFormatError(
                    path,
                    number,
                    f"unknown bone {bone!r}: the skeleton's bones with dofs are "
                    f"{list(width)}; is this AMC for another ASF?",
                )
            if bone in current:
                raise MocapFormatError(path, number, f"bone {bone!r} twice in one frame")
            if len(values) != width[bone]:
                raise MocapFormatError(
                    path, number, f"expected {width[bone]} values for {bone}, got {len(values)}"
                )
            try:
                current[bone] = [float(v) for v in values]
            except ValueError:
                raise MocapFormatError(
                    path, number, f"expected numbers for {bone}, got {' '.join(values)!r}"
                ) from None
    if not rows:
        raise MocapFormatError(path, None, "expected frames (a frame number, then bone lines)")
    close_frame(number)
    channels = tuple(f"{b}.{d}" for b in order for d in skeleton.joints[skeleton.index(b)].dofs)
    frames = np.array([[v for b in order for v in row[b]] for row in rows], dtype=np.float64)
    bad = np.argwhere(~np.isfinite(frames))
    if bad.size:
        frame, col = bad[0]
        raise MocapFormatError(
            path,
            starts[frame],
            f"frame {frame + 1}: {channels[col]} is {frames[frame, col]}; expected a finite number",
        )
    if skeleton.units.get("angle") == "rad" and ":DEGREES" not in headers:
        rotation = [k for k, c in enumerate(channels) if c.split(".")[-1] in ROTATIONS]
        frames[:, rotation] = np.degrees(frames[:, rotation])
    return Motion(frames, channels, CMU_FPS if fps is None else fps, skeleton)


def _rate(tokens: list[str], path: Path, line: int) -> float:
    """The frame rate after ``fps:`` in a comment: ``tokens`` must be that one number."""
    try:
        (rate,) = (float(t) for t in tokens)
    except ValueError:
        rate = float("nan")
    if not 0 < rate < float("inf"):
        raise MocapFormatError(
            path, line, f"expected 'fps: RATE' (a positive number) in the comment, got {tokens}"
        )
    return rate


def load_amc(asf: str | Path | Skeleton, amc: str | Path, fps: float | None = None) -> Motion:
    """The `Motion` of AMC file ``amc`` on skeleton ``asf`` (an ASF path or a `Skeleton`)."""
    skeleton = asf if isinstance(asf, Skeleton) else load_asf(asf)
    return read_amc(amc, skeleton, fps)


def format_amc(motion: Motion) -> str:
    """AMC text: ``:FULLY-SPECIFIED``, ``:DEGREES``, frames from 1, bones in channel order."""
    return amc_header(motion) + amc_frames(motion)


def amc_header(motion: Motion) -> str:
    """The lines before the frames: a comment with the frame rate, and the headers."""
    return (
        f"# AMC written by gpdm for skeleton {motion.skeleton.name}, fps: "
        f"{format_numbers([motion.fps])}\n:FULLY-SPECIFIED\n:DEGREES\n"
    )


def amc_frames(motion: Motion, first: int = 1) -> str:
    """The frames of ``motion`` as AMC text, numbered from ``first``, bones in channel order."""
    skeleton = motion.skeleton
    bones = list(dict.fromkeys(c.rsplit(".", 1)[0] for c in motion.channels))
    columns = [
        [motion.channels.index(f"{b}.{d}") for d in skeleton.joints[skeleton.index(b)].dofs]
        for b in bones
    ]
    lines = []
    for t, frame in enumerate(motion.frames, start=first):
        lines.append(str(t))
        lines.extend(f"{b} {format_numbers(frame[c])}" for b, c in zip(bones, columns, strict=True))
    return "".join(line + "\n" for line in lines)


def save_amc(path: str | Path, motion: Motion) -> None:
    """Write ``motion`` as an AMC file (atomically); its ASF is `save_asf` of the skeleton."""
    atomic_write(path, format_amc(motion))
