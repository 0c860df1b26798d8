"""BVH parser: every statement and edge case of issue 2 item 6 on text the tests write,
and the two real files of tests/data/bvh (counts from tests/data/PROVENANCE.md)."""

from __future__ import annotations

import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

import engine
from engine import LoadWarning, Motion, ParseError, load_bvh, parse_bvh
from engine.formats.motion import CHANNEL_NAMES

ZYX = ("Zrotation", "Yrotation", "Xrotation")
POS = ("Xposition", "Yposition", "Zposition")

# A small skeleton: a root with two chains, one End Site each, written as
# exporters write it (braces on their own lines, tabs).
SMALL = """\
HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 1.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 2 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 0.5 0
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 1 -2 0.25
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -1 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 4 5 6 7 8 9 10 11 12
-1 -2 -3 -4 -5 -6 -7 -8 -9 -10 -11 -12
"""


def parse(text: str, **kw) -> Motion:
    return parse_bvh(text, source="t.bvh", **kw)


def parse_error(text: str) -> ParseError:
    with pytest.raises(ParseError) as info:
        parse(text)
    assert info.value.source == "t.bvh"
    return info.value


def motion_text(frames: str, header: str = "Frames: 2\nFrame Time: 0.5\n") -> str:
    return SMALL.split("MOTION\n")[0] + "MOTION\n" + header + frames


# ------------------------------------------------------------------ the basic file


def test_small_file_structure_and_values():
    m = parse(SMALL)
    assert m.source == "t.bvh"
    assert m.joint_names == ["Hips", "Spine", "Leg"]
    assert m.parents.dtype == np.int32 and m.parents.tolist() == [-1, 0, 0]
    assert m.offsets.dtype == np.float64 and m.offsets.shape == (3, 3)
    np.testing.assert_array_equal(m.offsets, [[0, 1, 0], [0, 2, 0], [1, -2, 0.25]])
    assert m.channels == [POS + ZYX, ZYX, ("Xrotation", "Yrotation", "Zrotation")]
    assert m.channel_start.dtype == np.int64 and m.channel_start.tolist() == [0, 6, 9]
    assert m.frame_time == 0.5
    assert m.frames.dtype == np.float64 and m.frames.shape == (2, 12)
    assert m.frames.flags.c_contiguous
    np.testing.assert_array_equal(m.frames[0], np.arange(1, 13))
    np.testing.assert_array_equal(m.frames[1], -np.arange(1, 13))
    assert m.num_frames == 2 and m.num_joints == 3 and m.num_channels == 12
    assert m.duration == 0.5
    # End Sites are not joints, but their offsets are kept for drawing.
    assert m.end_site_parents.dtype == np.int32 and m.end_site_parents.tolist() == [1, 2]
    np.testing.assert_array_equal(m.end_site_offsets, [[0, 0.5, 0], [0, -1, 0]])


def test_public_names_are_exported():
    assert engine.parse_bvh is parse_bvh and engine.load_bvh is load_bvh
    assert issubclass(ParseError, ValueError)


def test_parents_first_dfs_preorder_and_channel_columns():
    text = """HIERARCHY
ROOT a
{ OFFSET 0 0 0 CHANNELS 3 Xposition Yposition Zposition
  JOINT b { OFFSET 1 0 0 CHANNELS 0
    JOINT c { OFFSET 2 0 0 CHANNELS 1 Zrotation }
  }
  JOINT d { OFFSET 3 0 0 CHANNELS 2 Yrotation Xrotation
    End Site { OFFSET 0 0 1 }
  }
}
MOTION
Frames: 1
Frame Time: 1
10 20 30 40 50 60
"""
    m = parse(text)
    assert m.joint_names == ["a", "b", "c", "d"]
    assert m.parents.tolist() == [-1, 0, 1, 0]
    assert all(m.parents[j] < j for j in range(m.num_joints))
    assert m.channels == [POS, (), ("Zrotation",), ("Yrotation", "Xrotation")]
    assert m.channel_start.tolist() == [0, 3, 3, 4]
    # Joint d's Yrotation is column 4 of the row.
    assert m.frames[0, m.channel_start[3]] == 50
    assert m.end_site_parents.tolist() == [3]


# ---------------------------------------------------------------- syntax variants


@pytest.mark.parametrize("end_site", ["End Site", "END SITE", "end site", "End  site", "EndSite"])
def test_end_site_in_any_case_is_never_a_joint(end_site):
    m = parse(SMALL.replace("End Site", end_site))
    assert m.joint_names == ["Hips", "Spine", "Leg"]
    assert len(m.end_site_parents) == 2


def test_keywords_and_channel_names_in_any_case_are_normalised():
    text = (SMALL.replace("CHANNELS", "channels").replace("OFFSET", "Offset")
            .replace("JOINT", "joint").replace("ROOT", "Root")
            .replace("HIERARCHY", "hierarchy").replace("MOTION", "motion")
            .replace("Frames:", "FRAMES:").replace("Frame Time:", "frame time:")
            .replace("Xposition", "XPOSITION").replace("Zrotation", "zrotation")
            .replace("Yrotation", "yRotation"))
    m = parse(text)
    assert m.channels == parse(SMALL).channels
    assert all(set(c) <= set(CHANNEL_NAMES) for c in m.channels)
    np.testing.assert_array_equal(m.frames, parse(SMALL).frames)


def test_every_channel_order_is_kept_per_joint():
    orders = [("Xrotation", "Yrotation", "Zrotation"), ("Yrotation", "Zrotation", "Xrotation"),
              ZYX, ("Xrotation", "Zrotation", "Yrotation")]
    joints = "".join(
        f"JOINT j{i} {{ OFFSET 0 {i} 0 CHANNELS 3 {' '.join(o)} }}\n" for i, o in enumerate(orders)
    )
    text = ("HIERARCHY\nROOT r {\nOFFSET 0 0 0\n"
            "CHANNELS 6 Zrotation Xposition Yrotation Zposition Xrotation Yposition\n"
            f"{joints}}}\nMOTION\nFrames: 0\nFrame Time: 0.1\n")
    m = parse(text)
    assert m.channels[0] == ("Zrotation", "Xposition", "Yrotation", "Zposition", "Xrotation",
                             "Yposition")
    assert m.channels[1:] == orders
    assert m.frames.shape == (0, 18)


def test_braces_on_the_same_line_and_one_line_hierarchy():
    compact = (
        "HIERARCHY\nROOT Hips { OFFSET 0.0 1.0 0.0 CHANNELS 6 Xposition Yposition Zposition"
        " Zrotation Yrotation Xrotation\n"
        "JOINT Spine{OFFSET 0 2 0 CHANNELS 3 Zrotation Yrotation Xrotation"
        " End Site{OFFSET 0 0.5 0}}\n"
        "JOINT Leg {\nOFFSET 1 -2 0.25 CHANNELS 3 Xrotation Yrotation Zrotation\n"
        "End Site { OFFSET 0 -1 0 } } }\n"
        "MOTION\nFrames: 2\nFrame Time: 0.5\n"
        "1 2 3 4 5 6 7 8 9 10 11 12\n-1 -2 -3 -4 -5 -6 -7 -8 -9 -10 -11 -12\n"
    )
    a, b = parse(compact), parse(SMALL)
    assert a.joint_names == b.joint_names
    assert a.channels == b.channels
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    np.testing.assert_array_equal(a.end_site_offsets, b.end_site_offsets)
    np.testing.assert_array_equal(a.frames, b.frames)


@pytest.mark.parametrize("newline", ["\r\n", "\r"], ids=["crlf", "cr"])
def test_crlf_and_cr_line_ends(newline):
    a, b = parse(SMALL.replace("\n", newline)), parse(SMALL)
    assert a.joint_names == b.joint_names
    np.testing.assert_array_equal(a.frames, b.frames)
    # Line numbers still count lines, whatever ends them.
    err = parse_error(SMALL.replace("OFFSET 0 2 0", "OFFSET 0 2").replace("\n", newline))
    assert err.line == 8


def test_tabs_and_extra_whitespace_everywhere():
    text = SMALL.replace(" ", "\t \t").replace("Frame\t \tTime:", "Frame Time:")
    m = parse(text)
    np.testing.assert_array_equal(m.frames, parse(SMALL).frames)
    assert m.joint_names == ["Hips", "Spine", "Leg"]


def test_leading_bom_and_blank_lines_are_ignored():
    m = parse("\ufeff\n\n" + SMALL + "\n\n")
    assert m.num_frames == 2


@pytest.mark.parametrize(
    "name", ["mixamorig:Hips", "Left Arm", "Bip01 L Thigh", "arm.L", "left-hand", "a.b:c-d e"]
)
def test_joint_names_keep_spaces_dots_colons_dashes(name):
    m = parse(SMALL.replace("JOINT Spine", f"JOINT {name}").replace("ROOT Hips", "ROOT\tHips "))
    assert m.joint_names == ["Hips", name, "Leg"]
    assert m.joint_index(name) == 1


def test_name_ends_at_a_brace_on_the_same_line():
    m = parse(SMALL.replace("JOINT Spine\n\t{", "JOINT Left Arm{"))
    assert m.joint_names[1] == "Left Arm"


def test_several_roots_each_get_parent_minus_one():
    second = "ROOT Prop\n{\nOFFSET 5 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n"
    text = SMALL.replace("MOTION\n", second + "MOTION\n").replace(
        "1 2 3 4 5 6 7 8 9 10 11 12", "1 2 3 4 5 6 7 8 9 10 11 12 13 14 15").replace(
        "-10 -11 -12", "-10 -11 -12 -13 -14 -15")
    m = parse(text)
    assert m.joint_names == ["Hips", "Spine", "Leg", "Prop"]
    assert m.parents.tolist() == [-1, 0, 0, -1]
    assert m.channel_start.tolist() == [0, 6, 9, 12]
    assert m.frames[1, 12:].tolist() == [-13, -14, -15]


def test_joint_without_children_or_end_site():
    text = SMALL.replace("\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 0.5 0\n\t\t}\n", "", 1)
    m = parse(text)
    assert m.end_site_parents.tolist() == [2]


def test_joints_with_no_channels():
    text = SMALL.replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 0").replace(
        "7 8 9 10 11 12", "7 8 9").replace("-7 -8 -9 -10 -11 -12", "-7 -8 -9")
    m = parse(text)
    assert m.channels[1] == ()
    assert m.channel_start.tolist() == [0, 6, 6]
    assert m.frames.shape == (2, 9)


# ------------------------------------------------------------------------- MOTION


@pytest.mark.parametrize(
    ("written", "value"),
    [(".0083333", 0.0083333), ("0.033333", 0.033333), ("1e-2", 0.01), ("1E-02", 0.01),
     ("+.5", 0.5), ("2", 2.0), ("3.", 3.0)],
)
def test_frame_time_in_any_number_format(written, value):
    m = parse(SMALL.replace("Frame Time: 0.5", f"Frame Time:\t{written}"))
    assert m.frame_time == value


@pytest.mark.parametrize("header", ["Frames: 2", "Frames:2", "frames :\t2", "Frames: +2"])
def test_frames_header_spellings(header):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert parse(SMALL.replace("Frames: 2", header)).num_frames == 2


def test_number_formats_in_rows():
    row = "1e2 -1.5E+1 .25 -.5 +3 4. 0 -0 7 8 9 1e-3"
    m = parse(motion_text(row + "\n" + row, "Frames: 2\nFrame Time: 1\n"))
    np.testing.assert_array_equal(m.frames[1], [100, -15, 0.25, -0.5, 3, 4, 0, 0, 7, 8, 9, 1e-3])


def test_rows_need_not_be_one_per_line_only_whitespace_differs():
    rows = "1   2\t3 4 5 6 7 8 9 10 11 12  \n\n   -1 -2 -3 -4 -5 -6 -7 -8 -9 -10 -11 -12\t\n"
    np.testing.assert_array_equal(parse(motion_text(rows)).frames, parse(SMALL).frames)


def test_careful_reader_agrees_with_the_numpy_pass():
    # A non-ASCII separator (no-break space) sends the block to the line-by-line
    # reader, which must give the same numbers as the one-pass numpy reader.
    rng = np.random.default_rng(1)
    values = rng.uniform(-180, 180, (40, 12)).round(4)
    rows = "\n".join(" ".join(f"{v:.4f}" for v in r) for r in values) + "\n"
    header = "Frames: 40\nFrame Time: 0.1\n"
    fast = parse(motion_text(rows, header))
    careful = parse(motion_text(rows.replace(" ", "\u00a0", 1), header))
    np.testing.assert_array_equal(fast.frames, values)
    np.testing.assert_array_equal(careful.frames, values)


def test_more_rows_than_frames_says_uses_them_and_warns():
    text = SMALL.replace("Frames: 2", "Frames: 1")
    with pytest.warns(LoadWarning, match=r"t\.bvh:26: Frames: says 1 but the file has 2 data rows"):
        m = parse(text)
    assert m.num_frames == 2


def test_fewer_rows_than_frames_says_uses_them_and_warns():
    text = SMALL.replace("Frames: 2", "Frames: 5")
    with pytest.warns(LoadWarning, match="says 5 but the file has 2 data rows; using 2"):
        m = parse(text)
    np.testing.assert_array_equal(m.frames, parse(SMALL).frames)


def test_zero_frames_is_a_skeleton_only():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = parse(motion_text("", "Frames: 0\nFrame Time: 0.5\n"))
    assert m.frames.shape == (0, 12) and m.frames.dtype == np.float64
    assert m.num_frames == 0 and m.duration == 0.0
    assert m.joint_names == ["Hips", "Spine", "Leg"]


def test_all_joints_without_channels():
    text = ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n"
            "MOTION\nFrames: 3\nFrame Time: 0.1\n\n\n\n")
    m = parse(text)
    assert m.frames.shape == (3, 0)
    err = parse_error(text.replace("\n\n\n\n", "\n\n1\n\n"))
    assert (err.line, err.message) == (15, "frame 1 has 1 values, expected 0")


def test_zero_frame_time_for_a_single_pose_warns_and_uses_30_fps():
    text = motion_text("1 2 3 4 5 6 7 8 9 10 11 12\n", "Frames: 1\nFrame Time: 0\n")
    with pytest.warns(LoadWarning, match=r"t\.bvh:27: Frame Time: 0 for a single pose"):
        m = parse(text)
    assert m.frame_time == pytest.approx(1 / 30)


def test_absurd_frames_header_is_refused_without_allocating():
    text = SMALL.replace("Frames: 2", "Frames: 1000000000000")
    tracemalloc.start()
    try:
        with pytest.raises(ParseError) as info:
            parse(text)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20
    assert info.value.line == 26
    assert info.value.message == (
        "Frames: 1000000000000 is more than the file holds (room for at most 2 frames)")


def test_counts_with_thousands_of_digits_are_parse_errors():
    digits = "9" * 5000
    err = parse_error(SMALL.replace("Frames: 2", f"Frames: {digits}"))
    assert err.line == 26
    assert err.message == (f"Frames: {'9' * 32}... is more than the file holds "
                           "(room for at most 2 frames)")
    err = parse_error(SMALL.replace("CHANNELS 3", f"CHANNELS {digits}", 1))
    assert (err.line, err.message) == (9, f"CHANNELS count must be 0 to 6, got {'9' * 32}...")


def test_parse_accepts_bytes_like_load():
    assert parse(SMALL.encode()).joint_names == ["Hips", "Spine", "Leg"]


# -------------------------------------------------------------------------- errors

ERRORS = [
    # (what, transform of SMALL, line, message)
    ("empty", lambda t: "", 1, "empty file"),
    ("blank", lambda t: " \n\t\n", 1, "empty file"),
    ("garbage", lambda t: "hello world\n", 1, "expected HIERARCHY, got 'hello'"),
    ("no root", lambda t: "HIERARCHY\nMOTION\n", 2, "HIERARCHY has no ROOT"),
    ("only header", lambda t: "HIERARCHY\n", 1, "expected ROOT, got end of file"),
    ("root without name", lambda t: t.replace("ROOT Hips", "ROOT"), 2, "ROOT without a name"),
    ("missing open brace", lambda t: t.replace("JOINT Spine\n\t{", "JOINT Spine"), 7,
     "expected '{' after JOINT 'Spine', got 'OFFSET'"),
    ("missing close brace", lambda t: t.replace("\t}\n\tJOINT Leg", "\tJOINT Leg"), 24,
     "missing '}': ROOT 'Hips' (line 2) is not closed before MOTION"),
    ("truncated", lambda t: t[: t.index("\tJOINT Leg")], 14,
     "unexpected end of file: ROOT 'Hips' (line 2) is not closed"),
    ("truncated in offset", lambda t: t[: t.index("2 0\n")], 8, "OFFSET has 1 numbers, expected 3"),
    ("missing channels", lambda t: t.replace("\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n", ""),
     9, "expected CHANNELS, got 'End'"),
    ("offset twice", lambda t: t.replace("\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n",
                                         "\t\tOFFSET 0 0 0\n"), 9,
     "expected CHANNELS, got 'OFFSET'"),
    ("channels before offset", lambda t: t.replace(
        "\tOFFSET 0.0 1.0 0.0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation"
        " Xrotation\n", "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
        "\n\tOFFSET 0.0 1.0 0.0\n"), 4, "expected OFFSET, got 'CHANNELS'"),
    ("unknown channel", lambda t: t.replace("3 Zrotation Yrotation", "3 Wrotation Yrotation", 1),
     9, "unknown channel 'Wrotation'"),
    ("channel twice", lambda t: t.replace("3 Zrotation Yrotation", "3 Zrotation Zrotation", 1),
     9, "channel Zrotation listed twice"),
    ("too few channel names", lambda t: t.replace("3 Zrotation Yrotation Xrotation",
                                                  "3 Zrotation Yrotation", 1), 9,
     "CHANNELS count 3 does not match the 2 names listed"),
    ("too many channel names", lambda t: t.replace("3 Zrotation Yrotation Xrotation",
                                                   "2 Zrotation Yrotation Xrotation", 1), 9,
     "CHANNELS count 2 does not match the 3 names listed"),
    ("channel count too big", lambda t: t.replace("CHANNELS 3", "CHANNELS 7", 1), 9,
     "CHANNELS count must be 0 to 6, got 7"),
    ("channel count not a number", lambda t: t.replace("CHANNELS 3", "CHANNELS three", 1), 9,
     "expected the CHANNELS count, got 'three'"),
    ("offset two numbers", lambda t: t.replace("OFFSET 1 -2 0.25", "OFFSET 1 -2"), 17,
     "OFFSET has 2 numbers, expected 3"),
    ("offset four numbers", lambda t: t.replace("OFFSET 1 -2 0.25", "OFFSET 1 -2 0.25 4"), 17,
     "OFFSET has 4 numbers, expected 3"),
    ("offset bad number", lambda t: t.replace("OFFSET 1 -2 0.25", "OFFSET 1 -2 0,25"), 17,
     "bad number '0,25' in OFFSET"),
    ("offset nan", lambda t: t.replace("OFFSET 1 -2 0.25", "OFFSET 1 -2 nan"), 17,
     "bad number 'nan' in OFFSET"),
    ("offset overflow", lambda t: t.replace("OFFSET 1 -2 0.25", "OFFSET 1 -2 1e999"), 17,
     "number out of range '1e999' in OFFSET"),
    ("duplicate names", lambda t: t.replace("JOINT Leg", "JOINT Spine"), 15,
     "duplicate joint name 'Spine' (first at line 6)"),
    ("end without site", lambda t: t.replace("End Site", "End Zone", 1), 10,
     "expected 'End Site', got 'End Zone'"),
    ("end site with channels", lambda t: t.replace("OFFSET 0 0.5 0", "OFFSET 0 0.5 0 CHANNELS 0"),
     12, "expected '}' to close End Site, got 'CHANNELS'"),
    ("stray token", lambda t: t.replace("\tJOINT Leg", "\tBONE Leg"), 15,
     "expected JOINT, End Site or '}', got 'BONE'"),
    ("root inside joint", lambda t: t.replace("\tJOINT Leg", "\tROOT Leg"), 15,
     "expected JOINT, End Site or '}', got 'ROOT'"),
    ("extra close brace", lambda t: t.replace("}\nMOTION", "}\n}\nMOTION"), 25,
     "expected ROOT or MOTION, got '}'"),
    ("missing motion", lambda t: t[: t.index("MOTION")], 24,
     "expected ROOT or MOTION, got end of file"),
    ("text after motion", lambda t: t.replace("MOTION", "MOTION 2"), 25,
     "unexpected '2' after MOTION"),
    ("missing frames", lambda t: t.replace("Frames: 2\n", ""), 26,
     "expected 'Frames:', got 'Frame Time: 0.5'"),
    ("eof after motion", lambda t: t[: t.index("Frames")], 25,
     "expected 'Frames:', got end of file"),
    ("bad frames", lambda t: t.replace("Frames: 2", "Frames: two"), 26,
     "bad frame count 'two' (expected a whole number)"),
    ("negative frames", lambda t: t.replace("Frames: 2", "Frames: -2"), 26,
     "bad frame count '-2' (expected a whole number)"),
    ("fractional frames", lambda t: t.replace("Frames: 2", "Frames: 2.5"), 26,
     "bad frame count '2.5' (expected a whole number)"),
    ("missing frame time", lambda t: t.replace("Frame Time: 0.5\n", ""), 27,
     "expected 'Frame Time:', got '1 2 3 4 5 6 7 8 9 10 11 12'"),
    ("bad frame time", lambda t: t.replace("Frame Time: 0.5", "Frame Time: fast"), 27,
     "bad frame time 'fast'"),
    ("empty frame time", lambda t: t.replace("Frame Time: 0.5", "Frame Time:"), 27,
     "bad frame time ''"),
    ("negative frame time", lambda t: t.replace("Frame Time: 0.5", "Frame Time: -0.5"), 27,
     "Frame Time must be positive, got -0.5"),
    ("zero frame time", lambda t: t.replace("Frame Time: 0.5", "Frame Time: 0.0"), 27,
     "Frame Time must be positive, got 0.0"),
    ("short row", lambda t: t.replace("-11 -12", "-11"), 29, "frame 2 has 11 values, expected 12"),
    ("long row", lambda t: t.replace("11 12\n", "11 12 13\n"), 28,
     "frame 1 has 13 values, expected 12"),
    ("bad number in row", lambda t: t.replace("-5 -6", "-5 x6"), 29, "bad number 'x6' in frame 2"),
    ("two dots", lambda t: t.replace("-5 -6", "-5 -6.0.0"), 29, "bad number '-6.0.0' in frame 2"),
    ("nan in row", lambda t: t.replace("4 5 6", "4 nan 6"), 28, "bad number 'nan' in frame 1"),
    ("inf in row", lambda t: t.replace("4 5 6", "4 -inf 6"), 28, "bad number '-inf' in frame 1"),
    ("overflow in row", lambda t: t.replace("4 5 6", "4 1e400 6"), 28,
     "number out of range '1e400' in frame 1"),
    ("comma in row", lambda t: t.replace("4 5 6", "4,5 6"), 28, "bad number '4,5' in frame 1"),
    ("row split in two", lambda t: t.replace("6 7", "6\n7"), 28,
     "frame 1 has 6 values, expected 12"),
]


@pytest.mark.parametrize(("transform", "line", "message"), [e[1:] for e in ERRORS],
                         ids=[e[0] for e in ERRORS])
def test_malformed_text_gives_place_and_reason(transform, line, message):
    err = parse_error(transform(SMALL))
    assert (err.line, err.message) == (line, message)
    assert str(err) == f"t.bvh:{line}: {message}"


def test_error_message_for_a_very_long_token_stays_short():
    err = parse_error("x" * 10_000)
    assert err.line == 1 and len(err.message) < 80


def test_deep_nesting_does_not_hit_the_recursion_limit():
    depth = 5000
    text = ("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 0\n"
            + "".join(f"JOINT j{i} {{ OFFSET 0 1 0 CHANNELS 0\n" for i in range(depth))
            + "}\n" * (depth + 1) + "MOTION\nFrames: 0\nFrame Time: 1\n")
    m = parse(text)
    assert m.num_joints == depth + 1 and m.parents[-1] == depth - 1


# ---------------------------------------------------------------------- load_bvh


def test_load_reads_utf8_with_bom_and_keeps_path_as_source(tmp_path: Path):
    path = tmp_path / "bom.bvh"
    path.write_bytes(b"\xef\xbb\xbf" + SMALL.replace("Spine", "Wirbels\u00e4ule").encode())
    m = load_bvh(path)
    assert m.joint_names[1] == "Wirbels\u00e4ule"
    assert m.source == str(path)
    assert load_bvh(str(path)).source == str(path)


def test_load_latin1_text_warns_and_reads(tmp_path: Path):
    path = tmp_path / "latin1.bvh"
    path.write_bytes(SMALL.replace("Spine", "Wirbels\u00e4ule").encode("latin-1"))
    with pytest.warns(LoadWarning, match=r"latin1\.bvh:6: not valid UTF-8 \(byte 0xe4\)"):
        m = load_bvh(path)
    assert m.joint_names[1] == "Wirbels\u00e4ule"


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be"])
def test_load_refuses_utf16_at_line_1(tmp_path: Path, encoding: str):
    path = tmp_path / "u16.bvh"
    path.write_bytes(SMALL.encode(encoding))
    with pytest.raises(ParseError) as info:
        load_bvh(path)
    assert info.value.line == 1 and info.value.source == str(path)
    assert "UTF-16" in info.value.message and "save it as UTF-8" in info.value.message


def test_load_refuses_binary_at_line_1(tmp_path: Path):
    path = tmp_path / "bin.bvh"
    path.write_bytes(b"HIERARCHY\n\x00\x01\x02garbage")
    with pytest.raises(ParseError) as info:
        load_bvh(path)
    assert (info.value.line, info.value.message) == (
        1, "binary data, not a text file (byte 0x00 at offset 10)")


def test_load_missing_file_raises_file_not_found(tmp_path: Path):
    with pytest.raises(FileNotFoundError):
        load_bvh(tmp_path / "nope.bvh")


# -------------------------------------------------------------------- real files


def _rows_from_text(path: Path) -> list[str]:
    """The data lines of a BVH file, found without the parser."""
    lines = path.read_bytes().decode().splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.strip().lower().startswith("frame time"))
    return [ln for ln in lines[at + 1 :] if ln.strip()]


def test_cmu_01_01_counts_and_values(data_dir: Path):
    path = data_dir / "bvh" / "cmu_01_01.bvh"
    m = load_bvh(path)
    assert m.num_joints == 31
    assert len(m.end_site_parents) == 7 and m.end_site_offsets.shape == (7, 3)
    assert m.num_frames == 2752
    assert m.frame_time == 0.0083333
    assert m.channels[0] == POS + ZYX
    assert all(c == ZYX for c in m.channels[1:])
    assert m.frames.shape == (2752, 6 + 30 * 3)
    assert m.joint_names[:3] == ["Hips", "LHipJoint", "LeftUpLeg"]
    assert m.parents[0] == -1 and (m.parents[1:] >= 0).all()
    assert all(m.parents[j] < j for j in range(31))
    np.testing.assert_array_equal(m.offsets[2], [1.36306, -1.79463, 0.83929])
    rows = _rows_from_text(path)
    assert len(rows) == 2752
    for k in (0, 1, 1000, 2751):
        np.testing.assert_array_equal(m.frames[k], [float(v) for v in rows[k].split()])


def test_mixamo_counts_and_values(data_dir: Path):
    path = data_dir / "bvh" / "mixamo_freebvh.bvh"
    assert b"\r\n" in path.read_bytes()
    m = load_bvh(path)
    assert m.num_joints == 55
    assert all(n.startswith("mixamorig:") for n in m.joint_names)
    assert m.joint_names[0] == "mixamorig:Hips"
    assert m.num_frames == 69
    assert m.frame_time == 0.0333333
    assert m.channels[0] == POS + ZYX and all(c == ZYX for c in m.channels[1:])
    np.testing.assert_array_equal(m.offsets[1], [0.0, 9.9235, -1.2273])
    rows = _rows_from_text(path)
    for k in (0, 34, 68):
        np.testing.assert_array_equal(m.frames[k], [float(v) for v in rows[k].split()])
