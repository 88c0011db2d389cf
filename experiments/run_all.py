"""Run every experiment and regenerate ``docs/results.md`` from their numbers.

    python experiments/run_all.py [--no-run]   # --no-run: only rewrite results.md

Each experiment writes ``docs/results/<name>.json`` (and its figures). The page is built from
those files and from ``PAPER``, the published numbers it quotes: every number on it, and every
comparison its prose states, is computed from the last run.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import common
import fig3
import forecast

from gpdm.atomic import atomic_write

#: The published numbers the page quotes, with their source. Everything else on the page is
#: read from ``docs/results/*.json``.
PAPER = {
    # Wang, Fleet & Hertzmann, "Gaussian Process Dynamical Models", NIPS 2005, §3.3: the table
    # of RMS pose errors of the forecasts (first-order dynamics, RBF map)
    "forecast": {
        "mean-prediction": {"linear": 59.69, "rbf": 48.72, "linear+rbf": 36.74},
        "optimisation": {"linear": 58.32, "rbf": 45.89, "linear+rbf": 31.97},
    },
    # NIPS 2005 §3.3: "mean-prediction was used to predict the pose 8 frames ahead"
    "frames_ahead": 8,
    # NIPS 2005 Figs. 2-4 and §3.4: 3-D latent spaces
    "latent_dim": 3,
    # Wang, Fleet & Hertzmann, TPAMI 30(2) 2008, Table 1 (four-walker models; our notation,
    # ../shared/paper/tpami-notes.md), by learning
    "tpami_table1": {
        "map": {"snr_alpha": 6.47, "cls_alpha": 0.32, "snr_beta": 34.0, "cls_beta": 0.54},
        "balanced": {"snr_alpha": 940, "cls_alpha": 1.44, "snr_beta": 5.23, "cls_beta": 0.77},
        "fixed": {"snr_alpha": 100, "cls_alpha": 2.24, "snr_beta": 9.32, "cls_beta": 1.43},
        "two_stage": {"snr_alpha": 18.0, "cls_alpha": 0.75, "snr_beta": 45.0, "cls_beta": 1.34},
    },
    # TPAMI Table 2: fill errors of the four-walker models, by test trial
    "tpami_table2": {
        "map": {
            "35_03": 58.06,
            "12_02": 48.51,
            "16_21": 72.28,
            "12_03": 57.46,
            "07_01": 84.16,
            "07_02": 85.58,
            "08_01": 87.77,
            "08_02": 97.15,
            "average": 73.87,
        },
        "balanced": {
            "35_03": 12.15,
            "12_02": 37.06,
            "16_21": 32.87,
            "12_03": 40.40,
            "07_01": 65.38,
            "07_02": 64.47,
            "08_01": 70.05,
            "08_02": 72.11,
            "average": 49.31,
        },
        "fixed": {
            "35_03": 16.32,
            "12_02": 30.95,
            "16_21": 73.46,
            "12_03": 26.00,
            "07_01": 42.41,
            "07_02": 56.70,
            "08_01": 114.86,
            "08_02": 102.12,
            "average": 57.85,
        },
        "two_stage": {
            "35_03": 20.74,
            "12_02": 26.60,
            "16_21": 53.13,
            "12_03": 23.16,
            "07_01": 68.69,
            "07_02": 64.43,
            "08_01": 72.61,
            "08_02": 90.80,
            "average": 52.52,
        },
        "KNN-15": {
            "35_03": 17.88,
            "12_02": 33.99,
            "16_21": 47.26,
            "12_03": 30.89,
            "07_01": 75.28,
            "07_02": 65.93,
            "08_01": 90.57,
            "08_02": 83.14,
            "average": 55.62,
        },
        "spline": {
            "35_03": 62.98,
            "12_02": 67.35,
            "16_21": 100.10,
            "12_03": 64.27,
            "07_01": 90.83,
            "07_02": 93.45,
            "08_01": 139.75,
            "08_02": 128.01,
            "average": 93.34,
        },
    },
    # TPAMI's training walkers; 10_04 has no public copy
    "tpami_train": ("35_02", "10_04", "12_01", "16_15"),
}

HERE = Path(__file__).resolve().parent
#: (script and options, the JSON file it writes)
EXPERIMENTS = (
    ("fig2_walk.py", "fig2_walk"),
    ("fig3.py", "fig3"),
    ("forecast.py", "forecast"),
    ("forecast.py --likelihood joint", "forecast_joint"),
    ("forecast_default.py", "forecast_default"),
    ("missing.py", "missing"),
    ("tpami.py", "tpami"),
)
#: the two predictions of the forecasting experiment, in the order of its error tuples
PREDICTIONS = ("mean-prediction", "optimisation")
#: Fig. 2's HMC runs: (key in fig2_walk.json, how its dynamics α was set)
HMC = (("hmc", "fixed"), ("hmc MAP", "MAP"), ("hmc balanced", "balanced"))


def load(name: str) -> dict:
    """The numbers ``docs/results/<name>.json`` holds."""
    return json.loads((common.OUT / f"{name}.json").read_text())


def load_all() -> dict[str, dict]:
    """Every experiment's numbers found in ``docs/results``: ``{JSON name: numbers}``."""
    return {name: load(name) for _, name in EXPERIMENTS if (common.OUT / f"{name}.json").exists()}


def yes(condition: bool) -> str:
    """A table's verdict: yes, or a bold no."""
    return "yes" if condition else "**no**"


def listing(items) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def which(chosen, among, noun: str) -> str:
    """The ``chosen`` ones of ``among`` in words: "every ``noun``", "no ``noun``" or a list."""
    chosen = list(chosen)
    if not chosen:
        return f"no {noun}"
    return f"every {noun}" if len(chosen) == len(among) else listing(chosen)


def than(a: float, b: float) -> str:
    """How ``a`` compares with ``b``: "more than", "as much as" or "less than"."""
    return "more than" if a > b else "less than" if a < b else "as much as"


def power(x: float) -> str:
    """``x`` as ``1e4`` where it is a power of ten, else as ``:g``."""
    exponent = round(math.log10(x)) if x > 0 else 0
    return f"1e{exponent}" if float(f"1e{exponent}") == x else f"{x:g}"


def box(bounds) -> str:
    """A box of hyperparameters, ``[1e-6, 1e6]``."""
    return f"[{power(bounds[0])}, {power(bounds[1])}]"


def inf(value: float | None) -> float:
    """A distance of ``fig3.json``, where None stands for a non-finite one."""
    return math.inf if value is None else value


def tpami_fits(t: dict) -> tuple[list[str], list[str]]:
    """The TPAMI experiment's learnings that did not converge, and those whose noise
    precision (the last α or β) ended at the box."""
    learnings = t["learnings"]
    stopped = [name for name, n in learnings.items() if not n["converged"]]
    at_box = [name for name, n in learnings.items() if {"alpha4", "beta3"} & set(n["at_box"])]
    return stopped, at_box


def intro(numbers: dict[str, dict]) -> list[str]:
    """The title and what holds for every experiment."""
    t = numbers["tpami"]
    learnings = list(t["learnings"])
    stopped, at_box = tpami_fits(t)
    longest = max(n["seconds"] for n in numbers.values())
    return [
        "# Reproducing the paper",
        "",
        "Generated by `python experiments/run_all.py` from the numbers the experiments wrote into "
        "`docs/results/*.json` (one run each, on the CPU machine this project is built on; the "
        f"longest took {longest:.0f} s). Data: CMU motion capture, encoded `nips62` (angles in "
        f"degrees) unless said otherwise; {PAPER['latent_dim']}-D latent spaces, as in the paper. "
        f"In the TPAMI experiment {which(stopped, learnings, 'learning')} stopped at an "
        "iteration limit (`max_iter`, or two_stage's outer EM iterations) before converging and "
        f"a noise precision ended at the box for "
        f"{which(at_box, learnings, 'learning')} (docs/model.md): where a fit stops at either, "
        "its results depend on both, so they are given for the settings named.",
        "",
    ]


def fig2_section(w: dict) -> list[str]:
    lines = [
        f"## Fig. 2: the walk's latent space (`experiments/fig2_walk.py`, {w['seconds']:.0f} s)",
        "",
        "![Fig. 2](results/fig2_walk.png)",
        "",
        f"CMU 07_01, {w['max_iter']} L-BFGS iterations. Smoothness of the learned latent "
        "trajectory (the spread is the RMS distance of the points to their mean; a large jump "
        "is a step over three times the median step):",
        "",
        "| latent trajectory | mean step / spread | large jumps | longest / median step |",
        "|---|---|---|---|",
    ]
    rows = (
        ("gplvm", "GPLVM (no dynamics)"),
        ("gpdm", "GPDM, lin+RBF, TPAMI's fixed α"),
        ("gpdm MAP", "GPDM, lin+RBF, MAP α"),
        ("gpdm balanced", "GPDM, lin+RBF, balanced"),
    )
    for name, label in rows:
        s = w[name]
        lines.append(
            f"| {label} | {s['step_over_spread']:.3f} | {s['large_jumps']} | "
            f"{s['max_over_median']:.1f} |"
        )
    lines += [
        "",
        "HMC samples from the last training point (`model.sample`; fair only as far as the "
        'chains mixed: see the smallest ESS and the divergences); "to data" is the median '
        "distance of the points to the nearest training latent point, over the spread:",
        "",
        "| dynamics α | seconds | acceptance | divergent | smallest ESS | samples to data "
        "| mean-prediction to data | samples' mean to mean-prediction |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, label in HMC:
        h = w[name]
        lines.append(
            f"| {label} | {h['seconds']:.0f} | {h['acceptance']:.2f} | {h['n_divergent']} | "
            f"{h['min_ess']:.1f} | {h['samples_to_data_over_spread']:.2f} | "
            f"{h['mean_prediction_to_data_over_spread']:.2f} | "
            f"{h['mean_sample_vs_mean_prediction']:.3f} |"
        )
    far = w["far"]
    lines += [
        "",
        "![HMC with learned α](results/fig2_learned_alpha.png)",
        "",
        f"Fig. 2(e): a mean-prediction started {far['start_distance_over_spread']:g} spreads "
        "from the latent mean has a median distance of its points to the training latents "
        f"of {far['median_distance_to_data_simulated']:.2f}; optimised "
        f"(`optimize_trajectory`), {far['median_distance_to_data_optimised']:.2f}, its log "
        "density going from "
        f"{far['log_density_simulated']:.1f} to {far['log_density_optimised']:.1f}.",
        "",
    ]
    return lines


def fig2_prose(w: dict) -> list[str]:
    """Fig. 2 against the paper: smoothness, and whether the HMC samples stay on the data."""
    gplvm, gpdm = w["gplvm"]["large_jumps"], w["gpdm"]["large_jumps"]
    stray = {label: w[name]["samples_to_data_over_spread"] for name, label in HMC}
    near = [f"{label} α ({d:.2f})" for label, d in stray.items() if d < 1]
    away = [f"{label} α ({d:.2f})" for label, d in stray.items() if d >= 1]
    sides = [
        f"{side} one for {listing(labels)}"
        for side, labels in (("below", near), ("above", away))
        if labels
    ]
    text = (
        "**Where we differ.** The latent trajectory of the GPDM with TPAMI's fixed α has "
        f"{gpdm} large jumps and the GPLVM's {gplvm}: "
        + (
            "as in the paper, the GPDM's is the smoother"
            if gpdm < gplvm
            else "unlike the paper, the GPDM's is not the smoother"
        )
        + ". The paper's learned-α model gives samples that stay on the cycle; the median "
        f"distance of ours to the data, in spreads, is {' and '.join(sides)}"
    )
    if away:
        text += (
            "; we think that away from the data the linear term of the kernel takes over (the "
            f"fits ran {w['max_iter']} iterations)"
        )
    return [text + ".", ""]


def check_run(v: dict) -> dict:
    """A Fig. 3(a) model's numbers when learned with ``check_iter`` iterations."""
    return next(run for key, run in v.items() if key.startswith("max_iter_"))


def fig3_section(g: dict) -> list[str]:
    walk, golf = g["walk"], g["golf"]
    lines = [
        f"## Fig. 3: linear against linear+RBF dynamics; golf swings (`experiments/fig3.py`, "
        f"{g['seconds']:.0f} s)",
        "",
        "![Fig. 3](results/fig3.png)",
        "",
        f"(a) CMU {walk['trial']}, {walk['steps']} mean-prediction steps from the last training "
        'point. Distances are over the spread of the training latents; "periodic" means the '
        "prediction returns to itself within "
        f"{walk['periodic_below']:g} spreads at its best lag without shrinking to a point "
        f"(its last cycle spans at least {walk['point_below']:g} spreads; the training period is "
        f"{walk['models']['fixed']['linear+rbf']['training_period']} frames). Each model was "
        f"also learned with {walk['check_iter']} instead of {walk['max_iter']} iterations (in "
        "brackets), to show how much its prediction depends on where L-BFGS stops.",
        "",
        "| learning | kernel | distance to data, last cycle | spread of last cycle "
        "| best period | periodic |",
        "|---|---|---|---|---|---|",
    ]
    for setting, kernels in walk["models"].items():
        for kernel, v in kernels.items():
            c = check_run(v)
            lines.append(
                f"| {setting} | {kernel} | {fig3.show(v['distance_last_cycle'])} "
                f"({fig3.show(c['distance_last_cycle'])}) | {fig3.show(v['spread_last_cycle'])} "
                f"({fig3.show(c['spread_last_cycle'])}) | {v['best_period']} "
                f"({c['best_period']}) | {yes(v['periodic'])} ({yes(c['periodic'])}) |"
            )
    lines += [
        "",
        f"(b) Golf swings {', '.join(golf['trials'])} at {golf['fps']:g} Hz "
        f"({'+'.join(map(str, golf['frames']))} frames, {golf['channels']} channels) as "
        "sequences of one latent space. For every frame, the nearest latent point of the "
        "other swings: its median distance (over the spread) and the correlation of the two "
        "frames' phases (arc length in pose space so far over the swing's total); "
        '"pose space" is the same measured on the poses themselves. Roughness is the mean '
        "second difference over the mean step.",
        "",
        "| latents | distance to other swings | phase correlation | large jumps per swing "
        "| roughness |",
        "|---|---|---|---|---|",
    ]
    for name, v in golf["models"].items():
        s = v.get("smoothness")
        rough = f"{s['large_jumps']:.1f} | {s['roughness']:.2f}" if s else "- | -"
        lines.append(
            f"| {name} | {v['distance_to_other_swings']:.3f} | {v['phase_correlation']:.3f} | "
            f"{rough} |"
        )
    lines.append("")
    return lines


def closes(v: dict) -> bool:
    """Whether a Fig. 3(a) mean-prediction ends on a closed cycle within a spread of the data."""
    return v["periodic"] and inf(v["distance_last_cycle"]) < 1


def course(v: dict) -> str:
    """What a Fig. 3(a) mean-prediction does, in words, from its numbers ("near": within a
    spread of the training latents)."""
    first, last = inf(v["distance_first_cycle"]), inf(v["distance_last_cycle"])
    if last < 1:
        return (
            "ends on a closed cycle near the data"
            if v["periodic"]
            else "stays near the data without closing a cycle"
        )
    return "drifts away from the data" if last > first else "ends away from the data"


def fig3_prose(g: dict) -> list[str]:
    """Fig. 3 against the paper: which kernels close a cycle; what aligns the golf swings."""
    walk, golf = g["walk"], g["golf"]["models"]
    runs = {  # iterations: {setting: {kernel: numbers}}
        walk["max_iter"]: walk["models"],
        walk["check_iter"]: {
            setting: {kernel: check_run(v) for kernel, v in kernels.items()}
            for setting, kernels in walk["models"].items()
        },
    }
    fixed = {iters: r["fixed"] for iters, r in runs.items()}
    contrast = [
        str(iters)
        for iters, r in fixed.items()
        if closes(r["linear+rbf"]) and not closes(r["linear"])
    ]
    learned = [
        (f"{setting} {kernel} ({iters} iterations)", closes(v))
        for iters, r in runs.items()
        for setting, kernels in r.items()
        if setting != "fixed"
        for kernel, v in kernels.items()
    ]
    cycles = [name for name, closed in learned if closed]
    models = [name for name, v in golf.items() if "fit_seconds" in v]
    phase = {name: v["phase_correlation"] for name, v in golf.items()}
    best = max(models, key=phase.get)
    rough = {name: golf[name]["smoothness"]["roughness"] for name in (*models, "PCA start")}
    smoother = [f"{n} ({rough[n]:.2f})" for n in models if rough[n] < rough["PCA start"]]
    rougher = [f"{n} ({rough[n]:.2f})" for n in models if rough[n] >= rough["PCA start"]]
    if min(phase["pose space"], phase["PCA start"]) >= phase[best]:
        alignment = (
            f"that alignment is already in pose space ({phase['pose space']:.3f}) and in the PCA "
            f"start ({phase['PCA start']:.3f}), at or above every learned model's"
        )
    else:
        alignment = f"the {best} latents align them best ({phase[best]:.3f})"
    jump = g["golf"]["largest_root_euler_jump_degrees"]
    return [
        "**Where we differ.** With TPAMI's fixed α (the Fig. 2 model, and for the linear model "
        "the same linear scale and noise), "
        + "; ".join(
            f"with {iters} iterations linear+RBF {course(r['linear+rbf'])} and linear "
            f"{course(r['linear'])}"
            for iters, r in fixed.items()
        )
        + " (near: within one spread). The paper's contrast, linear+RBF on a closed cycle near "
        "the data and linear not, "
        + (f"holds with {listing(contrast)} iterations" if contrast else "holds with neither")
        + ". With learned α a closed cycle near the data comes from "
        f"{which(cycles, learned, 'learned fit')}.",
        "",
        f"The phases of nearest points correlate by {min(phase.values()):.3f} or more in every "
        f"row of the golf table; {alignment}. The roughness of the latent trajectories is below "
        f"the PCA start's ({rough['PCA start']:.2f}) for {which(smoother, models, 'model')}"
        + (f" and above it for {listing(rougher)}" if smoother and rougher else "")
        + f". The golf swings' root Euler angles jump by up to {jump:.0f}° between frames (the "
        'Euler singularity), so the golf data use `PoseEncoder(root_rotation="rotvec")` '
        "(docs/mocap.md).",
        "",
    ]


def chosen_test(f: dict) -> dict:
    """The test errors ``{kernel: (mean-prediction, optimisation, window reconstruction)}`` of
    the setting chosen for each kernel."""
    return {k: f["results"][f["chosen"][k]]["test"][k] for k in forecast.KERNELS}


def forecast_table(f: dict) -> str:
    """The §3.3 table: the paper's errors, ours (the setting chosen per kernel), repeating."""
    names = {"linear": "linear", "rbf": "RBF", "linear+rbf": "lin+RBF"}
    ours, repeat = chosen_test(f), f["repeat"]["test"]
    lines = [
        "| | " + " | ".join(names[k] for k in forecast.KERNELS) + " |",
        "|---" * (len(forecast.KERNELS) + 1) + "|",
    ]
    for col, what in enumerate(PREDICTIONS):
        paper = [f"{PAPER['forecast'][what][k]:.2f}" for k in forecast.KERNELS]
        lines.append(f"| paper, {what} | " + " | ".join(paper) + " |")
        cells = [f"**{ours[k][col]:.2f}**" for k in forecast.KERNELS]
        lines.append(f"| **ours, {what}** | " + " | ".join(cells) + " |")
    lines.append(
        "| repeat the current pose | "
        + " | ".join(f"{repeat:.2f}" for _ in forecast.KERNELS)
        + " |"
    )
    return "\n".join(lines)


def forecast_section(f: dict) -> list[str]:
    ours, repeat = chosen_test(f), f["repeat"]["test"]
    ahead, (first, last) = PAPER["frames_ahead"], f["test_starts"][:2]
    lines = [
        f"## §3.3 forecasting (`experiments/forecast.py`, {f['seconds']:.0f} s)",
        "",
        f"Train on the first {first} frames; from each test frame t = {first}-{last} predict the "
        f"pose {ahead} frames ahead, as the paper does (every test frame whose target exists). "
        f"The latents of the {f['window']} frames ending at t are inferred with the model fixed "
        "(`infer_latents`: the window is a new sequence, its poses scored with "
        f"`likelihood={f['likelihood']!r}`), so only frames up to t are used. Then {ahead} "
        "steps are mean-predicted (`simulate`), or mean-predicted and optimised with the "
        "window's latents as fixed history (`optimize_trajectory`), and mapped to a pose by the "
        "map's mean given the training poses and the window's (`FittedState.predictor_given`); "
        f"that is `model.forecast(window, {ahead})` with no sampled paths, and with "
        "`optimize=True` (the library's default forecast averages the map's mean over sampled "
        "latent paths instead; below). Error: the Euclidean norm "
        "over all channels of the predicted pose, RMS over the test frames. For each kernel the "
        "setting (MAP; balanced; TPAMI's fixed α, lin+RBF only) was chosen on a validation "
        "split inside the training frames: "
        + ", ".join(f"{k}: {v}" for k, v in f["chosen"].items())
        + ".",
        "",
        forecast_table(f),
        "",
        "All settings (mean-prediction / optimisation):",
        "",
        "| setting | split | " + " | ".join(forecast.KERNELS) + " |",
        "|---|---|" + "---|" * len(forecast.KERNELS),
    ]
    for setting, r in f["results"].items():
        for split in ("validation", "test"):
            cells = [
                f"{r[split][k][0]:.2f} / {r[split][k][1]:.2f}" if k in r[split] else "-"
                for k in forecast.KERNELS
            ]
            lines.append(f"| {setting} | {split} | " + " | ".join(cells) + " |")
    lin, rbf, both = (ours[k] for k in forecast.KERNELS)
    paper = PAPER["forecast"]
    lines += [
        "",
        f"Repeating the current pose: {f['repeat']['validation']:.2f} on the validation split, "
        f"{repeat:.2f} on the test frames.",
        "",
        "Targets, on the chosen settings' test numbers:",
        "",
        f"- lin+RBF beats RBF beats linear: mean-prediction {yes(both[0] < rbf[0] < lin[0])}, "
        f"optimisation {yes(both[1] < rbf[1] < lin[1])}.",
        "- optimisation improves on mean-prediction: "
        + ", ".join(f"{k} {yes(ours[k][1] < ours[k][0])}" for k in forecast.KERNELS)
        + ".",
        f"- every GPDM number beats repeating the pose ({repeat:.2f}): "
        f"{yes(all(v < repeat for k in ours for v in ours[k][:2]))}.",
        "- at or below the paper: "
        + ", ".join(
            f"{k} {yes(ours[k][0] <= paper['mean-prediction'][k])} / "
            f"{yes(ours[k][1] <= paper['optimisation'][k])}"
            for k in forecast.KERNELS
        )
        + " (mean-prediction / optimisation).",
        "",
    ]
    return lines


def reconstruction(r: dict, chosen: dict) -> dict:
    """``{kernel: window reconstruction error}`` on the test frames, for the ``chosen`` settings."""
    return {k: r["results"][chosen[k]]["test"][k][2] for k in forecast.KERNELS}


def joint_lines(f: dict, j: dict) -> list[str]:
    """The forecasts again with ``infer_latents(likelihood="joint")``, and both likelihoods'
    reconstruction of the windows."""
    ours = chosen_test(j)
    cells = ["{:.2f} / {:.2f}".format(*ours[k][:2]) for k in forecast.KERNELS]
    fit = {  # for the same models: the settings chosen with the mean likelihood
        name: ", ".join(f"{k} {e:.1f}" for k, e in reconstruction(r, f["chosen"]).items())
        for name, r in (("mean", f), ("joint", j))
    }
    return [
        "The same protocol with the window's latents inferred under the map's full joint "
        'likelihood, `infer_latents(likelihood="joint")` (`experiments/forecast.py --likelihood '
        "joint`, "
        f"{j['seconds']:.0f} s; settings chosen on the validation split as above: "
        + ", ".join(f"{k}: {v}" for k, v in j["chosen"].items())
        + "), test (mean-prediction / optimisation): "
        + ", ".join(f"{k} {c}" for k, c in zip(forecast.KERNELS, cells, strict=True))
        + ". How well the inferred latents reconstruct the window's own frames (RMS per-frame "
        "error, test, the settings of the first table): mean likelihood "
        f"{fit['mean']}; joint {fit['joint']}.",
        "",
    ]


def joint_prose(f: dict, j: dict) -> str:
    """What the joint likelihood does to the windows' reconstruction and to the forecasts."""
    kernels = forecast.KERNELS
    fit = {name: reconstruction(r, f["chosen"]) for name, r in (("mean", f), ("joint", j))}
    worse = [k for k in kernels if fit["joint"][k] > fit["mean"][k]]
    joint, repeat = chosen_test(j), j["repeat"]["test"]
    behind = [k for k in kernels if min(joint[k][:2]) > repeat]
    text = (
        "With the map's full joint likelihood (the exact Eq. 15 inference, above) the windows "
        "are reconstructed worse than with the mean likelihood for "
        f"{which(worse, kernels, 'kernel')} and both forecasts are worse than repeating the "
        f"pose for {which(behind, kernels, 'kernel')}"
    )
    if worse:
        text += "; we think the joint likelihood moves the held-out latents to where σ²_Y is large"
    return text + ". "


def default_forecast_lines(d: dict, f: dict) -> list[str]:
    """§3.3 with every learning at the constructor's defaults (no per-kernel choice)."""
    best = chosen_test(f)["linear+rbf"]
    default = d["learnings"][d["default"]]
    rows = [
        f"| {_label(name, d['default'])} | {r['averaged']:.2f} | {r['forecast']:.2f} | "
        f"{r['optimised']:.2f} | {r['seconds']:.0f} | {r['n_iter']} | {yes(r['converged'])} |"
        for name, r in d["learnings"].items()
    ]
    return [
        "The same protocol with every learning at the constructor's defaults, no per-kernel "
        f"choice (`experiments/forecast_default.py`, {d['seconds']:.0f} s; first-order "
        "linear+RBF dynamics, the default `max_iter`), test frames. `averaged` is the "
        f"library's default forecast, `model.forecast(window, {PAPER['frames_ahead']})`: the "
        "map's mean averaged over latent paths drawn step by step from the dynamics' "
        "predictive distribution, an estimate of the expected pose; mean-prediction (no "
        "sampled paths) and its optimisation are the paper's two rows:",
        "",
        "| learning | averaged | mean-prediction | optimisation | fit s | iterations | converged |",
        "|---|---|---|---|---|---|---|",
        *rows,
        f"| repeat the current pose | {d['repeat']:.2f} | | | | | |",
        f"| nearest training frame, the frame {PAPER['frames_ahead']} after it | "
        f"{d['lookup']:.2f} | | | | | |",
        "",
        f"The setting the per-kernel table above chose for linear+RBF has {best[0]:.2f} / "
        f"{best[1]:.2f} (mean-prediction / optimisation). When the default learning was asked "
        f"for, the best setting of that table had {d['asked']:.2f} (mean-prediction), against "
        f"the default's {default['averaged']:.2f} as it forecasts by default, "
        f"{default['forecast']:.2f} by mean-prediction and {default['optimised']:.2f} "
        "optimised here.",
        "",
    ]


def forecast_prose(f: dict, j: dict | None) -> list[str]:
    """§3.3 against the paper, and how the setting chosen on validation does on the test."""
    kernels, ours = forecast.KERNELS, chosen_test(f)
    numbers = [f"{k} {what}" for what in PREDICTIONS for k in kernels]
    below = [
        f"{k} {what}"
        for col, what in enumerate(PREDICTIONS)
        for k in kernels
        if ours[k][col] <= PAPER["forecast"][what][k]
    ]

    def test_error(setting: str, kernel: str) -> float:
        """The mean of a setting's two test errors."""
        return sum(f["results"][setting]["test"][kernel][:2]) / 2

    def best(kernel: str) -> str:
        settings = [s for s, r in f["results"].items() if kernel in r["test"]]
        return min(settings, key=lambda s: test_error(s, kernel))

    missed = [
        f"{k} ({best(k)} {test_error(best(k), k):.2f}, chosen {f['chosen'][k]} "
        f"{test_error(f['chosen'][k], k):.2f})"
        for k in kernels
        if best(k) != f["chosen"][k]
    ]
    improved = [k for k in kernels if ours[k][1] < ours[k][0]]
    not_improved = [k for k in kernels if k not in improved]
    text = "**Where we differ.** The paper does not say how it placed the latents of test frames. "
    if j is not None:
        text += joint_prose(f, j)
    text += (
        f'With `likelihood="mean"` (gpdm\'s default since this experiment; docs/predict.md) our '
        f"error is at or below the paper's for {which(below, numbers, 'kernel and prediction')}. "
    )
    if missed:
        text += (
            "The setting chosen on the validation split is not the best on the test frames "
            f"(mean of the two errors) for {listing(missed)}. "
        )
    else:
        text += "The setting chosen on the validation split is also the best on the test frames. "
    text += f"Optimisation improves on mean-prediction for {which(improved, kernels, 'kernel')}"
    if improved and not_improved:
        text += f" and not for {listing(not_improved)}"
    text += "."
    if any(f["chosen"][k] == "fixed alpha" for k in not_improved):
        text += (
            " With TPAMI's fixed α the optimised continuation is conditioned on all the "
            "window's dynamics pairs, and we think their deviations from the learned dynamics "
            "carry over into it."
        )
    return [text, ""]


def _setting(value) -> str:
    """A setting as written in Python: strings in double quotes, None as None."""
    return "None" if value is None else json.dumps(value)


def missing_section(m: dict) -> list[str]:
    models = list(m["models"])
    learning = listing(
        f"{name} (`{', '.join(f'{k}={_setting(v)}' for k, v in n['settings'].items())}`, box "
        f"{box(n['hyper_bounds'])})"
        for name, n in m["models"].items()
    )
    lines = [
        f"## §3.4 missing data (`experiments/missing.py`, {m['seconds']:.0f} s)",
        "",
        "![Fig. 4](results/fig4_missing.png)",
        "",
        f"{m['data']}. The frames of a gap are removed, a GPDM is learned with them missing "
        "(two-stage learning on the long gap, as in the paper) and the gap is filled with the "
        f"map's mean at the learned latents (`fill_missing`). Error: {m['error']}. The GPDMs: "
        f"{learning}; spline and k-NN (`benchmarks/baselines.py`, k chosen on the observed "
        "frames) are the baselines.",
        "",
        "| gap | frames | " + " | ".join(models) + " | spline | k-NN |",
        "|---|---|" + "---|" * (len(models) + 2),
    ]
    for case in m["cases"]:
        cells = [f"{case[k]:.2f}" for k in (*models, "spline", "k-NN")]
        lines.append(f"| {case['gap']} | {case['length']} | " + " | ".join(cells) + " |")
    single = m["single_stage_paper_gap"]
    lines += [
        f"| {m['cases'][0]['gap']}, one stage | {m['cases'][0]['length']} | "
        + " | ".join(f"{single[k]:.2f}" for k in models)
        + " | | |",
        "",
        f"The paper gives no numbers for §3.4, only its claim: {m['paper']['claim']}.",
        "",
    ]
    return lines


def missing_prose(m: dict) -> list[str]:
    """§3.4 against the paper: the long gap, one-stage learning and the short gaps."""
    models = list(m["models"])
    gap, single = m["cases"][0], m["single_stage_paper_gap"]
    short = [c for c in m["cases"] if c["length"] < gap["length"]]
    worse = [f"{k} {single[k]:.2f} against {gap[k]:.2f}" for k in models if single[k] > gap[k]]
    if len(worse) == len(models):
        support = "which supports"
    else:
        support = "which supports only in part" if worse else "which does not support"
    everywhere = [k for k in models if all(c[k] < c["spline"] for c in short)]
    worst = {k: max(short, key=lambda c, k=k: c[k] / c["spline"]) for k in models}
    return [
        f"**Where we differ.** On the paper's {gap['length']}-frame gap the GPDMs' errors are "
        + listing(f"{k} {gap[k] / gap['spline']:.0%}" for k in models)
        + " of the spline's (the paper reports both of its models as visually indistinguishable "
        "from the truth). Learning in one stage from spline-initialised latents is worse on "
        f"that gap for {which(worse, models, 'model')}, {support} the paper's two-stage "
        "scheme. On the shorter gaps the spline is beaten on every gap by "
        f"{which(everywhere, models, 'model')}; the worst errors over the spline's are "
        + listing(
            f"{k} {case[k] / case['spline']:.2f}× (gap {case['gap']})" for k, case in worst.items()
        )
        + ".",
        "",
    ]


TABLE1_ROWS = (
    ("snr_alpha", "SNR(α) = √((α1+α3)α4)"),
    ("cls_alpha", "CLS(α), the inverse square root of α2"),
    ("snr_beta", "SNR(β) = √(β1β3)"),
    ("cls_beta", "CLS(β), the inverse square root of β2"),
)


def _label(name: str, default: str) -> str:
    return f"{name} (default)" if name == default else name


def tpami_section(t: dict) -> list[str]:
    """TPAMI Tables 1 and 2: ours for every learning beside TPAMI's numbers."""
    learnings, base = t["learnings"], t["baselines"]
    names = list(learnings)
    paper1, paper2 = PAPER["tpami_table1"], PAPER["tpami_table2"]
    train = ", ".join(f"{trial} ({n} frames)" for trial, n in t["train"].items())
    missing_walker = [w for w in PAPER["tpami_train"] if w not in t["train"]]
    lines = [
        f"## TPAMI's Table 1 and Table 2 (`experiments/tpami.py`, {t['seconds']:.0f} s)",
        "",
        "![TPAMI](results/tpami.png)",
        "",
        f"Three sequences of one {PAPER['latent_dim']}-D latent space: {train}, subsampled as "
        "TPAMI, `wang50`, first-order linear+RBF dynamics, every learning with the defaults. "
        "TPAMI's "
        f"training set also had {listing(missing_walker)}, which no public copy has, so no "
        "number here can match TPAMI's exactly: compare each learning with the baselines of "
        "the same run as well.",
        "",
        "Table 1 (ours / TPAMI):",
        "",
        "| | " + " | ".join(_label(n, t["default"]) for n in names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for key, label in TABLE1_ROWS:
        cells = [
            f"{learnings[n][key]:.3g} / {paper1[n][key]:g}"
            if n in paper1
            else f"{learnings[n][key]:.3g}"
            for n in names
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += _unidentified_width(learnings, missing_walker)
    columns = [*names, "KNN-15", "spline"]
    errors = {n: learnings[n]["fill"] for n in names} | base
    lines += [
        "",
        "Table 2: fill error (RMS over the missing frames of the per-frame Euclidean error "
        "over all channels, averaged over the windows of `experiments/tpami.py`; ours / TPAMI):",
        "",
        "| test | " + " | ".join(_label(n, t["default"]) for n in columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    for trial in [*t["test"], "average"]:
        cells = [
            f"{errors[n][trial]:.2f}"
            + (f" / {paper2[n][trial]:.2f}" if trial in paper2.get(n, {}) else "")
            for n in columns
        ]
        lines.append(f"| {trial} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "TPAMI's averages are over its eight test trials; ours over the "
        f"{len(t['test'])} that are here ({listing(t['test'])})"
        + (
            f"; {listing(list(t['unavailable']))} could not be had (no network)."
            if t["unavailable"]
            else "."
        ),
        "",
    ]
    return lines


def _unidentified_width(learnings: dict, missing_walker: list[str]) -> list[str]:
    """Why a CLS(α) is the box's: the learnings whose RBF scale α1 and width α2 both ended
    at the box (the RBF switched off, its width then unidentified), beside TPAMI's."""
    off = [n for n, r in learnings.items() if {"alpha1", "alpha2"} <= set(r["at_box"])]
    if not off:
        return []
    paper = PAPER["tpami_table1"]
    ours = ", ".join(f"{learnings[n]['cls_alpha']:.3g}" for n in off)
    theirs = ", ".join(f"{paper[n]['cls_alpha']:g}" for n in off if n in paper)
    return [
        "",
        f"For {listing(off)}, α1 and α2 both ended at the box, so CLS(α) = {ours} is "
        "the inverse square root of α2 at the box's lower end, not an estimate. With the RBF's "
        "scale α1 at the box the "
        "dynamics are linear plus noise; the likelihood then no longer depends on the RBF's "
        "inverse width α2, while the improper prior of the published learnings "
        "(the reference's −ln p(α2) = ln α2) keeps lowering the objective as α2 falls, so α2 "
        "runs to the box. The same prior pulls α1 down once the data do not need the RBF: the "
        "Monte Carlo EM scores the dynamics on HMC samples of the latents, whose steps carry "
        "the dynamics noise (SNR(α) above), and a linear map explains those as well. TPAMI's "
        + (f"{theirs} " if theirs else "")
        + f"came from a fit that kept its RBF (with {listing(missing_walker)} in its training "
        "set); the well-posed learning's proper priors on ln α give its column a finite width.",
    ]


def tpami_prose(t: dict) -> list[str]:
    """Which learnings meet the fill targets, against the baselines of the same run."""
    learnings, base = t["learnings"], t["baselines"]
    knn, spline = base["KNN-15"]["average"], base["spline"]["average"]
    beat = [n for n, r in learnings.items() if r["fill"]["average"] < knn]
    target = 0.9 * knn
    beat10 = [n for n, r in learnings.items() if r["fill"]["average"] <= target]
    best = min(learnings, key=lambda n: learnings[n]["fill"]["average"])
    times = ", ".join(f"{n} {r['seconds']:.0f} s" for n, r in learnings.items())

    def agreed(chosen, verb):  # "a and b beat"; "every learning beats", "no learning beats"
        who = which(chosen, learnings, "learning")
        return f"{who} {verb}" if 1 < len(chosen) < len(learnings) else f"{who} {verb}s"

    text = (
        f"**Where we stand.** The best fill is {best}'s "
        f"({learnings[best]['fill']['average']:.2f} against KNN-15's {knn:.2f} and the "
        f"spline's {spline:.2f}); {agreed(beat, 'beat')} the lookup of KNN-15 on average, and "
        f"{agreed(beat10, 'fill')} a tenth below it ({target:.2f}). Fit times: {times}."
    )
    return [text, ""]


def page(numbers: dict[str, dict]) -> str:
    """The results page built from ``numbers`` (as ``load_all`` reads them) and ``PAPER``."""
    f, w, g, m, t = (numbers[n] for n in ("forecast", "fig2_walk", "fig3", "missing", "tpami"))
    j = numbers.get("forecast_joint")
    lines = [*intro(numbers), *fig2_section(w), *fig2_prose(w), *fig3_section(g), *fig3_prose(g)]
    lines += forecast_section(f)
    if j is not None:
        lines += joint_lines(f, j)
    lines += forecast_prose(f, j)
    if "forecast_default" in numbers:
        lines += default_forecast_lines(numbers["forecast_default"], f)
    lines += [*missing_section(m), *missing_prose(m)]
    lines += [*tpami_section(t), *tpami_prose(t)]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-run", action="store_true")
    args = parser.parse_args(argv)
    if not args.no_run:
        for command, _ in EXPERIMENTS:
            script, *options = command.split()
            subprocess.run([sys.executable, str(HERE / script), *options], check=True)
    atomic_write(common.ROOT / "docs" / "results.md", page(load_all()))


if __name__ == "__main__":
    main()
