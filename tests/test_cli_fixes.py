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


# ---------------------------------------------------------------- numeric arguments


def _refused(argv, capsys):
    """Exit status and stderr of ``gpuskin argv`` (argparse errors included)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: usage and one error line
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


@pytest.mark.gl
@pytest.mark.parametrize("args, message", [
    (["--size", "16384x16384"], "need about"),  # the framebuffer's memory estimate
    (["--samples", "64"], "GL_MAX_SAMPLES"),
    (["--unit-scale", "inf"], "--unit-scale: must be a finite number"),
    (["--unit-scale", "1e308"], "--unit-scale: must be a finite number"),
    (["--spacing", "nan"], "--spacing: must be a finite number"),
    (["--frames", "0:2", "--fps", "inf", "-o", "OUT.mp4"], "--fps: must be a finite number"),
    (["--frames", "0:2", "--fps", "nan", "-o", "OUT.mp4"], "--fps: must be a finite number"),
    (["--frames", "0:2", "--fps", "1e-300", "-o", "OUT.gif"], "a GIF frame lasts at most"),
])
def test_render_refuses_numbers_beyond_what_the_driver_and_memory_allow(
        data_dir, tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.setenv("GPUSKIN_MEMORY_LIMIT", "1G")
    out = [a.replace("OUT", str(tmp_path / "x")) for a in args]
    if "-o" not in out:
        out += ["-o", str(tmp_path / "x.png")]
    code, err = _refused(["render", str(data_dir / "bvh" / "cmu_01_01.bvh"), *out], capsys)
    assert code == 2 and message in err and err.count("\n") == 1, err


@pytest.mark.parametrize("argv, message", [
    (["render", "BVH", "-o", "x.png", "--samples", "3"], "--samples: expected one of 0, 1, 2"),
    (["check", "BVH", "--workgroup-size", "0"], "expected 1..1024 threads"),
    (["check", "BVH", "--workgroup-size", "-3"], "expected 1..1024 threads"),
    (["check", "BVH", "--workgroup-size", "100000"], "expected 1..1024 threads"),
    (["bench", "--scale", "inf"], "triangle counts must be"),
    (["bench", "--scale", "1e12"], "triangle counts must be"),
])
def test_arguments_out_of_range_are_usage_errors(data_dir, capsys, argv, message):
    argv = [str(data_dir / "bvh" / "cmu_01_01.bvh") if a == "BVH" else a for a in argv]
    code, err = _refused(argv, capsys)
    assert code == 2 and message in err


def test_a_bake_too_big_for_memory_is_refused_with_the_estimate(data_dir, tmp_path, capsys,
                                                                 monkeypatch):
    monkeypatch.setenv("GPUSKIN_MEMORY_LIMIT", "2G")
    code, err = _refused(["bake", str(data_dir / "bvh" / "cmu_01_01.bvh"), "--frames",
                          "0:100000000", "-o", str(tmp_path / "b.npz")], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "--frames: 100000000 frames of" in err and "more than the memory limit of 2 GiB" in err
    assert not (tmp_path / "b.npz").exists()


def test_a_crowd_too_big_for_memory_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GPUSKIN_MEMORY_LIMIT", "1G")
    code, err = _refused(["demo", "--crowd", "10000", "--export", str(tmp_path / "c")], capsys)
    assert code == 2 and err.count("\n") == 1 and "--crowd: 10000 characters" in err
    assert not (tmp_path / "c").exists()


def test_a_scene_of_100k_instances_is_refused_before_it_is_read(tmp_path, data_dir, capsys):
    import time

    bvh = (data_dir / "bvh" / "cmu_01_01.bvh").as_posix()
    body = "".join(f'[[instance]]\nmotion = "w"\nposition = [{i}, 0, 0]\n'
                   for i in range(100_000))
    scene = tmp_path / "big.toml"
    scene.write_text(f'[motions]\nw = "{bvh}"\n' + body)
    start = time.perf_counter()
    code, err = _refused(["check", str(scene)], capsys)
    assert code == 2 and "100000 instances, more than gpuskin builds" in err
    assert time.perf_counter() - start < 20  # not read (reading alone takes far longer)


def test_the_memory_limit_is_read_from_the_environment(monkeypatch):
    from engine.formats.errors import GpuskinError
    from engine.pipeline import limits

    monkeypatch.setenv("GPUSKIN_MEMORY_LIMIT", "1.5G")
    assert limits.memory_limit() == 3 << 29
    monkeypatch.setenv("GPUSKIN_MEMORY_LIMIT", "lots")
    with pytest.raises(GpuskinError, match="GPUSKIN_MEMORY_LIMIT"):
        limits.memory_limit()
    monkeypatch.delenv("GPUSKIN_MEMORY_LIMIT")
    assert limits.memory_limit() > 0


# -------------------------------------------------------------------- video rates


@pytest.mark.parametrize("frame_time, rate", [
    (0.008333, "120"), (0.0083333, "120"), (1 / 30, "30"), (0.033333, "30"),
    (0.0416667, "24"), (0.041708, "24000/1001"), (0.0333667, "30000/1001"),
    (0.01, "100"), (1 / 7, "7"),
])
def test_a_video_gets_the_rate_the_frame_time_was_written_for(frame_time, rate):
    from engine.pipeline.render import video_rate

    assert str(video_rate(None, frame_time)) == rate
    assert str(video_rate(29.97, frame_time)) == "2997/100"  # --fps as written


@pytest.mark.gl
def test_a_120_fps_bvh_is_written_at_exactly_120(tmp_path, data_dir, monkeypatch):
    from fractions import Fraction

    from engine import outputs

    text = (data_dir / "bvh" / "cmu_01_01.bvh").read_text()
    text = re.sub(r"Frame Time:\s*\S+", "Frame Time: 0.008333", text)
    bvh = tmp_path / "fast.bvh"
    bvh.write_text(text)
    rates = []

    def fake_mp4(tmp, out, fps, images):
        rates.append(fps)
        for _ in images:
            pass
        tmp.write_bytes(b"mp4")

    monkeypatch.setattr(outputs, "write_mp4", fake_mp4)
    assert main(["render", str(bvh), "--frames", "0:3", "--size", "32x24", "--samples", "0",
                 "-o", str(tmp_path / "x.mp4")]) == 0
    assert rates == [Fraction(120)]


# -------------------------------------------------------------------------- demo


def test_demo_export_keeps_the_sky_and_counts_its_files(tmp_path, capsys):
    from engine.demo import SKY
    from engine.scenefile import load_scene

    assert main(["demo", "--export", str(tmp_path / "d")]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    listed = line.split("(", 1)[1].rstrip(")").split(", ")
    count = int(re.search(r"and (\d+) files beside it", line).group(1))
    assert count == len(listed) and "scene.toml" not in listed
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == sorted([*listed, "scene.toml"])
    scene = load_scene(tmp_path / "d" / "scene.toml")
    assert scene.background_hint == pytest.approx(SKY)


def test_bench_says_which_case_it_is_on(capsys):
    assert main(["bench", "--quick", "--cases", "pose", "--repeat", "2", "--budget",
                 "0.05"]) == 0
    err = capsys.readouterr().err
    assert "bench: case 1/1 pose" in err and "bench: 1 cases in" in err
