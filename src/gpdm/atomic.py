"""Atomic output: a file is either written whole or left as it was.

Every writer in gpdm (model files, motion files, pictures, animations) writes to a temporary
file in the target folder and moves it onto the target with `os.replace` only when writing
succeeded; on any exception, Ctrl-C included, the temporary file is removed. The result has
ordinary permissions (``0o666`` less the umask), not ``mkstemp``'s private ``0o600``: the
temporary file is created with mode ``0o666`` and the kernel applies the umask. The umask is
never read, because reading it means setting it, which changes it for every thread of the
process for a moment.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` (same suffix) that replaces ``path`` on success."""
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path}: the folder {path.parent} does not exist")
    tmp = _new_file_next_to(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8 with LF line endings, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="\n")


def _new_file_next_to(path: Path) -> Path:
    """Create an empty file with a new random name in ``path``'s folder, mode 0o666 less umask.

    ``O_EXCL`` makes the creation fail rather than open a file that is already there (another
    writer's temporary file, or a link planted under the name), so a taken name is retried.
    """
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp{path.suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
