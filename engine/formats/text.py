"""The text layer every reader shares: bytes -> checked text, names, numbers.

OBJ, MTL and BVH files are written by many tools on many systems, so the same
questions come up in all three, and are answered here once:

- A UTF-8 byte-order mark is dropped; UTF-16 (with or without a mark) and
  binary data are refused at line 1 (no parser can point at a better place).
- A DOS end-of-file mark (Ctrl-Z, 0x1A) after the last line is dropped.
- Names (groups, materials, joints, file names) are UTF-8; bytes that are not
  are read as Windows-1252 (what Western Windows exporters write), and the
  reader says so in one :class:`LoadWarning` per file with a count
  (:class:`NameDecoder`).
- Numbers are plain decimals (:data:`NUMBER`): no ``nan``, ``inf``, ``0x``,
  ``1_0``, and a malformed one such as ``3.1+e2`` stays an error.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import os
import re
import stat
import warnings
from collections.abc import Iterator

from engine.formats.errors import QUOTED, LoadWarning, ParseError

__all__ = [
    "INT",
    "NUMBER",
    "NUMBER_TEXT",
    "NameDecoder",
    "OutsideFolder",
    "allow_outside_paths",
    "check_text",
    "confine",
    "count_tokens",
    "cut_comment",
    "decode_name",
    "decode_text",
    "parse_number",
    "outside_allowed",
    "read_bytes",
    "redact",
    "short",
    "split_at_most",
    "strip_marks",
]

#: A decimal number as OBJ/MTL/BVH writers produce it (bytes).
NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
#: The same, for ``str`` text.
NUMBER_TEXT = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
#: A signed integer (bytes).
INT = re.compile(rb"[-+]?\d+")

_BOM = b"\xef\xbb\xbf"
_UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")
#: Bytes of a text file; the rest (NUL, other C0 controls) mean binary data.
_TEXT_BYTES = bytes(range(0x20, 0x100)) + b"\t\n\r\x0b\x0c"
_CONTROL_BYTE = re.compile(rb"[\x00-\x08\x0e-\x1f]")
_CTRL_Z = b"\x1a"


def read_bytes(path: str | os.PathLike[str], limit: int | None = None) -> bytes:
    """The bytes of the regular file at ``path`` (at most ``limit`` of them).

    Anything else is refused before a byte is read, as ``path:1: reason``:
    a FIFO or a device (``/dev/zero`` behind a symlink would be read forever),
    a socket, a symlink loop. A directory raises ``IsADirectoryError`` and a
    missing file ``FileNotFoundError``, as ``open`` does.
    """
    source = os.fspath(path)
    try:
        # Non-blocking, so opening a FIFO with no writer returns at once.
        fd = os.open(source, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ParseError(source, 1, "symlink loop: the path never reaches a file") from None
        raise
    with os.fdopen(fd, "rb") as f:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(errno.EISDIR, "Is a directory", source)
        if not stat.S_ISREG(mode):
            raise ParseError(source, 1, f"not a regular file ({file_kind(mode)}); "
                                        "refusing to read it")
        return f.read() if limit is None else f.read(limit)


# ------------------------------------------------------------------ referenced files

#: Whether files named inside other files may be read from outside the naming
#: asset's folder (see :func:`confine`); :func:`allow_outside_paths` sets it.
_OUTSIDE = contextvars.ContextVar("gpuskin_allow_outside_paths", default=False)


@contextlib.contextmanager
def allow_outside_paths(allowed: bool = True) -> Iterator[None]:
    """Within the block, loaders called without ``allow_outside=`` follow references
    out of an asset's folder (``allowed``) or not (the default outside any block)."""
    token = _OUTSIDE.set(bool(allowed))
    try:
        yield
    finally:
        _OUTSIDE.reset(token)


def outside_allowed(allow_outside: bool | None = None) -> bool:
    """``allow_outside`` as given, or where None the setting of
    :func:`allow_outside_paths` (False by default)."""
    return _OUTSIDE.get() if allow_outside is None else bool(allow_outside)


class OutsideFolder(ValueError):
    """A referenced file that resolves outside the folder it must stay in; the
    message is the short reason (it quotes nothing of the reference)."""


def inside(folder: str, path: str) -> bool:
    """Whether ``path``, ``..`` and symlinks resolved, is ``folder`` or below it."""
    root = os.path.realpath(folder)
    real = os.path.realpath(path)
    return real == root or real.startswith(root.rstrip(os.sep) + os.sep)


def confine(folder: str, path: str, allow_outside: bool | None = None) -> str:
    """``path`` (a file named inside an asset, already joined to ``folder`` where it
    was relative) if it is inside ``folder``; OutsideFolder otherwise.

    Inside means: after ``..`` and symlinks are resolved (``os.path.realpath``), the
    file is ``folder`` or below it. A service that reads uploaded files needs this:
    a buffer URI ``../../etc/passwd``, an absolute path, or a symlink out of the
    folder would otherwise hand it files it should not read. ``allow_outside``
    (or :func:`allow_outside_paths`) lifts it.
    """
    if outside_allowed(allow_outside):
        return path
    if inside(folder, path):
        return path
    raise OutsideFolder("it is outside the asset's folder (an absolute path, a .. or a "
                        "symlink out of it); only files inside it are read (allow_outside="
                        "True, or --allow-outside-paths, reads others)")


#: The most characters of a foreign file a message quotes (:func:`short`).
QUOTE_LIMIT = 64
_QUOTED = QUOTED


def short(text: str, limit: int = QUOTE_LIMIT) -> str:
    """``text`` as a message may quote it: one line, at most ``limit`` characters."""
    from engine.formats.errors import one_line

    text = one_line(text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def redact(message: str) -> str:
    """``message`` with every quoted part replaced by ``(...)``: what a message about
    a file reached only through another file's reference may say (it may be
    ``/etc/shadow``: its place and the kind of problem, never its text)."""
    return _QUOTED.sub("(...)", message)


def file_kind(mode: int) -> str:
    """What a non-regular file is, in words."""
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a file"


def strip_marks(data: bytes) -> bytes:
    """``data`` without a leading UTF-8 BOM and trailing DOS end-of-file marks."""
    if data.startswith(_BOM):
        data = data[3:]
    if data.endswith(_CTRL_Z):
        data = data.rstrip(_CTRL_Z)
    return data


def _looks_utf16(data: bytes) -> bool:
    head = data[:64]
    half = len(head) // 2
    return half >= 2 and max(head[0::2].count(0), head[1::2].count(0)) >= half - 1


def check_text(data: bytes, source: str) -> bytes:
    """The bytes of an OBJ or MTL file, checked: refuse UTF-16 and NUL bytes,
    drop a UTF-8 BOM and a trailing Ctrl-Z."""
    if data[:2] in _UTF16_BOMS:
        raise ParseError(source, 1, "UTF-16 text is not supported; save the file as UTF-8")
    data = strip_marks(data)
    nul = data.find(b"\x00")
    if nul >= 0:
        raise ParseError(source, 1, f"not a text file (NUL byte at offset {nul})")
    return data


def decode_text(data: bytes, source: str) -> str:
    """The bytes of a BVH file -> str.

    UTF-16 and binary data (C0 control bytes other than blanks) are refused at
    line 1; a BOM and a trailing Ctrl-Z are dropped; bytes that are not UTF-8
    are read as Windows-1252 with one :class:`LoadWarning`.
    """
    if data.startswith(_UTF16_BOMS):
        raise ParseError(
            source, 1, "the file is UTF-16 text (it starts with a UTF-16 byte-order mark); "
            "save it as UTF-8 or ASCII"
        )
    data = strip_marks(data)
    if data.translate(None, _TEXT_BYTES):
        if _looks_utf16(data):
            raise ParseError(
                source, 1, "the file looks like UTF-16 text without a byte-order mark; "
                "save it as UTF-8 or ASCII"
            )
        m = _CONTROL_BYTE.search(data)
        bad = m.start() if m is not None else 0
        raise ParseError(
            source, 1, f"binary data, not a text file (byte 0x{data[bad]:02x} at offset {bad})"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        warnings.warn(
            f"{source}:{line}: not valid UTF-8 (byte 0x{data[exc.start]:02x}); "
            "read as Windows-1252",
            LoadWarning,
            stacklevel=3,
        )
        return _cp1252(data)


def _cp1252(raw: bytes) -> str:
    # Five bytes are undefined in Windows-1252; Latin-1 gives them their code point.
    try:
        return raw.decode("cp1252")
    except UnicodeDecodeError:
        return "".join(raw[i : i + 1].decode("cp1252", "ignore") or chr(raw[i])
                       for i in range(len(raw)))


def decode_name(raw: bytes) -> tuple[str, bool]:
    """``raw`` as UTF-8, else as Windows-1252: (text, whether it was UTF-8)."""
    try:
        return raw.decode("utf-8"), True
    except UnicodeDecodeError:
        return _cp1252(raw), False


class NameDecoder:
    """Decodes the names of one file and warns once, with a count, about those
    that were not UTF-8 (:meth:`warn`, after the file is read)."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.count = 0
        self.first: tuple[int, str, int] | None = None  # line, what, the first bad byte

    def __call__(self, raw: bytes, line: int, what: str) -> str:
        text, ok = decode_name(raw)
        if not ok:
            self.count += 1
            if self.first is None:
                try:
                    raw.decode("utf-8")
                    byte = 0
                except UnicodeDecodeError as exc:
                    byte = raw[exc.start]
                self.first = (line, what, byte)
        return text

    def warn(self, stacklevel: int = 3) -> None:
        if self.first is None:
            return
        line, what, byte = self.first
        names = "1 name is" if self.count == 1 else f"{self.count} names are"
        warnings.warn(f"{self.source}:{line}: {names} not UTF-8 text (first: {what}, byte "
                      f"0x{byte:02X}); read as Windows-1252", LoadWarning, stacklevel=stacklevel)


def parse_number(tok: bytes) -> float | None:
    """``tok`` as a finite float, or None when it is not a plain decimal number."""
    if NUMBER.fullmatch(tok) is None:
        return None
    value = float(tok)
    if value != value or value in (float("inf"), float("-inf")):
        return None
    return value


def count_tokens(data: bytes) -> int:
    """How many blank-separated tokens ``data`` holds, without a list of them (a
    line of millions of numbers costs one byte per byte here, not ~60 per token)."""
    if len(data) < 65536:
        return len(data.split())
    import numpy as np

    word = np.frombuffer(data, np.uint8) > 32
    return int(word[0]) + int(np.count_nonzero(word[1:] & ~word[:-1]))


def split_at_most(data: bytes, most: int) -> tuple[list[bytes], int]:
    """The first ``most`` blank-separated tokens of ``data``, and how many it holds
    in all: a reader that needs a few never lists millions."""
    head = data.split(None, most)
    if len(head) <= most:
        return head, len(head)
    return head[:most], most + count_tokens(head[most])


def cut_comment(line: bytes) -> bytes:
    """``line`` up to a ``#`` that begins a token (the line itself when none)."""
    at = line.find(b"#")
    while at >= 0:
        if at == 0 or line[at - 1 : at].isspace():
            return line[:at]
        at = line.find(b"#", at + 1)
    return line


#: Whether a scene file's own paths (models, motions) must stay in its folder: set by
#: ``gpuskin batch`` (:func:`confine_scene_paths`), which reads files it was handed.
_SCENE_CONFINED = contextvars.ContextVar("gpuskin_confine_scene_paths", default=False)


@contextlib.contextmanager
def confine_scene_paths(confined: bool = True) -> Iterator[None]:
    """Within the block, scene files' paths resolve only inside the scene's folder
    (unless :func:`allow_outside_paths` allows more)."""
    token = _SCENE_CONFINED.set(bool(confined))
    try:
        yield
    finally:
        _SCENE_CONFINED.reset(token)


def scene_paths_confined() -> bool:
    """Whether scene files' paths must stay inside their folder (see above)."""
    return _SCENE_CONFINED.get() and not _OUTSIDE.get()


#: Warnings a referenced file's reading may print before the rest are counted.
REFERENCED_WARNINGS = 3


@contextlib.contextmanager
def referenced_file(path: str, folder: str) -> Iterator[None]:
    """Read a file reached only through another file's reference (an OBJ's
    ``mtllib``, a scene's models and motions) within this block.

    A file inside the referencing file's ``folder`` is part of that asset: its
    messages are as usual (short tokens). One outside it (read as an absolute path,
    through ``..``, or where outside paths are allowed) may be anything, say
    ``/etc/shadow``: its errors and warnings keep their place (``path:line``) and
    their kind but quote nothing of it (:func:`redact`), and past
    :data:`REFERENCED_WARNINGS` warnings the rest are one count."""
    if inside(folder, path):
        yield
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        except ParseError as exc:
            raise ParseError(exc.source, exc.line, redact(exc.message)) from None
    shown = 0
    hidden = 0
    for w in caught:
        if not issubclass(w.category, LoadWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        elif shown < REFERENCED_WARNINGS:
            shown += 1
            warnings.warn(LoadWarning(redact(str(w.message))), stacklevel=3)
        else:
            hidden += 1
    if hidden:
        warnings.warn(LoadWarning(f"{path}: {hidden} more warnings"), stacklevel=3)
