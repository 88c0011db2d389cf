"""Checks of everything a user passes in: clear `InputError`s before any JAX work.

Every message names the argument, says what was expected, what was got, and what to try.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from .errors import InputError
from .kernels import DYNAMICS_KERNELS, DynamicsKernel


def as_sequences(Y, name: str = "Y", finite: bool = True) -> list[np.ndarray]:
    """One ``(T, D)`` array or a list of them → a list of float64 arrays with the same ``D``.

    With ``finite`` (default) every value must be finite; `with_masks` checks only the
    observed frames instead.
    """
    items = list(Y) if isinstance(Y, list | tuple) else [Y]
    if not items:
        raise InputError(f"{name}: expected a (T, D) array or a non-empty list of them, got []")
    out = []
    for i, item in enumerate(items):
        label = name if len(items) == 1 else f"{name}[{i}]"
        try:
            arr = np.array(item, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{label}: expected a numeric (T, D) array ({exc})") from None
        if np.iscomplexobj(item):
            raise InputError(f"{label}: expected real numbers, got complex values")
        if arr.ndim != 2:
            raise InputError(
                f"{label}: expected a 2-D array (frames, channels), got shape {arr.shape}"
                + ("; for one channel use Y[:, None]" if arr.ndim == 1 else "")
            )
        if finite:
            _check_finite(arr, label)
        out.append(arr)
    widths = {a.shape[1] for a in out}
    if len(widths) > 1:
        got = [a.shape[1] for a in out]
        raise InputError(f"{name}: all sequences need the same number of columns, got {got}")
    return out


def _check_finite(arr: np.ndarray, label: str, missing: np.ndarray | None = None) -> None:
    bad = ~np.isfinite(arr)
    if missing is not None:
        bad[missing] = False
    if bad.any():
        t, k = np.argwhere(bad)[0]
        raise InputError(
            f"{label}: expected finite values, got {int(bad.sum())} NaN/inf entries in observed "
            f"frames (first at frame {t}, channel {k}); mark lost frames with `missing=` instead"
        )


def with_masks(Y, missing, name: str = "Y") -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """Sequences and their missing-frame masks; NaN/inf are allowed only in missing frames.

    Returns the arrays with every missing frame set to 0 (its values are never used) and the
    masks from `as_masks` (None when ``missing`` is None).
    """
    seqs = as_sequences(Y, name, finite=False)
    masks = as_masks(missing, [len(a) for a in seqs])
    for i, a in enumerate(seqs):
        label = name if len(seqs) == 1 else f"{name}[{i}]"
        _check_finite(a, label, None if masks is None else masks[i])
    if masks is not None:
        seqs = [np.where(m[:, None], 0.0, a) for a, m in zip(seqs, masks)]
    return seqs, masks


def check_frames(seqs: Sequence[np.ndarray], order: int, name: str = "Y") -> None:
    """Each sequence needs at least ``order + 1`` frames to give one dynamics pair."""
    for i, a in enumerate(seqs):
        if a.shape[0] < order + 1:
            raise InputError(
                f"{name}[{i}]: a dynamics model of order {order} needs at least {order + 1} "
                f"frames per sequence, got {a.shape[0]}"
            )


def make_kernel(dynamics, order, ard: bool) -> DynamicsKernel | None:
    """The dynamics kernel for a setting, or None for ``dynamics=None`` (the GPLVM)."""
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order not in (1, 2):
        raise InputError(f"order: expected 1 or 2, got {order!r}")
    if dynamics is None:
        return None
    if dynamics not in DYNAMICS_KERNELS:
        raise InputError(
            f"dynamics: expected one of {', '.join(map(repr, DYNAMICS_KERNELS))} or None, "
            f"got {dynamics!r}"
        )
    return DynamicsKernel(dynamics, order=order, ard=bool(ard))


def positive_vector(value, n: int, name: str, meaning: Sequence[str] = ()) -> np.ndarray:
    """A length-``n`` vector of positive finite floats."""
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        hint = f" ({', '.join(meaning)})" if meaning else ""
        raise InputError(f"{name}: expected {n} values{hint}, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"{name}: expected positive finite values, got {arr.tolist()}")
    return arr


def positive_float(value, name: str, expected: str = "a positive number") -> float:
    """A positive finite float, or a ``ValueError`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not np.isfinite(v) or v <= 0:
        raise InputError(f"{name}: expected {expected}, got {value!r}")
    return v


def resolve_balance(balance, D: int, d: int) -> float:
    """``balance``: a positive number, or ``"auto"`` for ``D/d`` (TPAMI's balanced GPDM)."""
    if isinstance(balance, str) and balance == "auto":
        return D / d
    return positive_float(balance, "balance", "a positive number or 'auto'")


def check_w_prior(w_prior_variance) -> float | None:
    """``w_prior_variance``: None (no prior) or a positive number κ²."""
    if w_prior_variance is None:
        return None
    return positive_float(w_prior_variance, "w_prior_variance", "a positive number or None")


def as_masks(missing, lengths: Sequence[int]) -> list[np.ndarray] | None:
    """``missing``: None, or one boolean mask per sequence (True = frame missing)."""
    if missing is None:
        return None
    items = list(missing) if isinstance(missing, list | tuple) else [missing]
    if len(items) != len(lengths):
        raise InputError(
            f"missing: expected one mask per sequence ({len(lengths)}), got {len(items)}"
        )
    out = []
    for i, (m, n) in enumerate(zip(items, lengths)):
        arr = np.asarray(m)
        if arr.dtype != bool or arr.shape != (n,):
            raise InputError(
                f"missing[{i}]: expected a boolean mask of shape ({n},), "
                f"got dtype {arr.dtype} and shape {arr.shape}"
            )
        out.append(arr)
    if all(m.all() for m in out):
        raise InputError("missing: every frame is marked missing; at least some must be observed")
    return out


def check_choice(value, choices: Sequence, name: str) -> None:
    """``value`` must be one of ``choices``."""
    if not (isinstance(value, str) and value in choices):
        raise InputError(f"{name}: expected one of {', '.join(map(repr, choices))}, got {value!r}")


def check_count(value, name: str, least: int = 1) -> int:
    """An integer ``>= least`` (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise InputError(f"{name}: expected an integer >= {least}, got {value!r}")
    return int(value)


def finite_array(value, name: str) -> np.ndarray:
    """``value`` as a float64 array of finite real numbers."""
    if np.iscomplexobj(value):
        raise InputError(f"{name}: expected real numbers, got complex values")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a numeric array ({exc})") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values, got NaN or inf")
    return arr


def points(X, name: str, width: tuple[int, ...], latent_dim: int, order: int):
    """``X`` as a finite float64 batch ``(n, *width)``, and whether it was one item."""
    arr = finite_array(X, name)
    single = arr.shape == width
    if single:
        arr = arr[None]
    if arr.shape[1:] != width or arr.shape[0] == 0:
        raise InputError(
            f"{name}: expected shape {width} or (n, {', '.join(map(str, width))}) with "
            f"n >= 1 for this model (latent_dim={latent_dim}, order={order}), got {arr.shape}"
        )
    return arr, single


def history(x_start, latent_dim: int, order: int, name: str = "x_start") -> np.ndarray:
    """The start of a trajectory as ``(h, d)``, ``h >= order``, in time order."""
    arr = finite_array(x_start, name)
    if arr.ndim == 1 and order == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != latent_dim or arr.shape[0] < order:
        one = f"one latent point ({latent_dim},) or " if order == 1 else ""
        raise InputError(
            f"{name}: expected {one}the last {order} latent point(s) in time order, shape "
            f"({order}, {latent_dim}) (earlier points may precede them: (h, {latent_dim}), "
            f"h >= {order}), got shape {arr.shape}"
        )
    return arr


def new_sequence(Y_new, missing, D: int, order: int, name: str):
    """One new sequence of poses ``(T, D)`` in data units and its mask (None when none missing)."""
    Ys, masks = with_masks(Y_new, missing, name)
    if len(Ys) != 1 or Ys[0].shape[1] != D:
        got = [a.shape for a in Ys]
        raise InputError(
            f"{name}: expected one sequence of poses (T, {D}) in data units, got shapes {got}"
        )
    check_frames(Ys, order, name)
    mask = None if masks is None or not masks[0].any() else masks[0]
    return Ys[0], mask


#: the share of this machine's physical memory one gpdm call may plan to use (`memory_limit`)
MEMORY_SHARE = 0.5
#: the memory limit where the physical memory cannot be read (8 GiB)
FALLBACK_MEMORY = 8 * 2**30


def memory_limit() -> int:
    """The bytes one gpdm call may plan to allocate: `MEMORY_SHARE` of the physical memory
    (`FALLBACK_MEMORY` where the system does not say), or ``GPDM_MEMORY_LIMIT`` (bytes) if set."""
    value = os.environ.get("GPDM_MEMORY_LIMIT", "").strip()
    if value:
        try:
            return int(float(value))
        except ValueError:
            raise InputError(
                f"GPDM_MEMORY_LIMIT: expected a number of bytes, got {value!r}"
            ) from None
    try:
        return int(MEMORY_SHARE * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return FALLBACK_MEMORY


def human_bytes(n: float) -> str:
    """``n`` bytes as text with a binary unit, e.g. ``5.9 TiB``."""
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def check_size(n: int, bytes_per_item: float, name: str, limit: int | None = None) -> int:
    """``n`` items of ``bytes_per_item`` bytes each must fit in ``limit`` (`memory_limit`).

    Called before any allocation, so that a huge size is a clear `InputError` naming ``name``
    rather than an XLA abort or ``MemoryError``. Returns ``n``.
    """
    limit = memory_limit() if limit is None else limit
    need = float(n) * float(bytes_per_item)
    if need > limit:
        raise InputError(
            f"{name}: {n} would need about {human_bytes(need)} of memory, more than gpdm's "
            f"limit of {human_bytes(limit)} (half this machine's memory, or GPDM_MEMORY_LIMIT); "
            "use a smaller value"
        )
    return n


def trajectory_bytes(n: int, state) -> int:
    """Bytes per point of optimising or scoring a trajectory of ``n`` points with a fitted
    ``state``: kernel rows against the trajectory and the training points, and gradients."""
    return 32 * (n + sum(len(x) for x in state.X))
