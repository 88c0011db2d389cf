"""Text reports: a fit's summary, a generated motion's check, ``gpdm info``'s tables."""

from __future__ import annotations

import math

import numpy as np

from . import scores
from .errors import InputError
from .kernels import DynamicsKernel
from .priors import SCALE_LOG_SD, WIDTH_LOG_SD
from .settings import HELD_ALPHA

#: the generated frames `generation_check` looks at: the last half, at most this many (issue
#: 31's measure looks at the last 500 of 1000), and no check below `MIN_CHECKED` of them
CHECKED_FRAMES, MIN_CHECKED = 500, 10


def fit_summary(model, Ys: list[np.ndarray], seconds: float) -> str:
    """One line about a finished fit of ``model`` to the sequences ``Ys`` in ``seconds``."""
    frames = "+".join(str(len(Y)) for Y in Ys)
    first = model.history_[0] if len(model.history_) else model.value_
    status = "converged" if model.converged_ else f"stopped: {model.message_}"
    tried = model.state_.fit.choice
    chosen = (
        f"; dynamics_choice {model.state_.settings.dynamics_choice!r} kept of "
        f"{', '.join(name for name, _ in tried)} (gpdm info shows their scores)"
        if tried is not None and len(tried) > 1
        else ""
    )
    return (
        f"fitted a {model.latent_dim}-D GPDM ({model.dynamics or 'no'} dynamics, order "
        f"{model.order}) to {len(Ys)} sequence(s) of {frames} frames x {Ys[0].shape[1]} "
        f"channels in {seconds:.1f} s: {model.n_iter_} iterations, objective {first:.2f} -> "
        f"{model.value_:.2f} ({status}){chosen}"
    )


def checked_frames(n_frames: int) -> int:
    """How many of ``n_frames`` generated frames `generation_check` looks at: the last half,
    at most `CHECKED_FRAMES`; 0 (no check) when that is under `MIN_CHECKED`."""
    n = min(CHECKED_FRAMES, n_frames // 2)
    return n if n >= MIN_CHECKED else 0


def generation_check(
    model,
    reference: list[np.ndarray],
    generated: np.ndarray,
    method: str = "mean",
    rate: float | None = None,
) -> tuple[str, str | None]:
    """How generated poses ``generated (n, D)`` (data units: the last `checked_frames` of a
    generation by ``method``, ``"mean"``, ``"optimize"`` or ``"hmc"``) move against
    ``reference``, the training poses (`gpdm.scores.training_poses`), at ``rate`` frames per
    second (None: `gpdm.scores.DEFAULT_RATE`): ``(summary, warning)``.

    ``pace`` and ``near`` are issue 31's (`gpdm.scores.near_and_pace`: the mean distance
    between poses 0.1 s apart over the training motion's, and the median distance to the
    nearest training pose over its median frame-to-frame distance). ``warning`` is None when
    the generation is good (`gpdm.scores.good`), else what went wrong and what to try. A
    motion that comes to rest or slows near the data, where the training motion itself rests
    (`gpdm.scores.local_pace` at the training frame nearest its last pose under
    `gpdm.scores.REST_PACE`: the end of a motion that does not repeat, such as a swing), is
    said to do what the training motion does there rather than blamed on the dynamics.
    """
    try:
        with np.errstate(divide="ignore", invalid="ignore"):
            figures = scores.near_and_pace(generated, reference, rate)
    except InputError:  # no two frames 0.1 s apart to compare: not measured
        figures = {"near": math.nan, "pace": math.nan}
    pace, near = figures["pace"], figures["near"]
    summary = (
        f"over the last {len(generated)} frames: pace {pace:.2f} of the training motion's, "
        f"{near:.2f} of its steps from it"
    )
    slow = 1 / scores.PACE_GOOD
    if not (math.isfinite(pace) and math.isfinite(near)):
        faults = ["cannot be measured against the training motion"]
    else:
        faults = [
            *(["comes to rest"] if pace < scores.FROZEN else []),
            *(["slows down"] if scores.FROZEN <= pace < slow else []),
            *(["speeds up"] if pace > scores.PACE_GOOD else []),
            *(["drifts away from the training motion"] if near > scores.NEAR_GOOD else []),
        ]
    if not faults:
        return summary, None
    limits = (
        f"motion that keeps to the training motion moves at {slow:.2f}-{scores.PACE_GOOD:.2f} "
        f"of its pace within {scores.NEAR_GOOD:g} of its steps"
    )
    if pace < slow and near <= scores.NEAR_GOOD:
        j, t = _nearest_frame(reference, generated[-1])
        with np.errstate(divide="ignore", invalid="ignore"):  # nan: not said
            there = scores.local_pace(reference[j], t, rate)
        if there < scores.REST_PACE:
            return summary, (
                f"the generated motion {' and '.join(faults)} ({summary}; {limits}). It ends "
                f"near frame {t} of training sequence {j + 1}, where the training motion itself "
                f"moves at {there:.2f} of its pace (a motion that does not repeat, such as a "
                "swing, ends at rest): for more of it, start from an earlier frame (`gpdm "
                "generate --start`)"
            )
    settings = model.state_.settings
    learning = settings.method
    if learning == "fixed":
        refit = ", or refit with the default learning, which keeps to the data on some motions"
        refit += " where fixed α does not"
    elif learning == "well_posed" and len(settings.replace(dynamics_choice=None).candidates) > 1:
        refit = (
            f", or refit with another `gpdm fit --dynamics-choice` than this model's "
            f"{settings.dynamics_choice!r}"
        )
    elif learning in ("map", "balanced"):
        refit = ", or refit with the default learning, which keeps to the data on more of the"
        refit += f" motions measured than {learning!r}"
    else:
        refit = ""
    what = "the learned dynamics' mean leads" if method == "mean" else "the trajectory goes"
    warning = (
        f"the generated motion {' and '.join(faults)} ({summary}; {limits}). From this start "
        f"{what} away from the training motion: try another start (`gpdm generate --start`)"
        f"{refit} (docs/default-learning.md)"
    )
    return summary, warning


def _choice_line(state) -> str:
    """``gpdm info``'s line on the well-posed learning's dynamics choice (`gpdm.choice`)."""
    held = HELD_ALPHA.get(state.settings.dynamics_choice)
    kept = "learned" if held is None else f"held at {tuple(held)}"
    line = f"dynamics: α {kept} (dynamics_choice={state.settings.dynamics_choice!r})"
    if state.fit.choice is not None:
        tried = ", ".join(f"{name} {score:.3g}" for name, score in state.fit.choice)
        line += f", chosen by the generation check from each sequence's end (scores: {tried};"
        line += " at most 1 is good)"
    return line


def _nearest_frame(reference: list[np.ndarray], pose: np.ndarray) -> tuple[int, int]:
    """``(j, t)``: the frame ``t`` of ``reference[j]`` nearest ``pose (D,)``, the last of
    equally near ones (a motion that ends held rests at its last frame)."""
    distances = [np.sum((R - pose) ** 2, axis=1) for R in reference]
    j = int(np.argmin([d.min() for d in distances]))
    return j, len(distances[j]) - 1 - int(np.argmin(distances[j][::-1]))


BETA_NAMES = ("scale", "inverse width", "noise precision")
#: how `gpdm info` names the sparse objectives (`gpdm.sparse.SPARSE_METHODS`)
BOUNDS = {"vfe": "Titsias's variational bound", "dtc": "DTC"}


def snr_and_length_scales(names: tuple[str, ...], values: np.ndarray) -> tuple[float, list]:
    """TPAMI Table 1's signal-to-noise ratio and characteristic length scales of a kernel.

    SNR = sqrt(scale · precision) with the kernel's first scale (the RBF's when there is one)
    and its noise precision (the last value); each length scale is 1/sqrt(inverse width).
    """
    scale = next(v for n, v in zip(names, values, strict=True) if "scale" in n)
    widths = [v for n, v in zip(names, values, strict=True) if "inverse width" in n]
    return math.sqrt(scale * values[-1]), [1.0 / math.sqrt(v) for v in widths]


def format_info(saved, path: str) -> str:
    """The text ``gpdm info`` prints for a loaded model file."""
    model, meta = saved.model, saved.metadata
    lines = [f"{path}: gpdm model (format {meta['format_version']}, gpdm {meta['gpdm_version']})"]
    frames = [len(x) for x in model.X_]
    D, d = model.mean_.shape[0], model.X_[0].shape[1]
    if saved.encoder is not None:
        rate = meta["encoder"]["fps"]
        data = (
            f"motion, encoding {saved.encoder.preset!r} at {rate:g} Hz, root rotation "
            f"{saved.encoder.root_rotation!r}"
        )
    else:
        data = "pose matrix" + (" with named columns" if saved.channels else "")
    lines += [
        f"data: {len(frames)} sequence(s) of {'+'.join(map(str, frames))} frames, D = {D} "
        f"channels ({data}); latent dimension d = {d}",
        "settings: "
        + ", ".join(f"{k}={v!r}" for k, v in meta["settings"].items() if k != "latent_dim"),
    ]
    state = model.state_
    lines.append(
        f"learning: {state.settings.method}"
        + (f", on the data over the scale {state.scale:.6g}" if state.scale != 1 else "")
        + (
            "; observed latents linear in the poses (back_constraint='linear')"
            if state.settings.latent_constraint == "linear"
            else ""
        )
        + (
            f"; constant channels {sorted(set(range(D)) - set(state.structure.channels))} "
            "left out of the map term"
            if state.structure.channels is not None
            else ""
        )
    )
    priors = state.structure.priors
    if priors is not None:
        lines.append(
            f"priors: latents at unit scale; exponential priors on the noise precisions "
            f"(dynamics floor {state.settings.dynamics_floor:g} of a latent step, rate "
            f"{priors.dynamics_rate:.4g}; map floor {state.settings.map_floor:g} of the signal, "
            f"rate {priors.map_rate:.4g}); ln θ ~ N(0, {WIDTH_LOG_SD:g}²) for the inverse widths, "
            f"N(0, {SCALE_LOG_SD:g}²) for the kernel scales"
        )
    if state.inducing is None:
        lines.append("GPs: exact")
    else:
        kinds = "the map's and the dynamics'" if state.inducing[1] is not None else "the map's"
        lines.append(
            f"GPs: sparse ({BOUNDS[state.settings.sparse]}), {len(state.inducing[0])} "
            "inducing points each "
            f"for {kinds} GP"
        )
    if state.settings.method == "well_posed" and state.settings.dynamics_choice is not None:
        lines.append(_choice_line(state))
    fit = meta["fit"]
    if fit["n_iter"] is not None:
        state = "converged" if fit["converged"] else "not converged"
        lines.append(f"fit: {fit['n_iter']} iterations, {state} ({fit['message']})")
    lines.append(f"objective -ln p(X, alpha, beta | Y) = {model.neg_log_posterior():.6f}")
    beta_snr, beta_cls = snr_and_length_scales(BETA_NAMES, model.beta_)
    lines.append("map kernel beta:")
    lines += [
        f"  beta{i + 1} = {v:.6g}  ({n})"
        for i, (n, v) in enumerate(zip(BETA_NAMES, model.beta_, strict=True))
    ]
    lines.append(
        f"  SNR = sqrt(beta1 beta3) = {beta_snr:.4g}; "
        f"length scale 1/sqrt(beta2) = {beta_cls[0]:.4g}"
    )
    if model.dynamics is None:
        lines.append("dynamics: none (GPLVM)")
    else:
        names = DynamicsKernel(model.dynamics, order=model.order, ard=model.ard).param_names
        snr, cls = snr_and_length_scales(names, model.alpha_)
        lines.append(f"dynamics kernel alpha ({model.dynamics}, order {model.order}):")
        lines += [
            f"  alpha{i + 1} = {v:.6g}  ({n})"
            for i, (n, v) in enumerate(zip(names, model.alpha_, strict=True))
        ]
        scale = next(i for i, n in enumerate(names) if "scale" in n) + 1
        text = f"  SNR = sqrt(alpha{scale} alpha{len(names)}) = {snr:.4g}"
        if cls:
            text += "; length scale(s) 1/sqrt(inverse width) = " + ", ".join(
                f"{c:.4g}" for c in cls
            )
        lines.append(text)
    w = model.w_
    lines.append(
        f"channel scales w: {D} values in [{w.min():.4g}, {w.max():.4g}], median {np.median(w):.4g}"
    )
    return "\n".join(lines)
