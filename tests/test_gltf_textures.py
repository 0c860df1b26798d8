"""glTF base colour textures embedded in the file (GLB bufferView, data URI), drawn.

The files are written here with pygltflib: one quad facing +Z whose texture is a
2x2 PNG made with Pillow, four colours, one per quadrant.
"""

from __future__ import annotations

import base64
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from PIL import Image

from engine.cli import main
from engine.formats.errors import LoadWarning
from engine.formats.gltf import load_gltf
from engine.formats.model import CLAMP_TO_EDGE, MIRRORED_REPEAT, NEAREST, REPEAT, EmbeddedImage
from engine.scene import Scene

#: the 2x2 image's texels, top row first (glTF's uv (0, 0) is the image's top left)
TEXELS = np.array([[[220, 30, 40], [30, 200, 50]],
                   [[40, 60, 210], [230, 210, 20]]], np.uint8)
FACTOR = (0.25, 0.25, 0.25, 1.0)


def png_bytes() -> bytes:
    out = io.BytesIO()
    Image.fromarray(TEXELS).save(out, format="PNG")
    return out.getvalue()


def quad_doc(image: bytes | None, how: str, *, sampler: bool = True,
             uv_scale: float = 1.0) -> tuple[dict, bytes]:
    """A unit quad in z = 0, x and y in [-1, 1], uv (0, 0) at its top left, uv (1, 1)
    (times ``uv_scale``) at its bottom right."""
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    nrm = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32) * np.float32(uv_scale)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blob = bytearray()
    views = []
    for data in (pos.tobytes(), nrm.tobytes(), uv.tobytes(), idx.tobytes()):
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob += data
    img: dict = {"name": "checker"}
    if how == "glb":
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(image or b"")})
        blob += image or b""
        img.update({"bufferView": 4, "mimeType": "image/png"})
    else:
        img["uri"] = "data:image/png;base64," + base64.b64encode(image or b"").decode()
    texture: dict = {"source": 0}
    doc = {
        "asset": {"version": "2.0", "generator": "gpuskin tests"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1,
                                                   "TEXCOORD_0": 2},
                                    "indices": 3, "material": 0}]}],
        "materials": [{"name": "painted", "pbrMetallicRoughness": {
            "baseColorFactor": list(FACTOR), "baseColorTexture": {"index": 0}}}],
        "textures": [texture], "images": [img],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-1, -1, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    if sampler:
        texture["sampler"] = 0
        doc["samplers"] = [{"magFilter": NEAREST, "minFilter": NEAREST,
                            "wrapS": CLAMP_TO_EDGE, "wrapT": CLAMP_TO_EDGE}]
    return doc, bytes(blob)


def write_quad(tmp_path: Path, how: str, image: bytes | None = None, **kw) -> Path:
    doc, blob = quad_doc(png_bytes() if image is None else image, how, **kw)
    with warnings.catch_warnings():  # pygltflib's dataclasses note the absent optional members
        warnings.simplefilter("ignore", RuntimeWarning)
        g = pygltflib.GLTF2.from_dict(json.loads(json.dumps(doc)))
    if how == "glb":
        path = tmp_path / "quad.glb"
        g.set_binary_blob(blob)
        g.save_binary(str(path))
    else:
        path = tmp_path / "quad.gltf"
        g.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(
            blob).decode()
        g.save_json(str(path))
    return path


@pytest.mark.parametrize("how", ["glb", "datauri"])
def test_embedded_image_reaches_the_material_undecoded(tmp_path: Path, how: str) -> None:
    path = write_quad(tmp_path, how)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LoadWarning)
        m = load_gltf(path).model.materials["painted"]
    assert m.map_kd is None
    assert isinstance(m.map_kd_image, EmbeddedImage)
    assert m.map_kd_image.data == png_bytes()
    assert m.map_kd_image.mime_type == "image/png"
    assert m.kd == pytest.approx(FACTOR[:3])
    assert m.map_kd_sampler is not None
    assert (m.map_kd_sampler.mag_filter, m.map_kd_sampler.wrap_s) == (NEAREST, CLAMP_TO_EDGE)


def test_bad_base64_image_is_one_warning_and_no_texture(tmp_path: Path) -> None:
    doc, blob = quad_doc(b"", "datauri")
    doc["images"][0]["uri"] = "data:image/png;base64,@@not base64@@"
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                + base64.b64encode(blob).decode())
    path = tmp_path / "bad.gltf"
    path.write_text(json.dumps(doc))
    with pytest.warns(LoadWarning, match="not base64") as record:
        m = load_gltf(path).model.materials["painted"]
    assert len([w for w in record if issubclass(w.category, LoadWarning)]) == 1
    assert m.map_kd is None and m.map_kd_image is None


@pytest.mark.parametrize("how", ["glb", "datauri"])
def test_info_lists_the_texture_as_embedded(tmp_path: Path, how: str, capsys) -> None:
    path = write_quad(tmp_path, how)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "textures:  1" in out
    assert f"painted: embedded images[0] 'checker' (image/png, {len(png_bytes())} bytes)" in out
    assert main(["info", str(path), "--json"]) == 0
    tex = json.loads(capsys.readouterr().out)["textures"]
    assert tex == [{"material": "painted", "embedded": True, "image": "images[0] 'checker'",
                    "mime_type": "image/png", "bytes": len(png_bytes()), "file": None}]


# ---------------------------------------------------------------- drawn


def render_quad(ctx, path: Path) -> np.ndarray:
    from engine.gpu.render import SceneRenderer

    scene = Scene()
    scene.add_gltf(load_gltf(path))
    renderer = SceneRenderer(ctx, scene, (64, 64), samples=0)
    try:
        lo, hi = scene.bounds()
        renderer.camera.frame_bounds(lo, hi, direction=(0.0, 0.0, 1.0))
        renderer.light_color = np.zeros(3)
        renderer.ambient_light = np.ones(3)
        return renderer.render_image()
    finally:
        renderer.release()


def quadrants(image: np.ndarray) -> np.ndarray:
    """(2, 2, 3) int mean colour near the centre of each screen quadrant, top row first."""
    h, w = image.shape[:2]
    out = np.zeros((2, 2, 3), int)
    for r in range(2):
        for c in range(2):
            y, x = h // 2 + (2 * r - 1) * h // 10, w // 2 + (2 * c - 1) * w // 10
            out[r, c] = image[y - 2:y + 2, x - 2:x + 2].reshape(-1, 3).mean(axis=0).round()
    return out


@pytest.mark.gl
@pytest.mark.parametrize("how", ["glb", "datauri"])
def test_embedded_texture_is_drawn_times_the_factor(ctx, tmp_path: Path, how: str) -> None:
    """Ambient 1, no light: each quadrant shows its texel times the base colour factor
    (in linear space), the texture's top left at the screen's top left."""
    from engine.gpu.textures import TextureCache

    image = render_quad(ctx, write_quad(tmp_path, how))

    def srgb(c: np.ndarray) -> np.ndarray:
        c = c / 255.0
        lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4) * FACTOR[0]
        return 255.0 * np.where(lin <= 0.0031308, lin * 12.92,
                                1.055 * lin ** (1 / 2.4) - 0.055)

    assert np.abs(quadrants(image) - srgb(TEXELS.astype(np.float64))).max() <= 3
    cache = TextureCache(ctx)
    try:
        tex = cache.get(load_gltf(write_quad(tmp_path, how)).model.materials["painted"])
        assert tex is not None
        assert tex.filter == (NEAREST, NEAREST)
        assert (tex.repeat_x, tex.repeat_y) == (False, False)
    finally:
        cache.release()


@pytest.mark.gl
@pytest.mark.parametrize("how", ["glb", "datauri"])
def test_corrupt_embedded_image_is_one_warning_and_the_factor_colour(ctx, tmp_path: Path,
                                                                      how: str) -> None:
    broken = png_bytes()[:20] + b"\x00garbage" * 4
    path = write_quad(tmp_path, how, image=broken, sampler=False)
    with pytest.warns(LoadWarning, match="cannot decode embedded texture") as record:
        image = render_quad(ctx, path)
    messages = [str(w.message) for w in record if issubclass(w.category, LoadWarning)]
    assert len(messages) == 1, messages
    assert "images[0] 'checker'" in messages[0] and "'painted'" in messages[0]
    factor = 255 * 1.055 * FACTOR[0] ** (1 / 2.4) - 0.055 * 255
    assert np.abs(quadrants(image) - factor).max() <= 3


def test_sampler_values_outside_the_spec_are_warned_once_and_mirrored_wrap_kept(
        tmp_path: Path) -> None:
    doc, blob = quad_doc(png_bytes(), "datauri")
    doc["samplers"] = [{"magFilter": 1234, "wrapS": 33648}]
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                + base64.b64encode(blob).decode())
    path = tmp_path / "mirror.gltf"
    path.write_text(json.dumps(doc))
    with pytest.warns(LoadWarning) as record:
        m = load_gltf(path).model.materials["painted"]
    messages = sorted(str(w.message) for w in record if issubclass(w.category, LoadWarning))
    assert len(messages) == 1 and "magFilter" in messages[0], messages  # mirroring is drawn
    assert m.map_kd_sampler is not None and m.map_kd_sampler.mag_filter is None
    assert m.map_kd_sampler.wrap_s == MIRRORED_REPEAT
    assert m.map_kd_image is not None


#: The texel column (row) each quarter of a quad with uv 0..2 shows, per wrap mode.
_WRAP_CELLS = {MIRRORED_REPEAT: [0, 1, 1, 0], REPEAT: [0, 1, 0, 1], CLAMP_TO_EDGE: [0, 1, 1, 1]}


@pytest.mark.gl
@pytest.mark.parametrize("wrap", [(MIRRORED_REPEAT, MIRRORED_REPEAT),
                                  (MIRRORED_REPEAT, REPEAT), (REPEAT, MIRRORED_REPEAT),
                                  (REPEAT, CLAMP_TO_EDGE)])
def test_wrap_modes_are_drawn_as_the_sampler_says(ctx, tmp_path: Path, wrap) -> None:
    """uv runs 0..2 across the quad and the 2x2 texture is sampled NEAREST: each quarter
    of the quad, across and down, shows the texel the wrap mode picks (MIRRORED_REPEAT:
    the texture, then the texture mirrored)."""
    doc, blob = quad_doc(png_bytes(), "datauri", uv_scale=2.0)
    doc["samplers"][0].update(wrapS=wrap[0], wrapT=wrap[1])
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                + base64.b64encode(blob).decode())
    path = tmp_path / "wrap.gltf"
    path.write_text(json.dumps(doc))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every wrap mode is drawn as given: no warning
        image = render_quad(ctx, path)[..., :3].astype(int)
    inside = np.argwhere(np.abs(image - image[0, 0]).sum(-1) > 0)
    (y0, x0), (y1, x1) = inside.min(0), inside.max(0) + 1
    assert min(y1 - y0, x1 - x0) >= 32  # the quad fills most of the frame

    def srgb(c: np.ndarray) -> np.ndarray:
        c = c / 255.0
        lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4) * FACTOR[0]
        return 255.0 * np.where(lin <= 0.0031308, lin * 12.92,
                                1.055 * lin ** (1 / 2.4) - 0.055)

    for r, row in enumerate(_WRAP_CELLS[wrap[1]]):
        for c, col in enumerate(_WRAP_CELLS[wrap[0]]):
            y = y0 + (2 * r + 1) * (y1 - y0) // 8
            x = x0 + (2 * c + 1) * (x1 - x0) // 8
            got = image[y - 1:y + 2, x - 1:x + 2].reshape(-1, 3).mean(0)
            want = srgb(TEXELS[row, col].astype(np.float64))
            assert np.abs(got - want).max() <= 3, (r, c, got, want)
