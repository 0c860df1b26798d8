"""Textures: sRGB decoding round-trips, rows flipped for OBJ's v axis, shared by path."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from render_scenes import boxes_model

from engine.formats.model import Material
from engine.gpu.render import SceneRenderer
from engine.gpu.textures import TextureCache, decode_image
from engine.scene import Scene

pytestmark = pytest.mark.gl

COLOUR = (128, 64, 200)


def flat_texture_scene(tmp_path, colour=COLOUR):
    Image.new("RGB", (8, 8), colour).save(tmp_path / "flat.png")
    material = Material("m", ka=(0, 0, 0), kd=(1, 1, 1), ks=(0, 0, 0), map_kd="flat.png",
                        base_dir=str(tmp_path))
    scene = Scene()
    scene.add_static(boxes_model([("m", (0, 0, 0), (1, 1, 1))], {"m": material}))
    return scene


def test_srgb_texture_comes_back_as_written_when_only_the_albedo_shows(ctx, tmp_path):
    """Ambient 1, no light: the output is the texture's linear value re-encoded, so the
    sRGB decode on sampling and the encode in the shader must cancel. Without the
    decode 128 would come out as ~188."""
    scene = flat_texture_scene(tmp_path)
    renderer = SceneRenderer(ctx, scene, (48, 48), samples=0)
    try:
        renderer.camera.frame_bounds(*scene.bounds())
        renderer.light_color = np.zeros(3)
        renderer.ambient_light = np.ones(3)
        image = renderer.render_image()
        centre = image[20:28, 20:28].reshape(-1, 3).astype(int)
        assert np.abs(centre - COLOUR).max() <= 2
    finally:
        renderer.release()


def test_decode_flips_rows_and_adds_alpha(tmp_path):
    image = np.zeros((2, 3, 3), np.uint8)
    image[0] = 255  # top row white
    Image.fromarray(image).save(tmp_path / "t.png")
    rgba = decode_image(str(tmp_path / "t.png"))
    assert rgba.shape == (2, 3, 4)
    assert (rgba[1, :, :3] == 255).all() and (rgba[0, :, :3] == 0).all()
    assert (rgba[..., 3] == 255).all()


def test_cache_shares_textures_and_uses_srgb_with_mipmaps(ctx, tmp_path):
    Image.new("RGB", (16, 4), (10, 20, 30)).save(tmp_path / "a.png")
    cache = TextureCache(ctx)
    try:
        a = Material("a", map_kd="a.png", base_dir=str(tmp_path))
        b = Material("b", map_kd="a.png", base_dir=str(tmp_path))
        tex = cache.get(a)
        assert tex is cache.get(b)
        assert tex.size == (16, 4)
        assert cache.get(Material("plain")) is None
        import moderngl

        assert tex.filter == (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
    finally:
        cache.release()
