"""Small rough edges: one warning per missing texture, a real GLSL version, the
``gpuskin:`` prefix on a missing file, ``view`` naming a missing file first."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from engine.cli import main


@pytest.mark.gl
def test_a_missing_texture_is_warned_about_once(tmp_path):
    (tmp_path / "t.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\n"
                                    "vt 0 1\nusemtl a\nf 1/1 2/2 3/3\n")
    (tmp_path / "m.mtl").write_text("newmtl a\nKd 1 1 1\nmap_Kd missing.png\n")
    done = subprocess.run([sys.executable, "-m", "engine.cli", "render", "t.obj", "--size",
                           "32x32", "-o", "out.png"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "missing.png" in warnings[0]


@pytest.mark.gl
def test_check_json_reports_the_real_glsl_version(data_dir, capsys):
    assert main(["check", str(data_dir / "bvh" / "mixamo_freebvh.bvh"), "--frames", "2",
                 "--json"]) == 0
    device = json.loads(capsys.readouterr().out)["device"]
    major, minor = device["glsl"].split()[0].split(".")
    assert int(major) >= 4 and minor.isdigit()


def test_info_on_a_missing_file_has_the_prefix(tmp_path, capsys):
    assert main(["info", str(tmp_path / "nosuch.obj")]) == 2
    assert capsys.readouterr().err == f"gpuskin: {tmp_path / 'nosuch.obj'}: no such file\n"


def test_view_names_a_missing_file_before_the_display(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run([sys.executable, "-m", "engine.cli", "view", "nosuch.bvh"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and "nosuch.bvh: no such file" in err[0]
