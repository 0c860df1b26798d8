"""``gpuskin info``: summaries of BVH, OBJ and MTL files, text and JSON, and the
one-line errors with exit status 2."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from engine.cli import main

SKELETON = """\
HIERARCHY
ROOT Hips
{
  OFFSET 0 1 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Left Arm
  {
    OFFSET 0 2 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 0.5 0
    }
  }
  JOINT mixamorig:Leg
  {
    OFFSET 1 -2 0
    CHANNELS 0
    End Site
    {
      OFFSET 0 -1 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.25
1 2 3 4 5 6 7 8 9
1 2 3 4 5 6 7 8 9
1 2 3 4 5 6 7 8 9
"""


def run_info(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(["info", *argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_bvh_json_summary(tmp_path: Path, capsys):
    path = tmp_path / "walk.bvh"
    path.write_text(SKELETON)
    status, out, err = run_info(capsys, str(path), "--json")
    assert (status, err) == (0, "")
    s = json.loads(out)
    assert s["type"] == "bvh" and s["path"] == str(path)
    assert s["num_joints"] == 3 and s["roots"] == ["Hips"]
    assert [j["name"] for j in s["joints"]] == ["Hips", "Left Arm", "mixamorig:Leg"]
    assert [j["parent"] for j in s["joints"]] == [None, "Hips", "Hips"]
    assert s["joints"][0]["order"] == "pos XYZ rot ZYX"
    assert s["joints"][1]["channels"] == ["Xrotation", "Yrotation", "Zrotation"]
    assert s["joints"][1]["order"] == "rot XYZ"
    assert s["joints"][2]["order"] == "none"
    assert s["num_end_sites"] == 2
    assert s["end_sites"] == [{"parent": "Left Arm", "offset": [0, 0.5, 0]},
                              {"parent": "mixamorig:Leg", "offset": [0, -1, 0]}]
    assert s["frames"] == 3 and s["frame_time"] == 0.25 and s["fps"] == 4.0
    assert s["duration"] == 0.5 and s["num_channels"] == 9
    # Rest pose: Left Arm's End Site at y = 1 + 2 + 0.5, the leg's at 1 - 2 - 1.
    assert s["rest_height"] == pytest.approx(3.5 - (-2.0))


def test_bvh_text_summary_and_extension_in_any_case(tmp_path: Path, capsys):
    path = tmp_path / "WALK.BVH"
    path.write_text(SKELETON)
    status, out, err = run_info(capsys, str(path))
    assert (status, err) == (0, "")
    lines = out.splitlines()
    assert lines[0] == f"{path}: BVH motion"
    assert "joints:      3 (1 root: Hips), End Sites: 2" in out
    assert "frames:      3 at 0.25 s (4 fps), duration 0.500 s" in out
    assert "rest height: 5.5" in out
    assert any(ln.split() == ["Left", "Arm", "rot", "XYZ"] for ln in lines)
    assert any(ln.startswith("    mixamorig:Leg") and ln.endswith("none") for ln in lines)


def test_real_bvh_files(data_dir: Path, capsys):
    status, out, _ = run_info(capsys, str(data_dir / "bvh" / "cmu_01_01.bvh"), "--json")
    s = json.loads(out)
    assert status == 0
    assert (s["num_joints"], s["num_end_sites"], s["frames"]) == (31, 7, 2752)
    assert s["frame_time"] == 0.0083333
    assert s["duration"] == pytest.approx(2751 * 0.0083333)
    assert s["joints"][0]["order"] == "pos XYZ rot ZYX"
    assert all(j["order"] == "rot ZYX" for j in s["joints"][1:])
    status, out, _ = run_info(capsys, str(data_dir / "bvh" / "mixamo_freebvh.bvh"))
    assert status == 0 and "joints:      55 (1 root: mixamorig:Hips)" in out


OBJ = """\
mtllib quad.mtl
v 0 0 0
v 2 0 0
v 2 1 0
v 0 1 -3
g board
usemtl red
f 1 2 3 4
"""
MTL = """\
newmtl red
Ka 0.1 0.1 0.1
Kd 0.8 0.1 0.1
Ks 0.5 0.5 0.5
Ns 32
d 0.5
illum 2
map_Kd -s 2 2 1 red tex.png
"""


def test_obj_json_summary(tmp_path: Path, capsys):
    (tmp_path / "quad.obj").write_text(OBJ)
    (tmp_path / "quad.mtl").write_text(MTL)
    status, out, _ = run_info(capsys, str(tmp_path / "quad.obj"), "--json")
    assert status == 0
    s = json.loads(out)
    assert s["type"] == "obj"
    assert s["vertices"] == 4 and s["triangles"] == 2
    assert s["groups"] == {"board": 2}
    assert s["materials"] == ["red"]
    assert s["parts"] == [{"material": "red", "first": 0, "count": 2}]
    assert s["bounds"] == {"min": [0, 0, -3], "max": [2, 1, 0]}


def test_mtl_json_summary(tmp_path: Path, capsys):
    (tmp_path / "quad.mtl").write_text(MTL)
    status, out, _ = run_info(capsys, str(tmp_path / "quad.mtl"), "--json")
    assert status == 0
    (m,) = json.loads(out)["materials"]
    assert m["name"] == "red"
    assert m["kd"] == pytest.approx([0.8, 0.1, 0.1]) and m["ks"] == [0.5, 0.5, 0.5]
    assert (m["ns"], m["d"], m["illum"]) == (32, 0.5, 2)
    assert m["map_kd"] == "red tex.png"
    assert m["texture"] == str(tmp_path / "red tex.png")


def test_real_obj_and_mtl_text(data_dir: Path, capsys):
    status, out, _ = run_info(capsys, str(data_dir / "obj" / "spider" / "spider.obj"))
    assert status == 0
    assert "triangles: 1368" in out and "groups:    19" in out
    status, out, _ = run_info(capsys, str(data_dir / "obj" / "cornell_box" / "cornell_box.mtl"))
    assert status == 0 and "5 materials" in out.splitlines()[0]


def test_bad_file_is_one_line_exit_2(tmp_path: Path, capsys):
    path = tmp_path / "walk.bvh"
    path.write_text(SKELETON.replace("CHANNELS 0", "OFFSET 0 0 0"))
    status, out, err = run_info(capsys, str(path))
    assert (status, out) == (2, "")
    assert err == f"{path}:18: expected CHANNELS, got 'OFFSET'\n"


def test_missing_file_is_one_line_exit_2(tmp_path: Path, capsys):
    path = tmp_path / "nope.bvh"
    status, out, err = run_info(capsys, str(path), "--json")
    assert (status, out) == (2, "")
    assert err == f"gpuskin: {path}: no such file\n"


def test_unknown_extension_is_one_line_exit_2(tmp_path: Path, capsys):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    status, out, err = run_info(capsys, str(path))
    assert (status, out) == (2, "")
    assert err.count("\n") == 1 and "unknown file type '.txt'" in err


def test_console_script(data_dir: Path):
    exe = shutil.which("gpuskin", path=str(Path(sys.executable).parent)) or shutil.which("gpuskin")
    assert exe, "the gpuskin console script is not installed"
    ok = subprocess.run([exe, "info", str(data_dir / "bvh" / "cmu_01_01.bvh"), "--json"],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["frames"] == 2752
    bad = data_dir / "bad" / "offset_two_numbers.bvh"
    fail = subprocess.run([exe, "info", str(bad)], capture_output=True, text=True, timeout=60)
    assert (fail.returncode, fail.stdout) == (2, "")
    assert fail.stderr == f"{bad}:22: OFFSET has 2 numbers, expected 3\n"


def test_warnings_are_one_line_each_and_the_summary_still_prints(tmp_path: Path, capsys):
    path = tmp_path / "walk.bvh"
    path.write_text(SKELETON.replace("Frames: 3", "Frames: 5"))
    status, out, err = run_info(capsys, str(path), "--json")
    assert status == 0 and json.loads(out)["frames"] == 3
    assert err == (f"warning: {path}:26: Frames: says 5 but the file has 3 data rows; "
                   "using 3\n")


def test_bvh_depth_line_counts_levels(tmp_path: Path, capsys):
    one = tmp_path / "one.bvh"
    one.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n"
                   " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\n"
                   "Frame Time: 0.1\n0\n")
    status, out, _ = run_info(capsys, str(one))
    assert status == 0 and "  depth:       1 level\n" in out
    three = tmp_path / "three.bvh"
    three.write_text(SKELETON)
    status, out, _ = run_info(capsys, str(three))
    assert status == 0 and "  depth:       2 levels\n" in out
