"""Public calls run in float64 with one BLAS thread, and leave the global settings alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from gpdm.runtime import compute

WAIT = 30.0  # seconds a thread waits for another before the test fails


def _blas_threads():
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def _in_own_thread(fn):
    """``fn()`` run in a thread that ends with it.

    threadpoolctl (3.8) lets only one thread at a time change a shared OpenBLAS pool and
    keeps that thread in control while it holds a limit, so a limit held by the test's own
    thread would make gpdm's ignored; one set from a thread that has ended leaves no one in
    control.
    """
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(fn).result()


@pytest.fixture
def two_blas_threads(monkeypatch):
    """BLAS set to 2 threads for the test (CI runs with 1), and gpdm's default limit of 1."""
    monkeypatch.delenv("GPDM_BLAS_THREADS", raising=False)
    limiter = _in_own_thread(lambda: threadpool_limits(limits=2, user_api="blas"))
    try:
        threads = _blas_threads()
        if not threads or any(n != 2 for n in threads):
            pytest.skip(f"BLAS cannot be set to 2 threads here (threadpoolctl reads {threads})")
        yield
    finally:
        _in_own_thread(limiter.restore_original_limits)


@compute
def _inside():
    return jnp.zeros(1).dtype, _blas_threads()


def test_calls_run_in_float64_without_changing_jax_config():
    before = jax.config.jax_enable_x64
    dtype, _ = _inside()
    assert dtype == jnp.float64
    assert jax.config.jax_enable_x64 == before


def test_blas_is_held_to_one_thread_during_the_call_only(two_blas_threads):
    _, inside = _inside()
    assert inside and all(n == 1 for n in inside)
    assert _blas_threads() == [2] * len(inside)


def test_blas_limit_can_be_changed_or_lifted(two_blas_threads, monkeypatch):
    monkeypatch.setenv("GPDM_BLAS_THREADS", "3")
    assert all(n == 3 for n in _inside()[1])
    monkeypatch.setenv("GPDM_BLAS_THREADS", "0")
    assert all(n == 2 for n in _inside()[1])
    monkeypatch.setenv("GPDM_BLAS_THREADS", "many")
    with pytest.raises(ValueError, match="GPDM_BLAS_THREADS: expected a number"):
        _inside()
    assert all(n == 2 for n in _blas_threads())


def test_nested_calls_keep_the_limit_until_the_outer_one_returns(two_blas_threads):
    @compute
    def outer():
        inner = _inside()[1]
        return inner, _blas_threads()

    inner, after_inner = outer()
    assert all(n == 1 for n in inner) and all(n == 1 for n in after_inner)
    assert all(n == 2 for n in _blas_threads())


def test_a_failing_call_restores_the_limit(two_blas_threads):
    @compute
    def failing():
        raise KeyError("inside")

    with pytest.raises(KeyError, match="inside"):
        failing()
    assert all(n == 2 for n in _blas_threads())


def test_overlapping_calls_in_two_threads_restore_the_limit(two_blas_threads):
    """A starts, B starts, A returns, B returns: saving and restoring per call would leave 1."""
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()

    @compute
    def first():
        a_in.set()
        assert b_in.wait(WAIT)
        return _blas_threads()

    @compute
    def second():
        assert a_in.wait(WAIT)
        b_in.set()
        assert a_out.wait(WAIT)
        return _blas_threads()  # A has returned and B still runs: the limit must hold

    with ThreadPoolExecutor(2) as pool:
        a, b = pool.submit(first), pool.submit(second)
        in_a = a.result(WAIT)
        a_out.set()
        in_b = b.result(WAIT)
        after = _blas_threads()  # both returned, their threads still alive
    assert all(n == 2 for n in after) and all(n == 2 for n in _blas_threads())
    assert all(n == 1 for n in in_a) and all(n == 1 for n in in_b)


def test_the_limit_covers_scipys_blas_in_a_process_that_has_not_loaded_it():
    """gpdm's factorisations use scipy's LAPACK, whose OpenBLAS is a library of its own beside
    numpy's; the limit is set on the libraries loaded when it is taken, so the first call must
    load scipy's before it (loaded later, inside the call, its default threads made fits
    10-20 times slower on a busy machine: docs/research/threads.md). A fresh interpreter with
    two BLAS threads, where ``import gpdm`` has not loaded scipy's LAPACK."""
    code = (
        "import json, gpdm\n"
        "from threadpoolctl import threadpool_info\n"
        "from gpdm.runtime import compute\n"
        "blas = lambda: {p['filepath']: p['num_threads'] for p in threadpool_info()"
        " if p['user_api'] == 'blas'}\n"
        "before = blas()\n"
        "inside = compute(blas)()\n"
        "print(json.dumps([before, inside, blas()]))\n"
    )
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2"}
    env.pop("GPDM_BLAS_THREADS", None)
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    before, inside, after = json.loads(out.stdout.splitlines()[-1])
    assert not any("scipy" in Path(path).parent.name for path in before), before
    assert any("scipy" in Path(path).parent.name for path in inside), inside  # loaded, limited
    assert all(n == 1 for n in inside.values()), inside
    assert all(n == 2 for n in after.values()), after
