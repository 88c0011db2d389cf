"""Interrupts of the ``gpdm`` command: Ctrl-C and SIGTERM stop it cleanly, whenever they come.

**Interrupts** (`interrupt_policy`, which the ``gpdm`` command holds while it runs): SIGINT
(Ctrl-C) and SIGTERM raise `Interrupted`, a ``KeyboardInterrupt`` whose ``status`` is the
command's exit status (130, 143), so the temporary files of writes in progress are removed on
the way out. A signal is also recorded: where the exception is swallowed (Python only prints
``Exception ignored in ...`` for one raised inside a garbage-collector callback, as JAX's, or a
``__del__``) it is raised again at once in the main thread, and no output is replaced once a
signal was received. When this process is the ``gpdm`` command itself, a signal that arrives
while its modules are still being imported (JAX takes seconds to start, and an exception
inside its start can crash the interpreter) ends the process at once with the same status:
nothing has been written yet.

This module is imported first of all gpdm (``gpdm/__init__.py``), so that its handler for the
start is in place before JAX loads.
"""

from __future__ import annotations

import _thread
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

#: the signals the policy handles, with the exit status each ends the command with
SIGNALS = {signal.SIGINT: 130, signal.SIGTERM: 143}

#: seconds after which a swallowed interrupt is raised again in the main thread
REDELIVERY_DELAY = 0.01

_received: list[int] = []  # signals received while the policy is held, in order


class Interrupted(KeyboardInterrupt):
    """The command was interrupted by ``signum``; ``status`` is its exit status (128 + signum)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.status = SIGNALS.get(signum, 128 + signum)


def _raise(signum: int, frame) -> None:
    _received.append(signum)
    raise Interrupted(signum)


def _exit_at_once(signum: int, frame) -> None:
    os.write(2, f"gpdm: interrupted ({signal.Signals(signum).name}) while starting\n".encode())
    os._exit(SIGNALS[signum])


def _redeliver(unraisable) -> None:
    """``sys.unraisablehook`` under the policy: an `Interrupted` that Python could only print
    (raised inside a gc callback or ``__del__``) is raised again in the main thread."""
    if isinstance(unraisable.exc_value, Interrupted):
        # from another thread a moment later: raised inside this hook, it would be lost again
        signum = unraisable.exc_value.signum
        threading.Timer(REDELIVERY_DELAY, _thread.interrupt_main, (signum,)).start()
    else:
        sys.__unraisablehook__(unraisable)


@contextlib.contextmanager
def interrupt_policy() -> Iterator[None]:
    """Hold the interrupt policy of the module docstring for the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise) for s in SIGNALS}
    hook, sys.unraisablehook = sys.unraisablehook, _redeliver
    _received.clear()
    try:
        yield
    finally:
        sys.unraisablehook = hook
        for s, handler in previous.items():
            signal.signal(s, handler)


def check_interrupted() -> None:
    """Raise `Interrupted` if a signal was received under the policy (a safe point)."""
    if _received:
        raise Interrupted(_received[0])


def end_interrupted_command(status: int) -> None:
    """In the ``gpdm`` command itself, end the process now with ``status``, flushing stdout and
    stderr first: after an interrupt the interpreter's shutdown can crash in JAX's threads
    (a segmentation fault instead of the status). Elsewhere (``main`` called from Python) it
    returns."""
    if _started_as_command():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)


def _started_as_command() -> bool:
    """Whether this process is the ``gpdm`` command (its script, or ``python -m gpdm.cli``)."""
    argv = getattr(sys, "orig_argv", sys.argv)[1:]
    module = argv[argv.index("-m") + 1] if "-m" in argv[:-1] else None
    return module == "gpdm.cli" or (module is None and Path(sys.argv[0]).name == "gpdm")


if _started_as_command():
    for _signum in SIGNALS:
        signal.signal(_signum, _exit_at_once)
