"""BVH (Biovision Hierarchy) files: read, write, and conversion of any `Motion` to BVH form.

Reading follows the usual conventions (Blender, the CMU BVH conversions): a joint's
``CHANNELS`` compose in the listed order (``Zrotation Xrotation Yrotation`` is
``M = Rz Rx Ry``); the root's position channels are absolute (its ``OFFSET`` only counts on
axes without a position channel); other joints' position channels add to their offset. A
frame rate within 1e-3 of a whole number (``Frame Time: 0.00833333``) is rounded to it.

Writing needs joints with no ASF axis rotation and no dof-less joints inside the tree, so
`to_bvh_motion` first re-expresses each axis-rotated joint's ``C M C⁻¹`` as ``Zrotation
Yrotation Xrotation`` angles and folds dof-less inner joints (CMU's hip joints) into their
children's offsets. The joint positions stay the same (see the tests).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from .motion import Motion
from .skeleton import ROTATIONS, TRANSLATIONS, Joint, Skeleton, euler_matrix
from .textfile import (
    MocapFormatError,
    expect_count,
    format_numbers,
    parse_floats,
    read_lines,
)

_CHANNEL_NAMES = {
    f"{axis}{kind}": f"{prefix}{axis.lower()}"
    for axis in "XYZ"
    for kind, prefix in (("position", "t"), ("rotation", "r"))
}
_DOF_NAMES = {v: k for k, v in _CHANNEL_NAMES.items()}


class _Tokens:
    """The hierarchy's tokens with their line numbers, read front to back."""

    def __init__(self, path: Path, lines: list[str]):
        self.path = path
        self.items = [(tok, n) for n, line in enumerate(lines, start=1) for tok in line.split()]
        self.pos = 0

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            last = self.items[-1][1] if self.items else None
            raise MocapFormatError(self.path, last, f"file ends early: expected {what}")
        self.pos += 1
        return self.items[self.pos - 1]

    def expect(self, word: str) -> int:
        token, line = self.next(repr(word))
        if token.upper() != word.upper():
            raise MocapFormatError(self.path, line, f"expected {word!r}, got {token!r}")
        return line

    def floats(self, n: int, what: str) -> np.ndarray:
        items = [self.next(what) for _ in range(n)]
        return parse_floats([t for t, _ in items], self.path, items[0][1], what)


def _parse_joint(tokens: _Tokens, name: str, parent: int, joints: list[Joint]) -> None:
    """Parse ``{ OFFSET ... CHANNELS ... (JOINT ... | End Site ...)* }`` after a joint name."""
    path = tokens.path
    tokens.expect("{")
    tokens.expect("OFFSET")
    offset = tokens.floats(3, f"the OFFSET of {name}")
    dofs: list[str] = []
    token, line = tokens.next("CHANNELS, JOINT, End Site or '}'")
    if token.upper() == "CHANNELS":
        count, line = tokens.next("the channel count")
        if not count.isdigit():
            raise MocapFormatError(path, line, f"expected a channel count, got {count!r}")
        for _ in range(int(count)):
            channel, line = tokens.next(f"{count} channel names")
            if channel not in _CHANNEL_NAMES:
                raise MocapFormatError(
                    path, line, f"expected a channel like Xposition or Zrotation, got {channel!r}"
                )
            dofs.append(_CHANNEL_NAMES[channel])
        if len(set(dofs)) != len(dofs):
            raise MocapFormatError(path, line, f"joint {name!r} lists a channel twice")
        token, line = tokens.next("JOINT, End Site or '}'")
    if parent < 0:
        offset = np.where([f"t{a}" in dofs for a in "xyz"], 0.0, offset)
    index = len(joints)
    if any(j.name == name for j in joints):
        raise MocapFormatError(path, line, f"joint name {name!r} used twice")
    joints.append(Joint(name, parent, offset, tuple(dofs), _order(dofs)))
    while token != "}":
        if token.upper() == "JOINT":
            child, _ = tokens.next("a joint name")
            _parse_joint(tokens, child, index, joints)
        elif token.upper() == "END":
            tokens.expect("Site")
            tokens.expect("{")
            tokens.expect("OFFSET")
            end = tokens.floats(3, f"the End Site OFFSET of {name}")
            tokens.expect("}")
            old = joints[index]
            joints[index] = Joint(
                old.name, old.parent, old.offset, old.dofs, old.rotation_order, end=end
            )
        else:
            raise MocapFormatError(path, line, f"expected JOINT, End Site or '}}', got {token!r}")
        token, line = tokens.next("'}'")


def _order(dofs) -> str:
    """BVH rotation order: the rotation channels in listed order (intrinsic, upper case)."""
    return "".join(d[1] for d in dofs if d in ROTATIONS).upper()


def _header_value(lines: list[str], number: int, key: str, path: Path) -> str:
    if number > len(lines):
        raise MocapFormatError(path, number, f"file ends early: expected '{key} ...'")
    text = lines[number - 1]
    if not text.strip().lower().startswith(key.lower()):
        raise MocapFormatError(path, number, f"expected '{key} ...', got {text.strip()!r}")
    return text.split(":", 1)[1].strip()


def load_bvh(path: str | Path) -> Motion:
    """Read a BVH file into a `Motion`; `MocapFormatError` on corrupt or truncated files."""
    path = Path(path)
    lines = read_lines(path, "BVH")
    motion_line = next(
        (n for n, line in enumerate(lines, start=1) if line.strip().upper() == "MOTION"), None
    )
    if motion_line is None:
        raise MocapFormatError(path, None, "expected a MOTION section after the HIERARCHY")
    tokens = _Tokens(path, lines[: motion_line - 1])
    tokens.expect("HIERARCHY")
    tokens.expect("ROOT")
    joints: list[Joint] = []
    name, _ = tokens.next("the root name")
    _parse_joint(tokens, name, -1, joints)
    if tokens.pos != len(tokens.items):
        token, line = tokens.items[tokens.pos]
        raise MocapFormatError(path, line, f"expected MOTION after the root's '}}', got {token!r}")
    count = _header_value(lines, motion_line + 1, "Frames:", path)
    frame_time = _header_value(lines, motion_line + 2, "Frame Time:", path)
    if not count.isdigit():
        raise MocapFormatError(path, motion_line + 1, f"expected a frame count, got {count!r}")
    dt = float(parse_floats([frame_time], path, motion_line + 2, "the frame time")[0])
    if dt <= 0:
        raise MocapFormatError(path, motion_line + 2, f"expected a positive frame time, got {dt}")
    skeleton = Skeleton(tuple(joints), name=path.stem)
    width = len(skeleton.channels)
    rows = []
    for number in range(motion_line + 3, len(lines) + 1):
        values = lines[number - 1].split()
        if values:
            expect_count(values, width, path, number, f"frame {len(rows) + 1}")
            rows.append(parse_floats(values, path, number, f"frame {len(rows) + 1}"))
    if len(rows) != int(count):
        raise MocapFormatError(
            path, len(lines), f"expected {count} frames (the Frames: line), got {len(rows)}"
        )
    if not rows:
        raise MocapFormatError(path, motion_line + 1, "expected at least one frame")
    fps = 1.0 / dt
    fps = float(round(fps)) if abs(fps - round(fps)) < 1e-3 else fps
    return Motion(np.array(rows), skeleton.channels, fps, skeleton)


def _is_native(joint: Joint) -> bool:
    return not np.any(joint.axis)


def to_bvh_motion(motion: Motion) -> Motion:
    """The same motion on a BVH-ready skeleton (same joint positions, see the module doc).

    Joints with an axis rotation get channels ``Zrotation Yrotation Xrotation``; dof-less inner
    joints are folded into their children's offsets; the root's offset moves into its position
    channels. A BVH-ready motion comes back with the same numbers.
    """
    skel = motion.skeleton
    column = {c: k for k, c in enumerate(motion.channels)}
    kept: dict[int, int] = {}  # old joint index -> new index
    lift = {}  # old dof-less joint index -> (new parent, offset added to its children)
    joints: list[Joint] = []
    values: list[np.ndarray] = []
    for i, joint in enumerate(skel.joints):
        parent, extra = lift.get(joint.parent, (kept.get(joint.parent, -1), np.zeros(3)))
        offset = joint.offset + extra
        if not joint.dofs and joint.parent >= 0 and skel.children(i):
            lift[i] = (parent, offset)
            continue
        own = {d: motion.frames[:, column[f"{joint.name}.{d}"]] for d in joint.dofs}
        if parent < 0:
            for a, dof in enumerate(TRANSLATIONS):
                if dof in own:
                    own[dof] = own[dof] + offset[a]
                    offset = np.where(np.arange(3) == a, 0.0, offset)
        order = joint.rotation_order
        if not _is_native(joint):
            c = joint.rest_rotation
            angles = np.column_stack([own.pop(f"r{a.lower()}") for a in order])
            local = c @ euler_matrix(order, angles) @ c.T
            from scipy.spatial.transform import Rotation  # on first use (0.5 s to import)

            zyx = Rotation.from_matrix(local).as_euler("ZYX", degrees=True)
            own.update(rz=zyx[:, 0], ry=zyx[:, 1], rx=zyx[:, 2])
            order = "ZYX"
        moves = tuple(d for d in joint.dofs if d in TRANSLATIONS)
        dofs = moves + tuple(f"r{a.lower()}" for a in order)
        kept[i] = len(joints)
        joints.append(Joint(joint.name, parent, offset, dofs, order, end=joint.end))
        values.extend(own[d] for d in dofs)
    bvh_skeleton = Skeleton(tuple(joints), name=skel.name, units=skel.units)
    frames = np.column_stack(values) if values else np.zeros((len(motion), 0))
    return Motion(frames, bvh_skeleton.channels, motion.fps, bvh_skeleton)


def _same_form(a: Skeleton, b: Skeleton) -> bool:
    """Whether ``a`` and ``b`` have the same joints in any order: names, parents, dofs (as
    sets), axes and offsets (to the 1e-6 of written numbers)."""

    def close(u, v) -> bool:
        return np.allclose(u, v, rtol=1e-6, atol=1e-6 * (1.0 + np.abs(v).max()))

    def parent(skel: Skeleton, joint: Joint) -> str | None:
        return skel.joints[joint.parent].name if joint.parent >= 0 else None

    joints = {j.name: j for j in b.joints}
    return len(a.joints) == len(b.joints) and all(
        (k := joints.get(j.name)) is not None
        and parent(a, j) == parent(b, k)
        and set(j.dofs) == set(k.dofs)
        and close(j.axis, k.axis)
        and close(j.offset, k.offset)
        and (j.end is None) == (k.end is None)
        for j in a.joints
    )


def from_bvh_motion(
    motion: Motion, skeleton: Skeleton, reference: dict[str, float] | None = None
) -> Motion:
    """``motion`` on ``skeleton`` when its own skeleton is ``skeleton``'s BVH form, the inverse
    of `to_bvh_motion` (what reading back a BVH that gpdm wrote from an ASF motion gives).

    Each axis-rotated joint's angles are recovered from ``C⁻¹ M C`` in its own rotation order,
    each within 180° of ``reference[channel]`` (default 0); the root's offset comes out of its
    position channels; folded dof-less joints are restored. A motion that is not on the BVH
    form of ``skeleton`` (or already on ``skeleton``) comes back unchanged.
    """
    if motion.skeleton is skeleton or _same_form(motion.skeleton, skeleton):
        return motion  # the usual case: decided before the BVH form is built
    empty = Motion(np.zeros((1, len(skeleton.channels))), skeleton.channels, 1.0, skeleton)
    bvh_skeleton = to_bvh_motion(empty).skeleton
    if not _same_form(motion.skeleton, bvh_skeleton):
        return motion
    from scipy.spatial.transform import Rotation  # on first use (0.5 s to import)

    reference = reference or {}
    root_offset = {d: skeleton.root.offset[a] for a, d in enumerate(TRANSLATIONS)}
    columns = []
    for i, joint in enumerate(skeleton.joints):
        if not joint.dofs:
            continue
        written = motion.skeleton.joints[motion.skeleton.index(joint.name)]
        got = {d: motion.column(f"{joint.name}.{d}") for d in written.dofs}
        if i == 0:
            got = {d: v - root_offset[d] if d in TRANSLATIONS else v for d, v in got.items()}
        if not _is_native(joint):
            c = joint.rest_rotation
            local = euler_matrix("ZYX", np.column_stack([got[f"r{a}"] for a in "zyx"]))
            order = joint.rotation_order
            full = order + "".join(a for a in "XYZ" if a not in order)
            with warnings.catch_warnings():  # at gimbal lock any split composes the same
                warnings.filterwarnings("ignore", "Gimbal lock", UserWarning)
                angles = Rotation.from_matrix(c.T @ local @ c).as_euler(full, degrees=True)
            for k, a in enumerate(order):
                name = f"{joint.name}.r{a.lower()}"
                centre = reference.get(name, 0.0)
                got[f"r{a.lower()}"] = centre + (angles[:, k] - centre + 180.0) % 360.0 - 180.0
        columns.extend(got[d] for d in joint.dofs)
    return Motion(np.column_stack(columns), skeleton.channels, motion.fps, skeleton)


def format_bvh(motion: Motion) -> str:
    """BVH text of ``motion`` (converted by `to_bvh_motion` first)."""
    motion = to_bvh_motion(motion)
    return bvh_header(motion, len(motion)) + bvh_frames(motion)


def bvh_header(motion: Motion, n_frames: int) -> str:
    """The text before the frame lines of a BVH file of ``n_frames`` frames of ``motion``
    (BVH-ready, `to_bvh_motion`): the hierarchy, ``MOTION``, the frame count and time."""
    lines, _ = _hierarchy(motion.skeleton)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {format_numbers([1 / motion.fps])}"]
    return "\n".join(lines) + "\n"


def bvh_frames(motion: Motion) -> str:
    """The frame lines of ``motion`` (BVH-ready), in the channel order of `bvh_header`."""
    _, order = _hierarchy(motion.skeleton)
    columns = [motion.channels.index(c) for c in order]
    return "".join(format_numbers(frame) + "\n" for frame in motion.frames[:, columns])


def _hierarchy(skel: Skeleton) -> tuple[list[str], list[str]]:
    """The ``HIERARCHY`` lines of a BVH-ready skeleton, and its channels in file order."""
    lines = ["HIERARCHY"]
    order: list[str] = []

    def write(index: int, depth: int) -> None:
        joint = skel.joints[index]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {format_numbers(joint.offset)}")
        names = " ".join(_DOF_NAMES[d] for d in joint.dofs)
        lines.append(f"{pad}  CHANNELS {len(joint.dofs)} {names}".rstrip())
        order.extend(f"{joint.name}.{d}" for d in joint.dofs)
        children = skel.children(index)
        for child in children:
            write(child, depth + 1)
        if joint.end is not None or not children:
            end = np.zeros(3) if joint.end is None else joint.end
            lines.extend(
                [
                    f"{pad}  End Site",
                    f"{pad}  {{",
                    f"{pad}    OFFSET {format_numbers(end)}",
                    f"{pad}  }}",
                ]
            )
        lines.append(pad + "}")

    write(0, 0)
    return lines, order


def save_bvh(path: str | Path, motion: Motion) -> None:
    """Write ``motion`` as a BVH file (atomically); it opens in Blender and similar tools."""
    atomic_write(path, format_bvh(motion))
