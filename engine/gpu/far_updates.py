"""Update far characters less often (the animation update-rate LOD of game engines):
numpy only, no GL.

A character whose projected height is below ``thresholds[0]`` pixels is re-skinned
every 2nd frame, below ``thresholds[1]`` every 4th (``PERIODS``), staggered by its
index so that each frame skins about the same share. On the frames it is left out
its vertices stay as the compute pass last wrote them and its palette rows in the
staging are put back to the pose those vertices are in, so that culling, the level
choice and the transparent sort see the pose that is drawn.

:class:`FarUpdates` keeps, per character, the palette rows its vertices were last
skinned with (``held``) and how many vertices (a prefix of the skin pass's order)
are in that pose (``valid``). A character is only left out when every vertex the
frame draws of it is valid: one that comes into view, or moves to a finer level,
is skinned at once. Read-backs (``read_positions``, ``current_bounds``) skin every
character at the current pose first; offline renders, ``check`` and ``bake`` never
turn it on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Projected heights (pixels) below which a character is updated every 2nd, 4th frame.
THRESHOLDS_PX = (100.0, 40.0)
#: Frames between updates below each threshold.
PERIODS = (2, 4)


class FarUpdates:
    """The state of far-character updates over the skin pass's characters.

    Args:
        rows: per character (batch order, then instance order), the slice of its
            palette rows in the skin pass's staging.
        counts: per batch, (characters, vertices per character).
    """

    def __init__(self, rows: Sequence[slice], counts: Sequence[tuple[int, int]]) -> None:
        self.rows = list(rows)
        # the character of each palette row, for copying the rows of many at once
        total = max((r.stop for r in self.rows), default=0)
        self._owner = np.full(total, -1, np.int64)
        for i, r in enumerate(self.rows):
            self._owner[r] = i
        self.counts = [(int(n), int(v)) for n, v in counts]
        self.num = len(self.rows)
        self.full = np.concatenate([np.full(n, v, np.int64) for n, v in self.counts]
                                   ) if self.counts else np.zeros(0, np.int64)
        self.thresholds: tuple[float, float] = THRESHOLDS_PX
        self.frame = 0
        self.held: np.ndarray | None = None  # (rows, 4, 4) float32
        self.valid = np.zeros(self.num, np.int64)
        #: characters drawn at an older pose than the current one after the last frame
        self.behind = np.zeros(self.num, bool)
        #: character updates left out so far
        self.skipped = 0

    def periods(self, heights: np.ndarray) -> np.ndarray:
        """(characters,) frames between updates for projected ``heights`` (pixels)."""
        h = np.asarray(heights, np.float64)
        t0, t1 = self.thresholds
        return np.where(h < t1, PERIODS[1], np.where(h < t0, PERIODS[0], 1))

    def due(self, heights: np.ndarray) -> np.ndarray:
        """(characters,) bool: whose turn it is this frame (staggered by index)."""
        return (self.frame + np.arange(self.num)) % self.periods(heights) == 0

    def hold(self, staging: np.ndarray, heights: np.ndarray) -> np.ndarray:
        """Put the held rows back into ``staging`` for the characters whose turn it is
        not (and whose held pose is known); returns them as a (characters,) bool."""
        self.frame += 1
        if self.held is None:
            return np.zeros(self.num, bool)
        keep = ~self.due(heights) & (self.valid > 0)
        if keep.any():
            rows = self._rows_of(keep)
            staging[rows] = self.held[rows]
        return keep

    def _rows_of(self, chars: np.ndarray) -> np.ndarray:
        """(rows,) bool: the palette rows of the characters ``chars`` ((characters,) bool)."""
        return np.append(chars, False)[self._owner]

    def leave_out(self, needed: Sequence[np.ndarray], keep: np.ndarray) -> list[np.ndarray]:
        """``needed`` (per batch, per character: vertices the frame draws) with 0 for
        the held characters whose drawn vertices are all valid; the others held are
        skinned (at their held pose) to cover what they now draw."""
        flat = np.concatenate([np.asarray(n, np.int64) for n in needed]
                              ) if needed else np.zeros(0, np.int64)
        out_flat = np.where(keep & (flat <= self.valid), 0, flat)
        self.skipped += int((keep & (flat <= self.valid) & (flat > 0)).sum())
        self.behind = keep.copy()
        out, k = [], 0
        for n, _ in self.counts:
            out.append(out_flat[k:k + n])
            k += n
        return out

    def skinned(self, staging: np.ndarray, needed: Sequence[np.ndarray] | None) -> None:
        """After a dispatch of ``needed`` (None: every vertex) from ``staging`` (absolute
        palettes): those characters' vertices are in their staging rows' pose."""
        if self.held is None:
            self.held = staging.copy()
            self.valid = np.zeros(self.num, np.int64)
        if needed is None:
            np.copyto(self.held, staging)
            self.valid = self.full.copy()
            self.behind[:] = False
            return
        flat = np.concatenate([np.asarray(n, np.int64) for n in needed])
        rows = self._rows_of(flat > 0)
        self.held[rows] = staging[rows]
        self.valid = np.where(flat > 0, flat, self.valid)

    def forget(self) -> None:
        """The vertices follow another form (incremental, CPU): no held pose."""
        self.held = None
        self.valid = np.zeros(self.num, np.int64)
        self.behind[:] = False
