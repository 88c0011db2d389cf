"""How every public gpdm call runs (`compute`): in float64, and with BLAS held to one thread.

- **float64.** GPDM objectives lose digits fast in float32 (log-determinants of 100s-by-100s
  kernel matrices, small differences of large terms), so each public entry point runs inside
  ``jax.enable_x64(True)``. JAX keeps that setting per thread, so it holds for the call only:
  gpdm returns NumPy float64 arrays, other threads keep their own precision, and
  ``jax.config`` is left exactly as the user set it.
- **One BLAS thread.** The kernel factorisations go through scipy's OpenBLAS while XLA runs
  its own thread pool; with OpenBLAS's default threads the two pools fight and idle BLAS
  threads spin, which on a 2-core machine made one evaluation 40 times slower (92 ms against
  2.4 ms at N = 130 with another process busy). So gpdm holds BLAS to one thread with
  threadpoolctl while any of its calls runs. The limit of a shared BLAS thread pool (as in
  the OpenBLAS of the numpy and scipy wheels) is process-wide by nature, so it is
  reference-counted rather than set and restored by each call (with calls overlapping in
  two threads, the second would save the first's limit as the setting to restore and leave
  it behind): the first call to start sets the limit, calls that start while one runs (in
  other threads, or nested) run under it, and the last one to finish restores the setting
  the first found. Setting the environment variable ``GPDM_BLAS_THREADS`` to another count
  changes the limit, and ``0`` leaves BLAS alone; it is read at each call, and a call that
  finds ``0`` neither sets the limit nor counts towards it.

The limit is set, and later restored, by a helper thread that gpdm starts for as long as the
limit is held, inside an ordinary ``with threadpool_limits(...)`` block. threadpoolctl 3.8
gives a shared OpenBLAS pool to one thread at a time (the first to set a limit, until it
leaves its ``with`` block or ends) and silently ignores the others, so a limit set in one
caller's thread could not be restored from another's, and one set without a ``with`` block
would leave that thread in control for good. Two consequences: while another thread holds a
threadpoolctl limit of its own (even a ``with threadpool_limits(...)`` around the gpdm call),
threadpoolctl 3.8 keeps that limit; and BLAS builds whose limit is per thread (OpenBLAS on
OpenMP) are not limited in the calling threads.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import ParamSpec, TypeVar

import jax
from threadpoolctl import threadpool_limits

from .errors import InputError

P = ParamSpec("P")
R = TypeVar("R")


class _SharedBlasLimit:
    """The BLAS thread limit held while any gpdm call runs, shared by all threads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()  # guards the count, and is held while the limit changes
        self._active = 0  # gpdm calls now running under the limit
        self._held = contextlib.ExitStack()  # the limit, while set

    @contextlib.contextmanager
    def hold(self, threads: int) -> Iterator[None]:
        """Run the block under a limit of ``threads`` BLAS threads, or the one already set."""
        with self._lock:
            if self._active == 0:
                _load_lapack()  # so that the limit covers scipy's BLAS too
                limit = functools.partial(threadpool_limits, limits=threads, user_api="blas")
                self._held.enter_context(_held_by_own_thread(limit))
            self._active += 1
        try:
            yield
        finally:
            with self._lock:
                self._active -= 1
                if self._active == 0:
                    self._held.close()


def _load_lapack() -> None:
    """Load scipy's LAPACK (and with it scipy's OpenBLAS, a library of its own beside numpy's).

    threadpoolctl limits the BLAS libraries loaded when the limit is set. gpdm's host
    factorisations (`gpdm.linalg`) import scipy's LAPACK on first use, inside the first call;
    loaded after the limit, its OpenBLAS kept its default threads for that whole call, and on
    a busy machine those threads and XLA's, waiting on them, made a fit 10-20 times slower
    (docs/research/threads.md).
    """
    import scipy.linalg.lapack  # noqa: F401


@contextlib.contextmanager
def _held_by_own_thread(make: Callable[[], AbstractContextManager]) -> Iterator[None]:
    """Enter ``make()`` in a new thread, which stays in it until this block is left.

    A plain daemon thread: ``concurrent.futures`` executors refuse work once the main thread
    has ended, even from threads still running, and this one must not keep a process alive.
    """
    entered, leave = threading.Event(), threading.Event()
    errors: list[Exception] = []

    def hold() -> None:
        try:
            with make():
                entered.set()
                leave.wait()
        except Exception as error:
            errors.append(error)
        finally:
            entered.set()

    thread = threading.Thread(target=hold, name="gpdm-blas-limit", daemon=True)
    thread.start()
    try:
        entered.wait()
        if errors:
            raise errors[0]
        yield
    finally:
        leave.set()
        thread.join()
    if errors:  # raised on leaving the block
        raise errors[0]


_BLAS = _SharedBlasLimit()


def _blas_threads() -> int:
    """``GPDM_BLAS_THREADS`` (default 1) as a count; 0 or less means no limit."""
    value = os.environ.get("GPDM_BLAS_THREADS", "1").strip()
    try:
        return int(value)
    except ValueError:
        raise InputError(
            f"GPDM_BLAS_THREADS: expected a number of threads (0 = no limit), got {value!r}"
        ) from None


def compute(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorator: run ``fn`` in JAX's 64-bit mode and with limited BLAS threads, for the call."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        threads = _blas_threads()
        blas = _BLAS.hold(threads) if threads > 0 else contextlib.nullcontext()
        with jax.enable_x64(True), blas:
            return fn(*args, **kwargs)

    return wrapper
