"""`Motion`: frames of channel values on a skeleton."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .skeleton import Skeleton, forward_kinematics


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion: ``frames (T, C)`` float64 channel values at ``fps`` frames per second.

    ``channels`` names the columns ``"joint.dof"`` (e.g. ``"rfemur.rx"``, ``"root.tx"``);
    angles are in degrees, translations in the skeleton's length units. The channels are
    exactly the skeleton's channels, in any order (an AMC file's order is kept).
    Slicing (``motion[10:50]``, ``motion[::2]``) gives a Motion over the selected frames.
    """

    frames: np.ndarray
    channels: tuple[str, ...]
    fps: float
    skeleton: Skeleton

    def __post_init__(self):
        frames = np.array(self.frames, dtype=np.float64)
        channels = tuple(self.channels)
        if frames.ndim != 2 or frames.shape[1] != len(channels):
            raise InputError(
                f"expected frames of shape (T, {len(channels)}) for {len(channels)} channels, "
                f"got {frames.shape}"
            )
        if not np.all(np.isfinite(frames)):
            bad = np.argwhere(~np.isfinite(frames))[0]
            raise InputError(
                f"frames must be finite; frame {bad[0]} channel {channels[bad[1]]!r} is "
                f"{frames[tuple(bad)]}"
            )
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"fps must be a positive number, got {self.fps}")
        missing = sorted(set(self.skeleton.channels) - set(channels))
        extra = sorted(set(channels) - set(self.skeleton.channels))
        if missing or extra or len(set(channels)) != len(channels):
            raise InputError(
                "channels must be the skeleton's channels, each once; "
                f"missing {missing}, unknown {extra}, {len(channels)} given"
            )
        frames.setflags(write=False)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "fps", float(self.fps))

    def __len__(self) -> int:
        return self.frames.shape[0]

    def __getitem__(self, index: slice) -> Motion:
        if not isinstance(index, slice):
            raise TypeError(f"index a Motion with a slice of frames, got {type(index).__name__}")
        step = index.step or 1
        return Motion(self.frames[index], self.channels, self.fps / abs(step), self.skeleton)

    def subsample(self, k: int) -> Motion:
        """Every ``k``-th frame, starting with the first; ``fps`` divides by ``k``."""
        if not (isinstance(k, int | np.integer) and k >= 1):
            raise InputError(f"subsample needs a positive integer step, got {k!r}")
        return self[:: int(k)]

    def column(self, channel: str) -> np.ndarray:
        """The values ``(T,)`` of one channel."""
        try:
            return self.frames[:, self.channels.index(channel)]
        except ValueError:
            raise KeyError(f"no channel {channel!r}; channels: {list(self.channels)}") from None

    def positions(self) -> np.ndarray:
        """World positions ``(T, P, 3)`` of `Skeleton.point_names` (forward kinematics)."""
        return forward_kinematics(self.skeleton, self.frames, self.channels)
