"""Hostile files and the files they name: FIFOs and devices, paths out of the asset's
folder, foreign text in messages, non-finite poses, huge clips, decompression bombs."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_gltf import Builder, two_bone_doc, write

from engine.cli import main
from engine.formats.errors import GpuskinError, LoadWarning, ParseError
from engine.formats.gltf import json_line, load_gltf
from engine.formats.obj import load_obj
from engine.formats.text import allow_outside_paths, confine_scene_paths, redact

SECRET = "root:$6$VerySecretHash:19000:0:99999:7:::"


@pytest.fixture
def secret(tmp_path) -> Path:
    """A file outside the asset's folder that no message may show."""
    p = tmp_path / "private" / "shadow"
    p.parent.mkdir()
    p.write_text("".join(f"{SECRET}{i}\n" for i in range(24)))
    return p


def gltf_with_buffer(folder: Path, uri: str) -> Path:
    doc, blob, _ = two_bone_doc(folder)
    path = write(doc, blob, folder / "a.gltf", "file")
    d = json.loads(path.read_text())
    d["buffers"][0]["uri"] = uri
    path.write_text(json.dumps(d, indent=1))
    return path


# ------------------------------------------------------------ FIFOs and devices


def test_a_gltf_that_is_a_fifo_or_dev_zero_is_refused_before_reading(tmp_path, capsys):
    fifo = tmp_path / "f.gltf"
    os.mkfifo(fifo)
    zero = tmp_path / "z.glb"
    zero.symlink_to("/dev/zero")
    for path, kind in ((fifo, "a FIFO"), (zero, "a device")):
        assert main(["info", str(path)]) == 2
        assert capsys.readouterr().err == (f"{path}:1: not a regular file ({kind}); "
                                           "refusing to read it\n")


def test_a_buffer_that_is_a_fifo_or_dev_zero_is_refused(tmp_path):
    asset = tmp_path / "asset"
    asset.mkdir()
    os.mkfifo(asset / "fifo.bin")
    path = gltf_with_buffer(asset, "fifo.bin")
    with pytest.raises(ParseError, match=r"buffer 'fifo.bin': not a regular file \(a FIFO\)"):
        load_gltf(path)
    (asset / "zero.bin").symlink_to("/dev/zero")
    path = gltf_with_buffer(asset, "zero.bin")
    with pytest.raises(ParseError, match="outside the asset's folder"):  # a symlink out
        load_gltf(path)
    with pytest.raises(ParseError, match=r"not a regular file \(a device\)"):
        load_gltf(path, allow_outside=True)


def test_a_texture_that_is_a_fifo_is_not_read(tmp_path):
    from engine.gpu.textures import decode_image

    os.mkfifo(tmp_path / "t.png")
    with pytest.raises(ValueError, match=r"not a regular file \(a FIFO\)"):
        decode_image(str(tmp_path / "t.png"))


# ------------------------------------------------------------ confinement


@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlink"])
def test_buffer_uris_stay_in_the_asset_folder(tmp_path, how, capsys):
    asset = tmp_path / "asset"
    asset.mkdir()
    doc, blob, _ = two_bone_doc(asset)
    (tmp_path / "outside.bin").write_bytes(blob)
    uri = {"dotdot": "../outside.bin", "absolute": str(tmp_path / "outside.bin"),
           "symlink": "link.bin"}[how]
    if how == "symlink":
        (asset / "link.bin").symlink_to(tmp_path / "outside.bin")
    path = gltf_with_buffer(asset, uri)
    with pytest.raises(ParseError, match=r"refused: it is outside the asset's folder"):
        load_gltf(path)
    assert load_gltf(path, allow_outside=True).model.num_vertices > 0
    with allow_outside_paths():
        assert load_gltf(path).model.num_vertices > 0
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--allow-outside-paths" in err
    assert main(["info", "--allow-outside-paths", str(path)]) == 0


def test_gltf_images_outside_the_folder_are_drawn_in_the_base_colour(tmp_path):
    asset = tmp_path / "asset"
    asset.mkdir()
    doc, blob, _ = two_bone_doc(asset)
    doc["images"][0]["uri"] = "../../etc/passwd"
    path = write(doc, blob, asset / "a.gltf", "file")
    with pytest.warns(LoadWarning, match="image URIs outside the asset's folder are refused"):
        mats = load_gltf(path).model.materials
    assert all(m.map_kd is None for m in mats.values())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mats = load_gltf(path, allow_outside=True).model.materials
    assert any(m.map_kd == "../../etc/passwd" for m in mats.values())


SQUARE = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"


def test_mtllib_outside_the_folder_is_refused_and_never_quoted(tmp_path, secret, capsys):
    obj = tmp_path / "m" / "m.obj"
    obj.parent.mkdir()
    (secret.parent / "other").write_text(secret.read_text())
    obj.write_text(f"mtllib {secret}\nmtllib ../private/other\n" + SQUARE)
    assert main(["info", str(obj)]) == 0
    err = capsys.readouterr().err
    assert "Secret" not in err
    assert err.count("material library") == 2 and err.count("refused") == 2
    # Allowed, the file is read (as an MTL it is not): its place, never its text, and
    # at most three warnings and a count instead of 24.
    assert main(["info", "--allow-outside-paths", str(obj)]) == 0
    err = capsys.readouterr().err
    assert "Secret" not in err
    assert err.count("\n") <= 8 and "more warnings" in err  # two libraries
    assert main(["batch", "info", "--json", "--allow-outside-paths", str(obj),
                 "--workers", "1"]) == 0
    out = capsys.readouterr()
    assert "Secret" not in out.out and "Secret" not in out.err


def test_map_kd_outside_the_folder_is_refused(tmp_path):
    (tmp_path / "tex.png").write_bytes(b"not read")
    d = tmp_path / "m"
    d.mkdir()
    (d / "m.mtl").write_text("newmtl a\nKd 1 0 0\nmap_Kd ../tex.png\n")
    (d / "m.obj").write_text("mtllib m.mtl\nusemtl a\n" + SQUARE)
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        model = load_obj(d / "m.obj")
    assert model.materials["a"].map_kd is None
    assert [str(w.message) for w in got] == [
        f"{d / 'm.mtl'}: material 'a': texture refused: it is outside the asset's folder (an "
        "absolute path, a .. or a symlink out of it); only files inside it are read "
        "(allow_outside=True, or --allow-outside-paths, reads others); drawing it in its "
        "colour"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = load_obj(d / "m.obj", allow_outside=True)
    assert model.materials["a"].texture_path() == str(tmp_path / "tex.png")


def test_a_scene_naming_a_secret_as_a_motion_does_not_print_it(tmp_path, secret, capsys):
    scene = tmp_path / "s" / "scene.toml"
    scene.parent.mkdir()
    scene.write_text(f'[motions]\nm = "{secret}"\n[[instance]]\nmotions = ["m"]\n')
    with allow_outside_paths():  # a user's own scene: read as written, never quoted
        assert main(["check", str(scene)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{secret}:1: ")
    assert "Secret" not in err


def test_scene_paths_stay_in_the_scene_folder_under_batch(tmp_path, data_dir):
    from engine.scenefile import load_scene

    bvh = tmp_path / "walk.bvh"
    bvh.write_bytes((data_dir / "bvh" / "cmu_01_01.bvh").read_bytes())
    scene = tmp_path / "s" / "scene.toml"
    scene.parent.mkdir()
    scene.write_text('[motions]\nm = "../walk.bvh"\n[[instance]]\nmotions = ["m"]\n')
    assert load_scene(scene).characters  # a user's own scene: as written
    with confine_scene_paths(), pytest.raises(ParseError, match=r":2: motions.m: "
                                              r"\.\./walk\.bvh: refused: it is outside"):
        load_scene(scene)
    with confine_scene_paths(), allow_outside_paths():
        assert load_scene(scene).characters


def test_a_library_inside_the_folder_is_quoted_as_usual(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl a\nKd 1 0 0\nmap_Kd gone.png\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nusemtl a\n" + SQUARE)
    with pytest.warns(LoadWarning, match="material 'a': texture 'gone.png' not found"):
        load_obj(tmp_path / "m.obj")


def test_redact_keeps_the_kind_of_problem():
    assert redact("expected HIERARCHY, got 'root:*:19000'") == "expected HIERARCHY, got (...)"


# ------------------------------------------------------------ values and sizes


def _animated(tmp_path: Path, mutate) -> Path:
    doc, blob, _ = two_bone_doc(tmp_path)
    b = Builder()
    b.blob = bytearray(blob)
    b.views = doc["bufferViews"]
    b.accessors = doc["accessors"]
    mutate(doc, b)
    doc["buffers"][0]["byteLength"] = len(b.blob)
    return write(doc, bytes(b.blob), tmp_path / "a.gltf", "file")


def test_all_zero_rotation_keys_are_refused(tmp_path, capsys):
    def zero_rotation(doc, b):
        keys = b.accessor(np.zeros((3, 4), np.float32), "VEC4", 5126)
        doc["animations"][0]["samplers"][0]["output"] = keys
        doc["animations"][0]["samplers"][0]["interpolation"] = "LINEAR"

    path = _animated(tmp_path, zero_rotation)
    out = tmp_path / "out.npz"
    assert main(["bake", str(path), "--frames", "0:3", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rotation key 0 has length 0" in err
    assert not out.exists()


def test_bake_refuses_to_write_nonfinite_positions(tmp_path, monkeypatch, capsys):
    """Whatever gives them (a pose no check foresaw): one line, exit 2, no file."""
    import engine.pipeline.bake as bake

    real = bake.bake_gltf

    def nan_bake(*a, **k):
        arrays = real(*a, **k)
        arrays["positions"][1, 4:, :] = np.nan
        return arrays

    monkeypatch.setattr(bake, "bake_gltf", nan_bake)
    path = _animated(tmp_path, lambda doc, b: None)
    out = tmp_path / "out.npz"
    assert main(["bake", str(path), "--frames", "0:3", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (f"gpuskin: {path}: frame 1, vertex 4: the posed position is nan (32 of 108 "
                   "vertex "
                   "positions not finite; a rotation key of length 0, or a translation or "
                   "scale beyond float range?); nothing written\n")
    assert not out.exists()


@pytest.mark.parametrize("key,value", [("translation", [1e300, 0, 0]),
                                       ("scale", [1e200, 1, 1])])
def test_node_values_beyond_range_are_refused_at_their_line(tmp_path, key, value):
    def huge(doc, b):
        doc["nodes"][0][key] = value

    path = _animated(tmp_path, huge)
    with pytest.raises(ParseError, match=f"{key}: .* is beyond 1e.09 in magnitude"):
        load_gltf(path)


@pytest.mark.parametrize("end", [1e5, 1e7])
def test_clips_of_absurd_length_are_refused(tmp_path, end):
    def long(doc, b):
        t = b.accessor(np.array([0.0, 1.0, end], np.float32), "SCALAR", 5126)
        for s in doc["animations"][0]["samplers"]:
            s["input"] = t

    path = _animated(tmp_path, long)
    with pytest.raises(ParseError, match=r"key time (100000|1e\+07) s is beyond 86400 s"):
        load_gltf(path)


def test_json_line_of_an_error_after_a_million_element_array(tmp_path):
    text = '{"a": [' + ",".join(["0"] * 1_000_000) + '],\n"b": {\n"c": 1}}'
    assert json_line(text, ("b", "c")) == 3
    assert json_line(text, ("a", 999_999)) == 1


def test_a_bone_mesh_past_its_joint_limit_is_one_line(tmp_path, capsys):
    from engine.animation import bonemesh

    n = bonemesh.MAX_JOINTS + 1
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Xrotation Yrotation "
             "Zrotation"]
    for i in range(1, n):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Xrotation Yrotation "
                  "Zrotation", "}"]
    lines += ["}", "MOTION", "Frames: 1", "Frame Time: 0.033333", " ".join(["0"] * 3 * n)]
    path = tmp_path / "wide.bvh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(GpuskinError, match=f"{n} joints; a bone mesh is built for up to"):
        from engine.formats import load_bvh

        bonemesh.bone_mesh(load_bvh(path))
    assert main(["check", str(path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_a_decompression_bomb_is_one_gpuskin_warning(tmp_path, monkeypatch):
    from PIL import Image

    from engine.gpu.textures import decode_image

    Image.new("RGB", (12, 12)).save(tmp_path / "big.png")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 100)  # 144 pixels: above, not twice
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        assert decode_image(str(tmp_path / "big.png")).shape == (12, 12, 4)
    assert [(w.category, str(w.message)) for w in got] == [
        (LoadWarning, f"{tmp_path / 'big.png'}: texture of 12 x 12 pixels is above Pillow's "
                      "decompression-bomb limit (100 pixels); it costs 0 MiB to decode")]
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 50)  # twice over: refused
    with pytest.raises(ValueError, match="DecompressionBombError"):
        decode_image(str(tmp_path / "big.png"))


def test_messages_quote_at_most_a_short_token(tmp_path, capsys):
    (tmp_path / "v.obj").write_text("v 1 2 " + "Y" * 5000 + "\n")
    (tmp_path / "k.mtl").write_text("newmtl a\n" + "K" * 5000 + " 1 1 1\n")
    (tmp_path / "u.obj").write_text("usemtl " + "Z" * 5000 + "\n" + SQUARE)
    assert main(["info", str(tmp_path / "v.obj")]) == 2
    err = capsys.readouterr().err
    assert err == f"{tmp_path / 'v.obj'}:1: v: '{'Y' * 61}...' is not a number\n"
    for name in ("k.mtl", "u.obj"):
        assert main(["info", str(tmp_path / name)]) == 0
        (warning,) = [w for w in capsys.readouterr().err.splitlines() if w.startswith("warning")]
        assert len(warning) < len(str(tmp_path)) + 170 and "...'" in warning


def test_batch_info_on_a_fifo_input_does_not_block(tmp_path):
    from engine.batch import tasks

    fifo = tmp_path / "f.gltf"
    os.mkfifo(fifo)
    r = tasks.execute("info", str(fifo), None, {})
    assert r["status"] == "error"
    assert r["message"] == f"{fifo}:1: not a regular file (a FIFO); refusing to read it"


def test_extensions_required_as_a_string_is_refused_at_its_line(tmp_path):
    """A string would be skipped as "no extension", and a required Draco not refused."""
    path = _animated(tmp_path, lambda doc, b: None)
    d = json.loads(path.read_text())
    d["extensionsRequired"] = "KHR_draco_mesh_compression"  # as written, not via pygltflib
    path.write_text(json.dumps(d, indent=1))
    line = next(i for i, text in enumerate(path.read_text().splitlines(), 1)
                if '"extensionsRequired"' in text)
    with pytest.raises(ParseError, match=f":{line}: extensionsRequired must be an array"):
        load_gltf(path)
