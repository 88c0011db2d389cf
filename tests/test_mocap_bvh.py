"""BVH: reading, writing, and ASF/AMC -> BVH with the same joint positions."""

from pathlib import Path

import numpy as np
import pytest

from gpdm.mocap import (
    MocapFormatError,
    format_bvh,
    from_bvh_motion,
    load_amc,
    load_bvh,
    save_bvh,
    synthetic_walk,
    to_bvh_motion,
)

DATA = Path(__file__).parent / "data"


def _assert_same_points(a, b, tol):
    na, nb = a.skeleton.point_names, b.skeleton.point_names
    common = [n for n in na if n in nb]
    # only CMU-style dof-less inner joints (which sit where their parent bone ends) are folded
    assert set(na) - set(nb) <= {"hip", "lhipjoint", "rhipjoint"}
    pa = a.positions()[:, [na.index(n) for n in common]]
    pb = b.positions()[:, [nb.index(n) for n in common]]
    np.testing.assert_allclose(pb, pa, rtol=0, atol=tol)


def _min_bone(motion):
    lengths = [np.linalg.norm(j.offset) for j in motion.skeleton.joints[1:]]
    return min(x for x in lengths if x > 0)


def test_cmu_asf_amc_to_bvh_keeps_joint_positions(cmu, tmp_path):
    m = load_amc(cmu / "07" / "07.asf", cmu / "07" / "07_01.amc")
    save_bvh(tmp_path / "walk.bvh", m)
    back = load_bvh(tmp_path / "walk.bvh")
    assert back.fps == 120.0 and len(back) == 316
    _assert_same_points(m, back, 1e-6 * _min_bone(m))


def test_tiny_and_walker_to_bvh_keep_joint_positions(tmp_path):
    for m in (load_amc(DATA / "tiny.asf", DATA / "tiny.amc"), synthetic_walk(40)):
        save_bvh(tmp_path / "m.bvh", m)
        _assert_same_points(m, load_bvh(tmp_path / "m.bvh"), 1e-6 * _min_bone(m))


def test_bvh_round_trip_is_exact(tmp_path):
    m = to_bvh_motion(load_amc(DATA / "tiny.asf", DATA / "tiny.amc"))
    save_bvh(tmp_path / "a.bvh", m)
    back = load_bvh(tmp_path / "a.bvh")
    assert back.channels == m.channels
    np.testing.assert_array_equal(back.frames, m.frames)
    assert format_bvh(back) == (tmp_path / "a.bvh").read_text()


def _reordered(motion, channels):
    return motion.frames[:, [motion.channels.index(c) for c in channels]]


def test_from_bvh_motion_inverts_to_bvh_motion(cmu, tmp_path):
    """A BVH written from an ASF motion reads back onto the ASF skeleton with its own numbers:
    axis rotations, folded dof-less joints, 1- and 2-dof joints and the root offset undone."""
    for m in (
        load_amc(DATA / "tiny.asf", DATA / "tiny.amc"),
        load_amc(cmu / "07" / "07.asf", cmu / "07" / "07_01.amc"),
    ):
        save_bvh(tmp_path / "m.bvh", m)
        written = load_bvh(tmp_path / "m.bvh")
        assert set(written.channels) != set(m.channels) or not np.allclose(
            _reordered(written, m.channels), m.frames
        )
        reference = dict(zip(m.channels, m.frames.mean(axis=0)))
        back = from_bvh_motion(written, m.skeleton, reference)
        assert back.skeleton is m.skeleton and set(back.channels) == set(m.channels)
        np.testing.assert_allclose(_reordered(back, m.channels), m.frames, rtol=0, atol=1e-5)


def test_from_bvh_motion_leaves_other_motions_and_takes_angles_near_the_reference(tmp_path):
    m = load_amc(DATA / "tiny.asf", DATA / "tiny.amc")
    assert from_bvh_motion(m, m.skeleton) is m  # already on the skeleton
    walk = synthetic_walk(20)
    assert from_bvh_motion(walk, m.skeleton) is walk  # another skeleton
    save_bvh(tmp_path / "m.bvh", m)
    written = load_bvh(tmp_path / "m.bvh")
    plain = from_bvh_motion(written, m.skeleton)
    shifted = {c: 360.0 if ".r" in c else 0.0 for c in m.channels}
    turned = from_bvh_motion(written, m.skeleton, shifted)
    axis_joints = [j.name for j in m.skeleton.joints if np.any(j.axis) and j.dofs]
    for c in (c for c in m.channels if c.split(".")[0] in axis_joints and ".r" in c):
        a, b = plain.column(c), turned.column(c)
        assert np.all(np.abs(b - 360.0) <= 180.0) and np.allclose((b - a) % 360.0, 0.0)


def test_bvh_text_layout():
    text = format_bvh(load_amc(DATA / "tiny.asf", DATA / "tiny.amc"))
    lines = text.splitlines()
    assert lines[:5] == [
        "HIERARCHY",
        "ROOT root",
        "{",
        "  OFFSET 0.0 0.0 0.0",
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
    ]
    assert "  JOINT thigh" in lines and "  JOINT hip" not in lines  # the dof-less hip is folded
    assert lines[lines.index("  JOINT thigh") + 2] == "    OFFSET 1.0 0.0 0.0"
    assert "Frames: 3" in lines and f"Frame Time: {1 / 120!r}" in lines


def test_reads_the_imusim_bvh(cmu):
    m = load_bvh(cmu / "16" / "16_15.bvh")
    assert m.frames.shape == (471, 90) and m.fps == 120.0
    assert m.channels[:4] == ("root.tx", "root.ty", "root.tz", "root.rz")
    assert m.skeleton.joints[0].rotation_order == "ZXY"
    np.testing.assert_allclose(m.positions()[0, 0], [6.939, 97.422, -151.953])  # absolute


def test_lf_and_crlf_bvh(tmp_path):
    text = format_bvh(synthetic_walk(5))
    (tmp_path / "lf.bvh").write_text(text)
    (tmp_path / "crlf.bvh").write_bytes(text.replace("\n", "\r\n").encode())
    np.testing.assert_array_equal(
        load_bvh(tmp_path / "lf.bvh").frames, load_bvh(tmp_path / "crlf.bvh").frames
    )


BVH_TEXT = format_bvh(load_amc(DATA / "tiny.asf", DATA / "tiny.amc"))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("Frames: 3", "Frames: 4", "expected 4 frames"),
        ("Frames: 3", "Frames: three", "expected a frame count"),
        ("Zrotation Yrotation Xrotation", "Zrotation Yrotation Wrotation", "expected a channel"),
        ("CHANNELS 6", "CHANNELS six", "expected a channel count"),
        ("OFFSET 1.0 0.0 0.0", "OFFSET 1.0 zero 0.0", "expected numbers for the OFFSET"),
        ("JOINT shin", "JOINT thigh", "joint name 'thigh' used twice"),
        ("MOTION", "MOTIONS", "expected a MOTION section"),
        ("\n1.0 2.0 3.0", "\nnan 2.0 3.0", "expected finite numbers for frame 2"),
    ],
)
def test_corrupt_bvh(tmp_path, old, new, message):
    assert old in BVH_TEXT
    (tmp_path / "bad.bvh").write_text(BVH_TEXT.replace(old, new, 1))
    with pytest.raises(MocapFormatError, match=message) as err:
        load_bvh(tmp_path / "bad.bvh")
    assert "bad.bvh" in str(err.value)


def test_truncated_bvh(tmp_path):
    lines = BVH_TEXT.splitlines()
    (tmp_path / "cut.bvh").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(MocapFormatError, match=r"expected 3 frames .* got 2"):
        load_bvh(tmp_path / "cut.bvh")
    (tmp_path / "short.bvh").write_text(BVH_TEXT[:120])
    with pytest.raises(MocapFormatError, match=r"expected a MOTION section"):
        load_bvh(tmp_path / "short.bvh")
    head = BVH_TEXT[: BVH_TEXT.index("MOTION")]
    (tmp_path / "open.bvh").write_text(head[: head.rindex("}")] + "MOTION\nFrames: 1\n")
    with pytest.raises(MocapFormatError, match=r"file ends early: expected '}'"):
        load_bvh(tmp_path / "open.bvh")
    last = lines[-1].split()
    (tmp_path / "wide.bvh").write_text("\n".join([*lines[:-1], " ".join(last[:-1])]) + "\n")
    with pytest.raises(MocapFormatError, match=f"line {len(lines)}: expected {len(last)} values"):
        load_bvh(tmp_path / "wide.bvh")
