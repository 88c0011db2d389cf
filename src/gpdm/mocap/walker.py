"""A built-in skeleton and a synthetic, periodic walking gait on it.

The skeleton follows the CMU bone names, hierarchy and dofs (so every encoder preset works on
it) with its own proportions: Y up, facing and walking along +Z, arms hanging down at rest, in
CMU-like length units (``length 0.45``: one unit is 1/0.45 inch, about 5.6 cm). Every channel
moves: a Fourier series in the gait phase plus small seeded Gaussian noise, so no column of an
encoded pose matrix is constant.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .layout import CMU_CHANNELS, CMU_LAYOUT
from .motion import Motion
from .skeleton import Joint, Skeleton

# (bone, parent, direction at rest, length); the right side mirrors the left in x.
_BONES = (
    ("lhipjoint", "root", (1.0, -1.0, 0.4), 2.2),
    ("lfemur", "lhipjoint", (0.3, -1.0, 0.0), 7.0),
    ("ltibia", "lfemur", (0.3, -1.0, 0.0), 7.2),
    ("lfoot", "ltibia", (0.0, -0.25, 1.0), 2.0),
    ("ltoes", "lfoot", (0.0, 0.0, 1.0), 1.0),
    ("lowerback", "root", (0.0, 1.0, -0.1), 2.0),
    ("upperback", "lowerback", (0.0, 1.0, 0.0), 2.0),
    ("thorax", "upperback", (0.0, 1.0, 0.0), 2.0),
    ("lowerneck", "thorax", (0.0, 1.0, 0.1), 1.6),
    ("upperneck", "lowerneck", (0.0, 1.0, 0.0), 1.6),
    ("head", "upperneck", (0.0, 1.0, 0.0), 1.6),
    ("lclavicle", "thorax", (1.0, 0.3, 0.0), 3.2),
    ("lhumerus", "lclavicle", (0.1, -1.0, 0.0), 5.0),
    ("lradius", "lhumerus", (0.0, -1.0, 0.1), 3.6),
    ("lwrist", "lradius", (0.0, -1.0, 0.0), 1.8),
    ("lhand", "lwrist", (0.0, -1.0, 0.0), 0.7),
    ("lfingers", "lhand", (0.0, -1.0, 0.0), 0.6),
    ("lthumb", "lwrist", (0.0, -1.0, 0.6), 0.8),
)

# Gait of the right side and the midline: channel -> (mean, ((harmonic, amplitude, phase), ...)),
# degrees for angles, length units for the root translations (tz also moves forward linearly).
_GAIT = {
    "root.tx": (0.0, ((1, 0.3, 0.0),)),
    "root.ty": (15.03, ((2, 1.51, 0.74),)),  # keeps the lower foot near y = 0
    "root.tz": (0.0, ((2, 0.1, 0.3),)),
    "root.rx": (2.0, ((2, 1.0, 0.4),)),
    "root.ry": (0.0, ((1, 3.0, 0.0),)),
    "root.rz": (0.0, ((1, 2.0, 1.2),)),
    "lowerback.rx": (3.0, ((2, 1.5, 0.2),)),
    "lowerback.ry": (0.0, ((1, -2.5, 0.1),)),
    "upperback.ry": (0.0, ((1, -2.0, 0.2),)),
    "thorax.ry": (0.0, ((1, -2.0, 0.3),)),
    "head.ry": (0.0, ((1, 1.5, 0.2),)),
    "rfemur.rx": (-10.0, ((1, -22.0, 0.0), (2, -3.0, 0.5))),
    "rfemur.ry": (0.0, ((1, 4.0, 0.6),)),
    "rfemur.rz": (-3.0, ((1, 3.0, 1.0), (2, 1.0, 0.2))),
    "rtibia.rx": (36.0, ((1, 26.0, 2.6), (2, 9.0, 0.4))),
    "rfoot.rx": (-2.0, ((1, 8.0, 1.0), (2, 5.0, 0.0))),
    "rfoot.rz": (0.0, ((1, 3.0, 0.5),)),
    "rtoes.rx": (5.0, ((1, 10.0, 2.0),)),
    "rclavicle.ry": (0.0, ((1, 2.0, 0.0),)),
    "rclavicle.rz": (0.0, ((2, 1.5, 0.0),)),
    "rhumerus.rx": (0.0, ((1, 15.0, 0.0), (2, 2.0, 0.7))),
    "rhumerus.rz": (6.0, ((1, 3.0, 0.5),)),
    "rradius.rx": (-20.0, ((1, -8.0, 0.5), (2, -2.0, 0.0))),
}
_MINOR_AMPLITUDE = 2.0  # degrees, for the channels the table leaves out
_PERIOD = 1.1  # seconds per gait cycle (two steps)
_SPEED = 21.0  # length units per second (about 1.2 m/s)
_NOISE = {"angle": 0.2, "translation": 0.01}  # noise standard deviations


_SIDED = {
    "hipjoint",
    "femur",
    "tibia",
    "foot",
    "toes",
    "clavicle",
    "humerus",
    "radius",
    "wrist",
    "hand",
    "fingers",
    "thumb",
}


def _is_left(bone: str) -> bool:
    return bone[0] == "l" and bone[1:] in _SIDED


def _mirror(vector: tuple[float, float, float]) -> tuple[float, float, float]:
    return (-vector[0], vector[1], vector[2])


def walker_skeleton() -> Skeleton:
    """The built-in skeleton: CMU bones and dofs (62 channels), no axis rotations."""
    bones = list(_BONES)
    bones += [
        ("r" + b[1:], "r" + p[1:] if _is_left(p) else p, _mirror(d), n)
        for b, p, d, n in _BONES
        if _is_left(b)
    ]
    dofs = dict(CMU_LAYOUT)
    vectors = {"root": np.zeros(3)}
    children: dict[str, list[str]] = {}
    for bone, parent, direction, length in bones:
        vectors[bone] = length * np.asarray(direction) / np.linalg.norm(direction)
        children.setdefault(parent, []).append(bone)
    joints: list[Joint] = []
    index: dict[str, int] = {}
    stack = [("root", None)]
    while stack:
        name, parent = stack.pop()
        d = dofs.get(name, ())
        index[name] = len(joints)
        joints.append(
            Joint(
                name=name,
                parent=-1 if parent is None else index[parent],
                offset=np.zeros(3) if parent is None else vectors[parent],
                dofs=d,
                rotation_order="".join(x[1] for x in d if x[0] == "r")[::-1].upper(),
                end=None if name in children else vectors[name],
            )
        )
        stack.extend((c, name) for c in reversed(children.get(name, [])))
    return Skeleton(
        tuple(joints), name="gpdm-walker", units={"mass": 1.0, "length": 0.45, "angle": "deg"}
    )


def _curve(channel: str) -> tuple[float, tuple[tuple[int, float, float], ...]]:
    """Mean and harmonics of one channel; the left side is the right one half a cycle later."""
    if channel in _GAIT:
        return _GAIT[channel]
    bone, dof = channel.split(".")
    mirrored = "r" + bone[1:] + "." + dof
    if _is_left(bone) and mirrored in _GAIT:
        mean, harmonics = _GAIT[mirrored]
        sign = -1.0 if dof in ("ry", "rz") else 1.0  # x-mirror flips y and z rotations
        return sign * mean, tuple((k, sign * a, p + k * np.pi) for k, a, p in harmonics)
    k = CMU_CHANNELS.index(channel)
    return 0.0, ((1 + k % 2, _MINOR_AMPLITUDE, 0.37 * k),)


def synthetic_walk(n_frames: int = 160, fps: float = 60.0, seed: int = 0) -> Motion:
    """A synthetic walk of ``n_frames`` at ``fps`` on `walker_skeleton` (seeded noise)."""
    if not (isinstance(n_frames, int | np.integer) and n_frames >= 2):
        raise InputError(f"n_frames must be an integer >= 2, got {n_frames!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a positive number, got {fps!r}")
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    phase = 2.0 * np.pi * t / _PERIOD
    frames = np.empty((n_frames, len(CMU_CHANNELS)))
    for c, channel in enumerate(CMU_CHANNELS):
        mean, harmonics = _curve(channel)
        frames[:, c] = mean + sum(a * np.sin(k * phase + p) for k, a, p in harmonics)
        scale = _NOISE["translation" if channel.startswith("root.t") else "angle"]
        frames[:, c] += scale * rng.standard_normal(n_frames)
    frames[:, CMU_CHANNELS.index("root.tz")] += _SPEED * t
    return Motion(frames, CMU_CHANNELS, fps, walker_skeleton())
