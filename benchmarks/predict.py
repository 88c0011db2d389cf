"""Speed of using a learned model: mean-prediction and fair HMC samples on the walk model.

The model is the original implementation's learned first-order linear+RBF GPDM of CMU walk
07_01 (130 frames at 60 Hz, 50 channels; ``../shared/reference/wang-matlab/walk130/fit-205``),
loaded with ``GPDM.from_state`` from its saved state (no fitting here). Prints:

- µs per mean-prediction step and the time of a 1,000-step mean-prediction, after compilation
  (target: under 50 ms);
- ms per gradient of the trajectory log density (60 steps);
- seconds for 25 fair samples of 60 steps (Fig. 2d) with the default sampler settings, after
  compilation (a first identical call compiles; the timed call includes the window
  adaptation), acceptance rate, divergences, and the effective sample size per second
  (smallest and median over the 180 coordinates). Target: under 30 s.

BLAS is held to one thread (OPENBLAS_NUM_THREADS=1 unless already set): on this 2-core machine
idle BLAS threads spin and slow every evaluation several-fold.

    python benchmarks/predict.py [--samples 25] [--steps 60] [--seeds 0]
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
from gpdm.infer import trajectory_value_and_grad

FIT = Path(__file__).resolve().parents[2] / "shared/reference/wang-matlab/walk130"


def _csv(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", ndmin=2)


def walk_model() -> gpdm.GPDM:
    """fit-205 as a GPDM; the reference stores θ = [β2, β1, β3], θd = [α3, α2, α1, α4]."""
    fit = FIT / "fit-205"
    theta, thetad = _csv(fit / "theta.csv")[0], _csv(fit / "thetad.csv")[0]
    Y = _csv(FIT / "init/Y.csv") + _csv(FIT / "init/Ymean.csv")
    return gpdm.GPDM.from_state(
        Y,
        _csv(fit / "X.csv"),
        thetad[[2, 1, 0, 3]],
        theta[[1, 0, 2]],
        _csv(fit / "w.csv")[0],
        mean=_csv(fit / "Ymean.csv")[0],
        dynamics="linear+rbf",
    )


def best_of(fn, reps: int) -> float:
    """The fastest of ``reps`` wall times of ``fn()``, in seconds."""
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def gradient_ms(model: gpdm.GPDM, X: np.ndarray, x0: np.ndarray, reps: int = 200) -> float:
    p, s = model.state_.predictor, model.state_.dynamics
    with jax.enable_x64(True):
        X, history = jnp.asarray(X), jnp.asarray(x0[None])

        def once():
            jax.block_until_ready(trajectory_value_and_grad(X, p, s, history))

        once()
        return 1e3 * best_of(lambda: [once() for _ in range(reps)], 3) / reps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=25)
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--seeds", default="0", help="the timed sampler runs, one per seed")
    args = parser.parse_args()

    model = walk_model()
    x0 = model.X_[0][-1]
    print(
        f"walk model (reference fit-205): N = {model.X_[0].shape[0]}, "
        f"D = {model.mean_.size}, d = 3, first-order linear+RBF; "
        f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}"
    )

    compile_s = best_of(lambda: model.simulate(x0, 1000), 1)  # the first call compiles
    seconds = best_of(lambda: model.simulate(x0, 1000), 20)
    print(
        f"mean-prediction: {1e6 * seconds / 1000:.1f} µs per step, 1000 steps in "
        f"{1e3 * seconds:.1f} ms (after compilation; target < 50 ms); the first (compiling) "
        f"call took {compile_s:.2f} s"
    )

    X = model.simulate(x0, args.steps)
    print(
        f"trajectory log density, {args.steps} steps: {gradient_ms(model, X, x0):.3f} ms "
        "per value and gradient"
    )

    compile_s = best_of(lambda: model.sample(x0, args.steps, args.samples, seed=1), 1)
    for seed in (int(k) for k in args.seeds.split(",")):
        start = time.perf_counter()
        result = model.sample(x0, args.steps, args.samples, seed=seed)
        seconds = time.perf_counter() - start
        transitions = result.n_warmup + args.samples * result.thin
        print(
            f"HMC, seed {seed}: {args.samples} fair samples x {args.steps} steps in "
            f"{seconds:.1f} s after compilation (target < 30 s), {transitions} transitions of "
            f"{result.num_integration_steps} leapfrog steps on average ({result.n_warmup} "
            f"adaptation, thin {result.thin}); step size {result.step_size:.3g}, acceptance "
            f"{result.acceptance_rate:.2f}, {result.n_divergent} divergent; the first (compiling) "
            f"call took {compile_s:.1f} s"
        )
        ess = result.ess.ravel()
        print(
            f"effective sample size: smallest {ess.min():.1f}, median {np.median(ess):.1f} of "
            f"{args.samples}; per second: {ess.min() / seconds:.2f} (smallest), "
            f"{np.median(ess) / seconds:.2f} (median)"
        )


if __name__ == "__main__":
    main()
