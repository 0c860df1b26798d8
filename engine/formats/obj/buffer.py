"""The OBJ file as one byte buffer: line ends, continuations, comments, and
each statement's kind and line, found with numpy."""

from __future__ import annotations

import re

import numpy as np

from engine.formats.errors import ParseError
from engine.formats.obj.common import _BLANKS, _COMMENT, _EMPTY, _F, _OTHER, _S, _V, _VN, _VT
from engine.formats.text import cut_comment

_CONT = re.compile(rb"\\[ \t\x0b\x0c]*\n")


def _first_two_table() -> np.ndarray:
    """Statement code by a line's first two bytes (``c0 | c1 << 8``): a one-letter
    keyword needs a blank or the line end after it; 'vt' / 'vn' are candidates
    that ``_Text._classify`` checks the third byte of."""
    table = np.full(65536, _OTHER, np.int8)
    for end in (*_BLANKS, 10):
        table[ord("v") | end << 8] = _V
        table[ord("f") | end << 8] = _F
        table[ord("s") | end << 8] = _S
    table[ord("v") | ord("t") << 8] = _VT
    table[ord("v") | ord("n") << 8] = _VN
    table[ord("#") | np.arange(256) << 8] = _COMMENT
    return table


_FIRST_TWO = _first_two_table()


def _find_byte(arr: np.ndarray, value: int, chunk: int = 1 << 18) -> np.ndarray:
    """Positions of ``value`` in a uint8 array; in chunks, so the temporary mask
    stays in cache instead of costing a fresh allocation of the whole file."""
    if arr.size <= chunk:
        return np.flatnonzero(arr == value)
    return np.concatenate([np.flatnonzero(arr[i : i + chunk] == value) + i
                           for i in range(0, arr.size, chunk)])


def _is_blank(c: np.ndarray) -> np.ndarray:
    """Space, tab, VT or FF (uint8 array)."""
    return (c == 32) | ((c >= 9) & (c <= 12) & (c != 10))



class _Text:
    """The file as one byte buffer, its statements and their line numbers.

    Line ends are normalised, continuations joined and inline comments blanked
    by same-length substitutions, so byte offsets stay those of the file and a
    statement's line number is one binary search away.
    """

    def __init__(self, data: bytes, source: str) -> None:
        self.source = source
        if b"\r" in data:
            data = data.replace(b"\r\n", b" \n").replace(b"\r", b"\n")
        if not data.endswith(b"\n"):
            data += b"\n"
        self.buf: bytes | bytearray = data  # a bytearray once something is blanked
        self.arr = np.frombuffer(self.buf, np.uint8)
        # Offsets fit int32 below 2 GiB: half the memory of a table per line.
        self.offset_type = np.int32 if self.arr.size < 2**31 - 1 else np.int64
        self.newlines = _find_byte(self.arr, 10).astype(self.offset_type)
        changed = False
        if b"\\" in data:
            changed = self._join_continuations(data)
        if b"#" in data:
            self._blank_inline_comments(data)
        nl = _find_byte(self.arr, 10).astype(self.offset_type) if changed else self.newlines
        self.ends = nl
        starts = np.empty(nl.size, self.offset_type)
        starts[0] = 0
        starts[1:] = nl[:-1] + 1
        self.starts = self._skip_blanks(starts)
        self.codes = self._classify()

    def release(self) -> None:
        """Drop the file's bytes and the statement table once everything is read;
        :meth:`line` and :meth:`stmt_line` keep working."""
        self.buf = b""
        self.arr = np.empty(0, np.uint8)
        self.codes = np.empty(0, np.int8)

    def _writable(self) -> bytearray:
        if not isinstance(self.buf, bytearray):
            self.buf = bytearray(self.buf)
            self.arr = np.frombuffer(self.buf, np.uint8)
        return self.buf

    def line(self, offset: int) -> int:
        """1-based line number of a byte offset."""
        return int(np.searchsorted(self.newlines, offset)) + 1

    def stmt_line(self, stmt: int) -> int:
        return self.line(int(self.starts[stmt]))

    def stmt_bytes(self, stmt: int) -> bytes:
        return bytes(self.buf[self.starts[stmt] : self.ends[stmt]])

    def _join_continuations(self, data: bytes) -> bool:
        changed = False
        for m in _CONT.finditer(data):
            ls = data.rfind(b"\n", 0, m.start()) + 1
            segment = data[ls : m.start()]
            if cut_comment(segment) != segment:
                continue  # the backslash is inside a comment
            if m.end() == len(data):
                raise ParseError(self.source, self.line(m.start()),
                                 "line continuation '\\' at the end of the file")
            self._writable()[m.start() : m.end()] = b" " * (m.end() - m.start())
            changed = True
        return changed

    def _blank_inline_comments(self, data: bytes) -> None:
        arr = self.arr
        # A few comments are found with bytes.find (on the bytes, not the
        # bytearray: many times faster); many with one numpy pass.
        found: list[int] = []
        h = data.find(b"#")
        while h >= 0 and len(found) < 4096:
            found.append(h)
            h = data.find(b"#", h + 1)
        hashes = np.array(found, np.int64) if h < 0 else np.flatnonzero(arr == 35)
        hashes = hashes[hashes > 0]
        inline = hashes[_is_blank(arr[hashes - 1])]
        done = -1
        for at in inline.tolist():
            if at < done:
                continue
            end = data.find(b"\n", at)
            self._writable()[at:end] = b" " * (end - at)
            done = end

    def _skip_blanks(self, starts: np.ndarray) -> np.ndarray:
        arr, ends = self.arr, self.ends
        s = starts.copy()
        active = np.flatnonzero(_is_blank(arr[s]) & (s < ends))
        for _ in range(16):
            if active.size == 0:
                return s
            s[active] += 1
            active = active[_is_blank(arr[s[active]]) & (s[active] < ends[active])]
        for i in active.tolist():  # deep indentation: finish in Python
            while s[i] < ends[i] and arr[s[i]] in _BLANKS:
                s[i] += 1
        return s

    def _classify(self) -> np.ndarray:
        arr, s, ends = self.arr, self.starts, self.ends
        last = arr.size - 1
        key = arr[s].astype(np.uint16)
        key |= arr[np.minimum(s + 1, last)].astype(np.uint16) << 8
        codes = _FIRST_TWO[key]
        two = np.flatnonzero((codes == _VT) | (codes == _VN))
        if two.size:  # 'vt' / 'vn' must be followed by a blank or the line end
            s2 = s[two]
            c2 = arr[np.minimum(s2 + 2, last)]
            codes[two[~(_is_blank(c2) | (c2 == 10)) | (s2 + 1 >= ends[two])]] = _OTHER
        codes[s >= ends] = _EMPTY
        return codes

    def _runs(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bytes]:
        brk = np.flatnonzero(np.diff(idx) != 1) + 1
        first = np.concatenate(([0], brk))
        last = np.concatenate((brk - 1, [idx.size - 1]))
        lo, hi = self.starts[idx[first]], self.ends[idx[last]] + 1
        mv = memoryview(self.buf)
        block = b"".join([mv[a:b] for a, b in zip(lo.tolist(), hi.tolist(), strict=True)])
        return first, lo, hi, block

    def gather_block(self, idx: np.ndarray) -> bytes:
        """The statements ``idx`` (sorted) copied into one buffer, back to back."""
        return self._runs(idx)[3]

    def gather(self, idx: np.ndarray) -> tuple[bytes, np.ndarray]:
        """The statements ``idx`` (sorted) copied into one buffer, back to back.

        Returns the buffer and each statement's offset in it (the statement
        runs to the next offset; its last byte is its newline).
        """
        first, lo, hi, block = self._runs(idx)
        s = self.starts[idx]
        run_at = np.concatenate(([0], np.cumsum(hi - lo)[:-1]))
        run_of = np.repeat(np.arange(first.size), np.diff(np.concatenate((first, [idx.size]))))
        offsets = run_at[run_of] + (s - lo[run_of])
        return block, offsets
