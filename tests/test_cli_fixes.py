"""Rough edges of the commands a new user met first (issue #22's command-level items)."""

from __future__ import annotations

import json
import re

import pytest

from engine.cli import main


@pytest.mark.gl
def test_check_json_extent_is_the_extent_the_text_prints(data_dir, capsys):
    bvh = str(data_dir / "bvh" / "cmu_01_01.bvh")
    assert main(["check", bvh, "--frames", "3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["extent"] > 0 and data["extent"] == min(data["extents"])
    assert main(["check", bvh, "--frames", "3"]) == 0
    text = capsys.readouterr().out
    shown = re.search(r"extent per animated instance ([0-9.e+-]+)", text)
    assert shown and float(shown.group(1)) == pytest.approx(data["extent"], rel=1e-3)


@pytest.fixture
def empties(tmp_path, data_dir):
    """An empty OBJ (a valid model), a glTF with no mesh, a scene whose model is empty."""
    (tmp_path / "empty.obj").write_text("")
    (tmp_path / "minimal.gltf").write_text('{"asset": {"version": "2.0"}}')
    bvh = data_dir / "bvh" / "cmu_01_01.bvh"
    (tmp_path / "scene.toml").write_text(
        f'[models]\ne = "empty.obj"\n[motions]\nw = "{bvh.as_posix()}"\n'
        '[[instance]]\nmodel = "e"\nmotion = "w"\n')
    return tmp_path, str(bvh)


@pytest.mark.gl
@pytest.mark.parametrize("files", [["empty.obj"], ["minimal.gltf"], ["scene.toml"],
                                   ["empty.obj", "BVH"]])
def test_an_empty_model_renders_an_empty_picture(empties, files, capsys):
    import numpy as np
    from PIL import Image

    folder, bvh = empties
    args = [bvh if f == "BVH" else str(folder / f) for f in files]
    out = folder / "e.png"
    assert main(["render", *args, "-o", str(out), "--size", "40x30"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and "wrote" in err
    pixels = np.asarray(Image.open(out)).reshape(-1, 3)
    assert (pixels == pixels[0]).all()  # the background, nothing drawn


@pytest.mark.gl
@pytest.mark.parametrize("files, skin", [(["empty.obj", "BVH"], None),
                                         (["empty.obj", "BVH"], "smooth"),
                                         (["minimal.gltf"], None), (["scene.toml"], None),
                                         (["empty.obj"], None)])
def test_an_empty_model_checks_trivially(empties, files, skin, capsys):
    folder, bvh = empties
    args = [bvh if f == "BVH" else str(folder / f) for f in files]
    args += ["--skin", skin] if skin else []
    assert main(["check", *args, "--frames", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] is True and data["vertices"] == 0
