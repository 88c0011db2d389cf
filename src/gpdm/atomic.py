"""Atomic output: a file is either written whole or left as it was.

Every writer in gpdm (model files, motion files, pictures, animations) writes to a temporary
file in the target folder and moves it onto the target with `os.replace` only when writing
succeeded; on any exception, Ctrl-C included, the temporary file is removed. `atomic_paths`
does the same for several files at once: all are written to temporaries first and replaced
only when every one was written, so one failure replaces none. A symbolic link as target is
written through (the file it points to is replaced, the link stays a link). The result has
ordinary permissions (``0o666`` less the umask), not ``mkstemp``'s private ``0o600``: the
temporary file is created with mode ``0o666`` and the kernel applies the umask. The umask is
never read, because reading it means setting it, which changes it for every thread of the
process for a moment.
No output is replaced once the command was interrupted (`gpdm.interrupts`).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator, Sequence
from pathlib import Path

from .interrupts import check_interrupted


@contextlib.contextmanager
def atomic_paths(paths: Sequence[str | Path]) -> Iterator[list[Path]]:
    """Temporary paths next to ``paths`` (same suffixes) that replace them all on success."""
    targets = [resolved(p) for p in paths]
    temps: list[Path] = []
    try:
        for target, path in zip(targets, paths):
            temps.append(_new_file_next_to(target, Path(path)))
        yield temps
        check_interrupted()
        for tmp, target in zip(temps, targets):
            os.replace(tmp, target)
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` (same suffix) that replaces ``path`` on success."""
    with atomic_paths([path]) as (tmp,):
        yield tmp


def atomic_write(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8 with LF line endings, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="\n")


def resolved(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` with symbolic links followed."""
    return Path(os.path.realpath(path))


def _new_file_next_to(target: Path, path: Path) -> Path:
    """Create an empty file with a new random name in ``target``'s folder, mode 0o666 less umask.

    ``O_EXCL`` makes the creation fail rather than open a file that is already there (another
    writer's temporary file, or a link planted under the name), so a taken name is retried.
    Errors name ``path``, the user's target, not the temporary file.
    """
    if not target.parent.is_dir():
        raise FileNotFoundError(f"{path}: the folder {target.parent} does not exist")
    while True:
        tmp = target.parent / f".{target.name}.{secrets.token_hex(8)}.tmp{target.suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:
            raise type(exc)(
                f"{path}: cannot write in the folder {target.parent}: {exc.strerror}"
            ) from None
        os.close(fd)
        return tmp
