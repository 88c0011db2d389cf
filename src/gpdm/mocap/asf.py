"""ASF skeleton files (Acclaim Skeleton File, as written by the CMU database).

Read: ``:units`` (mass, length, angle), ``:root`` (``order``, ``axis``, ``position``,
``orientation``), ``:bonedata`` (``name``, ``direction``, ``length``, ``axis a b c ORDER``,
``dof``; ``limits`` are skipped) and ``:hierarchy``. Each ASF bone becomes a `Joint` at the
bone's start: its offset is the parent bone's vector ``direction · length`` (bones hanging
from the root start at the root), a leaf bone's own vector becomes its end site. The rotation
dofs compose in the order the ``dof`` line lists them (x first for ``rx ry rz``); the root's
in its ``axis`` order, its values in its ``order``. The root ``orientation`` is its axis.
Angles are stored in degrees (``angle rad`` files are converted).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..errors import InputError
from .skeleton import ROTATIONS, TRANSLATIONS, Joint, Skeleton
from .textfile import (
    MocapFormatError,
    expect_count,
    format_numbers,
    parse_floats,
    read_lines,
)

_SECTIONS = (":version", ":name", ":units", ":documentation", ":root", ":bonedata", ":hierarchy")


def _tokens(path: Path) -> list[tuple[int, list[str]]]:
    """Non-blank, non-comment lines as ``(line number, tokens)``."""
    out = []
    for number, line in enumerate(read_lines(path, "ASF"), start=1):
        tokens = line.split("#", 1)[0].split()
        if tokens:
            out.append((number, tokens))
    return out


def _rotation_order(dofs: list[str]) -> str:
    """Intrinsic rotation order for dofs listed "first applied first" (``rx ry rz`` -> ZYX)."""
    return "".join(d[1] for d in dofs if d in ROTATIONS)[::-1].upper()


def _root_rotation_order(axis_order: str, dofs) -> str:
    """The root's rotations compose in its ``axis`` order (only the dofs it has)."""
    return _rotation_order([f"r{a.lower()}" for a in axis_order if f"r{a.lower()}" in dofs])


def _parse_axis_order(token: str, path: Path, line: int) -> str:
    order = token.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise MocapFormatError(path, line, f"expected an axis order like XYZ, got {token!r}")
    return order


def _parse_dofs(tokens: list[str], path: Path, line: int, allowed: tuple[str, ...]) -> list[str]:
    dofs = [t.lower() for t in tokens]
    bad = [d for d in dofs if d not in allowed]
    if bad or len(set(dofs)) != len(dofs):
        raise MocapFormatError(
            path, line, f"expected distinct dofs from {' '.join(allowed)}, got {' '.join(tokens)}"
        )
    return dofs


class _Bone:
    """A bone block of ``:bonedata`` while it is being read."""

    def __init__(self, line: int):
        self.line = line
        self.name: str | None = None
        self.direction = np.zeros(3)
        self.length = 0.0
        self.axis = np.zeros(3)
        self.axis_order = "XYZ"
        self.dofs: list[str] = []

    @property
    def vector(self) -> np.ndarray:
        return self.direction * self.length


def _parse_bone_line(bone: _Bone, number: int, tokens: list[str], path: Path) -> None:
    key, args = tokens[0].lower(), tokens[1:]
    if key == "name":
        expect_count(args, 1, path, number, "name")
        bone.name = args[0]
    elif key == "direction":
        expect_count(args, 3, path, number, "direction")
        bone.direction = parse_floats(args, path, number, "direction")
    elif key == "length":
        expect_count(args, 1, path, number, "length")
        bone.length = float(parse_floats(args, path, number, "length")[0])
    elif key == "axis":
        expect_count(args, 4, path, number, "axis (three angles and an order)")
        bone.axis = parse_floats(args[:3], path, number, "axis")
        bone.axis_order = _parse_axis_order(args[3], path, number)
    elif key == "dof":
        bone.dofs = _parse_dofs(args, path, number, ROTATIONS + TRANSLATIONS)
    elif key not in ("id", "limits", "bodymass", "cofmass") and not key.startswith("("):
        raise MocapFormatError(path, number, f"unexpected {tokens[0]!r} in a bone block")


def load_asf(path: str | Path) -> Skeleton:
    """Read an ASF file into a `Skeleton`; `MocapFormatError` on corrupt or incomplete files."""
    path = Path(path)
    lines = _tokens(path)
    units = {"mass": 1.0, "length": 1.0, "angle": "deg"}
    name = path.stem
    root = {"order": None, "axis": "XYZ", "position": np.zeros(3), "orientation": np.zeros(3)}
    bones: dict[str, _Bone] = {}
    hierarchy: dict[str, list[str]] = {}
    section, bone, in_hierarchy = None, None, False
    for number, tokens in lines:
        key = tokens[0].lower()
        if key.startswith(":"):
            if key not in _SECTIONS:
                raise MocapFormatError(path, number, f"unknown ASF section {tokens[0]!r}")
            if bone is not None:
                raise MocapFormatError(path, number, "expected 'end' to close the bone block")
            section = key
            if key == ":name" and len(tokens) > 1:
                name = tokens[1]
        elif section == ":units":
            expect_count(tokens, 2, path, number, f"units {tokens[0]}")
            units[key] = (
                tokens[1]
                if key == "angle"
                else float(parse_floats(tokens[1:], path, number, key)[0])
            )
        elif section == ":root":
            args = tokens[1:]
            if key == "order":
                root["order"] = _parse_dofs(args, path, number, TRANSLATIONS + ROTATIONS)
            elif key == "axis":
                expect_count(args, 1, path, number, "root axis")
                root["axis"] = _parse_axis_order(args[0], path, number)
            elif key in ("position", "orientation"):
                expect_count(args, 3, path, number, f"root {key}")
                root[key] = parse_floats(args, path, number, f"root {key}")
            else:
                raise MocapFormatError(path, number, f"unexpected {tokens[0]!r} in :root")
        elif section == ":bonedata":
            if key == "begin":
                if bone is not None:
                    raise MocapFormatError(path, number, "expected 'end' before the next 'begin'")
                bone = _Bone(number)
            elif key == "end":
                if bone is None or bone.name is None:
                    raise MocapFormatError(path, number, "expected a bone block with a name")
                if bone.name in bones or bone.name == "root":
                    raise MocapFormatError(path, number, f"bone {bone.name!r} defined twice")
                bones[bone.name] = bone
                bone = None
            elif bone is None:
                raise MocapFormatError(path, number, f"expected 'begin', got {tokens[0]!r}")
            else:
                _parse_bone_line(bone, number, tokens, path)
        elif section == ":hierarchy":
            if key in ("begin", "end"):
                in_hierarchy = key == "begin"
                continue
            if not in_hierarchy:
                raise MocapFormatError(path, number, "expected 'begin' to open :hierarchy")
            for child in tokens:
                if child != "root" and child not in bones:
                    raise MocapFormatError(path, number, f"unknown bone {child!r} in :hierarchy")
            hierarchy.setdefault(tokens[0], []).extend(tokens[1:])
    if bone is not None:
        raise MocapFormatError(path, bone.line, "bone block not closed by 'end' (truncated?)")
    if root["order"] is None:
        raise MocapFormatError(path, None, "expected a :root section with an 'order' line")
    if units["angle"] not in ("deg", "rad"):
        raise MocapFormatError(
            path, None, f"expected 'angle deg' or 'angle rad' in :units, got {units['angle']!r}"
        )
    return _build(path, name, units, root, bones, hierarchy)


def _build(path, name, units, root, bones, hierarchy) -> Skeleton:
    """Joints in depth-first order from the root."""
    to_deg = 180.0 / np.pi if units["angle"] == "rad" else 1.0
    joints = [
        Joint(
            name="root",
            parent=-1,
            offset=root["position"],
            dofs=tuple(root["order"]),
            rotation_order=_root_rotation_order(root["axis"], root["order"]),
            axis=root["orientation"] * to_deg,
            axis_order=root["axis"],
        )
    ]
    stack = [(child, 0) for child in reversed(hierarchy.get("root", []))]
    vectors = {0: np.zeros(3)}
    while stack:
        bone_name, parent = stack.pop()
        if any(j.name == bone_name for j in joints):
            raise MocapFormatError(path, None, f"bone {bone_name!r} has two parents in :hierarchy")
        bone = bones[bone_name]
        children = hierarchy.get(bone_name, [])
        joints.append(
            Joint(
                name=bone_name,
                parent=parent,
                offset=vectors[parent],
                dofs=tuple(bone.dofs),
                rotation_order=_rotation_order(bone.dofs),
                axis=bone.axis * to_deg,
                axis_order=bone.axis_order,
                end=None if children else bone.vector,
            )
        )
        vectors[len(joints) - 1] = bone.vector
        stack.extend((child, len(joints) - 1) for child in reversed(children))
    unattached = sorted(set(bones) - {j.name for j in joints})
    if unattached:
        raise MocapFormatError(
            path, None, f"bones {unattached} are not reachable from the root in :hierarchy"
        )
    return Skeleton(tuple(joints), name=name, units=units)


def _bone_vector(skeleton: Skeleton, index: int) -> np.ndarray:
    """The ASF bone vector of joint ``index``: its children's common offset, or its end site."""
    joint = skeleton.joints[index]
    offsets = [skeleton.joints[c].offset for c in skeleton.children(index)]
    if joint.end is not None:
        offsets.append(joint.end)
    if not offsets:
        return np.zeros(3)
    if any(not np.allclose(o, offsets[0], rtol=0, atol=1e-12) for o in offsets):
        raise InputError(
            f"joint {joint.name!r} has children at different offsets; an ASF bone has one end. "
            "Save this skeleton as BVH instead."
        )
    return offsets[0]


def format_asf(skeleton: Skeleton) -> str:
    """The ASF text of ``skeleton`` (angles in degrees)."""
    root = skeleton.root
    if root.name != "root":
        raise InputError(f"an ASF skeleton's root must be called 'root', got {root.name!r}")
    if _root_rotation_order(root.axis_order, root.dofs) != root.rotation_order:
        raise InputError(
            f"the root's rotation order {root.rotation_order} differs from its axis order "
            f"{root.axis_order}; ASF composes the root rotations in axis order"
        )
    units = skeleton.units
    lines = [
        "# ASF file written by gpdm",
        ":version 1.10",
        f":name {skeleton.name}",
        ":units",
        f"  mass {format_numbers([units.get('mass', 1.0)])}",
        f"  length {format_numbers([units.get('length', 1.0)])}",
        "  angle deg",
        ":root",
        f"  order {' '.join(d.upper() for d in root.dofs)}",
        f"  axis {root.axis_order}",
        f"  position {format_numbers(root.offset)}",
        f"  orientation {format_numbers(root.axis)}",
        ":bonedata",
    ]
    for i, joint in enumerate(skeleton.joints[1:], start=1):
        if joint.parent == 0 and np.any(joint.offset):
            raise InputError(
                f"joint {joint.name!r} hangs from the root at a nonzero offset; ASF bones start "
                "at the root. Save this skeleton as BVH instead."
            )
        if _rotation_order([d for d in joint.dofs if d in ROTATIONS]) != joint.rotation_order:
            raise InputError(
                f"joint {joint.name!r}: rotation order {joint.rotation_order} cannot be written "
                "as an ASF dof line (it composes the rotations in the listed order)"
            )
        vector = _bone_vector(skeleton, i)
        length = float(np.linalg.norm(vector))
        direction = vector / length if length > 0 else np.array([0.0, 0.0, 1.0])
        lines += [
            "  begin",
            f"    id {i}",
            f"    name {joint.name}",
            f"    direction {format_numbers(direction)}",
            f"    length {format_numbers([length])}",
            f"    axis {format_numbers(joint.axis)} {joint.axis_order}",
        ]
        if joint.dofs:
            lines.append(f"    dof {' '.join(joint.dofs)}")
        lines.append("  end")
    lines += [":hierarchy", "  begin"]
    for i, joint in enumerate(skeleton.joints):
        children = skeleton.children(i)
        if children:
            lines.append(f"    {joint.name} " + " ".join(skeleton.joints[c].name for c in children))
    lines.append("  end")
    return "\n".join(lines) + "\n"


def save_asf(path: str | Path, skeleton: Skeleton) -> None:
    """Write ``skeleton`` as an ASF file (atomically)."""
    atomic_write(path, format_asf(skeleton))
