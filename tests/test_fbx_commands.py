"""FBX in every command: info, bake, check, render, batch and view (under Xvfb),
on the generated Z-up centimetre character and a Blender export."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fbx_compare import posed
from PIL import Image

from engine.cli import main
from engine.formats.fbx import load_fbx

pytest_plugins = ("xvfb",)

DATA = Path(__file__).parent / "data" / "fbx"
CHARACTER = DATA / "zup_cm_character.fbx"
BLENDER = DATA / "huesitos.fbx"


def test_info_text_and_json(capsys):
    assert main(["info", str(CHARACTER)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{CHARACTER}: FBX\n  unit:      1 m (Y up)\n")
    assert "Walk: 10 channels, from 0 s for 1 s, LINEAR" in out
    assert "Wave: 9 channels, from 0.5 s for 1.5 s, LINEAR" in out  # starts after 0
    assert "  blend shapes: 1: Body.Smile" in out
    assert main(["info", "--json", str(CHARACTER)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["type"] == "fbx" and s["meters_per_unit"] == 1.0
    assert s["joints"] == ["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Head"]
    assert [(a["name"], a["start"], a["duration"]) for a in s["animations"]] == [
        ("Walk", 0.0, 1.0), ("Wave", 0.5, 1.5)]
    np.testing.assert_allclose(s["bounds"]["max"][1] - s["bounds"]["min"][1], 1.8, atol=1e-6)


def test_bake_is_the_asset_models_pose(tmp_path):
    out = tmp_path / "c.npz"
    assert main(["bake", str(CHARACTER), "--frames", "0:30:5", "-o", str(out)]) == 0
    d = np.load(out)
    asset = load_fbx(CHARACTER)
    mesh = asset.meshes[0]
    np.testing.assert_allclose(d["times"], np.arange(0, 30, 5) / 30.0)
    for f, t in enumerate(d["times"]):
        want = posed(asset, mesh, 0, float(t))  # the first clip, morph targets applied
        got = d["positions"][f]
        # the bake's vertices are the layout's: pair them by their rest positions
        rest = posed(asset, mesh, None, 0.0)
        k = np.argmin(((d["rest_positions"][:, None] - rest[None]) ** 2).sum(-1), axis=1)
        assert np.abs(got - want[k]).max() <= 1e-5 * 1.8, f


@pytest.mark.parametrize("path", [CHARACTER, BLENDER], ids=["character", "blender"])
def test_check_agrees(path, capsys):
    assert main(["check", str(path), "--frames", "12"]) == 0
    assert "ok: GPU and CPU agree" in capsys.readouterr().out


def test_render_draws_the_character(tmp_path):
    out = tmp_path / "c.png"
    assert main(["render", str(CHARACTER), "-o", str(out), "--frame", "15",
                 "--size", "160x120"]) == 0
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    skin = (image[..., 0] > image[..., 2] + 40)  # the material's orange, not the sky
    assert skin.sum() > 200


def test_batch_info_and_check_on_a_folder_of_fbx(tmp_path, capsys):
    lib = tmp_path / "lib"
    lib.mkdir()
    for p in (CHARACTER, BLENDER):
        (lib / p.name).write_bytes(p.read_bytes())
    assert main(["batch", "info", str(lib), "--workers", "1", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()
            if line.startswith("{")]
    assert sorted(Path(r["path"]).name for r in rows if r["status"] == "ok") == [
        "huesitos.fbx", "zup_cm_character.fbx"]
    assert {r["figures"]["type"] for r in rows} == {"fbx"}
    assert main(["batch", "check", str(lib), "--frames", "6", "--workers", "1"]) == 0


def test_view_plays_an_fbx_in_a_window(xvfb):
    done = subprocess.run([sys.executable, "-m", "engine.cli", "view", "--size", "320x240",
                           str(CHARACTER), "--frames", "3", "--report"], env=xvfb.env(),
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout[done.stdout.index("{"):])
    assert report["frames"] == 3 and report["gl_error"] == "GL_NO_ERROR"
