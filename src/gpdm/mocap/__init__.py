"""Motion capture data: ASF/AMC and BVH files, forward kinematics and pose encodings.

The conventions (units, rotation orders, channel names) are in ``docs/mocap.md`` and in the
docstrings of `gpdm.mocap.skeleton`.
"""

from .amc import CMU_FPS, format_amc, load_amc, read_amc, save_amc
from .asf import format_asf, load_asf, save_asf
from .bvh import format_bvh, from_bvh_motion, load_bvh, save_bvh, to_bvh_motion
from .encode import PRESETS, ROOT_ROTATIONS, PoseEncoder
from .layout import CMU_CHANNELS, WANG50_CHANNELS
from .motion import Motion
from .skeleton import Joint, Skeleton, forward_kinematics
from .textfile import MocapFormatError
from .walker import synthetic_walk, walker_skeleton

__all__ = [
    "CMU_CHANNELS",
    "CMU_FPS",
    "PRESETS",
    "ROOT_ROTATIONS",
    "WANG50_CHANNELS",
    "Joint",
    "MocapFormatError",
    "Motion",
    "PoseEncoder",
    "Skeleton",
    "format_amc",
    "format_asf",
    "format_bvh",
    "forward_kinematics",
    "from_bvh_motion",
    "load_amc",
    "load_asf",
    "load_bvh",
    "read_amc",
    "save_amc",
    "save_asf",
    "save_bvh",
    "synthetic_walk",
    "to_bvh_motion",
    "walker_skeleton",
]
