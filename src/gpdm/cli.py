"""The ``gpdm`` command and its subcommands (fit, search, generate, forecast, fill, ...).

Subcommands: fit, fit-each, search, generate, forecast, fill, plot, animate, info, demo.
Every subcommand has ``--help`` with examples. User errors (a missing or corrupt file, a bad
option, an unknown extension: `gpdm.errors.InputError`, ``OSError``, a kernel matrix that
cannot be factorised) end with exit status 2 and one line on stderr, never a traceback;
anything else is a bug in gpdm and ends with status 1, the traceback and a line asking to
report it. Ctrl-C ends with status 130 and SIGTERM with 143, and either leaves every output
as it was (`gpdm.interrupts.interrupt_policy`). Before any work every command checks its outputs
with one rule (`gpdm.files.check_outputs`) and its sizes against the memory and disk they need.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import json
import math
import sys
import time
import traceback
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import files, report, scores
from .atomic import atomic_paths
from .errors import InputError
from .files import Output, Source
from .interrupts import Interrupted, check_interrupted, end_interrupted_command, interrupt_policy
from .mocap.encode import PRESETS, ROOT_ROTATIONS
from .progress import ProgressBar
from .settings import (
    BACK_CONSTRAINTS,
    CONSTANT_CHANNELS,
    DYNAMICS_CHOICES,
    DYNAMICS_FLOOR,
    HYPER_RANGE,
    LEARNINGS,
    MAP_FLOOR,
    MAX_ITER,
    WELL_POSED_MAX_ITER,
)
from .sparse import DEFAULT_SPARSE_METHOD, SPARSE_METHODS
from .validate import check_size
from .version import __version__

EXIT_BUG = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block) and exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


# ----------------------------------------------------------------- shared pieces


def _frame_ranges(spec: str, n_frames: int) -> list[tuple[int, int]]:
    """Frame ranges ``(start, stop)`` from ``"40:90,120,130:140"`` (0-based, STOP excluded),
    each checked against a motion of ``n_frames`` frames before anything is built from them."""
    ranges = []
    for part in spec.split(","):
        try:
            start, stop = (int(v) for v in part.split(":")) if ":" in part else (int(part),) * 2
        except ValueError:
            start = stop = -1
        stop = stop + 1 if ":" not in part else stop
        if not 0 <= start < stop:
            raise InputError(
                f"--missing: expected frame ranges like '40:90' or '40:90,120' (0-based, "
                f"stop excluded), got {spec!r}"
            )
        if stop > n_frames:
            raise InputError(
                f"--missing: frame {stop - 1} is past the end of the motion ({n_frames} frames, "
                f"0..{n_frames - 1})"
            )
        ranges.append((start, stop))
    return ranges


def _mask(spec: str, n_frames: int) -> np.ndarray:
    """The boolean mask ``(n_frames,)`` of the frames in ``spec`` (`_frame_ranges`)."""
    mask = np.zeros(n_frames, dtype=bool)
    for start, stop in _frame_ranges(spec, n_frames):
        mask[start:stop] = True
    return mask


def _motion_files(paths: list[str], asf: str | None) -> tuple[list[str], str | None]:
    """The input files that ``paths`` name: a folder stands for its motion files (AMC, BVH,
    CSV, NPY; sorted), a pattern with ``*``, ``?`` or ``[`` for the files it matches (sorted);
    and the skeleton: ``asf``, else the one ``.asf`` of the folders when AMC files are read."""
    out, folders = [], []
    inputs = files.MOTION_INPUTS + files.ARRAY_INPUTS
    for text in paths:
        path = Path(text)
        if path.is_dir():
            found = sorted(str(f) for f in path.iterdir() if f.suffix.lower() in inputs)
            if not found:
                raise InputError(f"{text}: a folder without motion files ({' '.join(inputs)})")
            out += found
            folders.append(path)
        elif not path.exists() and any(c in text for c in "*?["):
            found = sorted(f for f in glob.glob(text) if Path(f).suffix.lower() in inputs)
            if not found:
                raise InputError(f"{text}: no motion file ({' '.join(inputs)}) matches it")
            out += found
            folders += sorted({Path(f).parent for f in found})
        else:
            out.append(text)
    if asf is None and any(Path(f).suffix.lower() == ".amc" for f in out):
        skeletons = sorted({f for d in folders for f in d.glob("*.asf")})
        if len(skeletons) == 1:
            asf = str(skeletons[0])
    return out, asf


def _read_sources(paths: list[str], asf: str | None, subsample: int) -> list[Source]:
    if subsample < 1:
        raise InputError(f"--subsample: expected a positive integer, got {subsample}")
    return [files.read_input(p, asf).subsample(subsample) for p in paths]


def _rate(sources: list[Source]) -> float | None:
    """The frames per second of motion inputs (after ``--subsample``); None for pose matrices."""
    return sources[0].motion.fps if sources[0].motion is not None else None


def _encode(sources: list[Source], encoding: str, root_rotation: str):
    """``(Y list, encoder or None, channels or None)`` for motion or pose-matrix inputs."""
    kinds = {s.motion is not None for s in sources}
    if len(kinds) > 1:
        raise InputError(
            "expected all inputs to be motions (AMC, BVH) or all pose matrices (CSV, NPY), "
            "got a mix"
        )
    if kinds == {True}:
        from .mocap import PoseEncoder

        encoder = PoseEncoder(preset=encoding, root_rotation=root_rotation)
        try:
            Ys = encoder.fit_transform([s.motion for s in sources])
        except InputError as exc:
            options = f"--encoding {encoding}" + (
                f" --root-rotation {root_rotation}" if root_rotation != "euler" else ""
            )
            raise InputError(f"{options}: {exc}") from None
        return Ys, encoder, encoder.channels_
    if root_rotation != "euler":
        raise InputError(
            f"--root-rotation {root_rotation}: applies to motion inputs (AMC, BVH), got pose "
            "matrices (CSV, NPY); encode their root rotation before, or leave the option out"
        )
    headers = {s.channels for s in sources}
    if len(headers) > 1:
        raise InputError("the CSV inputs have different column names; expected the same header")
    return [s.Y for s in sources], None, headers.pop()


class ModelInput(NamedTuple):
    """A motion or pose matrix for an existing model: ``source`` as read, at its own rate, and
    its poses ``Y`` (data units) at the model's rate, every ``step``-th input frame."""

    source: Source
    step: int
    Y: np.ndarray

    @property
    def frames(self) -> np.ndarray:
        """The input's rows at its own rate: motion frames (its channel order) or poses."""
        return self.source.Y if self.source.motion is None else self.source.motion.frames

    def at_model_rate(self) -> Source:
        """The input with every ``step``-th frame."""
        return self.source.subsample(self.step)


def _model_input(path: str, asf: str | None, saved) -> ModelInput:
    """A motion or pose matrix for an existing model (`ModelInput`)."""
    source = files.read_input(path, asf)
    step = _rate_step(source, saved)
    if saved.encoder is None and source.motion is not None:
        raise InputError(
            f"{path}: this model was trained on pose matrices; give a .csv or .npy input"
        )
    if source.motion is None:
        return ModelInput(source, step, _check_width(source.Y[::step], saved, path))
    source = Source(source.path, motion=saved.encoder.on_training_skeleton(source.motion))
    _check_channels(source.motion, saved, path)
    return ModelInput(source, step, saved.encoder.transform(source.motion[::step]))


def _rate_step(source: Source, saved) -> int:
    """Input frames per model frame: a motion's rate over the model's (a whole number), or for
    pose matrices (which state no rate) the model's ``--subsample``."""
    if source.motion is None or saved.encoder is None:
        return int(saved.metadata.get("extra", {}).get("subsample", 1))
    rate, model_rate = source.motion.fps, float(saved.metadata["encoder"]["fps"])
    step = round(rate / model_rate)
    if step < 1 or abs(rate / model_rate - step) > 1e-6 * step:
        raise InputError(
            f"{source.path}: the motion is at {rate:g} Hz and the model at {model_rate:g} Hz; "
            "expected the model's rate or a whole multiple of it"
        )
    return step


def _check_channels(motion, saved, path: str) -> None:
    """The motion must have the channels of the model's training motions."""
    expected = set(saved.metadata["encoder"]["motion_channels"])
    missing, extra = (
        sorted(expected - set(motion.channels)),
        sorted(set(motion.channels) - expected),
    )
    if missing or extra:
        raise InputError(
            f"{path}: expected a motion on the model's skeleton ({len(expected)} channels); "
            f"{_few(missing)} of the model's channels are missing, {_few(extra)} are not the "
            "model's"
        )


def _few(names: list[str], shown: int = 3) -> str:
    """``"2 (a, b)"`` or ``"40 (a, b, c, ...)"``: a count with the first few names."""
    more = ", ..." if len(names) > shown else ""
    return f"{len(names)} ({', '.join(names[:shown])}{more})" if names else "0"


def _check_width(Y: np.ndarray, saved, path: str) -> np.ndarray:
    D = saved.model.mean_.shape[0]
    if Y.shape[1] != D:
        raise InputError(f"{path}: expected {D} columns as the model's data, got {Y.shape[1]}")
    return Y


def _model_rows(saved, given: ModelInput, Y: np.ndarray, start, observed=None) -> np.ndarray:
    """Poses ``Y`` at the model's rate as rows like `ModelInput.frames`: decoded motion frames
    (the root integrated from ``start``; for a fill, the root where the input has it outside
    the gaps ``observed (T,)``, `PoseEncoder.pin_root`) in the input's channel order, or the
    poses."""
    if given.source.motion is None:
        return Y
    motion = saved.encoder.inverse_transform(Y, start=start)
    if observed is not None:
        motion = saved.encoder.pin_root(motion, given.at_model_rate().motion, observed)
    return motion.frames[:, [motion.channels.index(c) for c in given.source.motion.channels]]


def _interpolated(times: np.ndarray, rows: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Rows at ``wanted`` times, linear in time between ``rows`` at ``times`` (increasing);
    before the first or after the last the nearest row."""
    return np.column_stack([np.interp(wanted, times, rows[:, c]) for c in range(rows.shape[1])])


def _write_input_rate(path: str, saved, given: ModelInput, rows: np.ndarray, skip: int):
    """Write ``rows`` (like `ModelInput.frames`) at the input's rate, less the first ``skip``."""
    motion = given.source.motion
    if motion is None:
        return _write(path, rows, saved, skip=skip)
    motion = type(motion)(rows, motion.channels, motion.fps, motion.skeleton)
    start = _root_start(Source(given.source.path, motion=motion), saved.encoder)
    Y = saved.encoder.transform(motion)
    return files.write_poses(
        path, Y, saved.encoder, saved.channels, start=start, skip=skip, fps=motion.fps
    )


def _root_start(
    source: Source, encoder, Y: np.ndarray | None = None, mask: np.ndarray | None = None
) -> np.ndarray | None:
    """The root position where decoding starts, to place decoded output where the input was.

    The input motion's first root position; when ``mask (T,)`` marks the first frame missing,
    the first observed frame's position less the root velocities of ``Y (T, D)`` (data units)
    before it, so that frame (and every later observed one) keeps its place.
    """
    if source.motion is None or encoder is None:
        return None
    names = [encoder.channels_[k] for k in encoder.velocity_columns_]
    first = 0 if mask is None or not mask[0] else int(np.argmin(mask))
    start = np.array([source.motion.column(n)[first] for n in names])
    return start - Y[:first, encoder.velocity_columns_].sum(axis=0) if first else start


def _write(path, Y: np.ndarray, saved, start=None, skip: int = 0) -> list[Path]:
    return files.write_poses(path, Y, saved.encoder, saved.channels, start=start, skip=skip)


def _check_outputs(outputs, *inputs) -> None:
    """`gpdm.files.check_outputs` of the files a command writes, against all its inputs."""
    flat = [p for group in inputs for p in (group if isinstance(group, list) else [group])]
    files.check_outputs(outputs, flat)


def _motion_outputs(path: str, n: int = 1) -> list[Path]:
    """Every file that writing ``n`` motion outputs to ``path`` replaces (numbered for n > 1,
    with the ``.asf`` beside an ``.amc``)."""
    return [f for k in range(1, n + 1) for f in files.motion_files(files.numbered(path, k, n))]


def _room(path, n_frames: int, saved, name: str) -> None:
    """``n_frames`` frames of this model's output must fit on the disk of ``path``."""
    width = max(saved.model.mean_.shape[0], len(saved.channels or ()))
    if saved.encoder is not None:
        width = max(width, len(saved.metadata["encoder"]["motion_channels"]))
    files.check_room(path, n_frames, width, name)


@contextlib.contextmanager
def _in_option_terms(**names: str):
    """Library errors about an argument in the command's terms: with ``n_steps="--steps"``,
    ``n_steps: ...`` is reported as ``--steps: ...``."""
    try:
        yield
    except InputError as exc:
        name, colon, rest = str(exc).partition(": ")
        if not (colon and name in names):
            raise
        raise InputError(f"{names[name]}: {rest}") from None


class Loaded(NamedTuple):
    """A model file as the commands use it: the model, its encoder, channels and metadata."""

    model: object
    encoder: object
    channels: tuple[str, ...] | None
    metadata: dict


def load_file(path: str) -> Loaded:
    """Read a model file for a command (`gpdm.io.load_model`, with the state as a `GPDM`)."""
    from .io import load_model
    from .model import GPDM

    file = load_model(path)
    return Loaded(GPDM.from_fitted(file.state), file.encoder, file.channels, file.metadata)


# ----------------------------------------------------------------- fit


def _positive(text: str, expected: str = "a positive number") -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def _balance(text: str) -> float | str:
    return "auto" if text == "auto" else _positive(text, "'auto' or a positive number")


def _alpha_values(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = (math.nan,)
    if not all(0 < v < math.inf for v in values):
        raise argparse.ArgumentTypeError(
            f"expected positive numbers separated by commas, e.g. 0.009,0.2,0.001,1e6, got {text!r}"
        )
    return values


def _bounds(text: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in text.split(":"))
    except ValueError:
        low = high = math.nan
    if not HYPER_RANGE[0] <= low < high <= HYPER_RANGE[1]:
        raise argparse.ArgumentTypeError(
            f"expected LOW:HIGH with {HYPER_RANGE[0]:g} <= LOW < HIGH <= {HYPER_RANGE[1]:g}, "
            f"e.g. 1e-6:1e4, got {text!r}"
        )
    return low, high


def _count(least: int):
    """An argparse type: an integer of at least ``least``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = least - 1
        if value < least:
            raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {text!r}")
        return value

    parse.__name__ = f"integer >= {least}"
    return parse


def _fit_masks(specs: list[str] | None, Ys: list[np.ndarray], encoder) -> list[np.ndarray] | None:
    """Masks from ``--missing [K@]RANGES`` options (K: 1-based motion number, default 1),
    widened to the encoded frames the lost motion frames corrupt (`PoseEncoder.missing_frames`)."""
    if not specs:
        return None
    masks = [np.zeros(len(Y), dtype=bool) for Y in Ys]
    for spec in specs:
        which, _, ranges = spec.rpartition("@")
        k = int(which) - 1 if which.isdigit() else 0
        if which and not (which.isdigit() and 0 <= k < len(Ys)):
            raise InputError(f"--missing {spec!r}: expected a motion number 1..{len(Ys)} before @")
        masks[k] |= _mask(ranges, len(Ys[k]))
    return masks if encoder is None else [encoder.missing_frames(m) for m in masks]


def run_fit(Ys: list[np.ndarray], *, missing=None, label: str = "gpdm fit", rate=None, **settings):
    """Fit a GPDM with ``settings`` to data at ``rate`` frames per second (None: unknown) and a
    progress bar on stderr; returns ``(model, seconds)``."""
    from .model import GPDM

    model = GPDM(**settings)
    bar = ProgressBar(model.settings().max_iterations, label)
    start = time.perf_counter()
    try:
        model.fit(Ys, missing=missing, callback=bar, rate=rate)
    finally:
        bar.close()
    return model, time.perf_counter() - start


def _fit(args: argparse.Namespace) -> int:
    from .io import save_model

    out = files.check_suffix(args.output, (".gpdm",), "model")
    motions, asf = _motion_files(args.motion, args.asf)
    _check_outputs([out], motions, asf)
    sources = _read_sources(motions, asf, args.subsample)
    Ys, encoder, channels = _encode(sources, args.encoding, args.root_rotation)
    masks = _fit_masks(args.missing, Ys, encoder)
    model, seconds = run_fit(Ys, missing=masks, rate=_rate(sources), **_settings(args))
    save_model(out, model.state_, encoder, channels, extra={"subsample": args.subsample})
    print(report.fit_summary(model, Ys, seconds))
    print(f"wrote {out}; see it with: gpdm info {out}")
    return 0


def _settings(args: argparse.Namespace) -> dict:
    """The model settings that the options of `_add_model_options` give."""
    return {
        "max_iter": args.max_iter,
        "seed": args.seed,
        "latent_dim": args.latent_dim,
        "dynamics": None if args.dynamics == "none" else args.dynamics,
        "order": args.order,
        "velocity": args.velocity,
        "learning": args.learning,
        "balance": args.balance,
        "fix_dynamics": args.fix_dynamics,
        "hyper_bounds": args.bounds,
        "inducing": args.inducing,
        "sparse_method": args.sparse_method,
        "back_constraint": args.back_constraint,
        "constant_channels": args.constant_channels,
        "dynamics_choice": args.dynamics_choice,
        **{k: v for k in ("dynamics_floor", "map_floor") if (v := getattr(args, k)) is not None},
    }


# ----------------------------------------------------------------- fit-each, search


def _fit_each(args: argparse.Namespace) -> int:
    from .io import save_model
    from .search import fit_each

    motions, asf = _motion_files(args.motion, args.asf)
    out = _output_folder(args.output, "gpdm fit-each")
    paths = [out / f"{Path(m).stem}.gpdm" for m in motions]
    _check_outputs(paths, motions, asf)
    sources = _read_sources(motions, asf, args.subsample)
    encoded = [_encode([source], args.encoding, args.root_rotation) for source in sources]
    bar = ProgressBar(len(paths), "gpdm fit-each", quantity="objective", early_stop=False)
    written: list[int] = []

    def done(i: int, model) -> None:  # each model is written as soon as it is fitted
        _, encoder, channels = encoded[i]
        save_model(paths[i], model.state_, encoder, channels, extra={"subsample": args.subsample})
        written.append(i)
        bar(len(written), model.neg_log_posterior())

    try:
        fit_each(
            [e[0][0] for e in encoded],
            _settings(args),
            n_jobs=args.jobs,
            scheduler=args.scheduler,
            done=done,
            rate=_rate(sources),
        )
    finally:
        bar.close()
    print(f"wrote {len(paths)} models into {out}/: " + ", ".join(p.name for p in paths))
    return 0


#: what ``gpdm search`` writes into its folder
SEARCH_OUTPUTS = ("results.csv", "results.md", "scores.png", "best.gpdm")


def _search(args: argparse.Namespace) -> int:
    from matplotlib.figure import Figure

    from . import plots
    from .io import save_model
    from .search import label, search

    motions, asf = _motion_files(args.motion, args.asf)
    out = _output_folder(args.output, "gpdm search")
    paths = {name: out / name for name in SEARCH_OUTPUTS}
    _check_outputs(list(paths.values()), motions, asf)
    grid = dict(_grid_entry(text) for text in args.grid or [])
    if not grid:
        raise InputError("--grid: expected at least one, e.g. --grid latent_dim=2,3,4")
    sources = _read_sources(motions, asf, args.subsample)
    Ys, encoder, channels = _encode(sources, args.encoding, args.root_rotation)
    result = search(
        Ys,
        grid,
        validation=args.validation,
        score=args.score.split(","),
        horizon=args.horizon,
        window=args.window,
        gap=args.gap,
        rate=_rate(sources),
        settings={k: v for k, v in _settings(args).items() if k not in grid},
        n_jobs=args.jobs,
        scheduler=args.scheduler,
        resume=out / "search.jsonl",
        progress=True,
    )
    fig = Figure(figsize=(3.2 * len(result.names) + 1, 3.6), dpi=100)
    plots.search_scores(result.records, result.names, result.score, fig)
    with atomic_paths(list(paths.values())) as (csv_tmp, md_tmp, png_tmp, model_tmp):
        csv_tmp.write_text(result.to_csv(), encoding="utf-8")
        md_tmp.write_text(result.to_markdown(), encoding="utf-8")
        fig.savefig(png_tmp)
        if result.model is None:
            raise InputError("every fit of the search failed (see the error column); no model")
        save_model(
            model_tmp, result.model.state_, encoder, channels, extra={"subsample": args.subsample}
        )
    print(result.to_markdown(), end="")
    print(f"best by {result.score}: {label(result.best or {})}")
    print(f"wrote into {out}/: " + ", ".join(SEARCH_OUTPUTS) + " (and search.jsonl, to resume)")
    return 0


def _output_folder(text: str, who: str) -> Path:
    """The folder ``-o`` names, created if missing (an existing file is an error naming
    ``who`` writes there)."""
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file; {who} writes into a folder, give another -o")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _grid_entry(text: str) -> tuple[str, list]:
    """``"latent_dim=2,3"`` → ``("latent_dim", [2, 3])``; values are JSON (numbers, true,
    false, null, lists) or else text, ``none`` is None; commas inside brackets stay."""
    name, sep, values = text.partition("=")
    if not sep or not name.strip() or not values.strip():
        raise InputError(
            f"--grid: expected NAME=V1,V2,... such as latent_dim=2,3 or dynamics=rbf,"
            f"linear+rbf, got {text!r}"
        )
    parts, depth, current = [], 0, ""
    for char in values:
        depth += (char == "[") - (char == "]")
        if char == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += char
    return name.strip().replace("-", "_"), [_grid_value(v.strip()) for v in [*parts, current]]


def _grid_value(text: str):
    if text.lower() == "none":
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return text
    return tuple(value) if isinstance(value, list) else value


# ----------------------------------------------------------------- generate


def start_state(X: np.ndarray, spec: str, order: int) -> np.ndarray:
    """The latent start of generation from training sequence ``X (T, d)``.

    ``spec`` is ``"last"``, ``"first"`` or a 0-based frame index; the result is ``(d,)`` for
    order 1 and ``(2, d)`` (the frame and the one before it) for order 2.
    """
    T = len(X)
    if spec == "last":
        t = T - 1
    elif spec == "first":
        t = order - 1
    else:
        try:
            t = int(spec)
        except ValueError:
            raise InputError(
                f"--start: expected 'last', 'first' or a frame number, got {spec!r}"
            ) from None
        if not order - 1 <= t < T:
            raise InputError(f"--start: expected a frame in {order - 1}..{T - 1}, got {t}")
    return X[t] if order == 1 else X[t - 1 : t + 1]


#: mean-prediction steps simulated, decoded and written at a time by ``gpdm generate``
CHUNK_STEPS = 100_000


def generate_latents(
    model, x_start, steps: int, method: str, samples: int | None, seed: int
) -> list[Iterable[np.ndarray]]:
    """New latent trajectories by ``method`` (mean, optimize or hmc), each as chunks ``(t, d)``.

    ``samples`` (K) defaults to 1 for mean and optimize (which give one trajectory) and 4 for
    hmc (which needs at least 2). Mean-prediction comes lazily in chunks of `CHUNK_STEPS`
    steps, each continuing from the last point(s) of the one before, so that memory does not
    grow with ``steps``; the others come whole.
    """
    if steps < 1:
        raise InputError(f"--steps: expected a positive number of frames, got {steps}")
    if method == "hmc":
        result = model.sample(x_start, steps, 4 if samples is None else samples, seed=seed)
        return [[X] for X in np.asarray(result.samples)]
    if samples not in (None, 1):
        raise InputError(f"--samples {samples} needs --method hmc; mean and optimize give one")
    if method == "optimize":
        return [[model.optimize_trajectory(x_start=x_start, n_steps=steps)]]
    return [_mean_chunks(model, x_start, steps)]


def _mean_chunks(model, x_start, steps: int) -> Iterator[np.ndarray]:
    """`GPDM.simulate` of ``steps`` points in chunks of `CHUNK_STEPS`."""
    history = np.atleast_2d(x_start)
    for done in range(0, steps, CHUNK_STEPS):
        X = model.simulate(history, min(CHUNK_STEPS, steps - done))
        history = np.vstack([history, X])[-model.order :]
        yield X


def _generate(args: argparse.Namespace) -> int:
    files.output_kind(args.output)
    n = 1 if args.method != "hmc" else 4 if args.samples is None else max(args.samples, 1)
    paths = [files.numbered(args.output, k, n) for k in range(1, n + 1)]
    _check_outputs(_motion_outputs(args.output, n), args.model)
    saved = load_file(args.model)
    model = saved.model
    for path in paths:
        _room(path, args.steps, saved, "--steps")
    x_start = start_state(model.X_[0], args.start, model.order)
    terms = dict(n_steps="--steps", X_init="--steps", X="--steps", n_samples="--samples")
    keep = report.checked_frames(args.steps)
    with _in_option_terms(**terms):
        trajectories = generate_latents(
            model, x_start, args.steps, args.method, args.samples, args.seed
        )
        posed = [_PosesKeepingTail(model, chunks, keep) for chunks in trajectories]
        outputs = [Output(path, args.steps, p) for path, p in zip(paths, posed, strict=True)]
        files.write_outputs(outputs, saved.encoder, saved.channels)
    rate = saved.metadata["encoder"]["fps"] if saved.encoder is not None else None
    checks = _generation_checks(model, [p.tail for p in posed], args.method, rate)
    for path, (summary, warning) in zip(paths, checks, strict=True):
        written = ", ".join(map(str, files.motion_files(path)))
        print(f"wrote {written}: {args.steps} generated frames ({args.method}){summary}")
        if warning:
            warnings.warn(f"{path}: {warning}", stacklevel=1)
    return 0


class _PosesKeepingTail:
    """The poses (the map's mean) of latent ``chunks``, one array per chunk, as they are
    iterated; afterwards ``tail`` holds their last ``keep`` rows ``(≤ keep, D)`` (a copy, so
    no chunk stays alive), for `gpdm.report.generation_check`."""

    def __init__(self, model, chunks: Iterable[np.ndarray], keep: int) -> None:
        self.model, self.chunks, self.keep = model, chunks, keep
        self.tail = np.empty((0, 0))

    def __iter__(self) -> Iterator[np.ndarray]:
        for X in self.chunks:
            P = self.model.reconstruct(X)[0]
            if self.keep:
                kept = self.tail.reshape(-1, P.shape[1])
                self.tail = np.vstack([kept, P[-self.keep :]])[-self.keep :].copy()
            yield P


def _generation_checks(
    model, tails: list[np.ndarray], method: str, rate: float | None
) -> list[tuple[str, str | None]]:
    """``("; " + summary, warning)`` of `gpdm.report.generation_check` at ``rate`` frames per
    second for each array of generated poses in ``tails`` (the training poses built once, if
    needed); ``("", None)`` for an empty one, too short to check (`gpdm.report.checked_frames`)."""
    reference = scores.training_poses(model.state_) if any(len(t) for t in tails) else []
    out = []
    for tail in tails:
        if len(tail) == 0:
            out.append(("", None))
        else:
            summary, warning = report.generation_check(model, reference, tail, method, rate)
            out.append((f"; {summary}", warning))
    return out


# ----------------------------------------------------------------- forecast, fill


def _forecast(args: argparse.Namespace) -> int:
    files.output_kind(args.output)
    _check_outputs(_motion_outputs(args.output), args.model, args.motion, args.asf)
    saved = load_file(args.model)
    given = _model_input(args.motion, args.asf, saved)
    if args.horizon < 1:
        raise InputError(f"--horizon: expected a positive number of frames, got {args.horizon}")
    T, step = len(given.frames), given.step
    _room(args.output, args.horizon + (T if args.with_observed else 0), saved, "--horizon")
    last = (len(given.Y) - 1) * step  # the input frame of the last model-rate frame
    ahead = -(-(T - 1 + args.horizon - last) // step)  # model-rate frames to reach the horizon
    options = dict(optimize=args.optimize, samples=args.samples, seed=args.seed)
    with _in_option_terms(horizon="--horizon", Y_observed=args.motion, samples="--samples"):
        Y_new = np.asarray(saved.model.forecast(given.Y, ahead, **options))
    Y = np.vstack([given.Y, Y_new])
    start = _root_start(given.at_model_rate(), saved.encoder)
    if step == 1:
        skip = 0 if args.with_observed else T
        written = _write(args.output, Y, saved, start=start, skip=skip)
    else:
        times = np.concatenate([np.arange(T), last + step * np.arange(1, ahead + 1)])
        rows = np.vstack([given.frames, _model_rows(saved, given, Y, start)[len(given.Y) :]])
        first = 0 if args.with_observed else T - 1
        wanted = _interpolated(times, rows, np.arange(first, T + args.horizon))
        written = _write_input_rate(args.output, saved, given, wanted, skip=int(first > 0))
    print(
        f"wrote {', '.join(map(str, written))}: {args.horizon} forecast frames after {T} observed"
    )
    return 0


def _fill(args: argparse.Namespace) -> int:
    files.output_kind(args.output)
    _check_outputs(_motion_outputs(args.output), args.model, args.motion, args.asf)
    saved = load_file(args.model)
    given = _model_input(args.motion, args.asf, saved)
    T, step = len(given.frames), given.step
    lost = _mask(args.missing, T)
    mask = lost[::step]
    filled = np.asarray(saved.model.fill_missing(given.Y, mask, encoder=saved.encoder))
    start = _root_start(given.at_model_rate(), saved.encoder, filled, mask)
    decoded = _model_rows(saved, given, filled, start, observed=mask)
    rows = given.frames.copy()
    at = np.flatnonzero(mask) * step
    rows[at] = decoded[mask]
    known = ~lost
    known[at] = True
    rows = _interpolated(np.flatnonzero(known), rows[known], np.arange(T))
    written = _write_input_rate(args.output, saved, given, rows, skip=0)
    before = (mask if saved.encoder is None else saved.encoder.missing_frames(mask)) & ~mask
    if step > 1:
        extra = (
            f" ({int(mask.sum())} at the model's rate, 1 frame in {step}; the rest interpolated)"
        )
    else:
        extra = f" (and the root velocity of {int(before.sum())} before)" if before.any() else ""
    print(f"wrote {', '.join(map(str, written))}: {int(lost.sum())} of {T} frames filled in{extra}")
    return 0


# ----------------------------------------------------------------- plot, animate


PLOT_KINDS = ("latent", "variance", "history", "poses")
IMAGE_TYPES = (".png", ".pdf", ".svg")
#: memory a picture takes per pixel while drawn and saved (RGBA buffer and copies), about
PIXEL_BYTES = 16
#: memory matplotlib takes per drawn point of a generated trajectory, about
POINT_BYTES = 1000


def _image_path(path: str) -> Path:
    path = Path(path)
    if path.suffix.lower() not in IMAGE_TYPES:
        raise InputError(
            f"{path}: unknown image type {path.suffix or '(no extension)'!r}; expected one of "
            f"{', '.join(IMAGE_TYPES)}"
        )
    return path


def save_figure(fig, path: Path) -> None:
    """Save a matplotlib figure atomically, its format from the extension."""
    from .atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lower()[1:])


def draw_plot(saved, kind: str, fig, steps: int = 0) -> None:
    """Draw plot ``kind`` of a loaded model file on an empty matplotlib figure."""
    from . import plots

    model = saved.model
    d = model.X_[0].shape[1]
    if kind == "latent":
        generated = None
        if steps > 0:
            x0 = start_state(model.X_[0], "last", model.order)
            generated = model.simulate(x0, steps)
        ax = fig.add_subplot(projection="3d" if d >= 3 else None)
        plots.latent_trajectories(model.X_, generated, ax=ax)
    elif kind == "variance":
        pairs = [(0, 1), (0, 2), (1, 2)] if d >= 3 else [(0, 1)]
        if d < 2:
            raise InputError("--kind variance needs a latent space of at least 2 dimensions")
        for k, dims in enumerate(pairs, start=1):
            plots.reconstruction_variance(model, dims=dims, ax=fig.add_subplot(1, len(pairs), k))
    elif kind == "history":
        if len(model.history_) == 0:
            raise InputError("this model file has no fit history (it was not made by fit)")
        plots.objective_history(model.history_, ax=fig.add_subplot())
    else:
        if saved.encoder is None:
            raise InputError("--kind poses needs a model trained on motion files (AMC or BVH)")
        motion = saved.encoder.inverse_transform(model.Y_[0] + model.mean_)
        plots.poses(motion, ax=fig.add_subplot(projection="3d"))


def _plot(args: argparse.Namespace) -> int:
    from matplotlib.figure import Figure

    path = _image_path(args.output)
    _check_outputs([path], args.model)
    check_size(
        args.width * args.height, PIXEL_BYTES, f"--width {args.width} --height {args.height}"
    )
    check_size(args.steps, POINT_BYTES, "--steps")
    saved = load_file(args.model)
    fig = Figure(figsize=(args.width / args.dpi, args.height / args.dpi), dpi=args.dpi)
    with _in_option_terms(n_steps="--steps"):
        draw_plot(saved, args.kind, fig, steps=args.steps)
    fig.tight_layout()
    save_figure(fig, path)
    print(f"wrote {path}: {args.kind} plot, {args.width}x{args.height} pixels")
    return 0


def _animation_motions(args: argparse.Namespace) -> list:
    saved = load_file(args.model) if args.model else None
    motions = []
    for path in args.motion:
        source = files.read_input(path, args.asf).subsample(args.subsample)
        if source.motion is None:
            if saved is None or saved.encoder is None:
                raise InputError(
                    f"{path}: a pose matrix has no skeleton; pass --model MODEL (trained on "
                    "motion files) to decode it, or animate a BVH or AMC file"
                )
            source = Source(source.path, motion=saved.encoder.inverse_transform(source.Y))
        motions.append(source.motion)
    return motions


def _animate(args: argparse.Namespace) -> int:
    from .plots import animate

    files.check_suffix(args.output, (".gif", ".mp4"), "animation")
    _check_outputs([args.output], args.motion, args.asf, args.model)
    motions = _animation_motions(args)
    titles = args.titles.split(",") if args.titles else [Path(p).stem for p in args.motion]
    n = animate(motions, args.output, titles=titles, fps=args.fps)
    print(f"wrote {args.output}: {n} frames, {len(motions)} motion(s) side by side")
    return 0


# ----------------------------------------------------------------- info


def _info(args: argparse.Namespace) -> int:
    print(report.format_info(load_file(args.model), args.model))
    return 0


# ----------------------------------------------------------------- demo


def _demo_motion(args: argparse.Namespace):
    """``(motion, description)`` for the demo's data source."""
    from .datasets import cmu, synthetic_walk
    from .mocap import load_amc

    if (args.amc is None) != (args.asf is None):
        raise InputError("--amc and --asf go together: pass both, or neither")
    if args.cmu and args.amc:
        raise InputError("give either --cmu TRIAL or --amc FILE --asf FILE, not both")
    if args.cmu:
        return cmu(args.cmu).subsample(2), f"CMU trial {args.cmu} at 60 Hz"
    if args.amc:
        return load_amc(args.asf, args.amc).subsample(2), f"{args.amc} at 60 Hz"
    walk = synthetic_walk(n_frames=args.frames, fps=60.0, seed=args.seed)
    return walk, "the built-in synthetic walk at 60 Hz"


def _demo(args: argparse.Namespace) -> int:
    from matplotlib.figure import Figure

    from . import plots
    from .io import save_model
    from .mocap import PoseEncoder

    out = _output_folder(args.output, "the demo")
    paths = {name: out / name for name in ("walk.gpdm", "generated.bvh", "walk.gif", "latent.png")}
    _check_outputs(list(paths.values()), args.amc, args.asf)
    motion, description = _demo_motion(args)
    encoder = PoseEncoder(preset="nips62")
    Y = encoder.fit_transform(motion)
    print(f"gpdm demo: {description}, {Y.shape[0]} frames of {Y.shape[1]} channels")
    model, seconds = run_fit(
        [Y], max_iter=args.max_iter, seed=args.seed, label="gpdm demo", rate=motion.fps
    )
    print(report.fit_summary(model, [Y], seconds))
    X_new = model.simulate(start_state(model.X_[0], "last", model.order), len(Y))
    Y_new, _ = model.reconstruct(X_new)
    keep = report.checked_frames(len(Y_new))
    [(summary, warning)] = _generation_checks(
        model, [Y_new[len(Y_new) - keep :]], "mean", motion.fps
    )
    generated = encoder.inverse_transform(Y_new)

    save_model(paths["walk.gpdm"], model.state_, encoder, extra={"subsample": 1})
    files.write_poses(paths["generated.bvh"], Y_new, encoder)
    plots.animate([motion, generated], paths["walk.gif"], titles=["training", "generated"])
    fig = Figure(figsize=(6.4, 5.6), dpi=100)
    plots.latent_trajectories(model.X_, X_new, ax=fig.add_subplot(projection="3d"))
    fig.tight_layout()
    save_figure(fig, paths["latent.png"])
    print(
        f"wrote into {out}/:\n"
        f"  {paths['walk.gpdm'].name:<14} the learned model (gpdm info {paths['walk.gpdm']})\n"
        f"  {paths['generated.bvh'].name:<14} {len(Y)} frames of new motion from the model's "
        f"mean dynamics (opens in Blender){summary}\n"
        f"  {paths['walk.gif'].name:<14} stick figures: the training motion (blue) beside the "
        "generated one (red)\n"
        f"  {paths['latent.png'].name:<14} the 3-D latent space: training trajectory (blue, "
        "arrows give time) and the generated one (red)"
    )
    if warning:
        warnings.warn(f"{paths['generated.bvh']}: {warning}", stacklevel=1)
    return 0


# ----------------------------------------------------------------- parser


FIT_EXAMPLES = """examples:
  gpdm fit walk.bvh -o walk.gpdm
  gpdm fit 07_01.amc 07_02.amc --asf 07.asf --subsample 2 --encoding wang50 -o walks.gpdm
  gpdm fit 64_01.amc 64_02.amc --asf 64.asf --subsample 4 --root-rotation rotvec -o golf.gpdm
  gpdm fit poses.csv --dynamics rbf --order 2 --balance auto --max-iter 500 -o poses.gpdm
  gpdm fit 07_01.amc --asf 07.asf --missing 40:90 -o gappy.gpdm   (frames 0-based, stop excluded)
"""
FIT_EACH_EXAMPLES = """examples:
  gpdm fit-each 35/ --subsample 4 --jobs 2 -o models/        (models/35_01.gpdm, ...)
  gpdm fit-each '07/*.amc' --asf 07.asf --scheduler tcp://host:8786 -o models/
"""
SEARCH_EXAMPLES = """examples:
  gpdm search 07/ --subsample 2 --grid latent_dim=2,3,4 --grid dynamics=linear+rbf,rbf -o sel/
  gpdm search walk.bvh --grid learning=map,balanced --score fill,forecast --jobs 2 -o sel/
  gpdm search '35/*.amc' --grid inducing=32,64 --scheduler tcp://host:8786 -o sel/
"""
GENERATE_EXAMPLES = """examples:
  gpdm generate walk.gpdm --steps 300 -o new.bvh
  gpdm generate walk.gpdm --steps 200 --start first --method optimize -o new.amc  (+ new.asf)
  gpdm generate walk.gpdm --steps 100 --method hmc --samples 4 --seed 1 -o sample.csv
"""
FORECAST_EXAMPLES = """examples:
  gpdm forecast walk.gpdm start.bvh --horizon 60 -o future.bvh
  gpdm forecast walk.gpdm 07_03.amc --asf 07.asf --horizon 60 --with-observed -o both.bvh
  gpdm forecast walk.gpdm start.bvh --horizon 60 --samples 0 -o mean-path.bvh
"""
FILL_EXAMPLES = """examples:
  gpdm fill walk.gpdm gappy.bvh --missing 40:90 -o filled.bvh
  gpdm fill poses.gpdm poses.csv --missing 10:20,50:60 -o filled.csv
"""
PLOT_EXAMPLES = """examples:
  gpdm plot walk.gpdm -o latent.png                  (latent trajectories, as the paper)
  gpdm plot walk.gpdm --kind latent --steps 300 -o latent.png   (+ a generated run, red)
  gpdm plot walk.gpdm --kind variance -o variance.png           (-ln sigma^2 slices, Fig. 2c)
  gpdm plot walk.gpdm --kind history -o history.png
  gpdm plot walk.gpdm --kind poses --width 1200 --height 500 -o poses.png
"""
ANIMATE_EXAMPLES = """examples:
  gpdm animate walk.bvh new.bvh -o compare.gif
  gpdm animate 07_01.amc --asf 07.asf --subsample 2 --fps 30 -o walk.mp4   (needs ffmpeg)
  gpdm animate new.csv --model walk.gpdm --titles generated -o new.gif
"""
DEMO_EXAMPLES = """examples:
  gpdm demo                       (offline, the built-in synthetic walk; about 10 s)
  gpdm demo -o out --cmu 07_01    (a CMU walk; downloads it unless GPDM_CMU_DIR has it)
  gpdm demo --amc 07_01.amc --asf 07.asf
"""


def _subparser(sub, name: str, help: str, examples: str, run) -> argparse.ArgumentParser:
    parser = sub.add_parser(
        name, help=help, description=help, epilog=examples, formatter_class=_formatter
    )
    parser.set_defaults(run=run)
    return parser


def _add_fit(sub) -> None:
    p = _subparser(sub, "fit", "learn a GPDM from motion files", FIT_EXAMPLES, _fit)
    _add_model_options(p, "each file a sequence of one model")
    p.add_argument(
        "--missing",
        action="append",
        metavar="FRAMES",
        help="missing frames, e.g. 40:90 or 2@10:20 for the second motion (repeatable)",
    )
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write")


def _add_fit_each(sub) -> None:
    p = _subparser(
        sub, "fit-each", "learn one GPDM per motion file, in parallel", FIT_EACH_EXAMPLES, _fit_each
    )
    _add_model_options(p, "one model each, with the same settings")
    _add_engine_options(p)
    p.add_argument(
        "-o", "--output", required=True, metavar="DIR", help="folder for the NAME.gpdm files"
    )


def _add_search(sub) -> None:
    p = _subparser(
        sub, "search", "fit a grid of settings and pick the best", SEARCH_EXAMPLES, _search
    )
    _add_model_options(p, "the sequences of every model; their ends are held out")
    p.add_argument(
        "--grid",
        action="append",
        metavar="NAME=V1,V2",
        help="a setting (Python name, e.g. latent_dim, dynamics, order, learning, inducing) "
        "and its values; repeatable, the grid is every combination",
    )
    p.add_argument(
        "--score",
        default="forecast",
        metavar="S1,S2",
        help="forecast, fill, generation, or several (all reported, the first ranks); "
        "default forecast",
    )
    p.add_argument(
        "--validation",
        type=float,
        default=0.25,
        metavar="F",
        help="fraction held out at the end of each sequence (default 0.25)",
    )
    p.add_argument("--horizon", type=_count(1), default=8, help="forecast: frames ahead")
    p.add_argument("--window", type=_count(1), default=10, help="forecast: frames seen")
    p.add_argument("--gap", type=_count(1), help="fill: missing frames per gap (default 62%%)")
    _add_engine_options(p)
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DIR",
        help="folder for results.csv, results.md, scores.png, best.gpdm (and search.jsonl, "
        "which a rerun resumes from)",
    )


def _add_engine_options(p) -> None:
    p.add_argument(
        "--jobs", type=int, default=1, metavar="N", help="local processes (-1 = one per core)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="a Dask scheduler such as tcp://host:8786 (pip install 'gpdm[dask]'), or ray",
    )


def _add_model_options(p, what: str) -> None:
    """The inputs and model settings of fit, fit-each and search (`_settings`)."""
    p.add_argument(
        "motion",
        nargs="+",
        metavar="MOTION",
        help=f"AMC, BVH, CSV or NPY files, folders of them or patterns such as '35/*.amc' ({what})",
    )
    p.add_argument("--asf", metavar="SKEL", help="the ASF skeleton of AMC inputs")
    p.add_argument("--subsample", type=int, default=1, metavar="K", help="keep every K-th frame")
    p.add_argument(
        "--encoding",
        choices=tuple(PRESETS),
        default="nips62",
        help="pose channels: NIPS'05 62 (default), TPAMI 50, or all (non-CMU skeletons)",
    )
    p.add_argument(
        "--root-rotation",
        choices=ROOT_ROTATIONS,
        default="euler",
        help="root orientation as Euler angles (default) or as a rotation vector from the mean "
        "orientation (smooth near the Euler singularity, e.g. CMU subject 64; see docs/mocap.md)",
    )
    p.add_argument("--latent-dim", type=int, default=3, metavar="D", help="latent dimension")
    p.add_argument(
        "--dynamics", choices=("linear+rbf", "rbf", "linear", "none"), default="linear+rbf"
    )
    p.add_argument("--order", type=int, choices=(1, 2), default=1, help="dynamics order")
    p.add_argument("--velocity", action="store_true", help="dynamics predict velocities")
    p.add_argument(
        "--learning",
        choices=LEARNINGS,
        help="map (the NIPS paper), balanced (TPAMI's B-GPDM), fixed (TPAMI's fixed "
        "dynamics), two_stage (TPAMI's two-stage MAP) or well_posed (a posterior with a "
        "finite maximum; docs/model.md); default: the one the options below imply, else the "
        "default learning",
    )
    p.add_argument(
        "--dynamics-floor",
        type=_positive,
        metavar="F",
        help=f"with --learning well_posed: the floor of the dynamics noise std, as a fraction "
        f"of the mean latent step (default {DYNAMICS_FLOOR:g})",
    )
    p.add_argument(
        "--map-floor",
        type=_positive,
        metavar="F",
        help=f"with --learning well_posed: the floor of the map noise std, as a fraction of "
        f"the standardised signal (default {MAP_FLOOR:g})",
    )
    p.add_argument(
        "--dynamics-choice",
        choices=DYNAMICS_CHOICES,
        help="with --learning well_posed: learned (α learned), held or tpami (α held at a "
        "small dynamics noise: TPAMI's fixed values with noise precision 1e4, or TPAMI's own), "
        "or auto (the default: fit them in that order, keep the first whose generation from "
        "the last frame keeps to the training motion's pace and poses; docs/default-learning.md)",
    )
    p.add_argument(
        "--back-constraint",
        choices=BACK_CONSTRAINTS,
        help="linear: each observed frame's latent point is a linear function of its pose, so "
        "the cycles of a motion stay together (default with well_posed); none: every point "
        "free (the paper; default with the other learnings)",
    )
    p.add_argument(
        "--constant-channels",
        choices=CONSTANT_CHANNELS,
        help="omit: channels that never move stay out of the map term (default with "
        "well_posed and two_stage); keep: every channel counts (the reference implementation; "
        "default with the other learnings)",
    )
    p.add_argument(
        "--balance",
        type=_balance,
        metavar="auto|X",
        help="with --learning balanced: the dynamics weight (default auto = D/d)",
    )
    p.add_argument(
        "--fix-dynamics",
        type=_alpha_values,
        metavar="A1,A2,..",
        help="with --learning fixed: the dynamics hyperparameters to hold, paper order "
        "(default TPAMI's 0.009,0.2,0.001,1e6 for linear+rbf)",
    )
    p.add_argument(
        "--bounds",
        type=_bounds,
        default=(1e-6, 1e6),
        metavar="LOW:HIGH",
        help="box for the learned hyperparameters (default 1e-6:1e6; 1e-6:1e4 with "
        "--balance auto fills long gaps best, see docs/missing.md)",
    )
    p.add_argument(
        "--inducing",
        type=_count(1),
        metavar="M",
        help="a sparse model with M inducing points per GP: time linear in the frames, for "
        "long or many motions (default: the exact model; see docs/sparse.md)",
    )
    p.add_argument(
        "--sparse-method",
        choices=SPARSE_METHODS,
        help=f"with --inducing: Titsias's variational bound (vfe) or DTC (default "
        f"vfe under --learning well_posed, {DEFAULT_SPARSE_METHOD} under the others; "
        "docs/sparse.md)",
    )
    _add_max_iter(p)
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of random choices")


def _add_generate(sub) -> None:
    p = _subparser(sub, "generate", "new motion from a model", GENERATE_EXAMPLES, _generate)
    p.add_argument("model", metavar="MODEL")
    p.add_argument("--steps", type=_count(1), required=True, metavar="N", help="frames to generate")
    p.add_argument(
        "--start",
        default="last",
        metavar="last|first|FRAME",
        help="start at this frame of the first training sequence (default last)",
    )
    p.add_argument(
        "--method",
        choices=("mean", "optimize", "hmc"),
        default="mean",
        help="mean prediction, optimised trajectory (Sec. 3.2) or HMC samples",
    )
    p.add_argument(
        "--samples", type=_count(2), metavar="K", help="HMC samples, K >= 2 (K files; default 4)"
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the HMC sampler")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help=".bvh .amc .csv .npy")


def _add_model_input(p) -> None:
    p.add_argument("model", metavar="MODEL")
    p.add_argument("motion", metavar="MOTION", help="AMC, BVH, CSV or NPY")
    p.add_argument("--asf", metavar="SKEL", help="the ASF skeleton of an AMC input")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help=".bvh .amc .csv .npy")


def _add_forecast(sub) -> None:
    p = _subparser(sub, "forecast", "continue a motion", FORECAST_EXAMPLES, _forecast)
    _add_model_input(p)
    p.add_argument(
        "--horizon", type=_count(1), required=True, metavar="H", help="frames to forecast"
    )
    p.add_argument("--with-observed", action="store_true", help="write observed frames too")
    p.add_argument(
        "--samples",
        type=_count(0),
        metavar="K",
        help="latent paths the forecast poses are averaged over (default 256; 0: mean-prediction)",
    )
    p.add_argument("--seed", type=_count(0), default=0, metavar="S", help="seed of the paths")
    p.add_argument(
        "--optimize", action="store_true", help="optimise the mean-prediction (Sec. 3.3)"
    )


def _add_fill(sub) -> None:
    p = _subparser(sub, "fill", "fill in missing frames of a motion", FILL_EXAMPLES, _fill)
    _add_model_input(p)
    p.add_argument("--missing", required=True, metavar="FRAMES", help="e.g. 40:90 or 10:20,50")


def _add_plot(sub) -> None:
    p = _subparser(sub, "plot", "draw a picture of a model", PLOT_EXAMPLES, _plot)
    p.add_argument("model", metavar="MODEL")
    p.add_argument("--kind", choices=PLOT_KINDS, default="latent")
    p.add_argument(
        "--steps", type=_count(0), default=0, metavar="N", help="latent: add N generated"
    )
    p.add_argument("--width", type=_count(1), default=800, help="pixels")
    p.add_argument("--height", type=_count(1), default=600, help="pixels")
    p.add_argument("--dpi", type=_count(1), default=100)
    p.add_argument("-o", "--output", required=True, metavar="PNG", help=".png .pdf .svg")


def _add_animate(sub) -> None:
    p = _subparser(sub, "animate", "stick-figure animation of motions", ANIMATE_EXAMPLES, _animate)
    p.add_argument("motion", nargs="+", metavar="MOTION", help="BVH, AMC, or CSV/NPY with --model")
    p.add_argument("--asf", metavar="SKEL", help="the ASF skeleton of AMC inputs")
    p.add_argument("--model", metavar="MODEL", help="decode CSV/NPY poses with this model")
    p.add_argument("--subsample", type=int, default=1, metavar="K", help="keep every K-th frame")
    p.add_argument("--fps", type=float, help="frames per second (default min(rate, 30))")
    p.add_argument("--titles", metavar="A,B,..", help="panel titles (default: file names)")
    p.add_argument("-o", "--output", required=True, metavar="GIF|MP4")


def _add_info(sub) -> None:
    examples = "example:\n  gpdm info walk.gpdm\n"
    p = _subparser(sub, "info", "settings and hyperparameters of a model", examples, _info)
    p.add_argument("model", metavar="MODEL")


def _add_max_iter(p) -> None:
    p.add_argument(
        "--max-iter",
        type=_count(1),
        default=None,
        metavar="N",
        help=f"most L-BFGS iterations (default the library's: {WELL_POSED_MAX_ITER} for "
        f"well_posed, which stops at its optimum, {MAX_ITER} for the others)",
    )


def _add_demo(sub) -> None:
    p = _subparser(sub, "demo", "fit, generate and draw a walk (offline)", DEMO_EXAMPLES, _demo)
    p.add_argument("-o", "--output", default="gpdm-demo", metavar="DIR", help="output folder")
    p.add_argument("--cmu", metavar="TRIAL", help="a CMU trial such as 07_01 instead")
    p.add_argument("--amc", metavar="FILE", help="an AMC file instead (with --asf)")
    p.add_argument("--asf", metavar="FILE", help="its ASF skeleton")
    p.add_argument("--frames", type=int, default=160, help="frames of the synthetic walk")
    _add_max_iter(p)
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the synthetic walk")


def build_parser() -> argparse.ArgumentParser:
    """The ``gpdm`` argument parser with all subcommands."""
    parser = _Parser(
        prog="gpdm",
        description="Gaussian Process Dynamical Models for motion capture.",
        epilog="run 'gpdm COMMAND --help' for a command's options and examples",
    )
    parser.add_argument("--version", action="version", version=f"gpdm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_fit, _add_fit_each, _add_search, _add_generate, _add_forecast, _add_fill):
        add(sub)
    _add_plot(sub)
    _add_animate(sub)
    _add_info(sub)
    _add_demo(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"gpdm: warning: {_one_line(message)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gpdm`` command; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        try:
            with interrupt_policy():
                try:
                    return args.run(args)
                except Exception:
                    check_interrupted()  # an interrupt that JAX wrapped in an error of its own
                    raise
        except (InputError, OSError, np.linalg.LinAlgError) as exc:
            print(f"gpdm {args.command}: error: {_one_line(exc)}", file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt as exc:
            print(
                f"gpdm {args.command}: interrupted; no output was replaced or left half-written",
                file=sys.stderr,
            )
            status = exc.status if isinstance(exc, Interrupted) else EXIT_INTERRUPTED
            end_interrupted_command(status)
            return status
        except Exception:
            traceback.print_exc()
            print(
                f"gpdm {args.command}: internal error (a bug in gpdm, not in your input); please "
                "report it with the command line and the traceback above",
                file=sys.stderr,
            )
            return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())
