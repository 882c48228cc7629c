"""BVH reader and writer: forgiving input, faithful output, one error type for broken files."""

from __future__ import annotations

import os
import re
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_bvh_files, shared_path

from stylegraft import kinematics, quat
from stylegraft.errors import FormatError
from stylegraft.io import load_motion, save_motion
from stylegraft.io.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from stylegraft.motion import Motion
from stylegraft.skeleton import Skeleton

# A small valid file; the broken-file tests each damage one thing in it.
GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
1 90 0 0 0 0 10 0 0
"""


def line_of(text: str, needle: str, nth: int = 0) -> int:
    """1-based number of the ``nth`` line containing ``needle``."""
    hits = [i + 1 for i, line in enumerate(text.split("\n")) if needle in line]
    return hits[nth]


def broken(text: str, line: int) -> FormatError:
    """Parse ``text``, expect a FormatError naming ``line``; return it for message checks."""
    with pytest.raises(FormatError) as info:
        parse_bvh(text, "broken.bvh")
    assert info.value.line == line, str(info.value)
    assert str(info.value).startswith(f"broken.bvh:{line}: "), str(info.value)
    return info.value


def world(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World positions of joints [F, J, 3] and end sites [F, E, 3]."""
    rot, pos = kinematics.forward(motion)
    return pos, kinematics.end_site_positions(motion.skeleton, rot, pos)


@cache
def cached_read(path: Path) -> Motion:
    return read_bvh(path)


def frame_block(text: str) -> np.ndarray:
    """The raw numbers after 'Frame Time', one row per non-blank line (independent of the reader)."""
    body = re.split(r"Frame Time:[^\n]*\n", text.replace("\r", ""), maxsplit=1)[1]
    rows = [line.split() for line in body.split("\n") if line.strip()]
    return np.array(rows, dtype=float)


SHARED = shared_bvh_files()
SHARED_IDS = [p.name for p in SHARED]


def shared_or_skip(path: Path | None) -> Path:
    if path is None:
        pytest.skip("shared test data not available: no BVH under ../shared/data")
    return path


# ------------------------------------------------------------------------------------------------
# broken files: FormatError naming the line
# ------------------------------------------------------------------------------------------------
def test_good_fixture_reads():
    """The base fixture itself is valid (so each broken case below fails for its one defect)."""
    m = parse_bvh(GOOD)
    assert m.num_frames == 2 and m.skeleton.names == ("Hips", "Chest")


def test_truncated_after_frames_line():
    """A MOTION block cut after 'Frames:' reports the missing Frame Time line."""
    text = GOOD[: GOOD.index("Frame Time")]
    err = broken(text, line_of(text, "Frames:"))
    assert "Frame Time" in err.detail


def test_truncated_inside_frame_line():
    """A file cut in the middle of a frame line names that frame, its line and the count."""
    text = GOOD[: GOOD.rindex(" 10 0 0")]
    err = broken(text, line_of(text, "1 90 0"))
    assert "frame 2" in err.detail and "6 values" in err.detail and "expected 9" in err.detail


def test_fewer_values_than_channels():
    """A frame line with fewer values says which frame and how many were expected."""
    text = GOOD.replace("0 90 0 0 0 0 0 0 0", "0 90 0 0 0 0 0 0")
    err = broken(text, line_of(text, "0 90 0"))
    assert "frame 1 has 8 values" in err.detail and "expected 9" in err.detail


def test_more_values_than_channels():
    """A frame line with an extra value is an error too, not silently shifted data."""
    text = GOOD.replace("1 90 0 0 0 0 10 0 0", "1 90 0 0 0 0 10 0 0 7")
    err = broken(text, line_of(text, "1 90 0"))
    assert "10 values" in err.detail


def test_unknown_channel_name():
    """An unknown channel name is named, with the valid names listed."""
    text = GOOD.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrot Yrotation")
    err = broken(text, line_of(text, "Xrot "))
    assert "'Xrot'" in err.detail and "Xrotation" in err.detail


def test_channel_count_larger_than_names():
    """CHANNELS 6 with only three names on the line says so."""
    text = GOOD.replace("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation")
    err = broken(text, line_of(text, "End Site"))
    assert "only 3 names" in err.detail


def test_repeated_channel():
    """A channel listed twice in one joint is rejected."""
    text = GOOD.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation Zrotation")
    err = broken(text, line_of(text, "CHANNELS 3"))
    assert "twice" in err.detail


def test_missing_closing_brace():
    """A joint block that is never closed names the joint and the line where it opened."""
    lines = GOOD.split("\n")
    del lines[line_of(GOOD, "}", nth=2) - 1]  # the root's closing brace
    text = "\n".join(lines)
    err = broken(text, line_of(text, "MOTION"))
    assert "missing '}'" in err.detail and "'Hips'" in err.detail


def test_missing_opening_brace():
    """A JOINT not followed by '{' is reported on the line of what came instead."""
    lines = GOOD.split("\n")
    del lines[line_of(GOOD, "JOINT Chest")]  # the '{' after JOINT Chest
    text = "\n".join(lines)
    err = broken(text, line_of(text, "OFFSET 0 10 0"))
    assert "missing '{'" in err.detail


def test_extra_closing_brace():
    """One '}' too many is called unbalanced braces."""
    text = GOOD.replace("}\nMOTION", "}\n}\nMOTION")
    err = broken(text, line_of(text, "MOTION") - 1)
    assert "unbalanced braces" in err.detail


@pytest.mark.parametrize("value", ["-3", "2.5", "many", "inf"])
def test_bad_frames_count(value):
    """A negative, fractional or non-numeric Frames count is rejected on its line."""
    text = GOOD.replace("Frames: 2", f"Frames: {value}")
    err = broken(text, line_of(text, "Frames:"))
    assert "Frames" in err.detail


def test_frames_zero():
    """Frames: 0 is an error: a motion needs frames."""
    text = GOOD.replace("Frames: 2", "Frames: 0")
    err = broken(text, line_of(text, "Frames:"))
    assert "no frames" in err.detail


def test_no_frame_lines():
    """Frames declared but no frame lines at all is an error naming the line after Frame Time."""
    text = GOOD[: GOOD.index("0 90 0")]
    err = broken(text, line_of(text, "Frame Time") + 1)
    assert "no frame lines" in err.detail


def test_non_numeric_value():
    """A word among the frame values is named with its line."""
    text = GOOD.replace("1 90 0 0 0 0 10 0 0", "1 90 0 0 zero 0 10 0 0")
    err = broken(text, line_of(text, "zero"))
    assert "'zero' is not a number" in err.detail


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN", "1e400", "-1e13"])
def test_non_finite_value(value):
    """nan, inf, overflowing and absurdly large values are rejected with their line."""
    text = GOOD.replace("1 90 0 0 0 0 10 0 0", f"1 90 0 0 {value} 0 10 0 0")
    err = broken(text, line_of(text, value))
    assert value in err.detail


def test_non_finite_offset():
    """A nan OFFSET is rejected too (it would poison every world position)."""
    text = GOOD.replace("OFFSET 0 10 0", "OFFSET 0 nan 0")
    err = broken(text, line_of(text, "nan"))
    assert "OFFSET of joint 'Chest'" in err.detail


def test_missing_hierarchy():
    """A file not starting with HIERARCHY says what it found."""
    text = GOOD.replace("HIERARCHY\n", "")
    err = broken(text, 1)
    assert "expected HIERARCHY" in err.detail


def test_missing_root():
    """HIERARCHY not followed by ROOT is an error on that line."""
    text = GOOD.replace("ROOT Hips", "JOINT Hips")
    err = broken(text, 2)
    assert "expected ROOT" in err.detail


def test_missing_motion_section():
    """A file that ends after the hierarchy reports the missing MOTION section."""
    text = GOOD[: GOOD.index("MOTION")]
    err = broken(text, text.count("\n") + 1)
    assert "no MOTION" in err.detail


@pytest.mark.parametrize("value", ["0", "-0.01", "abc", "nan", "1e-320"])
def test_bad_frame_time(value):
    """A zero, negative, non-numeric or reciprocal-overflowing Frame Time is rejected."""
    text = GOOD.replace("Frame Time: 0.0333333", f"Frame Time: {value}")
    err = broken(text, line_of(text, "Frame Time"))
    assert "Frame Time" in err.detail


def test_duplicate_joint_names():
    """Two joints of one name: the second is reported, with the line of the first."""
    text = GOOD.replace("JOINT Chest", "JOINT Hips")
    err = broken(text, line_of(text, "JOINT Hips"))
    assert "duplicate joint name 'Hips'" in err.detail and "line 2" in err.detail


@pytest.mark.parametrize("text", ["", "   \n\n\t\r\n"])
def test_empty_file(text):
    """An empty or whitespace-only file is an error on line 1."""
    err = broken(text, 1)
    assert "empty" in err.detail


def test_binary_garbage():
    """Binary data is reported as such, with the line of the first binary byte."""
    lines = GOOD.encode().split(b"\n")
    lines.insert(3, b"\x89PNG\x00\x01\xff\xfe")
    with pytest.raises(FormatError) as info:
        parse_bvh(b"\n".join(lines), "broken.bvh")
    assert info.value.line == 4 and "binary" in info.value.detail


def test_binary_file_on_disk(tmp_path):
    """read_bvh on a random binary file raises FormatError, never a decode error."""
    path = tmp_path / "noise.bvh"
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(FormatError) as info:
        read_bvh(path)
    assert info.value.line is not None and str(path) in str(info.value)


def test_missing_file(tmp_path):
    """A path that does not exist is a FormatError naming it."""
    with pytest.raises(FormatError, match="no such file"):
        read_bvh(tmp_path / "nope.bvh")


def test_fewer_frame_lines_than_declared():
    """Frames: 3 with two frame lines names the expected and the found count."""
    text = GOOD.replace("Frames: 2", "Frames: 3")
    err = broken(text, line_of(text, "1 90 0"))
    assert "Frames: 3 declared but only 2" in err.detail


def test_more_frame_lines_than_declared_reads_declared():
    """Frames: 1 with two frame lines reads one frame and warns (documented choice)."""
    text = GOOD.replace("Frames: 2", "Frames: 1")
    with pytest.warns(UserWarning, match="2 frame lines but Frames: 1"):
        m = parse_bvh(text)
    assert m.num_frames == 1 and m.root_pos[0, 0] == 0.0


# ------------------------------------------------------------------------------------------------
# forgiving input
# ------------------------------------------------------------------------------------------------
FORGIVING = (
    "HIERARCHY\r\n"
    "ROOT root\r\n"
    "{\r\n"
    "\tOFFSET\t1 2 3\r\n"
    "\tCHANNELS 3 Yrotation Xrotation Zrotation\r\n"  # 3-channel root, YXZ
    "\r\n"
    "\tJOINT a\r\n"
    "\t{\r\n"
    "\t\tOFFSET 10 0 0\r\n"
    # XYZ order, positions after rotations
    "\t\tCHANNELS 6 Xrotation Yrotation Zrotation Xposition Yposition Zposition\r\n"
    "\t\tEnd Site\r\n"
    "\t\t{\r\n"
    "\t\t\tOFFSET 0 5 0\r\n"
    "\t\t}\r\n"
    "\t}\r\n"
    "}\r\n"
    "MOTION\r\n"
    "Frames:\t4\r\n"
    "Frame Time:\t0.04\r\n"
    "9.0e1 0 0    0 0 90   2.0E+01 0 0\r\n"
    "\r\n"
    "0\t90\t0\t0 0 0\t1.5E+1 -0 2.5e0\r\n"
    "90 90 0 0 0 0 0 1e1 0\r\n"
    "   \r\n"
    "0 0 0 90 90 0 10 0 0\r\n"
)
# World positions worked out by hand (Ry(90) takes x to -z; Rx(90) takes y to z).
FORGIVING_JOINTS = [
    [[1, 2, 3], [1, 2, -17]],  # root Ry90; a at (20,0,0)
    [[1, 2, 3], [16, -0.5, 3]],  # root Rx90; a at (15,0,2.5)
    [[1, 2, 3], [11, 2, 3]],  # root Ry90*Rx90 (YXZ); a at (0,10,0) -> (10,0,0)
    [[1, 2, 3], [11, 2, 3]],  # root identity; a at (10,0,0)
]
FORGIVING_SITES = [
    [[1, 2, -12]],  # Ry90*Rz90 (0,5,0) = (0,0,5)
    [[16, -0.5, 8]],  # Rx90 (0,5,0) = (0,0,5)
    [[16, 2, 3]],  # Ry90*Rx90 (0,5,0) = (5,0,0)
    [[11, 2, 8]],  # a: Rx90*Ry90 (XYZ) (0,5,0) = (0,0,5)
]


def test_forgiving_file_world_positions():
    """Tabs, CRLF, blank lines, sci notation, positions after rotations, YXZ and XYZ orders."""
    m = parse_bvh(FORGIVING.encode(), "forgiving.bvh")
    joints, sites = world(m)
    np.testing.assert_allclose(joints, FORGIVING_JOINTS, atol=1e-9)
    np.testing.assert_allclose(sites, FORGIVING_SITES, atol=1e-9)
    assert m.fps == pytest.approx(25.0)
    assert m.skeleton.channels[0] == ("Yrotation", "Xrotation", "Zrotation")
    assert m.pos_local is not None  # joint 'a' animates its translation


def test_forgiving_old_mac_line_endings():
    """Bare CR line endings read the same as LF."""
    a = parse_bvh(FORGIVING.replace("\r\n", "\r"))
    b = parse_bvh(FORGIVING.replace("\r\n", "\n"))
    np.testing.assert_array_equal(world(a)[0], world(b)[0])


def test_forgiving_layout_variants():
    """Braces on keyword lines, lower-case keywords, 'End site', spaced names, BOM, partial channels."""
    text = (
        "\ufeffhierarchy\nroot Left Hip {\n offset 0 0 0\n channels 1 Yposition\n"
        " joint Knee  Joint { offset 1 2 3 channels 0\n end site { offset 0 -4 0 } }\n"
        " JOINT Toe\n {\n OFFSET 0 0 7\n CHANNELS 2 zrotation xposition\n }\n}\n"
        "motion\nframes: 1\nframe time: 0.5\n5 90 3\n"
    )
    m = parse_bvh(text)
    assert m.skeleton.names == ("Left Hip", "Knee Joint", "Toe")
    assert m.skeleton.channels == (("Yposition",), (), ("Zrotation", "Xposition"))
    joints, sites = world(m)
    # Root: only Y animated (5), X and Z keep the OFFSET; Toe: X replaced by 3, Y/Z from OFFSET.
    np.testing.assert_allclose(joints[0], [[0, 5, 0], [1, 7, 3], [3, 5, 7]], atol=1e-12)
    np.testing.assert_allclose(sites[0], [[1, 3, 3]], atol=1e-12)


def test_latin1_joint_name(tmp_path):
    """A Latin-1 encoded joint name reads (no UnicodeDecodeError)."""
    path = tmp_path / "latin.bvh"
    path.write_bytes(GOOD.replace("Chest", "\xc9paule").encode("latin-1"))
    assert read_bvh(path).skeleton.names[1] == "\xc9paule"


def test_without_frames_line_reads_every_frame():
    """A MOTION block without 'Frames:' reads every frame line."""
    m = parse_bvh(GOOD.replace("Frames: 2\n", ""))
    assert m.num_frames == 2


def test_euler_order_matches_quat_from_euler():
    """Channels 'Zrotation Xrotation Yrotation' give quat.from_euler(radians, 'ZXY')."""
    m = parse_bvh(GOOD.replace("0 0 0 0 0 0\n1 90", "0 0 0 10 20 30\n1 90"))
    expected = quat.from_euler(np.radians([10.0, 20.0, 30.0]), "ZXY")
    np.testing.assert_allclose(m.rot_local[0, 1], expected, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# real data: declared values, speed, round trips
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", SHARED or [None], ids=SHARED_IDS or ["no-data"])
def test_declared_frames_and_frame_time_honored(path):
    """Frames: and Frame Time: of every shared BVH are what the motion reports."""
    path = shared_or_skip(path)
    head = path.read_text(errors="replace")
    frames = int(re.search(r"Frames:\s*(\d+)", head).group(1))
    frame_time = float(re.search(r"Frame Time:\s*(\S+)", head).group(1))
    m = cached_read(path)
    assert m.num_frames == frames
    assert m.fps == pytest.approx(1.0 / frame_time, rel=1e-12)


@pytest.mark.parametrize("path", SHARED or [None], ids=SHARED_IDS or ["no-data"])
def test_round_trip_shared_file(path, tmp_path):
    """read, write, read: same topology, channels, end sites, timing and world positions."""
    path = shared_or_skip(path)
    a = cached_read(path)
    out = tmp_path / path.name
    write_bvh(a, out)
    b = read_bvh(out)
    sa, sb = a.skeleton, b.skeleton
    assert sb.names == sa.names and sb.channels == sa.channels
    np.testing.assert_array_equal(sb.parents, sa.parents)
    np.testing.assert_array_equal(sb.end_site_parents, sa.end_site_parents)
    np.testing.assert_allclose(sb.end_site_offsets, sa.end_site_offsets, atol=1e-9)
    np.testing.assert_allclose(sb.offsets, sa.offsets, atol=1e-9)
    assert b.num_frames == a.num_frames and b.fps == pytest.approx(a.fps, rel=1e-8)
    tol = 1e-4 * sa.height()
    for wa, wb in zip(world(a), world(b)):
        assert np.abs(wa - wb).max() <= tol


@pytest.mark.parametrize("path", SHARED or [None], ids=SHARED_IDS or ["no-data"])
def test_unedited_file_rewrites_same_channel_values(path):
    """Rewritten channel values equal the file's: positions exactly, angles modulo 360.

    Joints whose middle Euler angle reaches 80 degrees are skipped (gimbal: there the writer may
    pick the other, equivalent triple to stay continuous).
    """
    path = shared_or_skip(path)
    m = cached_read(path)
    before = frame_block(path.read_text(errors="replace"))
    after = frame_block(format_bvh(m))
    assert before.shape == after.shape
    col, checked = 0, 0
    for chans in m.skeleton.channels:
        rot = [col + k for k, c in enumerate(chans) if c.endswith("rotation")]
        pos = [col + k for k, c in enumerate(chans) if c.endswith("position")]
        col += len(chans)
        np.testing.assert_allclose(after[:, pos], before[:, pos], atol=1e-5)
        if len(rot) == 3 and np.abs(before[:, rot[1]]).max() < 80:
            diff = (after[:, rot] - before[:, rot] + 180.0) % 360.0 - 180.0
            assert np.abs(diff).max() < 1e-5
            checked += 1
    assert checked >= len(m.skeleton.channels) // 2


def test_largest_bandai_clip_reads_whole():
    """The largest Bandai clip (2.4 MB) reads all its frames (its read time is in `stylegraft bench`'s notes)."""
    path = shared_path("bandai", "dataset-1_dance-short_normal_001.bvh")
    m = read_bvh(path)
    assert m.num_frames == 1901


def test_bandai_has_pos_local_cmu_does_not():
    """pos_local is set only when a non-root joint has position channels."""
    assert cached_read(shared_path("bandai", "dataset-1_run_normal_001.bvh")).pos_local is not None
    assert cached_read(shared_path("cmu", "131_01.bvh")).pos_local is None


def test_against_pybvh_on_cmu():
    """World positions of the 3-channel CMU clip agree with pybvh, an independent reader."""
    pybvh = pytest.importorskip("pybvh")
    path = shared_path("cmu", "131_01.bvh")
    ref = pybvh.read_bvh_file(path)
    ours = cached_read(path)
    joints, sites = world(ours)
    idx = [ours.skeleton.index(n) for n in ref.joint_names]
    np.testing.assert_allclose(joints[:, idx], ref.joint_positions(), atol=1e-9)
    ref_sites = ref.node_positions()[:, [i for i, n in enumerate(ref.nodes) if n.is_end_site()]]
    np.testing.assert_allclose(sites, ref_sites, atol=1e-9)


# ------------------------------------------------------------------------------------------------
# writer
# ------------------------------------------------------------------------------------------------
def chain_skeleton(channels=()) -> Skeleton:
    return Skeleton(
        names=("root", "mid", "tip"),
        parents=np.array([-1, 0, 1]),
        offsets=np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0]], dtype=float),
        channels=channels,
        end_site_parents=np.array([2]),
        end_site_offsets=np.array([[0, 0.5, 0]]),
    )


def chain_motion(frames: int = 5, seed: int = 0, channels=()) -> Motion:
    rng = np.random.default_rng(seed)
    rot = quat.normalize(rng.normal(size=(frames, 3, 4)))
    return Motion(chain_skeleton(channels), 24.0, rng.normal(size=(frames, 3)), rot, name="chain")


def test_generated_motion_uses_default_channels(tmp_path):
    """A motion built in code writes the skeleton's default channels and reads back the same."""
    m = chain_motion()
    write_bvh(m, tmp_path / "gen.bvh")
    back = read_bvh(tmp_path / "gen.bvh")
    assert back.skeleton.channels[0] == ("Xposition", "Yposition", "Zposition",
                                         "Zrotation", "Xrotation", "Yrotation")
    assert back.skeleton.channels[1] == ("Zrotation", "Xrotation", "Yrotation")
    for wa, wb in zip(world(m), world(back)):
        np.testing.assert_allclose(wa, wb, atol=1e-7)
    assert back.fps == pytest.approx(24.0, rel=1e-8)


def test_layout_widened_when_it_cannot_express_the_motion(tmp_path):
    """A joint rotated about an axis it has no channel for gains channels instead of losing data."""
    chans = (("Xposition", "Yposition", "Zposition"), ("Yrotation",), ())
    m = chain_motion(channels=chans)
    back = parse_bvh(format_bvh(m))
    assert back.skeleton.channels[1][0] == "Yrotation" and len(back.skeleton.channels[1]) == 3
    assert len(back.skeleton.channels[2]) == 3
    for wa, wb in zip(world(m), world(back)):
        np.testing.assert_allclose(wa, wb, atol=1e-7)


def test_layout_kept_when_it_can_express_the_motion():
    """A joint with only 'Yrotation', rotated about Y only, keeps its one channel."""
    chans = (("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
             ("Yrotation",), ())
    m = chain_motion(channels=chans)
    angle = np.linspace(0, 3, m.num_frames)
    rot = m.rot_local.copy()
    rot[:, 1] = quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), angle)
    rot[:, 2] = quat.identity((m.num_frames,))
    back = parse_bvh(format_bvh(m.with_rotations(rot)))
    assert back.skeleton.channels == chans
    np.testing.assert_allclose(back.rot_local[:, 1], rot[:, 1], atol=1e-8)


def test_static_motion_without_channels_is_readable():
    """A rest pose on a skeleton with no channels at all still writes a file that reads back."""
    sk = chain_skeleton(channels=((), (), ()))
    m = Motion(sk, 30.0, np.zeros((2, 3)), quat.identity((2, 3)))
    back = parse_bvh(format_bvh(m))
    assert back.num_frames == 2
    np.testing.assert_allclose(world(back)[0], world(m)[0], atol=1e-12)


def test_non_depth_first_skeleton_writes_in_file_order():
    """Joints indexed breadth-first are written depth-first and keep their world positions."""
    sk = Skeleton(names=("root", "a", "b", "a2", "b2"), parents=np.array([-1, 0, 0, 1, 2]),
                  offsets=np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 2, 0]], float))
    rng = np.random.default_rng(3)
    m = Motion(sk, 30.0, rng.normal(size=(4, 3)), quat.normalize(rng.normal(size=(4, 5, 4))))
    back = parse_bvh(format_bvh(m))
    assert back.skeleton.names == ("root", "a", "a2", "b", "b2")
    idx = [sk.index(n) for n in back.skeleton.names]
    np.testing.assert_allclose(world(back)[0], world(m)[0][:, idx], atol=1e-7)


def test_written_euler_curves_are_continuous():
    """Spinning 720 degrees about Z is written as one rising curve, not jumps of 360."""
    frames = 73
    m = chain_motion(frames)
    rot = quat.identity((frames, 3))
    rot[:, 1] = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(np.arange(frames) * 10.0))
    values = frame_block(format_bvh(m.with_rotations(rot)))
    z_mid = values[:, 6]  # root has 6 channels; mid's first channel is Zrotation
    np.testing.assert_allclose(z_mid, np.arange(frames) * 10.0, atol=1e-6)


def test_written_euler_curves_continuous_through_gimbal():
    """Rotating about X past 90 degrees (ZXY middle axis) keeps X rising, no 180-degree flips."""
    frames = 30
    m = chain_motion(frames)
    rot = quat.identity((frames, 3))
    x_deg = np.arange(frames) * 7.0 + 1.0  # passes 90 without hitting it exactly
    rot[:, 1] = quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(x_deg))
    values = frame_block(format_bvh(m.with_rotations(rot)))
    np.testing.assert_allclose(values[:, 7], x_deg, atol=1e-6)
    assert np.abs(np.diff(values[:, 6:9], axis=0)).max() < 8.0


def test_writer_keeps_euler_orders_and_frame_time():
    """YXZ and XYZ orders, channel order and frame time survive a write."""
    m = parse_bvh(FORGIVING)
    text = format_bvh(m)
    assert "CHANNELS 3 Yrotation Xrotation Zrotation" in text
    assert "CHANNELS 6 Xrotation Yrotation Zrotation Xposition Yposition Zposition" in text
    assert "Frame Time: 0.04\n" in text
    back = parse_bvh(text)
    np.testing.assert_allclose(world(back)[0], FORGIVING_JOINTS, atol=1e-9)
    np.testing.assert_allclose(world(back)[1], FORGIVING_SITES, atol=1e-9)


def test_writer_rejects_non_finite_motion(tmp_path):
    """A motion with nan is refused before anything is written."""
    m = chain_motion()
    bad = m.with_rotations(m.rot_local, root_pos=np.full_like(m.root_pos, np.nan))
    with pytest.raises(FormatError, match="non-finite"):
        write_bvh(bad, tmp_path / "nan.bvh")
    assert list(tmp_path.iterdir()) == []


def test_save_and_load_motion_dispatch(tmp_path):
    """io.save_motion / io.load_motion reach this module for .bvh."""
    m = parse_bvh(GOOD)
    save_motion(m, tmp_path / "x.bvh")
    np.testing.assert_allclose(world(load_motion(tmp_path / "x.bvh"))[0], world(m)[0], atol=1e-9)


class _HalfWriter:
    """A file that writes half of what it is given, then fails like a full disk."""

    def __init__(self, fh):
        self.fh = fh

    def write(self, text):
        self.fh.write(text[: len(text) // 2])
        self.fh.flush()
        raise OSError(28, "No space left on device")

    def __getattr__(self, name):
        return getattr(self.fh, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.fh.close()


def test_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    """A write failing midway keeps the old file intact and leaves no partial or temp file."""
    dest = tmp_path / "clip.bvh"
    dest.write_text("old contents")
    real_fdopen = os.fdopen
    monkeypatch.setattr(os, "fdopen", lambda *a, **k: _HalfWriter(real_fdopen(*a, **k)))
    with pytest.raises(OSError, match="No space"):
        write_bvh(parse_bvh(GOOD), dest)
    with pytest.raises(OSError, match="No space"):
        write_bvh(parse_bvh(GOOD), tmp_path / "new.bvh")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh"]
    assert dest.read_text() == "old contents"
