"""Timing of TPAMI's two-stage MAP, first stage (Monte Carlo EM for Θ) on three CMU walkers.

The training set of TPAMI's Table 1 less 10_04 (not in the shared data): CMU 35_02 frames
55-338, 12_01 frames 22-328 and 16_15 frames 62-342 (1-based, inclusive), each subsampled ×4
(219 frames), ``wang50`` encoding, three sequences in one 3-D latent space, first-order
linear+RBF dynamics, whitened PCA start, hyperparameters from the reference defaults with β1
held at 1 and w = 1. `gpdm.two_stage.estimate_hyperparameters` runs with TPAMI's settings
(R = 50 samples, 10 outer iterations, M-step searches of at most J·K = 100 iterations, 10
burn-in trajectories of 100 leapfrog steps) unless told otherwise. TPAMI needed about 9 hours
for its 289 frames.

``--stand-in`` adds a fourth walker in place of TPAMI's 10_04: CMU 07_01 frames 1-280 ×4
(70 frames), so that the set has TPAMI's 289 frames; for timing only. ``--whole`` times the
whole learning a user runs instead, ``GPDM(learning="two_stage").fit`` on the walkers (both
stages, the data standardised, the constructor's defaults), and prints its time and Table 1's
properties.

Prints the time of every outer iteration (E- and M-step), the acceptance rates and step
sizes, the final Θ and Table 1's kernel properties beside TPAMI's two-stage column:
SNR(β) = √(β1 β3), CLS(β) = β2^(-1/2), SNR(α) = √((α1 + α3) α4), CLS(α) = α2^(-1/2). The
load average of the machine is printed before and after (timings on a shared machine).
BLAS runs on one thread.

    python benchmarks/two_stage.py [--n-outer 10] [--n-samples 50] [--seed 0] [--stand-in]
                                   [--whole]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import time
from pathlib import Path

import numpy as np

import gpdm
from gpdm.init import pca_latents
from gpdm.kernels import DEFAULT_BETA, DynamicsKernel
from gpdm.objective import Structure
from gpdm.two_stage import estimate_hyperparameters

CMU = Path(
    os.environ.get("GPDM_CMU_DIR", Path(__file__).resolve().parents[2] / "shared/data/cmu-mocap")
)

#: (subject, trial, first frame, last frame), 1-based and inclusive, as TPAMI Table 1
TRIALS = (("35", "35_02", 55, 338), ("12", "12_01", 22, 328), ("16", "16_15", 62, 342))

#: the fourth walker standing in for TPAMI's 10_04 with ``--stand-in`` (219 + 70 = 289 frames)
STAND_IN = ("07", "07_01", 1, 280)

#: TPAMI Table 1, two-stage MAP column (four walkers)
TPAMI_TWO_STAGE = {"SNR(α)": 18.0, "CLS(α)": 0.75, "SNR(β)": 45.0, "CLS(β)": 1.34}


def load_walkers(stand_in: bool = False) -> list[np.ndarray]:
    """The training walks (three, or four with `STAND_IN`), ``wang50``-encoded, one
    ``(T_i, 50)`` array each."""
    motions = []
    for subject, trial, first, last in TRIALS + ((STAND_IN,) if stand_in else ()):
        motion = gpdm.mocap.load_amc(
            CMU / subject / f"{subject}.asf", CMU / subject / f"{trial}.amc"
        )
        motions.append(motion[first - 1 : last].subsample(4))
    return gpdm.mocap.PoseEncoder(preset="wang50").fit_transform(motions)


def kernel_properties(alpha, beta) -> dict[str, float]:
    """Table 1's SNR and characteristic length scale of the map and dynamics kernels."""
    return {
        "SNR(α)": math.sqrt((alpha[0] + alpha[2]) * alpha[3]),
        "CLS(α)": alpha[1] ** -0.5,
        "SNR(β)": math.sqrt(beta[0] * beta[2]),
        "CLS(β)": beta[1] ** -0.5,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-outer", type=int, default=10)
    parser.add_argument("--n-samples", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stand-in", action="store_true", help="a fourth walker (289 frames)")
    parser.add_argument("--whole", action="store_true", help="time GPDM(learning='two_stage')")
    args = parser.parse_args()

    Ys = load_walkers(args.stand_in)
    if args.whole:
        print(f"walkers: {tuple(len(y) for y in Ys)} frames; GPDM(learning='two_stage').fit")
        print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
        start = time.perf_counter()
        model = gpdm.GPDM(
            latent_dim=3,
            dynamics="linear+rbf",
            learning="two_stage",
            two_stage_samples=args.n_samples,
            two_stage_iterations=args.n_outer,
            seed=args.seed,
        ).fit(Ys)
        total = time.perf_counter() - start
        print("load average after: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
        print(
            f"both stages in {total:.1f} s (compilation included); the second stage: "
            f"{model.n_iter_} iterations, {model.message_}"
        )
        for name, value in kernel_properties(model.alpha_, model.beta_).items():
            print(f"{name:8} {value:8.2f} {TPAMI_TWO_STAGE[name]:8.2f}")
        return

    Y = np.concatenate(Ys)
    Y = Y - Y.mean(axis=0)
    kernel = DynamicsKernel("linear+rbf")
    s = Structure(lengths=tuple(len(y) for y in Ys), kernel=kernel)
    X0 = pca_latents(Y, 3)
    print(f"three walkers: {s.lengths} frames, D = {Y.shape[1]}; HMC over {X0.size} dimensions")
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    print(
        f"{'iter':>4} {'E s':>7} {'M s':>6} {'accept':>6} {'step':>8} {'tuning blocks':>14} "
        f"{'F before':>11} {'F after':>11} {'change':>8}"
    )

    def report(i, result):
        h = result.history[-1]
        tuning = "/".join(f"{rate:.2f}" for rate in h["tune_rates"])
        print(
            f"{i:4d} {h['seconds_e_step']:7.1f} {h['seconds_m_step']:6.1f} "
            f"{h['acceptance']:6.3f} {h['step_size']:8.5f} {tuning:>14} "
            f"{h['objective_before']:11.2f} {h['objective']:11.2f} {h['max_change']:8.4f}",
            flush=True,
        )

    start = time.perf_counter()
    result = estimate_hyperparameters(
        Y,
        X0,
        kernel.default_alpha(),
        DEFAULT_BETA,
        np.ones(Y.shape[1]),
        s,
        free_alpha=True,
        free_beta=(False, True, True),
        n_samples=args.n_samples,
        n_outer=args.n_outer,
        seed=args.seed,
        callback=report,
    )
    total = time.perf_counter() - start
    print("load average after: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    print(
        f"{result.message}; {result.n_outer} outer iterations in {total:.1f} s "
        f"({total / max(result.n_outer, 1):.1f} s each, first one with compilation)"
    )
    e_total = sum(h["seconds_e_step"] for h in result.history)
    m_total = sum(h["seconds_m_step"] for h in result.history)
    print(f"E-steps {e_total:.1f} s, M-steps {m_total:.1f} s in all")
    rates = [h["acceptance"] for h in result.history]
    print(f"acceptance: mean {np.mean(rates):.3f}, range {min(rates):.3f}-{max(rates):.3f}")
    print("α =", np.array2string(result.alpha, precision=4))
    print("β =", np.array2string(result.beta, precision=4))
    print("w =", np.array2string(result.w, precision=3))
    ours = kernel_properties(result.alpha, result.beta)
    print(f"{'':8} {'ours':>8} {'TPAMI':>8}")
    for name, value in ours.items():
        print(f"{name:8} {value:8.2f} {TPAMI_TWO_STAGE[name]:8.2f}")


if __name__ == "__main__":
    main()
