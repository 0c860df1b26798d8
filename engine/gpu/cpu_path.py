"""The renderer's CPU path: the numpy skinner's result written into the skin pass's
output VBO, so that the raster pass draws it exactly as it draws the GPU's.

The incremental form steps from the vertices the last frame left; when that frame
was skinned on the GPU, they are read back first (a live switch of path).
"""

from __future__ import annotations

from collections.abc import Sequence

from engine.gpu.skin import SkinPass
from engine.skinning.cpu import CpuSkinner
from engine.skinning.palette import Form
from engine.skinning.protocols import SkinnedBatch


class CpuPath:
    """numpy skinning of ``batches`` into ``skin``'s output (its palette staging holds
    the palettes)."""

    def __init__(self, skin: SkinPass, batches: Sequence[SkinnedBatch]) -> None:
        self.skin = skin
        self.skinners = [CpuSkinner(b.layout, len(b.characters)) for b in batches]
        self.batches = list(batches)
        #: whether the VBO holds what these skinners hold (the last frame was theirs)
        self.current = False

    def run(self, form: Form) -> None:
        skin = self.skin
        for b, (sk, view) in enumerate(zip(self.skinners, skin.palette_views(),
                                           strict=True)):
            if form == "incremental":
                if not self.current:  # the last frame was skinned on the GPU
                    sk.positions[...] = skin.read_positions(b)
                    sk.normals[...] = skin.read_normals(b)
                sk.incremental(view)
            else:
                sk.absolute(view)
                batch = self.batches[b]
                morph = getattr(batch, "morph", None)
                if morph is not None:  # morph targets, as the compute pass blends them
                    from engine.skinning.morph import skin_morphed

                    skin_morphed(batch.layout, morph, batch.morph_weights(),  # type: ignore[attr-defined]
                                 view, sk.positions, sk.normals)
            skin.write_vertices(b, sk.positions, sk.normals)
        self.current = True
