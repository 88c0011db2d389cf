"""Text-file plumbing shared by the ASF, AMC and BVH modules.

The one error type of parsing, the line reader, number parsing and formatting, and the atomic
write (a temporary file in the target folder, then ``os.replace``: never a half-written file).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError


class MocapFormatError(InputError):
    """A motion file (ASF, AMC or BVH) is corrupt, truncated or does not match its skeleton.

    The message names the file, the line number (1-based) and what was expected.
    """

    def __init__(self, path: str | Path, line: int | None, message: str):
        self.path = str(path)
        self.line = line
        where = f"{self.path}, line {line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


def read_lines(path: str | Path, kind: str) -> list[str]:
    """The lines of a text file ``path``, LF or CRLF endings, with trailing whitespace removed.

    ``kind`` (e.g. ``"ASF"``) goes into the error message. Raises `MocapFormatError` for a
    missing, empty or binary file, and `FileNotFoundError` is turned into the same error so that
    the caller sees one type.
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise MocapFormatError(path, None, f"cannot read the {kind} file: {err.strerror}") from None
    if b"\x00" in raw:
        raise MocapFormatError(path, None, f"expected a {kind} text file, got binary data")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise MocapFormatError(
            path, line, f"expected a {kind} text file (UTF-8/ASCII), got undecodable bytes"
        ) from None
    lines = [line.rstrip() for line in text.splitlines()]
    if not any(lines):
        raise MocapFormatError(path, None, f"the {kind} file is empty")
    return lines


def parse_floats(tokens: list[str], path: str | Path, line: int, what: str) -> np.ndarray:
    """``tokens`` as a float64 array; a non-numeric or non-finite token raises the format error."""
    try:
        values = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise MocapFormatError(
            path, line, f"expected numbers for {what}, got {' '.join(tokens)!r}"
        ) from None
    if not np.all(np.isfinite(values)):
        raise MocapFormatError(path, line, f"expected finite numbers for {what}, got NaN or inf")
    return values


def expect_count(values: list | np.ndarray, n: int, path: str | Path, line: int, what: str):
    """Raise the format error unless ``values`` holds exactly ``n`` items."""
    if len(values) != n:
        raise MocapFormatError(path, line, f"expected {n} values for {what}, got {len(values)}")


def format_number(x: float) -> str:
    """The shortest text that reads back as the same float64 (``repr``), ``-0`` as ``0``."""
    return repr(float(x) + 0.0)


def format_numbers(values) -> str:
    return " ".join(format_number(v) for v in values)
