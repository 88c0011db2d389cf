"""Scale of the sparse GPDM: seconds per objective+gradient evaluation against frames.

For N = 2,000, 10,000, 20,000, 40,000 and 100,000 frames (a synthetic walk-like cycle: latents on a
noisy helix, D = 62 channels of a random tanh map of them, first-order linear+RBF dynamics,
d = 3) prints the median seconds of one evaluation of the negative log posterior and its
gradient in every learned variable (X, the inducing inputs, ln α, ln β, ln w), as `gpdm.fit`
evaluates it, with M = 64, 128 and 256 inducing points per GP, and for the exact model up to
N = 2,000; each configuration runs in its own process, whose peak resident memory is printed
beside it. Then the ratio of the time at 2N to the time at N.

    python benchmarks/scale.py                # the table
    python benchmarks/scale.py --fit 100000 128 --max-iter 1000   # one sparse fit: time, memory

BLAS is held to one thread (OPENBLAS_NUM_THREADS=1 unless already set), as in fit_walk.py.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

FRAMES = (2_000, 10_000, 20_000, 40_000, 100_000)
INDUCING = (64, 128, 256)
EXACT_UP_TO = 2_000
D, d = 62, 3


def synthetic(N: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Latents ``(N, 3)`` on a noisy helix (a cycle every 100 frames) and poses ``(N, 62)``."""
    rng = np.random.default_rng(seed)
    t = 2 * np.pi * np.arange(N) / 100.0
    X = np.stack([np.cos(t), np.sin(t), np.sin(0.5 * t)], axis=1)
    X += 0.05 * rng.standard_normal((N, 3))
    Y = np.tanh(X @ rng.standard_normal((3, D))) + 0.1 * rng.standard_normal((N, D))
    return X, Y - Y.mean(axis=0)


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def one(N: int, M: int, reps: int) -> dict:
    """Seconds per evaluation at ``N`` frames, ``M`` inducing points (0: exact)."""
    import jax
    import jax.numpy as jnp

    from gpdm.fit import Packing, _value_and_grad, initial_inducing
    from gpdm.kernels import DynamicsKernel
    from gpdm.objective import Structure

    X, Y = synthetic(N)
    s = Structure((N,), DynamicsKernel("linear+rbf"))
    alpha, beta = np.array([0.1, 1.0, 0.9, np.e]), np.array([1.0, 1.0, np.e])
    with jax.enable_x64(True):
        inducing = initial_inducing(X, s, M) if M else None
        shapes = () if inducing is None else tuple(u.shape for u in inducing)
        p = Packing(N, d, D, 4, True, (False, True, True), True, shapes)
        theta = jnp.asarray(p.pack(X, alpha, beta, np.ones(D), inducing))
        consts = [jnp.asarray(a) for a in (alpha, beta, np.ones(D))]
        Yj = jnp.asarray(Y)
        start = time.perf_counter()
        jax.block_until_ready(_value_and_grad(theta, *consts, Yj, None, s, p))
        compile_s = time.perf_counter() - start
        times = []
        for _ in range(reps):
            start = time.perf_counter()
            jax.block_until_ready(_value_and_grad(theta, *consts, Yj, None, s, p))
            times.append(time.perf_counter() - start)
    return {"N": N, "M": M, "s": float(np.median(times)), "compile_s": compile_s, "mb": peak_mb()}


def fit(N: int, M: int, max_iter: int) -> None:
    """One sparse fit of ``N`` synthetic frames: wall time and peak memory."""
    import gpdm

    _, Y = synthetic(N)
    start = time.perf_counter()
    model = gpdm.GPDM(inducing=M, max_iter=max_iter).fit(Y, progress=True)
    seconds = time.perf_counter() - start
    print(
        f"sparse fit: N = {N}, D = {D}, M = {M}: {model.n_iter_} iterations, "
        f"{model.n_eval_} evaluations in {seconds:.0f} s ({seconds / model.n_eval_:.2f} s per "
        f"evaluation), peak memory {peak_mb():.0f} MB; {model.message_}"
    )


def table(reps: int) -> None:
    configs = [(N, M) for N in FRAMES for M in INDUCING]
    configs += [(N, 0) for N in FRAMES if N <= EXACT_UP_TO]
    results = {}
    print(f"seconds per objective+gradient evaluation, D = {D}, d = {d} (peak memory of the run)")
    for N, M in sorted(configs):
        out = subprocess.run(
            [sys.executable, __file__, "--one", str(N), str(M), "--reps", str(reps)],
            capture_output=True,
            text=True,
            check=True,
        )
        r = json.loads(out.stdout.strip().splitlines()[-1])
        results[N, M] = r["s"]
        name = "exact" if M == 0 else f"M = {M}"
        print(
            f"  N = {N:>7,}  {name:<9} {r['s']:8.4f} s   (compile {r['compile_s']:.1f} s, "
            f"peak {r['mb']:.0f} MB)",
            flush=True,
        )
    print("time at 2N over time at N (the pairs measured):")
    for M in INDUCING:
        for N in FRAMES:
            if (2 * N, M) in results:
                print(f"  M = {M}: N = {N:,} -> {2 * N:,}: {results[2 * N, M] / results[N, M]:.2f}")
    for M in INDUCING:
        low, high = results[FRAMES[0], M], results[FRAMES[-1], M]
        ratio = FRAMES[-1] / FRAMES[0]
        print(
            f"  M = {M}: N x {ratio:.0f} ({FRAMES[0]:,} -> {FRAMES[-1]:,}): time x {high / low:.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--one", nargs=2, type=int, metavar=("N", "M"), help=argparse.SUPPRESS)
    parser.add_argument("--fit", nargs=2, type=int, metavar=("N", "M"), help="one sparse fit")
    parser.add_argument("--max-iter", type=int, default=1000)
    parser.add_argument("--reps", type=int, default=3)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(*args.one, args.reps)))
    elif args.fit:
        fit(*args.fit, args.max_iter)
    else:
        table(args.reps)


if __name__ == "__main__":
    main()
