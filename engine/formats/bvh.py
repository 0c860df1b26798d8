"""BVH (Biovision Hierarchy) reader: ``load_bvh`` reads the file, ``parse_bvh`` is pure.

The HIERARCHY is small and read token by token; the MOTION block, which is
almost all of a file, is read by numpy in one pass (``np.loadtxt`` over the
data lines after a one-pass character check), and only when that fails is it
walked line by line to find the exact place of the problem.

Decisions where the format is silent (see the tests for each):

- Keywords (``HIERARCHY``, ``ROOT``, ``JOINT``, ``End Site``, ``OFFSET``,
  ``CHANNELS``, ``MOTION``, ``Frames:``, ``Frame Time:``) and channel names are
  matched in any letter case. Joint names are kept as written: the rest of the
  ``ROOT``/``JOINT`` line up to a brace, so spaces, ``.``, ``:``, ``-`` survive.
- Several ``ROOT`` blocks are supported; each root gets parent -1 and the
  channel columns follow the file order.
- A duplicate joint name is an error: binding matches OBJ groups to joints by
  name, so two joints with one name cannot both be bound.
- ``CHANNELS`` may list 0 to 6 distinct channels in any order (3 and 6 are what
  exporters write); a channel listed twice is an error.
- ``Frames:`` that disagrees with the data rows present: the rows present are
  used, with a :class:`LoadWarning`. A ``Frames:`` value larger than the data
  could possibly hold (each value needs at least one digit and one separator)
  that would also need more than 64 MiB is a corrupt header and a
  :class:`ParseError`; nothing is ever allocated from the header's count.
- ``Frame Time:`` must be a positive number. Zero is accepted only for a file
  of at most one frame (exporters write it for a single pose), with a warning,
  and read as 1/30 s.
- Values must be finite decimal numbers (``nan``, ``inf``, hexadecimal are errors)
  of at most :data:`MAX_VALUE` (1e9) in magnitude, OFFSET and channels alike:
  rotations are bounded whatever their angle, so no world position can then
  overflow, and a file whose forward kinematics would is refused at the line
  of the value, before anything is evaluated. An OFFSET line is refused at its
  fifth number, and a data row far longer than a frame is read token by token
  (bounded memory).
- Text: see :mod:`engine.formats.text` (UTF-8 or Windows-1252 with a warning,
  a trailing DOS Ctrl-Z ignored, UTF-16 and binary data refused at line 1).
"""

from __future__ import annotations

import functools
import logging
import math
import os
import re
import warnings
from collections.abc import Iterable

import numpy as np

from engine.asset import Asset
from engine.formats.errors import LoadWarning, ParseError
from engine.formats.motion import CHANNEL_NAMES, Motion, motion_asset
from engine.formats.text import NUMBER_TEXT as _NUMBER
from engine.formats.text import decode_text, read_bytes

log = logging.getLogger(__name__)

__all__ = ["decode_text", "load_bvh", "parse_bvh"]

_CHANNEL_BY_LOWER = {name.lower(): name for name in CHANNEL_NAMES}
_MAX_CHANNELS = len(CHANNEL_NAMES)
_KEYWORDS = frozenset(
    {"HIERARCHY", "ROOT", "JOINT", "END", "ENDSITE", "OFFSET", "CHANNELS", "MOTION"}
)
_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_UP_TO_BRACE_OR_EOL = re.compile(r"[^\n{}]*")
_COUNT = re.compile(r"\+?\d+")
_WORD = re.compile(r"\S+")
_FRAMES = re.compile(r"\s*frames\s*:(.*)", re.IGNORECASE)
_FRAME_TIME = re.compile(r"\s*frame\s*time\s*:(.*)", re.IGNORECASE)
#: Bytes a MOTION block of plain decimal numbers is made of; anything else
#: sends the block to the line-by-line reader.
_NUMERIC_BYTES = b"0123456789.eE+- \t\n\r\x0b\x0c"
_DEFAULT_FRAME_TIME = 1.0 / 30.0
#: A ``Frames:`` count claiming more than this many bytes of frames that the
#: file cannot hold is refused (a real take of an hour at 120 fps is ~330 MiB,
#: but then its rows are there).
_ABSURD_BYTES = 64 << 20
#: The largest magnitude of an OFFSET or channel value. Rotations are bounded
#: whatever their angle, so a joint's world position is at most the sum of
#: |OFFSET| and |position| along its chain: with every value within this limit
#: no chain a file can hold overflows, in float64 or in the GPU's float32.
MAX_VALUE = 1e9
#: The longest ``Frame Time:`` (seconds) read as one.
_MAX_FRAME_TIME = 1e6


# --------------------------------------------------------------------------- reading


def load_bvh(path: str | os.PathLike[str]) -> Motion:
    """Read a BVH file.

    The bytes must be UTF-8 (a BOM is allowed) or plain ASCII; a file that is
    not UTF-8 but holds no control bytes is read as Windows-1252 with a
    :class:`LoadWarning`. UTF-16 and binary files raise :class:`ParseError` at line 1.

    Returns:
        The :class:`Motion`, with ``source`` set to ``path`` as given.

    Raises:
        ParseError: the file is malformed (``path:line: what is wrong``).
        FileNotFoundError: ``path`` does not exist.
    """
    source = os.fspath(path)
    data = read_bytes(source)
    return parse_bvh(decode_text(data, source), source=source)


def load_bvh_asset(path: str | os.PathLike[str]) -> Asset:
    """A BVH file in the neutral model (:func:`~engine.formats.motion.motion_asset`): its
    skeleton (OFFSETs as rest translations) and one clip of its frames."""
    return motion_asset(load_bvh(path))


def _cut(token: str) -> str:
    return token if len(token) <= 32 else token[:32] + "..."


def _show(token: str) -> str:
    """A token quoted for a one-line message, cut when long."""
    return repr(_cut(token))


class _Tokens:
    """Whitespace/brace tokens of the text with their 1-based line numbers."""

    def __init__(self, text: str, source: str) -> None:
        self.text = text
        self.source = source
        self.pos = 0
        self._line = 1
        self._line_pos = 0

    @functools.cached_property
    def eof_line(self) -> int:
        """The line of the last non-blank character: where "end of file" is reported."""
        content_end = len(self.text.rstrip())
        return self.text.count("\n", 0, content_end) + 1

    def error(self, line: int | None, message: str) -> ParseError:
        return ParseError(self.source, self.eof_line if line is None else line, message)

    def _line_at(self, pos: int) -> int:
        # Tokens are read forwards, so counting from the previous token keeps this linear.
        if pos < self._line_pos:
            self._line, self._line_pos = 1, 0
        self._line += self.text.count("\n", self._line_pos, pos)
        self._line_pos = pos
        return self._line

    def next(self) -> tuple[str | None, int]:
        """The next token and its line; (None, :attr:`eof_line`) at the end of the text."""
        m = _TOKEN.search(self.text, self.pos)
        if m is None:
            self.pos = len(self.text)
            return None, self.eof_line
        self.pos = m.end()
        return m.group(), self._line_at(m.start())

    def peek(self) -> tuple[str | None, int]:
        m = _TOKEN.search(self.text, self.pos)
        if m is None:
            return None, self.eof_line
        return m.group(), self._line_at(m.start())

    def rest_of_line(self) -> str:
        """The raw text after the last token up to a brace or the end of the line, stripped."""
        m = _UP_TO_BRACE_OR_EOL.match(self.text, self.pos)
        assert m is not None  # (the pattern matches the empty string)
        self.pos = m.end()
        return m.group().strip()

    def skip_line(self) -> str:
        """The raw rest of the current line (the newline consumed), stripped."""
        end = self.text.find("\n", self.pos)
        end = len(self.text) if end < 0 else end
        rest = self.text[self.pos : end]
        self.pos = min(end + 1, len(self.text))
        return rest.strip()

    def next_line(self) -> tuple[str | None, int]:
        """The next non-blank raw line and its number; (None, eof_line) at the end."""
        while self.pos < len(self.text):
            line_no = self._line_at(self.pos)
            raw = self.skip_line()
            if raw:
                return raw, line_no
        return None, self.eof_line


# ----------------------------------------------------------------------- hierarchy


class _Skeleton:
    def __init__(self) -> None:
        self.names: list[str] = []
        self.lines: list[int] = []
        self.kinds: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[tuple[float, float, float]] = []
        self.channels: list[tuple[str, ...]] = []
        self.name_line: dict[str, int] = {}
        self.end_site_parents: list[int] = []
        self.end_site_offsets: list[tuple[float, float, float]] = []


def _expect(tz: _Tokens, want: str, what: str) -> int:
    tok, line = tz.next()
    if tok is None:
        raise tz.error(None, f"expected {what}, got end of file")
    if tok.upper() != want:
        raise tz.error(line, f"expected {what}, got {_show(tok)}")
    return line


def _read_offset(tz: _Tokens) -> tuple[float, float, float]:
    line = _expect(tz, "OFFSET", "OFFSET")
    values: list[float] = []
    while True:
        tok, tok_line = tz.peek()
        if tok is None or not _NUMBER.fullmatch(tok):
            break
        if len(values) == 4:  # say so now, not after a line of millions of numbers
            raise tz.error(line, "OFFSET has more than 4 numbers, expected 3")
        tz.next()
        value = float(tok)
        if not math.isfinite(value):
            raise tz.error(tok_line, f"number out of range {_show(tok)} in OFFSET")
        if abs(value) > MAX_VALUE:
            raise tz.error(tok_line, f"number out of range {_show(tok)} in OFFSET "
                                     f"(at most {MAX_VALUE:g} in magnitude)")
        values.append(value)
    if len(values) != 3:
        if tok is not None and tok_line == line and tok not in "{}" and (
            tok.upper() not in _KEYWORDS
        ):
            raise tz.error(tok_line, f"bad number {_show(tok)} in OFFSET")
        raise tz.error(line, f"OFFSET has {len(values)} numbers, expected 3")
    return values[0], values[1], values[2]


def _read_channels(tz: _Tokens) -> tuple[str, ...]:
    line = _expect(tz, "CHANNELS", "CHANNELS")
    tok, tok_line = tz.next()
    if tok is None:
        raise tz.error(None, "expected the CHANNELS count, got end of file")
    if not _COUNT.fullmatch(tok):
        raise tz.error(tok_line, f"expected the CHANNELS count, got {_show(tok)}")
    # Length first: int() of a huge digit string is slow, or refused past 4300 digits.
    count = int(tok) if len(tok) <= 3 else _MAX_CHANNELS + 1
    if count > _MAX_CHANNELS:
        raise tz.error(tok_line, f"CHANNELS count must be 0 to {_MAX_CHANNELS}, got "
                                 f"{_cut(tok)}")
    names: list[str] = []
    while len(names) < count:
        tok, tok_line = tz.peek()
        if tok is None:
            raise tz.error(None, "unexpected end of file in CHANNELS")
        name = _CHANNEL_BY_LOWER.get(tok.lower())
        if name is None:
            if tok in "{}" or tok.upper() in _KEYWORDS or _NUMBER.fullmatch(tok):
                raise tz.error(line, f"CHANNELS count {count} does not match the "
                                     f"{len(names)} names listed")
            raise tz.error(tok_line, f"unknown channel {_show(tok)}")
        if name in names:
            raise tz.error(tok_line, f"channel {name} listed twice")
        tz.next()
        names.append(name)
    extra = 0
    while True:
        tok, _ = tz.peek()
        if tok is None or tok.lower() not in _CHANNEL_BY_LOWER:
            break
        tz.next()
        extra += 1
    if extra:
        raise tz.error(line, f"CHANNELS count {count} does not match the "
                             f"{count + extra} names listed")
    return tuple(names)


def _open_joint(tz: _Tokens, sk: _Skeleton, kind: str, line: int, parent: int) -> int:
    name = tz.rest_of_line()
    if not name:
        raise tz.error(line, f"{kind} without a name")
    if name in sk.name_line:
        raise tz.error(line, f"duplicate joint name {_show(name)} (first at line "
                             f"{sk.name_line[name]})")
    _expect(tz, "{", f"'{{' after {kind} {_show(name)}")
    offset = _read_offset(tz)
    channels = _read_channels(tz)
    sk.name_line[name] = line
    sk.names.append(name)
    sk.lines.append(line)
    sk.kinds.append(kind)
    sk.parents.append(parent)
    sk.offsets.append(offset)
    sk.channels.append(channels)
    return len(sk.names) - 1


def _read_end_site(tz: _Tokens, sk: _Skeleton, token: str, line: int, parent: int) -> None:
    rest = tz.rest_of_line()
    if token.upper() == "END" and not rest.lower().startswith("site"):
        raise tz.error(line, f"expected 'End Site', got {_show(('End ' + rest).strip())}")
    _expect(tz, "{", "'{' after End Site")
    sk.end_site_offsets.append(_read_offset(tz))
    sk.end_site_parents.append(parent)
    tok, tok_line = tz.next()
    if tok != "}":
        got = "end of file" if tok is None else _show(tok)
        raise tz.error(tok_line, f"expected '}}' to close End Site, got {got}")


def _read_hierarchy(tz: _Tokens) -> tuple[_Skeleton, int]:
    """Everything up to and including the MOTION keyword; returns its line."""
    tok, line = tz.next()
    if tok is None:
        raise tz.error(1, "empty file")
    if tok.upper() != "HIERARCHY":
        raise tz.error(line, f"expected HIERARCHY, got {_show(tok)}")
    sk = _Skeleton()
    # Open joints, innermost last: an explicit stack, so a deep file cannot
    # exhaust Python's recursion limit.
    stack: list[int] = []
    while True:
        tok, line = tz.next()
        up = None if tok is None else tok.upper()
        if not stack:
            if up == "ROOT":
                stack.append(_open_joint(tz, sk, "ROOT", line, -1))
            elif up == "MOTION":
                if not sk.names:
                    raise tz.error(line, "HIERARCHY has no ROOT")
                return sk, line
            elif tok is None:
                what = "ROOT or MOTION" if sk.names else "ROOT"
                raise tz.error(None, f"expected {what}, got end of file")
            else:
                raise tz.error(line, f"expected ROOT or MOTION, got {_show(tok)}")
            continue
        top = stack[-1]
        if up == "JOINT":
            stack.append(_open_joint(tz, sk, "JOINT", line, top))
        elif up in ("END", "ENDSITE") and tok is not None:
            _read_end_site(tz, sk, tok, line, top)
        elif tok == "}":
            stack.pop()
        else:
            opened = f"{sk.kinds[top]} {_show(sk.names[top])} (line {sk.lines[top]})"
            if tok is None:
                raise tz.error(None, f"unexpected end of file: {opened} is not closed")
            if up == "MOTION":
                raise tz.error(line, f"missing '}}': {opened} is not closed before MOTION")
            raise tz.error(line, f"expected JOINT, End Site or '}}', got {_show(tok)}")


# -------------------------------------------------------------------------- motion


def _rows_fast(block: str, num_channels: int) -> np.ndarray | None:
    """All data rows in one numpy pass, or None when the block needs the careful reader."""
    if not block.isascii():
        return None
    data = block.encode("ascii")
    if data.translate(None, _NUMERIC_BYTES):
        return None  # letters, nan/inf, commas...: let the careful reader name them
    if not data or data.isspace():
        return np.zeros((0, num_channels))
    # A line far longer than a row of num_channels numbers is a bad row: the
    # careful reader names it without numpy parsing (and holding) all of it.
    ends = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
    longest = int(np.diff(ends, prepend=-1, append=len(data)).max())
    if longest > 48 * num_channels + 256:
        return None
    try:
        # loadtxt's C reader checks every row has as many columns as the first.
        rows = np.loadtxt(block.split("\n"), dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        return None
    if rows.shape[1] != num_channels or not (np.abs(rows) <= MAX_VALUE).all():
        return None  # also NaN: the careful reader names the value
    return rows


def _rows_careful(tz: _Tokens, block: str, first_line: int, num_channels: int) -> np.ndarray:
    """The reference reader: line by line, raising at the first bad line."""
    rows: list[list[float]] = []
    for i, raw in enumerate(block.split("\n")):
        # A long line is walked token by token, so a 50 MB row costs no list of
        # millions of strings (only the values a frame can hold are kept).
        tokens: Iterable[str] = raw.split() if len(raw) < 65536 else (
            m.group() for m in _WORD.finditer(raw))
        line, frame = first_line + i, len(rows) + 1
        values = []
        count = 0
        for tok in tokens:
            count += 1
            if not _NUMBER.fullmatch(tok):
                raise tz.error(line, f"bad number {_show(tok)} in frame {frame}")
            value = float(tok)
            if not math.isfinite(value):
                raise tz.error(line, f"number out of range {_show(tok)} in frame {frame}")
            if abs(value) > MAX_VALUE:
                raise tz.error(line, f"number out of range {_show(tok)} in frame {frame} "
                                     f"(at most {MAX_VALUE:g} in magnitude)")
            if count <= num_channels:
                values.append(value)
        if count == 0:
            continue
        if count != num_channels:
            raise tz.error(line, f"frame {frame} has {count} values, "
                                 f"expected {num_channels}")
        rows.append(values)
    return np.array(rows, dtype=np.float64).reshape(len(rows), num_channels)


def _read_motion(tz: _Tokens, motion_line: int, num_channels: int) -> tuple[float, np.ndarray]:
    rest = tz.skip_line()
    if rest:
        raise tz.error(motion_line, f"unexpected {_show(rest)} after MOTION")
    raw, frames_line = tz.next_line()
    m = None if raw is None else _FRAMES.fullmatch(raw)
    if m is None:
        got = "end of file" if raw is None else _show(raw)
        raise tz.error(frames_line, f"expected 'Frames:', got {got}")
    count_text = m.group(1).strip()
    if not _COUNT.fullmatch(count_text):
        raise tz.error(frames_line, f"bad frame count {_show(count_text)} "
                                    "(expected a whole number)")
    # A count past 18 digits is absurd whatever follows (and int() refuses 4300+ digits).
    declared = int(count_text) if len(count_text) <= 18 else 10**18

    raw, time_line = tz.next_line()
    m = None if raw is None else _FRAME_TIME.fullmatch(raw)
    if m is None:
        got = "end of file" if raw is None else _show(raw)
        raise tz.error(time_line, f"expected 'Frame Time:', got {got}")
    value = m.group(1).strip()
    frame_time = float(value) if _NUMBER.fullmatch(value) else math.nan
    if not math.isfinite(frame_time):
        raise tz.error(time_line, f"bad frame time {_show(value)}")
    if frame_time < 0:
        raise tz.error(time_line, f"Frame Time must be positive, got {value}")
    if frame_time > _MAX_FRAME_TIME:
        raise tz.error(time_line, f"Frame Time {_show(value)} is out of range (at most "
                                  f"{_MAX_FRAME_TIME:g} s)")

    block = tz.text[tz.pos :]
    first_line = time_line + 1
    # Each value takes at least one digit and one separator. A count that the
    # bytes present cannot hold and that claims a big array is a corrupt header;
    # a small mismatch is a truncated or trimmed file (a warning below). Arrays
    # are only ever sized by the data present, never by this count.
    per_row = max(2 * num_channels, 1)
    can_hold = (len(block) + 1) // per_row
    if declared > can_hold and declared * max(num_channels, 1) * 8 > _ABSURD_BYTES:
        raise tz.error(frames_line, f"Frames: {_cut(count_text)} is more than the file holds "
                                    f"(room for at most {can_hold} frames)")
    if num_channels == 0:
        _rows_careful(tz, block, first_line, 0)  # any value at all is an error
        # Frames of no values have no rows to count: trust the header, which
        # the check above bounds by the lines present.
        rows = np.zeros((min(declared, block.count("\n") + 1), 0))
    else:
        fast = _rows_fast(block, num_channels)
        rows = fast if fast is not None else _rows_careful(tz, block, first_line, num_channels)
        if rows.shape[0] != declared:
            warnings.warn(
                f"{tz.source}:{frames_line}: Frames: says {declared} but the file has "
                f"{rows.shape[0]} data rows; using {rows.shape[0]}",
                LoadWarning,
                stacklevel=4,
            )
    if frame_time == 0:
        if rows.shape[0] > 1:
            raise tz.error(time_line, f"Frame Time must be positive, got {value}")
        warnings.warn(
            f"{tz.source}:{time_line}: Frame Time: 0 for a single pose; using 1/30 s",
            LoadWarning,
            stacklevel=4,
        )
        frame_time = _DEFAULT_FRAME_TIME
    return frame_time, np.ascontiguousarray(rows)


def parse_bvh(text: str, *, source: str = "<bvh>") -> Motion:
    """Parse BVH text into a :class:`Motion`.

    Args:
        text: the whole file as text (any line ends: LF, CRLF, CR; a leading
            BOM is ignored). ``bytes`` are decoded as :func:`load_bvh` does.
        source: the name used in error messages and ``Motion.source``.

    Returns:
        Motion with ``joint_names`` (J,), ``parents`` (J,) int32 (-1 for roots,
        parents first), ``offsets`` (J, 3) float64, ``channels`` per joint,
        ``channel_start`` (J,) int64, ``frame_time`` seconds, ``frames`` (F, C)
        float64 (F may be 0), ``end_site_parents`` (E,) int32 and
        ``end_site_offsets`` (E, 3) float64.

    Raises:
        ParseError: malformed text, with the line of the problem.
    """
    source = os.fspath(source)
    if isinstance(text, (bytes, bytearray, memoryview)):
        text = decode_text(bytes(text), source)
    if text.startswith("\ufeff"):
        text = text[1:]
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    tz = _Tokens(text, source)
    sk, motion_line = _read_hierarchy(tz)
    channel_counts = [len(c) for c in sk.channels]
    frame_time, frames = _read_motion(tz, motion_line, sum(channel_counts))
    starts = np.zeros(len(channel_counts), dtype=np.int64)
    np.cumsum(channel_counts[:-1], out=starts[1:])
    motion = Motion(
        joint_names=sk.names,
        parents=np.array(sk.parents, dtype=np.int32),
        offsets=np.array(sk.offsets, dtype=np.float64).reshape(-1, 3),
        channels=sk.channels,
        channel_start=starts,
        frame_time=frame_time,
        frames=frames,
        end_site_parents=np.array(sk.end_site_parents, dtype=np.int32),
        end_site_offsets=np.array(sk.end_site_offsets, dtype=np.float64).reshape(-1, 3),
        source=source,
    )
    log.info("%s: %d joints, %d end sites, %d frames of %d channels", source,
             motion.num_joints, len(sk.end_site_parents), motion.num_frames,
             motion.num_channels)
    return motion
