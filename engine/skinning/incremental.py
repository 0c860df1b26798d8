"""The seed's incremental form, with its state owned by the consumer that applies it.

Each frame the incremental form moves the vertices from where the last frame
left them, by the increments ``G · W_j · W_{j-1}^-1 · G_{j-1}^-1``
(:func:`~engine.skinning.palette.increments`). That needs the last frame's
transforms, and the vertices they were applied to: state that belongs to one
consumer (a renderer, a CPU skinner), as three.js's mixer owns its objects'
state. Two consumers each hold their own :class:`IncrementalPalettes`.

float32 rounding accumulates in vertices moved frame after frame. The default
consumer therefore re-anchors: at every jump of playback (a loop wrap, a switch,
a rewind, the rest pose) and at least every :data:`REANCHOR_EVERY` frames, it
skins from the rest pose again through the absolute form, which is exact;
``reanchor_every=None`` selects the seed's pure form.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from engine.skinning.palette import Form, increments
from engine.skinning.protocols import PosedBatch

#: Frames between re-anchors at most (about two seconds at 60 Hz): the drift stays
#: that of at most this many float32 products.
REANCHOR_EVERY = 120


class IncrementalPalettes:
    """One consumer's state for the incremental form over a list of batches.

    :meth:`start` writes the rest pose's absolute palettes (the consumer skins the
    rest vertices with them); each :meth:`next` then writes, per batch, either the
    increments (to be applied to the previous frame's vertices) or, when it
    re-anchors, the absolute palettes (to be applied to the rest vertices again),
    and returns which form it wrote.

    Args:
        batches: the batches, in the order of the consumer's palette arrays.
        reanchor_every: frames between re-anchors at most (>= 1), or None for the
            seed's pure form (never re-anchored; the drift grows with time).
    """

    def __init__(self, batches: Sequence[PosedBatch], *,
                 reanchor_every: int | None = REANCHOR_EVERY) -> None:
        if reanchor_every is not None and int(reanchor_every) < 1:
            raise ValueError(f"reanchor_every: must be >= 1 or None, got {reanchor_every}")
        self.batches = list(batches)
        self.reanchor_every = None if reanchor_every is None else int(reanchor_every)
        self._previous_inverse: list[np.ndarray] | None = None
        self._epochs: list[list[int]] = []
        #: Increments applied since the vertices were last skinned from the rest pose.
        self.since_anchor = 0

    @property
    def started(self) -> bool:
        return self._previous_inverse is not None

    def start(self, outs: Sequence[np.ndarray]) -> None:
        """The rest pose's absolute palettes into ``outs`` (one (N, S, 4, 4) float32 per
        batch): the state the first increment starts from."""
        self._previous_inverse = []
        for batch, out in zip(self.batches, outs, strict=True):
            batch.palettes(out, rest=True)
            self._previous_inverse.append(np.linalg.inv(batch.transforms(rest=True)))
        self._anchored()

    def _anchored(self) -> None:
        self._epochs = [b.epochs() for b in self.batches]
        self.since_anchor = 0

    def _reanchor_due(self) -> bool:
        if self.reanchor_every is None:
            return False
        if self.since_anchor >= self.reanchor_every:
            return True
        return any(b.epochs() != e for b, e in zip(self.batches, self._epochs, strict=True))

    def next(self, outs: Sequence[np.ndarray]) -> Form:
        """Palettes of the current pose into ``outs``; returns the form to apply them in."""
        if self._previous_inverse is None:
            raise ValueError("incremental: call start() first (the vertices must be at rest)")
        form: Form = "absolute" if self._reanchor_due() else "incremental"
        for b, (batch, out) in enumerate(zip(self.batches, outs, strict=True)):
            now = batch.transforms()
            if form == "absolute":
                batch.palettes(out)
            else:
                increments(now, self._previous_inverse[b], out)
            self._previous_inverse[b] = np.linalg.inv(now)
        if form == "absolute":
            self._anchored()
        else:
            self.since_anchor += 1
        return form


class PaletteStream:
    """One consumer's palettes frame after frame, in the form it asks for: the one
    place the absolute / incremental / re-anchoring steps are decided.

    Each :meth:`frame` writes into ``outs`` (one (N, S, 4, 4) float32 per batch) and
    yields the form in which the consumer applies them, once, or twice on the first
    incremental frame (the rest pose's absolute palettes first, then the first step):

    * ``"absolute"`` asked: the current pose's palettes, applied to the rest
      vertices; the incremental state is dropped (the next incremental frame starts
      from the rest pose again);
    * ``"incremental"`` asked: the frame-to-frame steps of :class:`IncrementalPalettes`,
      applied to the vertices the last frame left, or the absolute pose where it
      re-anchors. A batch with no incremental form (``weighted``: blended vertices)
      gets its absolute pose in every step; a consumer that applies one form to
      every batch asks for ``"absolute"`` when it has such a batch.

    Usage::

        stream = PaletteStream(batches)
        for form in stream.frame(outs, "incremental"):
            skin(outs, form)            # rest vertices (absolute) or last frame's

    Consumers that drive the steps themselves call :meth:`start` and :meth:`next`.

    Args:
        batches: the batches, in the order of ``outs``.
        reanchor_every: see :class:`IncrementalPalettes` (None: the seed's pure form).
    """

    def __init__(self, batches: Sequence[PosedBatch], *,
                 reanchor_every: int | None = REANCHOR_EVERY) -> None:
        self.batches = list(batches)
        self.reanchor_every = reanchor_every
        self._absolute_only = [bool(getattr(b, "weighted", False)) for b in self.batches]
        self.incremental: IncrementalPalettes | None = None

    @property
    def started(self) -> bool:
        """Whether incremental steps are under way (the vertices follow them)."""
        return self.incremental is not None

    def reset(self) -> None:
        """The next incremental frame starts from the rest pose."""
        self.incremental = None

    def start(self, outs: Sequence[np.ndarray]) -> None:
        """The rest pose's absolute palettes into ``outs``: the consumer skins the rest
        vertices with them, where incremental steps start."""
        self.incremental = IncrementalPalettes(self.batches,
                                               reanchor_every=self.reanchor_every)
        self.incremental.start(outs)

    def next(self, outs: Sequence[np.ndarray], form: Form = "absolute") -> Form:
        """The current pose's palettes in ``form`` into ``outs``; returns the form to
        apply them in (``"absolute"`` where an incremental step re-anchors).
        ``form="incremental"`` needs :meth:`start` first."""
        if form == "absolute":
            self.incremental = None
            for batch, out in zip(self.batches, outs, strict=True):
                batch.palettes(out)
            return "absolute"
        if form != "incremental":
            raise ValueError(f"form: expected 'absolute' or 'incremental', got {form!r}")
        if self.incremental is None:
            raise ValueError("incremental: call start() first (the vertices must be at rest)")
        applied = self.incremental.next(outs)
        if applied == "incremental":
            for batch, out, absolute in zip(self.batches, outs, self._absolute_only,
                                            strict=True):
                if absolute:  # no incremental form: the pose itself
                    batch.palettes(out)
        return applied

    def frame(self, outs: Sequence[np.ndarray], form: Form = "absolute") -> Iterator[Form]:
        """Write this frame's palettes into ``outs`` and yield the form to apply them in,
        after the rest pose's (``"absolute"``) on the first incremental frame."""
        if form == "incremental" and self.incremental is None:
            self.start(outs)
            yield "absolute"
        yield self.next(outs, form)
