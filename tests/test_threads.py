"""gpdm in several threads at once: no process-wide side effects, and the same results."""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from synthetic import loop_sequence
from threadpoolctl import threadpool_info

import gpdm
from gpdm.atomic import atomic_path, atomic_write

WAIT = 30.0  # seconds a thread waits for another before the test fails
_set_umask = os.umask  # bound before any test replaces os.umask


@pytest.fixture
def umask():
    """A setter of the process umask for the test; the umask before is restored afterwards."""
    before = _set_umask(0o022)
    yield _set_umask
    _set_umask(before)


def _mode(path):
    return path.stat().st_mode & 0o777


def test_atomic_writes_never_touch_the_umask(tmp_path, umask, monkeypatch):
    def forbidden(mask):
        raise AssertionError("os.umask called: it changes the umask of every thread")

    umask(0o027)
    monkeypatch.setattr(os, "umask", forbidden)
    atomic_write(tmp_path / "a.txt", "text\n")
    with atomic_path(tmp_path / "b.bin") as tmp:
        assert tmp.parent == tmp_path and _mode(tmp) == 0o640
        assert tmp.name.startswith(".b.bin.") and tmp.name.endswith(".tmp.bin")
        tmp.write_bytes(b"\0")
    assert (tmp_path / "a.txt").read_text() == "text\n" and _mode(tmp_path / "a.txt") == 0o640
    assert (tmp_path / "b.bin").read_bytes() == b"\0" and _mode(tmp_path / "b.bin") == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


def test_a_temporary_name_in_use_is_not_taken(tmp_path, monkeypatch):
    taken = tmp_path / ".a.txt.0000.tmp.txt"
    taken.write_text("another writer's")
    names = iter(["0000", "0001"])
    monkeypatch.setattr("gpdm.atomic.secrets.token_hex", lambda n: next(names))
    atomic_write(tmp_path / "a.txt", "mine")
    assert taken.read_text() == "another writer's" and (tmp_path / "a.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == [taken.name, "a.txt"]


def test_files_made_in_another_thread_during_atomic_writes_keep_their_umask(
    tmp_path, umask, monkeypatch
):
    """Any change of the umask, however short, would show in the other thread's files.

    ``os.umask`` is slowed down so that such a change would last long enough to be seen, and
    the files are made one by one while the atomic writes go on.
    """

    def slow_umask(mask):
        before = umask(mask)
        time.sleep(0.001)
        return before

    start, done = threading.Barrier(2, timeout=WAIT), threading.Event()

    def write_atomically():
        start.wait()
        while not done.is_set():
            atomic_write(tmp_path / "atomic.txt", "text\n")

    def make_files():
        paths = [tmp_path / f"plain{i}" for i in range(20)]
        try:
            start.wait()
            for path in paths:
                path.touch()
                time.sleep(0.001)
        finally:
            done.set()
        return {_mode(path) for path in paths}

    umask(0o077)
    monkeypatch.setattr(os, "umask", slow_umask)
    with ThreadPoolExecutor(2) as pool:
        writes, files = pool.submit(write_atomically), pool.submit(make_files)
        assert files.result(WAIT) == {0o600}
        writes.result(WAIT)
    assert _mode(tmp_path / "atomic.txt") == 0o600


def test_concurrent_atomic_writes_to_one_file(tmp_path):
    texts = [f"writer {i}\n" for i in range(4)]
    with ThreadPoolExecutor(len(texts)) as pool:
        for done in [pool.submit(atomic_write, tmp_path / "a.txt", t) for t in texts]:
            done.result(WAIT)
    assert (tmp_path / "a.txt").read_text() in texts
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def _blas_threads():
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def _fit(Y, callback=None):
    return gpdm.GPDM(latent_dim=2).fit(Y, max_iter=30, callback=callback)


def test_fits_in_two_threads_at_once_match_fits_one_after_the_other():
    data = [loop_sequence(40, 6, seed=1), loop_sequence(40, 6, seed=2)]
    alone = [_fit(Y) for Y in data]
    blas_before = _blas_threads()

    both_running = threading.Barrier(2, timeout=WAIT)

    def meet_at_first_iteration(iteration, value):
        if iteration == 1:
            both_running.wait()  # neither fit goes on until the other is under way

    with ThreadPoolExecutor(2) as pool:
        fits = [pool.submit(_fit, Y, meet_at_first_iteration) for Y in data]
        together = [f.result(WAIT) for f in fits]

    assert _blas_threads() == blas_before
    for a, b in zip(alone, together, strict=True):
        for name in ("X_", "alpha_", "beta_", "w_", "value_"):
            np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
