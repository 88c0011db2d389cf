"""Speed of MAP learning on the reference walk, and of one evaluation at larger N.

Fits ``../shared/reference/wang-matlab/walk130/init/Y.csv`` (CMU 07_01, 130 frames, 50
channels) with the first-order linear+RBF GPDM from the reference's initialisation and
settings (X_init.csv, β = (1, 1, e), α = (0.1, 1, 0.9, e), w = 1, κ² = 1e6, β1 fixed), and
prints: the wall time (compilation included) to reach the original implementation's final
objective −3617.39, ms per objective+gradient evaluation, evaluations, total wall seconds and the
final objective; then ms per evaluation at N = 500 and N = 2000 (synthetic, D = 62, d = 3).

BLAS is held to one thread (OPENBLAS_NUM_THREADS=1 unless already set): on this 2-core machine
idle BLAS threads spin and slow every evaluation several-fold.

    python benchmarks/fit_walk.py [--max-iter 1000] [--w-update closed_form] [--no-scaling]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import gpdm
from gpdm.fit import Packing, _value_and_grad
from gpdm.kernels import DynamicsKernel
from gpdm.objective import Structure

REFERENCE = Path(__file__).resolve().parents[2] / "shared/reference/wang-matlab/walk130/init"
TARGET = -3617.3879978901168  # the original's objective after 1000 SCG iterations


def fit_reference(max_iter: int, w_update: str) -> None:
    Y = np.loadtxt(REFERENCE / "Y.csv", delimiter=",")
    X0 = np.loadtxt(REFERENCE / "X_init.csv", delimiter=",")
    reached = {}
    start = time.perf_counter()

    def watch(iteration, value):
        if value <= TARGET and not reached:
            reached.update(iteration=iteration, seconds=time.perf_counter() - start)

    model = gpdm.GPDM(
        latent_dim=3, learning="map", dynamics="linear+rbf", w_update=w_update, max_iter=max_iter
    ).fit(Y, X_init=[X0], callback=watch)
    total = time.perf_counter() - start
    # time per evaluation, measured after compilation at the learned state
    s = Structure((Y.shape[0],), DynamicsKernel("linear+rbf"))
    ms = _eval_ms(Y, np.concatenate(model.X_), s, reps=200)
    print(
        f"reference walk: N = {Y.shape[0]}, D = {Y.shape[1]}, d = 3, first-order linear+RBF, "
        f"w_update={w_update!r}"
    )
    if reached:
        print(
            f"  reached L <= {TARGET:.2f} after {reached['iteration']} iterations, "
            f"{reached['seconds']:.2f} s wall including compilation"
        )
    else:
        print(f"  did not reach L <= {TARGET:.2f} within {max_iter} iterations")
    print(f"  {ms:.2f} ms per objective+gradient evaluation")
    print(
        f"  full fit: {model.n_iter_} iterations, {model.n_eval_} evaluations, "
        f"{total:.2f} s wall including compilation; final L = {model.value_:.4f} "
        f"({model.message_})"
    )


def _eval_ms(Y, X, s, reps):
    N, D = Y.shape
    p = Packing(N, 3, D, 4, True, (False, True, True), True)
    alpha, beta = np.array([0.1, 1.0, 0.9, np.e]), np.array([1.0, 1.0, np.e])
    with jax.enable_x64(True):
        args = [jnp.asarray(a) for a in (alpha, beta, np.ones(D))]
        theta = jnp.asarray(p.pack(X, alpha, beta, np.ones(D)))
        Yj = jnp.asarray(Y)
        jax.block_until_ready(_value_and_grad(theta, *args, Yj, s, p))
        times = []
        for _ in range(reps):
            t = time.perf_counter()
            (_value, _), grad = _value_and_grad(theta, *args, Yj, s, p)
            np.asarray(grad)
            times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def scaling() -> None:
    rng = np.random.default_rng(0)
    for N, reps in ((500, 20), (2000, 5)):
        t = np.linspace(0, 12 * np.pi, N)
        X = np.stack([np.cos(t), np.sin(t), 0.1 * t], axis=1) + 0.05 * rng.standard_normal((N, 3))
        Y = np.tanh(X @ rng.standard_normal((3, 62))) + 0.1 * rng.standard_normal((N, 62))
        s = Structure((N,), DynamicsKernel("linear+rbf"))
        print(
            f"N = {N}, D = 62, d = 3: {_eval_ms(Y - Y.mean(0), X, s, reps):.1f} ms per evaluation"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-iter", type=int, default=1000)
    parser.add_argument("--w-update", choices=["gradient", "closed_form"], default="gradient")
    parser.add_argument("--no-scaling", action="store_true", help="skip N = 500, 2000")
    args = parser.parse_args()
    fit_reference(args.max_iter, args.w_update)
    if not args.no_scaling:
        scaling()


if __name__ == "__main__":
    main()
