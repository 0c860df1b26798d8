"""Diffuse textures: decoded with Pillow, uploaded sRGB, mipmapped, shared by source.

A texture comes from a file (``map_Kd``, a glTF image URI) or from bytes the model
file embeds (:class:`EmbeddedImage`: a glTF bufferView or data URI). Images are
stored ``GL_SRGB8_ALPHA8`` so sampling returns linear values and the lighting
happens in linear space; filtering is trilinear (plus anisotropic where the
driver has it) unless the material's :class:`TextureSampler` says otherwise;
wrapping repeats or clamps as it says, and MIRRORED_REPEAT, which moderngl's samplers
cannot set, is clamped and folded in the mesh shader (:func:`mirrored`).
OBJ texture coordinates have their origin at the bottom left, so rows are
flipped on upload. A texture that cannot be read or decoded gives one
:class:`engine.LoadWarning` and the material is drawn untextured, in its ``kd``
colour.
"""

from __future__ import annotations

import io
import logging
import os
import struct
import warnings
import zlib

import moderngl
import numpy as np

from engine.formats.errors import LoadWarning, ParseError
from engine.formats.model import (
    LINEAR,
    LINEAR_MIPMAP_LINEAR,
    MIRRORED_REPEAT,
    REPEAT,
    EmbeddedImage,
    Material,
    TextureSampler,
)
from engine.formats.text import read_bytes

log = logging.getLogger(__name__)

GL_SRGB8_ALPHA8 = 0x8C43


def decode_image(source: str | EmbeddedImage) -> np.ndarray:
    """(H, W, 4) uint8 RGBA, bottom row first (OBJ's v axis points up), of an image
    file's path or of embedded bytes.

    Raises:
        OSError, ValueError: the image cannot be read or decoded (Pillow's own
            errors are turned into ``ValueError``).
    """
    from PIL import Image, UnidentifiedImageError

    if isinstance(source, EmbeddedImage):
        fp = io.BytesIO(source.data)
    else:  # a regular file only: Pillow would block on a FIFO and read a device forever
        try:
            fp = io.BytesIO(read_bytes(source))
        except ParseError as exc:
            raise ValueError(exc.message) from None
    name = source.name if isinstance(source, EmbeddedImage) else source
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", Image.DecompressionBombWarning)
            with Image.open(fp) as image:
                rgba = np.asarray(image.convert("RGBA"), dtype=np.uint8)
    except UnidentifiedImageError:  # Pillow would name the anonymous BytesIO
        raise ValueError("not an image format Pillow can read") from None
    except (SyntaxError, EOFError, struct.error, zlib.error, IndexError,
            Image.DecompressionBombError) as exc:
        raise ValueError(f"{type(exc).__name__}: {exc}") from None
    bombs = 0
    for w in caught:
        if issubclass(w.category, Image.DecompressionBombWarning):
            bombs += 1
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if bombs:
        h, wd = rgba.shape[:2]
        # One line of ours, not Pillow's raw warning; past twice this limit Pillow
        # refuses (DecompressionBombError, above), and the part is drawn untextured.
        warnings.warn(f"{name}: texture of {wd} x {h} pixels is above Pillow's "
                      f"decompression-bomb limit ({Image.MAX_IMAGE_PIXELS} pixels); it "
                      f"costs {4 * wd * h / 2**20:.0f} MiB to decode", LoadWarning,
                      stacklevel=3)
    if rgba.ndim != 3 or 0 in rgba.shape:
        raise ValueError("empty image")
    return np.ascontiguousarray(rgba[::-1])


_Key = tuple[str | EmbeddedImage, TextureSampler | None]


def mirrored(sampler: TextureSampler | None) -> tuple[bool, bool]:
    """Per axis (s, t), whether ``sampler`` wraps MIRRORED_REPEAT: moderngl's samplers
    only repeat or clamp, so the mesh shader folds those coordinates itself (its
    ``mirror`` uniform)."""
    if sampler is None:
        return False, False
    return sampler.wrap_s == MIRRORED_REPEAT, sampler.wrap_t == MIRRORED_REPEAT


class TextureCache:
    """One texture per image file; one 1x1 white texture for untextured parts.

    Owns its textures: :meth:`release` frees them all.
    """

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._by_path: dict[_Key, moderngl.Texture | None] = {}
        self.white = self._upload(np.full((1, 1, 4), 255, np.uint8))

    def _upload(self, rgba: np.ndarray, sampler: TextureSampler | None = None) -> moderngl.Texture:
        h, w = rgba.shape[:2]
        tex = self.ctx.texture((w, h), 4, rgba.tobytes(), internal_format=GL_SRGB8_ALPHA8)
        tex.build_mipmaps()
        s = sampler or TextureSampler()
        # glTF's sampler enums are OpenGL's, as are moderngl's filter constants
        tex.filter = (s.min_filter or LINEAR_MIPMAP_LINEAR, s.mag_filter or LINEAR)
        # MIRRORED_REPEAT: clamped here, folded by the fragment shader (:func:`mirrored`)
        tex.repeat_x = s.wrap_s == REPEAT
        tex.repeat_y = s.wrap_t == REPEAT
        if s.min_filter is None and s.mag_filter is None:
            try:
                tex.anisotropy = 8.0
            except Exception:  # noqa: BLE001 - drivers without EXT_texture_filter_anisotropic
                pass
        return tex

    def get(self, material: Material) -> moderngl.Texture | None:
        """The material's diffuse texture, or ``None`` if it has none (or it failed to load)."""
        image = material.map_kd_image
        source: str | EmbeddedImage | None = image or material.texture_path()
        if source is None:
            return None
        key: _Key = (source, material.map_kd_sampler)
        if (key not in self._by_path and isinstance(source, str) and not os.path.exists(source)
                and material.texture_missing):
            # The MTL reader has warned about the missing file already: once is enough.
            self._by_path[key] = None
        if key not in self._by_path:
            try:
                self._by_path[key] = self._upload(decode_image(source), material.map_kd_sampler)
                log.info("texture %s", source if image is None else image)
            except (OSError, ValueError, MemoryError) as exc:
                where = (f"{image.source}: cannot decode embedded texture {image.name} "
                         f"({image.mime_type or 'no type given'}, {len(image.data)} bytes)"
                         if image is not None else f"{source}: cannot read texture")
                warnings.warn(
                    f"{where} of material {material.name!r} ({exc}); drawing it untextured "
                    f"in its base colour",
                    LoadWarning,
                    stacklevel=2,
                )
                self._by_path[key] = None
        return self._by_path[key]

    def release(self) -> None:
        for tex in self._by_path.values():
            if tex is not None:
                tex.release()
        self._by_path.clear()
        self.white.release()
