"""Pictures of GPDMs: latent trajectories, variance, objective history, poses, search scores.

matplotlib is imported inside the functions, never when gpdm is imported, and no function
changes matplotlib's global state (style, rcParams, backend). Each plotting function takes an
optional ``ax`` and returns the axes it drew on; without one it opens a new pyplot figure
(for notebooks and scripts; pass axes of a `matplotlib.figure.Figure` to stay off pyplot, as
the ``gpdm`` command does). `animate` writes a GIF (Pillow) or MP4 (ffmpeg) file.

Motion capture data are Y-up; 3-D pose plots show the data's (z, x, y) on matplotlib's
(x, y, z) axes (a rotation, so left and right stay as they are), so up is up on screen.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError
from .mocap import Motion

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .model import GPDM

TRAINING = "tab:blue"
GENERATED = "tab:red"
SAMPLES = "tab:green"


def _new_axes(ax: Axes | None, three_d: bool) -> Axes:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    fig = plt.figure()
    return fig.add_subplot(projection="3d" if three_d else None)


def _as_list(X) -> list[np.ndarray]:
    if X is None:
        return []
    items = list(X) if isinstance(X, list | tuple) else [X]
    return [np.asarray(a, dtype=np.float64) for a in items]


# ----------------------------------------------------------------- latent space


def latent_trajectories(
    X: np.ndarray | Sequence[np.ndarray],
    generated: np.ndarray | Sequence[np.ndarray] | None = None,
    samples: np.ndarray | None = None,
    *,
    arrows: int = 12,
    ax: Axes | None = None,
) -> Axes:
    """Latent trajectories as the paper's figures: training blue with arrows, generated red.

    Training lines are drawn wide and half transparent under the thin generated ones, so a
    generated run that retraces the training loop (as mean-prediction often does) shows both.

    Args:
        X: training latent points, ``(T, d)`` or a list of them (``model.X_``).
        generated: mean-prediction trajectories ``(n, d)`` (or a list), drawn red.
        samples: sampled trajectories ``(n_samples, n, d)``, drawn green.
        arrows: about this many arrows per training sequence point along time.
        ax: axes to draw on (3-D axes when ``d >= 3``); the first three dimensions are drawn.

    Returns:
        the axes.
    """
    train = _as_list(X)
    d = train[0].shape[1]
    if d < 2:
        raise InputError(f"latent_trajectories needs d >= 2 latent dimensions, got d = {d}")
    k = min(d, 3)
    ax = _new_axes(ax, k == 3)
    everything = np.concatenate(
        [a[:, :k] for a in train + _as_list(generated)]
        + ([] if samples is None else [np.reshape(samples, (-1, d))[:, :k]])
    )
    size = float(np.ptp(everything, axis=0).max()) or 1.0
    for i, a in enumerate(train):
        label = "training" if i == 0 else None
        ax.plot(*a[:, :k].T, color=TRAINING, lw=3.0, alpha=0.5, label=label)
        step = max(1, len(a) // arrows)
        base, tip = a[:-1:step, :k], a[1::step, :k]
        direction = tip - base
        norm = np.linalg.norm(direction, axis=1, keepdims=True)
        direction = direction / np.where(norm > 0, norm, 1.0) * 0.06 * size
        if k == 3:
            ax.quiver(*base.T, *direction.T, color=TRAINING, arrow_length_ratio=0.5, lw=1.0)
        else:
            ax.quiver(*base.T, *direction.T, color=TRAINING, angles="xy", scale_units="xy", scale=1)
    if samples is not None:
        for j, s in enumerate(np.asarray(samples, dtype=np.float64)):
            label = "samples" if j == 0 else None
            ax.plot(*s[:, :k].T, color=SAMPLES, lw=0.7, alpha=0.6, label=label)
    for j, g in enumerate(_as_list(generated)):
        ax.plot(*g[:, :k].T, color=GENERATED, lw=1.0, label="generated" if j == 0 else None)
    for name, axis in zip("xyz", range(k), strict=False):
        getattr(ax, f"set_{name}label")(f"$x_{axis + 1}$")
    ax.legend(loc="upper left", fontsize="small")
    return ax


def reconstruction_variance(
    model: GPDM,
    *,
    dims: tuple[int, int] = (0, 1),
    resolution: int = 60,
    margin: float = 0.2,
    ax: Axes | None = None,
) -> Axes:
    """−ln σ²_Y of the map over a slice of the latent space (the paper's Fig. 2c).

    The slice spans latent dimensions ``dims`` over the training points' bounding box
    (widened by ``margin`` of its size on each side); the other dimensions are held at the
    training points' mean. Bright means confident reconstruction (low variance). The training
    trajectories are drawn on top, projected onto the slice.

    Args:
        model: a fitted `GPDM` (uses ``model.X_`` and ``model.reconstruct``).
        dims: the two latent dimensions the slice spans.
        resolution: grid points per side.
        margin: widening of the bounding box, as a fraction of its size.
        ax: 2-D axes to draw on.

    Returns:
        the axes (its image is ``ax.images[0]``, values −ln σ² of shape
        ``(resolution, resolution)``).
    """
    X = np.concatenate(model.X_)
    d = X.shape[1]
    i, j = dims
    if not (0 <= i < d and 0 <= j < d and i != j):
        raise InputError(
            f"dims: expected two different latent dimensions below d = {d}, got {dims}"
        )
    ax = _new_axes(ax, False)
    low, high = X.min(axis=0), X.max(axis=0)
    pad = margin * (high - low)
    gi = np.linspace(low[i] - pad[i], high[i] + pad[i], resolution)
    gj = np.linspace(low[j] - pad[j], high[j] + pad[j], resolution)
    grid = np.tile(X.mean(axis=0), (resolution * resolution, 1))
    A, B = np.meshgrid(gi, gj)
    grid[:, i], grid[:, j] = A.ravel(), B.ravel()
    _, variance = model.reconstruct(grid)
    image = -np.log(np.asarray(variance).reshape(resolution, resolution))
    shown = ax.imshow(
        image,
        origin="lower",
        extent=(gi[0], gi[-1], gj[0], gj[-1]),
        aspect="auto",
        cmap="gray",
        interpolation="bilinear",
    )
    ax.figure.colorbar(shown, ax=ax, label=r"$-\ln \sigma^2_Y$")
    for a in model.X_:
        ax.plot(a[:, i], a[:, j], color=TRAINING, lw=0.8)
    ax.set_xlabel(f"$x_{i + 1}$")
    ax.set_ylabel(f"$x_{j + 1}$")
    return ax


def objective_history(history: Sequence[float] | np.ndarray, *, ax: Axes | None = None) -> Axes:
    """The negative log posterior after each L-BFGS iteration (``model.history_``)."""
    history = np.asarray(history, dtype=np.float64)
    if history.ndim != 1 or history.size == 0:
        raise InputError(f"history: expected a non-empty 1-D array, got shape {history.shape}")
    ax = _new_axes(ax, False)
    ax.plot(np.arange(history.size), history, color=TRAINING)
    ax.set_xlabel("iteration")
    ax.set_ylabel(r"$-\ln p(X, \bar\alpha, \bar\beta \mid Y)$")
    ax.grid(alpha=0.3)
    return ax


def search_scores(records: Sequence[dict], names: Sequence[str], score: str, fig) -> list:
    """A search's ``score`` against each setting in ``names``: one panel per setting, one
    point per fit (a failed fit, NaN, is left out), the best fit as a star.

    ``records`` are `gpdm.search.SearchResult.records`; ``fig`` a matplotlib ``Figure``.
    Returns the panels' axes.
    """
    values = np.array([r.get(score, np.nan) for r in records], dtype=np.float64)
    finite = np.isfinite(values)
    best = int(np.nanargmin(values)) if finite.any() else None
    axes = fig.subplots(1, max(len(names), 1), sharey=True, squeeze=False)[0]
    for ax, name in zip(axes, names):
        levels = list(dict.fromkeys(str(r.get(name)) for r in records))
        x = np.array([levels.index(str(r.get(name))) for r in records], dtype=np.float64)
        ax.scatter(x[finite], values[finite], color=TRAINING, alpha=0.7)
        if best is not None:
            ax.scatter([x[best]], [values[best]], marker="*", s=200, color=GENERATED)
        ax.set_xticks(range(len(levels)), levels, rotation=30, ha="right")
        ax.set_xlabel(name)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"{score} (lower is better)")
    fig.tight_layout()
    return list(axes)


# ----------------------------------------------------------------- poses


def _screen(points: np.ndarray) -> np.ndarray:
    """Data coordinates (x, y up, z) → matplotlib's (x, y, z up): (z, x, y)."""
    return points[..., [2, 0, 1]]


def _bone_segments(motion: Motion, positions: np.ndarray) -> np.ndarray:
    """``(T, n_bones, 2, 3)`` screen-coordinate bone segments of ``positions (T, P, 3)``."""
    bones = np.array(motion.skeleton.bones)
    return _screen(positions[:, bones])


def _equal_box(ax, centre: np.ndarray, half: float) -> None:
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1), zoom=1.4)


def poses(
    motion: Motion, frames: Sequence[int] | None = None, *, n: int = 6, ax: Axes | None = None
) -> Axes:
    """Stick figures of a motion's frames where they are in the world (a chronophotograph).

    Args:
        motion: a `Motion` with its skeleton.
        frames: the frame indices to draw; default ``n`` evenly spaced ones.
        n: number of frames when ``frames`` is None.
        ax: 3-D axes to draw on.

    Returns:
        the axes.
    """
    from matplotlib import colormaps
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    T = len(motion)
    frames = np.linspace(0, T - 1, min(n, T)).round().astype(int) if frames is None else frames
    frames = np.asarray(frames, dtype=int)
    if frames.size == 0 or frames.min() < -T or frames.max() >= T:
        raise InputError(f"frames: expected indices in 0..{T - 1}, got {frames.tolist()}")
    ax = _new_axes(ax, True)
    segments = _bone_segments(motion, motion.positions()[frames])
    colours = colormaps["viridis"](np.linspace(0.0, 0.85, len(frames)))
    for seg, colour in zip(segments, colours, strict=True):
        ax.add_collection3d(Line3DCollection(seg, colors=[colour], linewidths=1.5))
    points = segments.reshape(-1, 3)
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.05 * float((high - low).max())
    for name, lo, hi in zip("xyz", low - pad, high + pad, strict=True):
        getattr(ax, f"set_{name}lim")(lo, hi)
    ax.set_box_aspect(high - low + 2 * pad, zoom=1.2)
    ax.view_init(elev=10, azim=-80)
    ax.set_axis_off()
    return ax


# ----------------------------------------------------------------- animation


def animate(
    motions: Motion | Sequence[Motion],
    path: str | Path,
    *,
    titles: Sequence[str] | None = None,
    fps: float | None = None,
    panel_size: tuple[float, float] = (3.0, 3.4),
    dpi: int = 80,
) -> int:
    """Write stick-figure animations of one or more motions side by side to a GIF or MP4.

    The camera follows each figure's root along the ground (a grid on the floor scrolls by)
    and looks from the side. Shorter motions hold their last frame. Frames are taken every
    ``round(motion.fps / fps)``-th motion frame (from the first motion's rate), so GIFs play
    at their true speed (browsers slow GIF frames shorter than 20 ms).

    Args:
        motions: a `Motion` or a list of them (one panel each).
        path: ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg on the PATH); written atomically.
        titles: a title per panel.
        fps: frames per second of the output; default ``min(motion fps, 30)``.
        panel_size: ``(width, height)`` of each panel in inches; the image is
            ``(len(motions) * width * dpi, height * dpi)`` pixels.
        dpi: pixels per inch.

    Returns:
        the number of frames written.

    Raises:
        ValueError: an unknown extension, bad titles or rate.
        FileNotFoundError: MP4 without ffmpeg.
    """
    from matplotlib import animation
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from .atomic import atomic_path

    motions = [motions] if isinstance(motions, Motion) else list(motions)
    if not motions:
        raise InputError("animate needs at least one motion")
    path = Path(path)
    writer = _writer(path.suffix.lower(), animation)
    if titles is not None and len(titles) != len(motions):
        raise InputError(f"titles: expected {len(motions)} titles, got {len(titles)}")
    rate = motions[0].fps
    fps = min(rate, 30.0) if fps is None else float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"fps: expected a positive number, got {fps}")
    step = max(1, round(rate / fps))
    n_frames = -(-max(len(m) for m in motions) // step)

    width, height = panel_size
    fig = Figure(figsize=(width * len(motions), height), dpi=dpi)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.92 if titles else 1, wspace=0)
    panels = []
    for k, motion in enumerate(motions):
        ax = fig.add_subplot(1, len(motions), k + 1, projection="3d")
        segments = _bone_segments(motion, motion.positions())
        root = segments[:, :, 0, :].mean(axis=1)  # the figure's centre, per frame
        floor = float(segments[..., 2].min())
        spread = np.abs(segments[..., :2] - root[:, None, None, :2]).max()
        half = 0.55 * max(float(segments[..., 2].max()) - floor, 2 * float(spread))
        grid = Line3DCollection(segments[0], colors="0.8", linewidths=0.6)
        lines = Line3DCollection(segments[0], colors=TRAINING if k == 0 else GENERATED, lw=2.0)
        ax.add_collection3d(grid)
        ax.add_collection3d(lines)
        ax.view_init(elev=10, azim=-80)
        ax.set_axis_off()
        if titles:
            ax.set_title(titles[k], fontsize="medium")
        panels.append((ax, grid, lines, segments, root, half, floor))

    def draw(frame: int) -> None:
        for ax, grid, lines, segments, root, half, floor in panels:
            t = min(frame * step, len(segments) - 1)
            centre = np.array([root[t, 0], root[t, 1], floor + half * 0.9])
            grid.set_segments(_floor_lines(centre, half, floor))
            lines.set_segments(segments[t])
            _equal_box(ax, centre, half)

    movie = animation.FuncAnimation(fig, draw, frames=n_frames, blit=False)
    writer.fps = fps
    with atomic_path(path) as tmp:
        movie.save(str(tmp), writer=writer, dpi=dpi)
    return n_frames


def _writer(suffix: str, animation):
    if suffix == ".gif":
        return animation.PillowWriter()
    if suffix == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise FileNotFoundError(
                "writing MP4 needs the ffmpeg program, which is not on the PATH; install "
                "ffmpeg or write a .gif instead"
            )
        return animation.FFMpegWriter()
    raise InputError(f"expected an animation file ending in .gif or .mp4, got {suffix or 'none'!r}")


def _floor_lines(centre: np.ndarray, half: float, floor: float) -> list:
    """Floor grid segments (world-fixed lines every ``half / 2``) inside the view square."""
    spacing = half / 2
    low, high = centre[:2] - half, centre[:2] + half
    xs = np.arange(np.ceil(low[0] / spacing), np.floor(high[0] / spacing) + 1) * spacing
    ys = np.arange(np.ceil(low[1] / spacing), np.floor(high[1] / spacing) + 1) * spacing
    lines = [[(x, low[1], floor), (x, high[1], floor)] for x in xs]
    return lines + [[(low[0], y, floor), (high[0], y, floor)] for y in ys]
