"""The renderer's per-frame skinning: which pose, which vertices, on which path.

:class:`SkinFrames` drives a :class:`engine.gpu.skin.SkinPass` it does not own
(the renderer owns and releases every GL object) for a renderer's batches:

* the palette stream (:class:`engine.skinning.incremental.PaletteStream`: absolute,
  incremental, re-anchoring), one upload and one dispatch per step, or the numpy
  path (:class:`engine.gpu.cpu_path.CpuPath`) written into the same VBO;
* morph-target weights, each character's at its pose, before a GPU dispatch;
* skinning only what the frame draws (a look ahead at the view, kept for the
  draw that follows) and far characters less often
  (:class:`engine.gpu.far_updates.FarUpdates`);
* the pose the frame is drawn at (``pose_palettes``: culling, the level choice
  and the transparent sort read it) and completing every vertex before a read-back.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from engine.gpu.cpu_path import CpuPath
from engine.gpu.far_updates import FarUpdates
from engine.gpu.skin import SkinPass
from engine.gpu.visibility import Settings, View, Visibility
from engine.skinning.incremental import PaletteStream
from engine.skinning.palette import Form
from engine.skinning.protocols import SkinnedBatch


class SkinFrames:
    """The per-frame skinning state of a renderer (see the module docstring).

    Args:
        skin: the renderer's skin pass (None: a scene without characters).
        batches: the renderer's batches, in the skin pass's order.
        visibility: the renderer's cluster visibility (its levels' state included).
        level_need: per batch, the vertices of each level (the draw list's).
        reanchor_every: the palette stream's re-anchoring.
    """

    def __init__(self, skin: SkinPass | None, batches: Sequence[SkinnedBatch],
                 visibility: Visibility, level_need: Sequence[np.ndarray],
                 reanchor_every: int | None) -> None:
        self.skin = skin
        self.batches = list(batches)
        self.visibility = visibility
        self.level_need = level_need
        self.stream = PaletteStream(self.batches, reanchor_every=reanchor_every)
        rows, base = [], 0
        for b in self.batches:
            for _ in b.characters:
                rows.append(slice(base, base + b.layout.num_slots))
                base += b.layout.num_slots
        self.far = FarUpdates(rows, [(len(b.characters), b.layout.num_vertices)
                                     for b in self.batches])
        self.cpu: CpuPath | None = None
        #: (rows, 4, 4) palettes of the pose drawn
        self.pose_palettes: np.ndarray | None = None
        #: update()'s view key, clusters and levels (its look ahead)
        self.lookahead: tuple | None = None
        self._absolute: np.ndarray | None = None

    def update(self, form: Form, path: str, drawn_only: bool, far: bool,
               looking: Callable[[], tuple[View, Settings, tuple]]) -> None:
        """One frame's skinning in ``form`` on ``path`` (``"gpu"`` or ``"cpu"``),
        skinning only what is drawn (``drawn_only``) and far characters less often
        (``far``) on absolute GPU frames, at the view, settings and view key that
        ``looking()`` gives."""
        skin = self.skin
        assert skin is not None
        if skin.weighted:  # weighted layouts have no incremental form (SkinPass)
            form = "absolute"
        # Only an absolute GPU pose may leave out what the frame does not draw: the
        # incremental form and the CPU path read or write every vertex.
        gpu_absolute = form == "absolute" and path == "gpu"
        drawn_only = gpu_absolute and drawn_only
        far = gpu_absolute and far
        view, settings, key = looking() if drawn_only or far else (None, None, None)
        if not (drawn_only or far):
            skin.set_needed(None)
        self.lookahead = None
        applied: Form = form
        for applied in self.stream.frame(skin.palette_views(), form):
            if drawn_only or far:  # the absolute form: one step, the pose itself
                assert view is not None and settings is not None
                staging = self.pose_palettes = skin.palette_staging
                keep = None
                if far:  # characters small on screen keep their last pose this frame
                    heights = self.visibility.projected_heights(view, staging)
                    keep = self.far.hold(staging, heights[:self.far.num])
                if drawn_only:
                    visible, level = self.visibility.look(view, settings, staging,
                                                          commit=False)
                    need = self.needs(visible, level)
                    # what draw() would compute again for the same view and settings
                    self.lookahead = (key, visible, level)
                else:
                    need = [np.full(len(b.characters), b.layout.num_vertices, np.int64)
                            for b in self.batches]
                skin.set_needed(need if keep is None else self.far.leave_out(need, keep))
            self.skin_with(applied, path)
        if applied == "absolute":
            self.pose_palettes = skin.palette_staging
        else:  # the staging holds frame-to-frame steps: culling needs the pose itself
            if self._absolute is None:
                self._absolute = np.zeros_like(skin.palette_staging)
            start = 0
            for batch in self.batches:
                rows = batch.num_instances * batch.layout.num_slots
                batch.palettes(self._absolute[start:start + rows].reshape(
                    batch.num_instances, batch.layout.num_slots, 4, 4))
                start += rows
            self.pose_palettes = self._absolute

    def bounds(self, boxes: list[tuple[Any, Any]]) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) float64 over ``boxes`` and the skinned vertices as they
        are in the VBO once complete (read back)."""
        if self.skin is not None:
            self.complete()
            for b in range(len(self.batches)):
                p = self.skin.read_positions(b).reshape(-1, 3)
                if len(p):
                    boxes.append((p.min(axis=0), p.max(axis=0)))
        if not boxes:
            return np.zeros(3), np.zeros(3)
        lo = np.min([b[0] for b in boxes], axis=0).astype(np.float64)
        hi = np.max([b[1] for b in boxes], axis=0).astype(np.float64)
        return lo, hi

    def needs(self, visible: np.ndarray, level: np.ndarray) -> list[np.ndarray]:
        """Per batch, per character: the vertices the clusters ``visible`` draw."""
        return self.visibility.needs(visible, level, [len(b.characters) for b in self.batches],
                                     self.level_need)

    def complete(self) -> None:
        """Skin every vertex at the current pose when the last dispatch left some out or
        kept far characters at an older one (before a read-back)."""
        skin = self.skin
        if skin is None or not (skin.partial or self.far.behind.any()):
            return
        if self.far.behind.any():  # the staging holds older rows for those
            for batch, view in zip(self.batches, skin.palette_views(), strict=True):
                batch.palettes(view)
            skin.upload_palettes()
        skin.set_needed(None)
        skin.dispatch("absolute")  # the staging holds the absolute pose then
        self.far.skinned(skin.palette_staging, None)
        self.pose_palettes = skin.palette_staging

    def skin_with(self, form: Form, path: str) -> None:
        """One step of ``form`` on ``path`` with the staging's palettes."""
        skin = self.skin
        assert skin is not None
        if path == "gpu":
            skin.upload_palettes()
            if skin.morphing:  # each character's weights at its pose
                for b, batch in enumerate(self.batches):
                    if getattr(batch, "morph", None) is not None:
                        skin.set_morph_weights(b, batch.morph_weights())  # type: ignore[attr-defined]
            skin.dispatch(form)
            if self.cpu is not None:
                self.cpu.current = False
        else:
            if self.cpu is None:
                self.cpu = CpuPath(skin, self.batches)
            self.cpu.run(form)
        if form == "absolute":
            self.far.skinned(skin.palette_staging, skin.needed)
        else:
            self.far.forget()

    def look(self, view: View, settings: Settings, key: tuple,
             commit: bool) -> tuple[np.ndarray, np.ndarray]:
        """The clusters and levels of a draw at ``view``: update()'s look ahead when it
        looked at this very view (``key``; its levels taken when ``commit``), else a
        look now (skinning what it adds when update() left vertices out)."""
        ahead, self.lookahead = self.lookahead, None
        if ahead is not None and ahead[0] == key:
            _, visible, level = ahead
            if commit:
                self.visibility.commit(level)
            return visible, level
        visible, level = self.visibility.look(view, settings, self.pose_palettes)
        skin = self.skin
        if skin is not None and skin.partial:
            # The view changed since update(): skin what this draw needs too.
            need = self.needs(visible, level)
            have = skin.needed or need
            if any((n > h).any() for n, h in zip(need, have, strict=True)):
                skin.set_needed([np.maximum(n, h) for n, h in zip(need, have, strict=True)])
                skin.dispatch("absolute")
                self.far.skinned(skin.palette_staging, skin.needed)
        return visible, level
