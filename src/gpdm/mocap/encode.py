"""`PoseEncoder`: motions to the pose matrices Y that a GPDM learns from, and back.

Presets (channel names as in CMU AMC files, in CMU AMC order):

* ``"nips62"``: all 62 CMU channels, as the NIPS 2005 paper: 56 joint angles, 3 global
  orientation angles and 3 global translational velocities.
* ``"wang50"``: the 50 channels of the original GPDM code (TPAMI 2008): without the hands,
  fingers, thumbs and toes.
* ``"all"``: every channel of the training motion, in its order (for other skeletons).

The root translation columns become per-frame velocities: forward differences
``v_t = p_{t+1} - p_t``, the last row a copy of the one before (the original code's rule).
Angles stay in degrees. No channel is dropped for being constant: a constant column of Y is
the caller's to handle (the CMU clavicles are nearly so; `gpdm.datasets.synthetic_walk` has none).

Root rotations (``root_rotation``):

* ``"euler"`` (default): the root's Euler-angle channels as they are.
* ``"rotvec"``: the root's columns ``root.rx, root.ry, root.rz`` hold instead the x, y, z
  components of the rotation vector (degrees) of ``Q⁻¹ L``, where ``L = C M C⁻¹`` is the root
  rotation forward kinematics builds from the Euler channels (`gpdm.mocap.skeleton`) and ``Q``
  the mean of ``L`` over all training frames (`scipy.spatial.transform.Rotation.mean`).
  Smooth where Euler angles jump near their singularity (a middle angle near ±90°), as long
  as the root stays within about 180° of its mean orientation.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from .bvh import from_bvh_motion
from .layout import CMU_CHANNELS, WANG50_CHANNELS
from .motion import Motion
from .skeleton import TRANSLATIONS

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation


def _rotation():
    """scipy's `Rotation` class, imported on first use (the import takes about 0.5 s)."""
    from scipy.spatial.transform import Rotation

    return Rotation


PRESETS: dict[str, tuple[str, ...] | None] = {
    "nips62": CMU_CHANNELS,
    "wang50": WANG50_CHANNELS,
    "all": None,
}
ROOT_ROTATIONS = ("euler", "rotvec")


def _root_rotations(angles: np.ndarray, order: str, rest: np.ndarray) -> Rotation:
    """The root rotations ``L = C M C⁻¹`` of forward kinematics, one per frame.

    ``angles (T, 3)`` are Euler angles in degrees, one column per letter of ``order``
    (``M = R_{order[0]} R_{order[1]} R_{order[2]}``, intrinsic); ``rest (3, 3)`` is C.
    """
    c = _rotation().from_matrix(rest)
    return c * _rotation().from_euler(order, angles, degrees=True) * c.inv()


def _euler_to_rotvec(
    angles: np.ndarray, order: str, rest: np.ndarray, reference: np.ndarray
) -> np.ndarray:
    """Rotation vectors ``(T, 3)`` (degrees) of ``Q⁻¹ L`` for Euler ``angles (T, 3)``.

    ``reference (3,)`` is Q as a rotation vector in degrees.
    """
    q = _rotation().from_rotvec(reference, degrees=True)
    return (q.inv() * _root_rotations(angles, order, rest)).as_rotvec(degrees=True)


def _rotvec_to_euler(
    rotvec: np.ndarray, order: str, rest: np.ndarray, reference: np.ndarray
) -> np.ndarray:
    """Euler angles ``(T, 3)`` in ``order`` (degrees) of ``M = C⁻¹ Q R C``: `_euler_to_rotvec`'s
    inverse, ``R`` the rotations of ``rotvec (T, 3)`` (degrees)."""
    rotation = _rotation()
    c = rotation.from_matrix(rest)
    q = rotation.from_rotvec(reference, degrees=True)
    local = c.inv() * q * rotation.from_rotvec(rotvec, degrees=True) * c
    with warnings.catch_warnings():
        # at the singularity the split between the outer angles is arbitrary, but the
        # rotation (and so every decoded position) is still exact
        warnings.filterwarnings("ignore", "Gimbal lock detected", UserWarning)
        return local.as_euler(order, degrees=True)


def _as_list(motions) -> tuple[list, bool]:
    """``(list, was_single)`` for one item or a list/tuple of items."""
    if isinstance(motions, list | tuple):
        return list(motions), False
    return [motions], True


class PoseEncoder:
    """Encode `Motion` frames as pose vectors ``Y (T, D)`` and decode them back.

    After `fit`: ``channels_`` (the D channel names of Y's columns), ``mean_`` (the training
    mean of every motion channel, which fills the dropped channels on decoding), ``start_``
    (``(n_sequences, 3)`` first root position of each training motion, where decoding starts
    the integrated root), ``velocity_columns_`` (the columns of Y holding root velocities),
    ``rotation_columns_`` (the columns of Y holding ``root.rx``, ``root.ry``, ``root.rz``, those
    selected, in that order) and ``root_reference_``: with ``root_rotation="rotvec"`` the mean
    root orientation Q of the training frames as a rotation vector ``(3,)`` in degrees (world
    axes, the rotation L of forward kinematics); None with ``"euler"``.

    Args:
        preset: the channel selection, one of `PRESETS` (module docstring).
        root_rotation: ``"euler"`` keeps the root's Euler angles; ``"rotvec"`` encodes the root
            rotation as the rotation vector of ``Q⁻¹ L`` in degrees, in the same three columns
            and under the same channel names (module docstring). It needs all three root
            rotation channels among the encoded ones. Decoding converts back to Euler angles in
            the root's rotation order: the same rotations, not always the same angles.
    """

    def __init__(self, preset: str = "nips62", root_rotation: str = "euler"):
        if preset not in PRESETS:
            raise InputError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
        if root_rotation not in ROOT_ROTATIONS:
            raise InputError(
                f"unknown root_rotation {root_rotation!r}; expected one of {list(ROOT_ROTATIONS)}"
            )
        self.preset = preset
        self.root_rotation = root_rotation

    def fit(self, motions: Motion | list[Motion]) -> PoseEncoder:
        """Learn the channel selection, means, start positions and, with ``"rotvec"``, the
        mean root orientation from one or more motions."""
        motions, _ = _as_list(motions)
        if not motions or not all(isinstance(m, Motion) for m in motions):
            raise InputError("fit needs a Motion or a non-empty list of Motions")
        first = motions[0]
        for m in motions[1:]:
            if set(m.channels) != set(first.channels):
                raise InputError(
                    "all training motions need the same channels; "
                    f"{sorted(set(m.channels) ^ set(first.channels))} differ"
                )
        wanted = PRESETS[self.preset] or first.channels
        missing = [c for c in wanted if c not in first.channels]
        if missing:
            raise InputError(
                f"preset {self.preset!r} needs CMU channel names; the motion lacks {missing}. "
                "Try preset='all' for other skeletons."
            )
        root = first.skeleton.root
        rotations = [f"{root.name}.r{axis}" for axis in "xyz"]
        if self.root_rotation == "rotvec" and not set(rotations) <= set(wanted):
            raise InputError(
                f"root_rotation='rotvec' needs the root rotation channels {rotations} among the "
                f"encoded channels; root {root.name!r} has dofs {root.dofs} and preset "
                f"{self.preset!r} selects {[c for c in rotations if c in wanted]}"
            )
        self._template = first
        self.channels_ = tuple(wanted)
        self._root_channels = tuple(f"{root.name}.{t}" for t in TRANSLATIONS if t in root.dofs)
        self.velocity_columns_ = [
            self.channels_.index(c) for c in self._root_channels if c in self.channels_
        ]
        self.rotation_columns_ = [self.channels_.index(c) for c in rotations if c in self.channels_]
        self._euler_channels = tuple(f"{root.name}.r{a.lower()}" for a in root.rotation_order)
        frames = [self._ordered(m) for m in motions]
        self.mean_ = np.concatenate(frames).mean(axis=0)
        self.start_ = np.array([f[0, self._position_columns()] for f in frames])
        self.root_reference_ = None
        if self.root_rotation == "rotvec":
            angles = np.concatenate(frames)[:, self._euler_columns()]
            mean = _root_rotations(angles, root.rotation_order, root.rest_rotation).mean()
            self.root_reference_ = mean.as_rotvec(degrees=True)
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "channels_"):
            raise InputError("this PoseEncoder is not fitted yet; call fit or fit_transform first")

    def on_training_skeleton(self, motion: Motion) -> Motion:
        """``motion`` on the training motion's skeleton: a motion on its BVH form (a BVH that
        gpdm wrote from an ASF-based model) is converted back (`gpdm.mocap.bvh.from_bvh_motion`,
        angles taken nearest the training means), any other comes back as it is."""
        self._check_fitted()
        reference = dict(zip(self._template.channels, getattr(self, "mean_", ())))
        return from_bvh_motion(motion, self._template.skeleton, reference)

    def _ordered(self, motion: Motion) -> np.ndarray:
        """``motion.frames`` (on the training skeleton, `on_training_skeleton`) with columns in
        the training motion's channel order."""
        motion = self.on_training_skeleton(motion)
        template = self._template.channels
        if set(motion.channels) != set(template):
            raise InputError(f"expected a motion with the training channels {list(template)}")
        index = {c: k for k, c in enumerate(motion.channels)}
        return motion.frames[:, [index[c] for c in template]]

    def _position_columns(self) -> list[int]:
        """Columns of the training channel order that hold the selected root translations."""
        return [self._template.channels.index(self.channels_[k]) for k in self.velocity_columns_]

    def _euler_columns(self) -> list[int]:
        """Columns of the training channel order that hold the root's Euler angles, in order."""
        return [self._template.channels.index(c) for c in self._euler_channels]

    def transform(self, motions: Motion | list[Motion]) -> np.ndarray | list[np.ndarray]:
        """``Y (T, D)`` per motion (a list for a list); root translations become velocities
        and, with ``"rotvec"``, root Euler angles a rotation vector."""
        self._check_fitted()
        motions, single = _as_list(motions)
        out = []
        for motion in motions:
            if len(motion) < 2:
                raise InputError(f"need at least 2 frames to compute velocities, got {len(motion)}")
            frames = self._ordered(motion)
            columns = [self._template.channels.index(c) for c in self.channels_]
            Y = frames[:, columns].copy()
            v = self.velocity_columns_
            Y[:-1, v] = np.diff(Y[:, v], axis=0)
            Y[-1, v] = Y[-2, v]
            if self.root_reference_ is not None:
                root = self._template.skeleton.root
                Y[:, self.rotation_columns_] = _euler_to_rotvec(
                    frames[:, self._euler_columns()],
                    root.rotation_order,
                    root.rest_rotation,
                    self.root_reference_,
                )
            out.append(Y)
        return out[0] if single else out

    def missing_frames(self, lost: np.ndarray) -> np.ndarray:
        """The frames of encoded poses that lost motion frames corrupt, as a mask ``(T,)``.

        ``lost (T,)`` marks motion frames whose values are unknown. A root velocity
        ``v_t = p_{t+1} - p_t`` reads the next frame, so the frame before each gap is corrupted
        too (only in its velocity columns), and the last frame (a copy of the one before) when
        the second-last is lost. Encoders without root translations return ``lost`` as it is.
        """
        self._check_fitted()
        lost = np.asarray(lost)
        if lost.dtype != bool or lost.ndim != 1:
            raise InputError(
                f"missing: expected a boolean mask of frames, got dtype {lost.dtype} and shape "
                f"{lost.shape}"
            )
        if not self.velocity_columns_:
            return lost
        out = lost.copy()
        out[:-1] |= lost[1:]
        out[-1] |= len(lost) > 1 and lost[-2]
        if out.all() and not lost.all():
            raise InputError(
                f"missing: {int(lost.sum())} of {len(lost)} frames are lost, and the frame "
                "before each gap counts as missing too (its root velocity is the step into the "
                "gap), which leaves no frame observed; keep at least two consecutive frames"
            )
        return out

    def restore_observed(self, Y: np.ndarray, filled: np.ndarray, lost: np.ndarray) -> np.ndarray:
        """``filled (T, D)`` with the known channels of ``Y (T, D)`` put back.

        In the frames that `missing_frames` adds to ``lost`` (the frame before each gap) only
        the root velocities were unknown: every other channel is restored from ``Y``.
        """
        out = np.array(filled, dtype=np.float64)
        before = self.missing_frames(lost) & ~lost
        kept = np.setdiff1d(np.arange(out.shape[1]), self.velocity_columns_)
        out[np.ix_(before, kept)] = np.asarray(Y, dtype=np.float64)[np.ix_(before, kept)]
        return out

    def pin_root(self, decoded: Motion, observed: Motion, lost: np.ndarray) -> Motion:
        """``decoded``, a fill of ``observed`` whose frames ``lost (T,)`` were unknown, with its
        root positions put where ``observed`` has them: the observed frames' exactly, and in
        each gap the decoding's drift from them interpolated in time. (Filled root velocities
        integrate to wherever they end, not in general to the next observed frame, and encoded
        poses hold velocities only, so the place is mended here, on the motions.)"""
        self._check_fitted()
        lost = np.asarray(lost, dtype=bool)
        frames = decoded.frames.copy()
        times = np.arange(len(lost))
        for name in (self.channels_[k] for k in self.velocity_columns_):
            c, seen = decoded.channels.index(name), observed.column(name)[~lost]
            frames[lost, c] -= np.interp(times[lost], times[~lost], frames[~lost, c] - seen)
            frames[~lost, c] = seen
        return Motion(frames, decoded.channels, decoded.fps, decoded.skeleton)

    def fit_transform(self, motions: Motion | list[Motion]) -> np.ndarray | list[np.ndarray]:
        """`fit`, then `transform`."""
        return self.fit(motions).transform(motions)

    def inverse_transform(
        self, Y: np.ndarray | list[np.ndarray], start: np.ndarray | None = None
    ) -> Motion | list[Motion]:
        """A playable `Motion` per pose matrix ``Y (T, D)`` (a list for a list).

        The root is integrated from ``start`` (``(3,)`` for all sequences or ``(n, 3)`` one per
        sequence; default: the training start positions, sequence by sequence, the first one
        for sequences beyond the training count). Dropped channels are their training mean.
        With ``"rotvec"`` the root rotation becomes Euler angles in the root's rotation order.
        """
        self._check_fitted()
        Ys, single = _as_list(Y)
        starts = self._starts(start, len(Ys))
        template = self._template
        columns = [template.channels.index(c) for c in self.channels_]
        out = []
        for Yi, p0 in zip(Ys, starts, strict=True):
            Yi = np.asarray(Yi, dtype=np.float64)
            if Yi.ndim != 2 or Yi.shape[1] != len(self.channels_) or Yi.shape[0] < 1:
                raise InputError(
                    f"expected Y of shape (T, {len(self.channels_)}) for preset "
                    f"{self.preset!r}, got {Yi.shape}"
                )
            if not np.all(np.isfinite(Yi)):
                raise InputError("Y contains NaN or inf; expected finite pose vectors")
            frames = np.tile(self.mean_, (Yi.shape[0], 1))
            frames[:, columns] = Yi
            velocity = Yi[:-1, self.velocity_columns_]
            steps = np.vstack([np.zeros((1, velocity.shape[1])), np.cumsum(velocity, axis=0)])
            frames[:, self._position_columns()] = p0 + steps
            if self.root_reference_ is not None:
                root = template.skeleton.root
                frames[:, self._euler_columns()] = _rotvec_to_euler(
                    Yi[:, self.rotation_columns_],
                    root.rotation_order,
                    root.rest_rotation,
                    self.root_reference_,
                )
            out.append(Motion(frames, template.channels, template.fps, template.skeleton))
        return out[0] if single else out

    def _starts(self, start, n: int) -> np.ndarray:
        width = len(self.velocity_columns_)
        if start is None:
            return np.array([self.start_[min(i, len(self.start_) - 1)] for i in range(n)])
        start = np.asarray(start, dtype=np.float64)
        if start.shape == (width,):
            return np.tile(start, (n, 1))
        if start.shape != (n, width) or not np.all(np.isfinite(start)):
            raise InputError(
                f"expected a finite start position of shape ({width},) or ({n}, {width}), "
                f"got {start.shape}"
            )
        return start
