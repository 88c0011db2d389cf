"""Skeletons as joint trees, and forward kinematics.

Conventions (column vectors, right-handed, angles in degrees):

* A joint sits at the start of its bone. ``offset`` is the joint's position relative to its
  parent joint in the rest pose, in world-aligned axes; ``end`` is the optional end site.
* ``axis`` is the joint's constant rest orientation C (the ASF ``axis`` line; identity for BVH).
* The motion rotation M composes the joint's rotation channels as
  ``M = R_{o[0]} R_{o[1]} R_{o[2]}`` for ``rotation_order = o`` (an intrinsic sequence, as
  scipy's upper-case ``from_euler``). ASF ``dof rx ry rz`` means "x first": ``o = "ZYX"``;
  BVH ``Zrotation Xrotation Yrotation`` means ``o = "ZXY"``.
* The joint's rotation in its parent's frame is ``L = C M C⁻¹``; world rotations accumulate as
  ``G_j = G_parent L_j`` and positions as ``p_j = p_parent + G_parent (offset_j + t_j)`` where
  ``t_j`` are the joint's translation channels (the root's TX TY TZ).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

ROTATIONS = ("rx", "ry", "rz")
TRANSLATIONS = ("tx", "ty", "tz")


def euler_matrix(order: str, angles_deg: np.ndarray) -> np.ndarray:
    """Rotation matrices ``R_{order[0]} R_{order[1]} ...`` for angles ``(..., len(order))``."""
    from scipy.spatial.transform import Rotation  # on first use: it takes 0.5 s to import

    angles = np.asarray(angles_deg, dtype=np.float64)
    if not order:
        return np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3)).copy()
    flat = angles.reshape(-1, len(order))
    mats = Rotation.from_euler(order, flat, degrees=True).as_matrix()
    return mats.reshape(*angles.shape[:-1], 3, 3)


@dataclass(frozen=True, eq=False)
class Joint:
    """One joint of a `Skeleton` (see the module docstring for the conventions).

    ``dofs`` lists the joint's channels in file order (``"tx"``..``"rz"``); ``rotation_order``
    is the intrinsic order of its rotation channels (upper case, one letter per rotation dof);
    ``axis`` holds the ASF axis angles (degrees), one per letter of ``axis_order`` as written
    in the ASF file (``"XYZ"``: x applied first); ``end`` is the end-site offset or ``None``.
    """

    name: str
    parent: int
    offset: np.ndarray
    dofs: tuple[str, ...] = ()
    rotation_order: str = ""
    axis: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis_order: str = "XYZ"
    end: np.ndarray | None = None

    def __post_init__(self):
        rot = [d for d in self.dofs if d in ROTATIONS]
        unknown = [d for d in self.dofs if d not in ROTATIONS + TRANSLATIONS]
        if unknown or len(set(self.dofs)) != len(self.dofs):
            raise InputError(
                f"joint {self.name!r}: expected distinct dofs from {ROTATIONS + TRANSLATIONS}, "
                f"got {self.dofs}"
            )
        if sorted(self.rotation_order.lower()) != sorted(d[1] for d in rot):
            raise InputError(
                f"joint {self.name!r}: rotation_order {self.rotation_order!r} must name each "
                f"rotation dof of {self.dofs} once"
            )

    @property
    def rest_rotation(self) -> np.ndarray:
        """C (3, 3): the ASF axis rotation, ``axis_order`` applied first letter first."""
        return euler_matrix(self.axis_order[::-1], self.axis[::-1])


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint tree, parents before children (``joints[0]`` is the root).

    ``units`` keeps the ASF ``:units`` entries (``length`` is the file's scale factor: CMU's
    0.45 means one unit is 1/0.45 inch); positions from `forward_kinematics` are in file units.
    """

    joints: tuple[Joint, ...]
    name: str = "skeleton"
    units: dict = field(default_factory=lambda: {"mass": 1.0, "length": 1.0, "angle": "deg"})

    def __post_init__(self):
        if not self.joints or self.joints[0].parent != -1:
            raise InputError("a skeleton needs a root joint (parent -1) first")
        for i, joint in enumerate(self.joints[1:], start=1):
            if not 0 <= joint.parent < i:
                raise InputError(
                    f"joint {joint.name!r}: parent index {joint.parent} must come before it"
                )
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise InputError(f"joint names must be unique, got {names}")

    @property
    def root(self) -> Joint:
        return self.joints[0]

    def index(self, name: str) -> int:
        """The position of joint ``name``; ``KeyError`` names the known joints."""
        for i, joint in enumerate(self.joints):
            if joint.name == name:
                return i
        known = [j.name for j in self.joints]
        raise KeyError(f"no joint {name!r} in the skeleton; joints: {known}")

    @property
    def channels(self) -> tuple[str, ...]:
        """Every channel ``"joint.dof"``, joints in skeleton order, dofs in file order."""
        return tuple(f"{j.name}.{d}" for j in self.joints for d in j.dofs)

    @property
    def point_names(self) -> tuple[str, ...]:
        """Names of the points `forward_kinematics` returns: joints, then ``"<joint>.end"``."""
        ends = tuple(f"{j.name}.end" for j in self.joints if j.end is not None)
        return tuple(j.name for j in self.joints) + ends

    @property
    def bones(self) -> list[tuple[int, int]]:
        """Segments to draw as a stick figure: pairs of point indices into `point_names`."""
        pairs = [(j.parent, i) for i, j in enumerate(self.joints) if j.parent >= 0]
        ends = [i for i, j in enumerate(self.joints) if j.end is not None]
        return pairs + [(i, len(self.joints) + k) for k, i in enumerate(ends)]

    def children(self, index: int) -> list[int]:
        return [i for i, j in enumerate(self.joints) if j.parent == index]


def _rotate(rotations: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """``R_t v_t`` for rotations ``(T, 3, 3)`` and vectors ``(T, 3)`` or ``(3,)``."""
    return np.einsum("tij,tj->ti", rotations, np.broadcast_to(vectors, rotations.shape[:-1]))


def forward_kinematics(
    skeleton: Skeleton, frames: np.ndarray, channels: tuple[str, ...] | list[str]
) -> np.ndarray:
    """World positions ``(T, P, 3)`` of the skeleton's points (`Skeleton.point_names`).

    ``frames`` is ``(T, C)`` with columns named by ``channels`` (each skeleton channel once, in
    any order; angles in degrees).
    """
    frames = np.asarray(frames, dtype=np.float64)
    column = {name: k for k, name in enumerate(channels)}
    missing = [c for c in skeleton.channels if c not in column]
    if missing:
        raise InputError(f"frames lack the skeleton channels {missing}")
    n = frames.shape[0]
    rotations: list[np.ndarray] = []
    positions = np.zeros((n, len(skeleton.point_names), 3))
    for i, joint in enumerate(skeleton.joints):
        trans = np.zeros((n, 3))
        for axis, dof in enumerate(TRANSLATIONS):
            if dof in joint.dofs:
                trans[:, axis] = frames[:, column[f"{joint.name}.{dof}"]]
        angles = frames[:, [column[f"{joint.name}.r{a.lower()}"] for a in joint.rotation_order]]
        c = joint.rest_rotation
        local = c @ euler_matrix(joint.rotation_order, angles) @ c.T
        if joint.parent < 0:
            positions[:, i] = joint.offset + trans
            rotations.append(local)
        else:
            parent_rot = rotations[joint.parent]
            positions[:, i] = positions[:, joint.parent] + _rotate(parent_rot, joint.offset + trans)
            rotations.append(parent_rot @ local)
    ends = [i for i, j in enumerate(skeleton.joints) if j.end is not None]
    for k, i in enumerate(ends):
        positions[:, len(skeleton.joints) + k] = positions[:, i] + _rotate(
            rotations[i], skeleton.joints[i].end
        )
    return positions
