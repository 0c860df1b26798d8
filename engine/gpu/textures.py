"""Diffuse textures: decoded with Pillow, uploaded sRGB, mipmapped, shared by path.

Images are stored ``GL_SRGB8_ALPHA8`` so sampling returns linear values and the
lighting happens in linear space; filtering is trilinear (plus anisotropic where
the driver has it). OBJ texture coordinates have their origin at the bottom
left, so rows are flipped on upload. A ``map_Kd`` that cannot be read gives an
:class:`engine.LoadWarning` and the material is drawn untextured (white).
"""

from __future__ import annotations

import logging
import os
import warnings

import moderngl
import numpy as np

from engine.formats.errors import LoadWarning
from engine.formats.model import Material
from engine.formats.mtl import reported_missing

log = logging.getLogger(__name__)

GL_SRGB8_ALPHA8 = 0x8C43


def decode_image(path: str) -> np.ndarray:
    """(H, W, 4) uint8 RGBA, bottom row first (OBJ's v axis points up)."""
    from PIL import Image

    with Image.open(path) as image:
        rgba = np.asarray(image.convert("RGBA"), dtype=np.uint8)
    return np.ascontiguousarray(rgba[::-1])


class TextureCache:
    """One texture per image file; one 1x1 white texture for untextured parts.

    Owns its textures: :meth:`release` frees them all.
    """

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._by_path: dict[str, moderngl.Texture | None] = {}
        self.white = self._upload(np.full((1, 1, 4), 255, np.uint8))

    def _upload(self, rgba: np.ndarray) -> moderngl.Texture:
        h, w = rgba.shape[:2]
        tex = self.ctx.texture((w, h), 4, rgba.tobytes(), internal_format=GL_SRGB8_ALPHA8)
        tex.build_mipmaps()
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = True
        try:
            tex.anisotropy = 8.0
        except Exception:  # noqa: BLE001 - drivers without EXT_texture_filter_anisotropic
            pass
        return tex

    def get(self, material: Material) -> moderngl.Texture | None:
        """The material's diffuse texture, or ``None`` if it has none (or it failed to load)."""
        path = material.texture_path()
        if path is None:
            return None
        if path not in self._by_path and not os.path.exists(path) and reported_missing(path):
            # The MTL reader has warned about the missing file already: once is enough.
            self._by_path[path] = None
        if path not in self._by_path:
            try:
                self._by_path[path] = self._upload(decode_image(path))
                log.info("texture %s", path)
            except (OSError, ValueError) as exc:
                warnings.warn(
                    f"{path}: cannot read texture of material {material.name!r} ({exc}); "
                    f"drawing it untextured",
                    LoadWarning,
                    stacklevel=2,
                )
                self._by_path[path] = None
        return self._by_path[path]

    def release(self) -> None:
        for tex in self._by_path.values():
            if tex is not None:
                tex.release()
        self._by_path.clear()
        self.white.release()
