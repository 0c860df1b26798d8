"""Property-based fuzzing of the BVH parser: whatever the input, the result is a
Motion or a ParseError, never another exception, a hang, or memory out of
proportion to the input."""

from __future__ import annotations

import re
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine import LoadWarning, Motion, ParseError, parse_bvh
from engine.formats import bvh as bvh_module

VALID = """\
HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 1.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
\tJOINT mixamorig:Spine
\t{
\t\tOFFSET 0 2 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 0.5 0
\t\t}
\t}
\tJOINT Left Leg
\t{
\t\tOFFSET 1 -2 0.25
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t}
}
ROOT Prop
{
\tOFFSET 5 0 0
\tCHANNELS 0
}
MOTION
Frames: 3
Frame Time: .0083333
1 2 3 4 5 6 7 8 9 10 11 12
-1 -2 -3 -4 -5 -6 -7 -8 -9 -10 -11 -12
1e-2 .5 -0.25 4. 5 6 7 8 9 10 11 12
"""

FUZZ = settings(max_examples=300, deadline=2000, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])


def check(text: str | bytes) -> None:
    """The contract: a Motion consistent with itself, or a ParseError with a place."""
    size = len(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LoadWarning)
        try:
            m = parse_bvh(text, source="fuzz.bvh")
        except ParseError as err:
            assert err.source == "fuzz.bvh"
            assert err.line >= 1
            assert "\n" not in err.message and err.message
            return
    assert isinstance(m, Motion)
    j = m.num_joints
    assert j >= 1 and len(m.parents) == j and m.offsets.shape == (j, 3)
    assert all(-1 <= m.parents[i] < i for i in range(j))
    assert len(m.channels) == j and m.channel_start.shape == (j,)
    assert m.frames.ndim == 2 and m.frames.shape[1] == sum(len(c) for c in m.channels)
    assert np.isfinite(m.frames).all() and np.isfinite(m.offsets).all()
    assert m.frame_time > 0
    # Memory in proportion to the input: every value came from at least one character
    # (a channel-less file's frames hold no values at all).
    assert m.frames.size <= size


@FUZZ
@given(st.binary(max_size=2000))
def test_arbitrary_bytes(data: bytes):
    check(data)


@FUZZ
@given(st.text(max_size=500))
def test_arbitrary_text(text: str):
    check(text)


@FUZZ
@given(st.binary(max_size=300))
def test_valid_header_then_arbitrary_bytes(tail: bytes):
    check(VALID.encode()[: VALID.index("MOTION")] + tail)
    check(VALID.encode() + tail)


_TOKENS = re.compile(r"\S+|\s+")
_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.sampled_from(["1e999", "-.e", "1.2.3", "+", "-", ".", "0x1F", "1_0", "١", "1e", "",
                     "1000000000000", "-1", "0", "{", "}", "End", "Site", "JOINT"]),
)


@st.composite
def mutated(draw) -> str:
    pieces = _TOKENS.findall(VALID)
    for _ in range(draw(st.integers(1, 6))):
        if not pieces:
            break
        op = draw(st.sampled_from(["delete", "duplicate", "swap", "number", "line", "insert"]))
        i = draw(st.integers(0, len(pieces) - 1))
        if op == "delete":
            del pieces[i]
        elif op == "duplicate":
            pieces.insert(i, pieces[i])
        elif op == "swap":
            k = draw(st.integers(0, len(pieces) - 1))
            pieces[i], pieces[k] = pieces[k], pieces[i]
        elif op == "number":
            pieces[i] = draw(_NUMBERS)
        elif op == "insert":
            pieces.insert(i, draw(st.sampled_from(["\n", " ", "\r", "\t", "{", "}", "\r\n"])))
        else:  # line-level: delete, duplicate or swap whole lines
            lines = "".join(pieces).split("\n")
            a = draw(st.integers(0, len(lines) - 1))
            b = draw(st.integers(0, len(lines) - 1))
            how = draw(st.sampled_from(["delete", "duplicate", "swap"]))
            if how == "delete":
                del lines[a]
            elif how == "duplicate":
                lines.insert(b, lines[a])
            else:
                lines[a], lines[b] = lines[b], lines[a]
            pieces = _TOKENS.findall("\n".join(lines))
    return "".join(pieces)


@FUZZ
@given(mutated())
def test_mutated_valid_file(text: str):
    check(text)


def test_the_unmutated_file_is_valid():
    m = parse_bvh(VALID)
    assert m.joint_names == ["Hips", "mixamorig:Spine", "Left Leg", "Prop"]
    assert m.parents.tolist() == [-1, 0, 0, -1] and m.num_frames == 3


_NUMERIC = st.text(alphabet="0123456789.eE+- \t\n", max_size=200)


@FUZZ
@given(_NUMERIC, st.integers(1, 4))
def test_numpy_pass_agrees_with_the_careful_reader(block: str, channels: int):
    # On plain ASCII numbers the one-pass reader must accept exactly what the
    # careful reference reader accepts, with exactly its values.
    fast = bvh_module._rows_fast(block, channels)
    tz = bvh_module._Tokens(block, "b.bvh")
    try:
        careful = bvh_module._rows_careful(tz, block, 1, channels)
    except ParseError:
        careful = None
    assert (fast is None) == (careful is None), repr(block)
    if fast is not None:
        assert fast.shape == careful.shape
        np.testing.assert_array_equal(fast, careful)
