"""What the OBJ reader's parts share: statement codes, limits, the corner table."""

from __future__ import annotations

import numpy as np

from engine.formats.model import DEFAULT_MATERIAL_NAME

_EMPTY, _COMMENT, _V, _VT, _VN, _F, _S, _OTHER = range(8)
_BLANKS = (32, 9, 11, 12)  # space, tab, VT, FF: blanks inside a line
_FLOAT_CHARS = b"0123456789.-+eE \t\n"
_FACE_CHARS = b"0123456789-/ \t\n"
_SLASH_TO_SPACE = bytes.maketrans(b"/", b" ")
_F_SLASH_TO_SPACE = bytes.maketrans(b"f/", b"  ")
_DIGITS_TO_ZERO = bytes.maketrans(b"123456789", b"000000000")
_KINDS = {_V: "v", _VT: "vt", _VN: "vn"}
#: (fewest, most) numbers per statement.
_ARITY = {_V: (3, 7), _VT: (1, 3), _VN: (3, 3)}
#: Columns the model uses (x y z, u v, x y z).
_NEED = {_V: 3, _VT: 2, _VN: 3}
_DEFAULT_SET = (DEFAULT_MATERIAL_NAME,)
_F32_MAX = float(np.finfo(np.float32).max)


class _Error(Exception):
    """A statement's problem found on the reference path: (statement index, message)."""

    def __init__(self, stmt: int, message: str) -> None:
        super().__init__(message)
        self.stmt = stmt
        self.message = message



class _Corners:
    """Face corners as parsed: raw OBJ indices, 0 where a field is absent."""

    def __init__(self, counts: np.ndarray, v: np.ndarray, t: np.ndarray, n: np.ndarray,
                 zero_face: int = -1) -> None:
        self.counts = counts  # (F,) corners per face
        self.v, self.t, self.n = v, t, n  # (C,) int64 each
        self.zero_face = zero_face  # the first face with a 0 index written, or -1

