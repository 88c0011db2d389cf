"""Fig. 3: mean-prediction of linear against linear+RBF dynamics; golf swings in one latent space.

(a) Data: CMU 07_01 at 60 Hz (158 frames, ``nips62``). Models: first-order GPDMs with linear
and with linear+RBF dynamics, 3-D latent space, PCA start, ``--max-iter`` L-BFGS iterations,
learned the same three ways for both kernels:

- ``fixed``: the dynamics hyperparameters held, the rest MAP in the box [1e-6, 1e6]. For
  linear+RBF TPAMI's α = (0.009, 0.2, 0.001, 1e6), i.e. the Fig. 2 model (the paper: "the
  first is that from the previous figure"); for linear the same linear scale and noise
  precision, α = (0.001, 1e6) (the linear+RBF kernel without its RBF term);
- ``MAP``: everything learned, box [1e-6, 1e6] (the paper's learning);
- ``balanced``: TPAMI's balanced GPDM (``balance="auto"``), box [1e-6, 1e4].

From the last training latent point each model mean-predicts ``--steps`` points
(``model.simulate``). With s the spread of the training latents (the RMS distance to their
mean) and P the training gait period (the lag in 30-100 frames that minimises the mean
distance between x_t and x_{t+P} along the training latents), measured: the median distance
of the first and of the last P predicted points to the nearest training latent point, over s;
the spread of the last P predicted points over s (near 0: the prediction shrank to a point,
above 1: it grew); the return error, the mean distance between the prediction at t and at
t - k over the last 150 steps, over s, at k = P and at the best lag k in 10-200; the
prediction counts as periodic when its best return error is below 0.02 and its last P points
spread over at least 0.1 s (a prediction that shrank to a point returns to itself at every
lag, but is no cycle). Each model is fitted again with ``--check-iter`` iterations and
measured the same way (numbers only), because the mean-prediction of an unconverged MAP fit
depends on where L-BFGS stopped.

(b) Data: CMU golf swings 64_01-64_04 of subject 64 at 30 Hz (``--golf-divisor 4``:
112+124+111+103 = 450 frames) as four sequences of one latent space. Encoded with ``wang50``
(``nips62`` keeps the left thumb and hand, whose rz angles wrap by 180 degrees between
frames), with ``root_rotation="rotvec"``: the root's rotation vector relative to the mean root
orientation, in degrees, instead of its Euler angles (docs/mocap.md): subject 64's root has ry
near 88 degrees, near the Euler singularity, where rx and rz jump by up to 153 degrees between
30 Hz frames. Models: 3-D
latent space, PCA start, ``--max-iter`` iterations: the GPLVM (``dynamics=None``) and GPDMs
with second-order RBF dynamics (``dynamics="rbf", order=2``), MAP and balanced. Measured per
model (and for the PCA start): for every frame of a swing, the nearest latent point of the
other swings; the median distance to it over the spread of all latents; the correlation and
mean absolute difference between the frame's phase and the neighbour's phase, where a frame's
phase is its swing's arc length in pose space up to that frame over the swing's total arc
length (a speed-independent time); the same with normalised time t / (T - 1); the same
measures for nearest neighbours in pose space itself as a reference; and the smoothness of
each swing's latent trajectory (``common.smoothness``, and the mean second difference over
the mean step), averaged over the swings.

Writes ``fig3.png`` (rows 1-2: each (a) model's training latents, blue, and its
mean-prediction, red, cut where it first goes 3 spreads from the training latents; the
distance of the prediction to the nearest training latent and to the training mean over the
steps; row 3: the swings' latents of the (b) models in the x1-x2 and x1-x3 projections, one
colour per swing, as the paper's two projections) and ``fig3.json``.

    python experiments/fig3.py [--max-iter 500] [--check-iter 1500] [--steps 500]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import time

import common
import numpy as np
from matplotlib.figure import Figure

import gpdm
import gpdm.plots
from gpdm.init import pca_latents

KERNELS = ("linear+rbf", "linear")
#: part (a), "fixed": TPAMI's α for linear+RBF; for linear its linear scale and noise precision
FIXED_ALPHA = {"linear+rbf": common.TPAMI_ALPHA, "linear": (0.001, 1e6)}
#: part (a): name: the ``common.LEARNING`` setting
SETTINGS = {"fixed": "fixed alpha", "MAP": "MAP", "balanced": "balanced"}
GOLF = ("64_01", "64_02", "64_03", "64_04")
GOLF_MODELS = {  # name: (the ``common.LEARNING`` setting, GPDM keyword arguments)
    "GPLVM": ("MAP", {"dynamics": None}),
    "GPDM MAP": ("MAP", {"dynamics": "rbf", "order": 2}),
    "GPDM balanced": ("balanced", {"dynamics": "rbf", "order": 2}),
}
PERIODIC = 0.02  # best return error (over the spread) below which a prediction is periodic
POINT = 0.1  # spread of the last cycle (over the training spread) below which it is a point
SWING_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def finite(value: float) -> float | None:
    """``value`` as a float, None if it is not finite (JSON has no inf or NaN)."""
    value = float(value)
    return value if math.isfinite(value) else None


def show(value: float | None) -> str:
    """A number for the printed summary (None, a non-finite value, as inf)."""
    return "inf" if value is None else f"{value:.3g}"


def return_errors(P: np.ndarray, lags, window: int) -> np.ndarray:
    """Mean ``‖P[t] - P[t - k]‖`` over the last ``window`` points, for each lag k."""
    with np.errstate(over="ignore", invalid="ignore"):
        return np.array(
            [
                np.mean(np.linalg.norm(P[-window:] - P[-window - k : len(P) - k], axis=1))
                for k in lags
            ]
        )


def training_period(X: np.ndarray) -> int:
    """The lag in 30-100 frames with the smallest mean ``‖x_{t+k} - x_t‖`` along ``X``."""
    lags = np.arange(30, 101)
    errors = [np.mean(np.linalg.norm(X[k:] - X[:-k], axis=1)) for k in lags]
    return int(lags[np.argmin(errors)])


def cycle_numbers(X: np.ndarray, P: np.ndarray) -> dict:
    """How a mean-prediction ``P`` relates to its training latents ``X`` (module docstring)."""
    s, period = common.spread(X), training_period(X)
    with np.errstate(over="ignore", invalid="ignore"):
        distance = common.nearest_distances(P, X) / s
        lags = np.arange(10, 201)
        errors = return_errors(P, lags, 150) / s
        best = int(np.nanargmin(errors)) if np.any(np.isfinite(errors)) else 0
        last = P[-period:]
        radius = common.spread(last) / s
    return {
        "training_period": period,
        "distance_first_cycle": finite(np.median(distance[:period])),
        "distance_last_cycle": finite(np.median(distance[-period:])),
        "spread_last_cycle": finite(radius),
        "return_error_at_training_period": finite(errors[period - lags[0]]),
        "best_period": int(lags[best]),
        "return_error_at_best_period": finite(errors[best]),
        "periodic": bool(np.isfinite(errors[best]) and errors[best] < PERIODIC and radius >= POINT),
    }


def fit(Y, setting: str, kernel: str, max_iter: int):
    """Part (a)'s model with ``kernel`` dynamics learned as ``SETTINGS[setting]``."""
    fixed = {"fix_dynamics": FIXED_ALPHA[kernel]} if setting == "fixed" else {}
    return common.fit(Y, SETTINGS[setting], max_iter, dynamics=kernel, **fixed)


def walk_models(Y, max_iter: int, check_iter: int, steps: int):
    """Part (a): every setting and kernel, ``({(setting, kernel): (X, P)}, numbers)``."""
    runs, numbers = {}, {}
    for setting in SETTINGS:
        numbers[setting] = {}
        for kernel in KERNELS:
            t = time.perf_counter()
            model = fit(Y, setting, kernel, max_iter)
            X = model.X_[0]
            with np.errstate(over="ignore", invalid="ignore"):
                P = model.simulate(X[-1], steps)
            runs[setting, kernel] = (X, P)
            entry = {
                "alpha": model.alpha_.tolist(),
                "fit_seconds": time.perf_counter() - t,
                **cycle_numbers(X, P),
            }
            if check_iter:
                check = fit(Y, setting, kernel, check_iter)
                with np.errstate(over="ignore", invalid="ignore"):
                    P_check = check.simulate(check.X_[0][-1], steps)
                entry[f"max_iter_{check_iter}"] = {
                    "alpha": check.alpha_.tolist(),
                    **cycle_numbers(check.X_[0], P_check),
                }
            numbers[setting][kernel] = entry
    return runs, numbers


def golf_data(divisor: int):
    """The golf swings at 120/``divisor`` Hz: ``wang50`` with the root as a rotation vector.

    Returns the pose matrices, the frame rate and the largest jump between frames of the
    root's Euler angles (what ``root_rotation="rotvec"`` avoids), in degrees.
    """
    motions = [
        gpdm.datasets.cmu(trial, data_dir=common.CMU, download=False).subsample(divisor)
        for trial in GOLF
    ]
    euler = gpdm.mocap.PoseEncoder(preset="wang50")
    largest_root_jump = max(
        float(np.abs(np.diff(Y[:, euler.rotation_columns_], axis=0)).max())
        for Y in euler.fit_transform(motions)
    )
    Ys = gpdm.mocap.PoseEncoder(preset="wang50", root_rotation="rotvec").fit_transform(motions)
    return Ys, motions[0].fps, largest_root_jump


def phase(Y: np.ndarray) -> np.ndarray:
    """Arc length in pose space up to each frame over the total: a speed-independent time."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Y, axis=0), axis=1))])
    return arc / arc[-1]


def alignment(Xs: list[np.ndarray], Ys: list[np.ndarray]) -> dict:
    """How well the swings' latent points ``Xs`` line up with the other swings'."""
    s = common.spread(np.concatenate(Xs))
    phases = [phase(Y) for Y in Ys]
    times = [np.linspace(0.0, 1.0, len(Y)) for Y in Ys]
    distance, own_phase, other_phase, own_time, other_time = [], [], [], [], []
    for i, X in enumerate(Xs):
        others = [j for j in range(len(Xs)) if j != i]
        pool = np.concatenate([Xs[j] for j in others])
        k = np.argmin(np.linalg.norm(X[:, None] - pool[None], axis=2), axis=1)
        distance.append(np.linalg.norm(X - pool[k], axis=1) / s)
        own_phase.append(phases[i])
        other_phase.append(np.concatenate([phases[j] for j in others])[k])
        own_time.append(times[i])
        other_time.append(np.concatenate([times[j] for j in others])[k])
    a, b, ta, tb = map(np.concatenate, (own_phase, other_phase, own_time, other_time))
    return {
        "distance_to_other_swings": float(np.median(np.concatenate(distance))),
        "distance_per_swing": [float(np.median(d)) for d in distance],
        "phase_correlation": float(np.corrcoef(a, b)[0, 1]),
        "phase_mean_abs_difference": float(np.mean(np.abs(a - b))),
        "time_correlation": float(np.corrcoef(ta, tb)[0, 1]),
        "time_mean_abs_difference": float(np.mean(np.abs(ta - tb))),
    }


def roughness(X: np.ndarray) -> float:
    """Mean second difference over the mean step (0 on a straight line at constant speed)."""
    steps = np.linalg.norm(np.diff(X, axis=0), axis=1)
    return float(np.linalg.norm(np.diff(X, 2, axis=0), axis=1).mean() / steps.mean())


def smoothness(Xs: list[np.ndarray]) -> dict:
    """``common.smoothness`` and ``roughness`` of each swing, averaged over the swings."""
    per_swing = [{**common.smoothness(X), "roughness": roughness(X)} for X in Xs]
    return {key: float(np.mean([p[key] for p in per_swing])) for key in per_swing[0]}


def golf_models(Ys: list[np.ndarray], max_iter: int):
    """Part (b): ``({name: latents}, numbers)`` for the PCA start and the three models."""
    Y_all = np.concatenate(Ys)
    X_pca = pca_latents(Y_all - Y_all.mean(0), 3)
    latents = {"PCA start": np.split(X_pca, np.cumsum([len(Y) for Y in Ys])[:-1])}
    numbers = {"pose space": alignment(Ys, Ys)}
    for name, (learning, settings) in GOLF_MODELS.items():
        t = time.perf_counter()
        model = common.fit(Ys, learning, max_iter, **settings)
        latents[name] = model.X_
        numbers[name] = {
            "fit_seconds": time.perf_counter() - t,
            "alpha": None if model.alpha_ is None else np.asarray(model.alpha_).tolist(),
            "beta": model.beta_.tolist(),
        }
    for name, Xs in latents.items():
        numbers.setdefault(name, {}).update(alignment(Xs, Ys), smoothness=smoothness(Xs))
    return latents, numbers


def shown(X: np.ndarray, P: np.ndarray, limit: float = 3.0) -> tuple[np.ndarray, str]:
    """The prediction up to where it first leaves ``limit`` spreads from the training latents."""
    with np.errstate(over="ignore", invalid="ignore"):
        far = ~(common.nearest_distances(P, X) / common.spread(X) <= limit)
    if not far.any():
        return P, f"{len(P)} steps"
    n = max(int(np.argmax(far)), 2)
    return P[:n], f"first {n} of {len(P)} steps, then leaves"


def draw_walk(fig, runs, numbers, steps: int) -> None:
    panels = [
        (1, "fixed", "linear+rbf"),
        (2, "fixed", "linear"),
        (3, "MAP", "linear+rbf"),
        (4, "MAP", "linear"),
        (5, "balanced", "linear+rbf"),
        (6, "balanced", "linear"),
    ]
    names = {"linear+rbf": "linear+RBF", "linear": "linear"}
    for position, setting, kernel in panels:
        X, P = runs[setting, kernel]
        P_shown, what = shown(X, P)
        ax = fig.add_subplot(3, 4, position, projection="3d")
        gpdm.plots.latent_trajectories(X, [P_shown], ax=ax)
        ax.scatter(*X[-1], color="black", s=25, zorder=5)
        n = numbers[setting][kernel]
        distance = n["distance_last_cycle"]
        ax.set_title(
            f"(a) {names[kernel]}, {setting} α: {what}\nlast cycle: distance "
            f"{'inf' if distance is None else f'{distance:.2f}'}, "
            f"{'periodic' if n['periodic'] else 'not periodic'}",
            fontsize="medium",
        )
    styles = {"fixed": "-", "MAP": "--", "balanced": ":"}
    colours = {"linear+rbf": "tab:red", "linear": "tab:purple"}
    ax_d, ax_r = fig.add_subplot(3, 4, 7), fig.add_subplot(3, 4, 8)
    for (setting, kernel), (X, P) in runs.items():
        s = common.spread(X)
        with np.errstate(over="ignore", invalid="ignore"):
            distance = common.nearest_distances(P, X) / s
            radius = np.linalg.norm(P - X.mean(0), axis=1) / s
        label = f"{names[kernel]}, {setting}"
        style = dict(color=colours[kernel], ls=styles[setting], lw=1.2, label=label)
        ax_d.plot(np.arange(1, steps + 1), np.clip(distance, 1e-3, 1e3), **style)
        ax_r.plot(np.arange(1, steps + 1), np.clip(radius, 1e-3, 1e3), **style)
    ax_d.set_yscale("log")
    ax_d.set_ylim(1e-3, 1e3)
    ax_d.set_title("(a) distance to the nearest training latent / spread", fontsize="medium")
    ax_r.set_yscale("log")
    ax_r.set_ylim(1e-2, 1e3)
    ax_r.axhline(1.0, color="0.5", lw=0.8)
    ax_r.set_title("(a) distance to the training mean / spread", fontsize="medium")
    for ax in (ax_d, ax_r):
        ax.set_xlabel("prediction step (60 Hz)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small")


def draw_golf(fig, latents, numbers) -> None:
    panels = [
        (11, "GPDM MAP", (0, 1)),
        (12, "GPDM MAP", (0, 2)),
        (13, "GPDM balanced", (0, 1)),
        (14, "GPDM balanced", (0, 2)),
        (15, "GPLVM", (0, 1)),
    ]
    for position, name, (i, j) in panels:
        ax = fig.add_subplot(3, 5, position)
        for k, X in enumerate(latents[name]):
            colour = SWING_COLOURS[k]
            ax.plot(X[:, i], X[:, j], color=colour, lw=1.0, marker=".", ms=3, label=GOLF[k])
            ax.plot(*X[0, [i, j]], "o", color=colour, ms=6)
        n = numbers[name]
        label = "GPLVM" if name == "GPLVM" else f"{name}, RBF order 2"
        ax.set_title(
            f"(b) {label}\nto other swings {n['distance_to_other_swings']:.2f}, "
            f"phase r {n['phase_correlation']:.3f}",
            fontsize="medium",
        )
        ax.set_xlabel(f"$x_{i + 1}$")
        ax.set_ylabel(f"$x_{j + 1}$")
        ax.legend(fontsize="x-small", title="dot: first frame", title_fontsize="x-small")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-iter", type=int, default=500)
    parser.add_argument("--check-iter", type=int, default=1500, help="0: no second fit")
    parser.add_argument("--steps", type=int, default=500, help="mean-prediction steps")
    parser.add_argument("--golf-divisor", type=int, default=4, help="120 Hz / this")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()

    _, _, Y = common.load_trial("07_01")
    runs, walk = walk_models(Y, args.max_iter, args.check_iter, args.steps)
    Ys, fps, root_jump = golf_data(args.golf_divisor)
    latents, golf = golf_models(Ys, args.max_iter)

    fig = Figure(figsize=(22, 16))
    draw_walk(fig, runs, walk, args.steps)
    draw_golf(fig, latents, golf)
    fig.subplots_adjust(hspace=0.35, wspace=0.3)
    common.save_figure(fig, "fig3")

    numbers = {
        "walk": {
            "trial": "07_01",
            "frames": len(Y),
            "max_iter": args.max_iter,
            "check_iter": args.check_iter,
            "steps": args.steps,
            "periodic_below": PERIODIC,
            "point_below": POINT,
            "fixed_alpha": FIXED_ALPHA,
            "models": walk,
        },
        "golf": {
            "trials": list(GOLF),
            "fps": fps,
            "frames": [len(Y) for Y in Ys],
            "channels": Ys[0].shape[1],
            "largest_root_euler_jump_degrees": root_jump,
            "max_iter": args.max_iter,
            "models": golf,
        },
    }
    numbers["seconds"] = time.perf_counter() - t0
    common.save_numbers("fig3", numbers)

    print(f"(a) 07_01, mean-prediction of {args.steps} steps from the last training point")
    for setting, by_kernel in walk.items():
        for kernel, n in by_kernel.items():
            rows = [(args.max_iter, n)]
            if args.check_iter:
                rows.append((args.check_iter, n[f"max_iter_{args.check_iter}"]))
            for iters, m in rows:
                print(
                    f"  {setting:8} {kernel:10} iter {iters:4}  distance to data first/last "
                    f"cycle {show(m['distance_first_cycle'])} / {show(m['distance_last_cycle'])}"
                    f"  spread of last cycle {show(m['spread_last_cycle'])}  return error "
                    f"k={m['training_period']} {show(m['return_error_at_training_period'])}, "
                    f"best k={m['best_period']} {show(m['return_error_at_best_period'])}"
                    f"  periodic {m['periodic']}"
                )
    print(
        f"(b) golf {', '.join(GOLF)} at {fps:g} Hz, frames {[len(Y) for Y in Ys]}, "
        f"{Ys[0].shape[1]} channels (largest root Euler-angle jump {root_jump:.0f} degrees)"
    )
    for name, n in golf.items():
        sm = n.get("smoothness", {})
        print(
            f"  {name:14} to other swings {n['distance_to_other_swings']:.3f}  phase r "
            f"{n['phase_correlation']:.3f} |Δ| {n['phase_mean_abs_difference']:.3f}  time r "
            f"{n['time_correlation']:.3f} |Δ| {n['time_mean_abs_difference']:.3f}"
            + (
                f"  step/spread {sm['step_over_spread']:.3f} roughness {sm['roughness']:.2f}"
                if sm
                else ""
            )
        )
    print(f"{numbers['seconds']:.0f} s")


if __name__ == "__main__":
    main()
