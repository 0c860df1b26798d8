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


# -------------------------------------------------------------------------- clips


@pytest.fixture
def two_clips(tmp_path, data_dir):
    """SimpleSkin with a second animation, "stepped": the same keys, STEP interpolation."""
    data = json.loads((data_dir / "gltf" / "SimpleSkin.gltf").read_text())
    first = data["animations"][0]
    first["name"] = "smooth"
    second = json.loads(json.dumps(first))
    second["name"] = "stepped"
    second["samplers"][0]["interpolation"] = "STEP"
    data["animations"].append(second)
    path = tmp_path / "two.gltf"
    path.write_text(json.dumps(data))
    return path


def test_info_lists_each_clip_with_its_start_duration_and_channels(two_clips, data_dir,
                                                                   capsys):
    assert main(["info", str(two_clips), "--json"]) == 0
    clips = json.loads(capsys.readouterr().out)["animations"]
    assert [(c["name"], c["channels"]) for c in clips] == [("smooth", 1), ("stepped", 1)]
    assert all(c["start"] == 0.0 and c["duration"] > 0 for c in clips)
    assert main(["info", str(two_clips)]) == 0
    text = capsys.readouterr().out
    assert "0: smooth: 1 channels, from 0 s for" in text and "1: stepped:" in text
    assert main(["info", str(data_dir / "bvh" / "cmu_01_01.bvh"), "--json"]) == 0
    (clip,) = json.loads(capsys.readouterr().out)["animations"]
    assert clip["name"] == "cmu_01_01" and clip["channels"] == 96 and clip["duration"] > 20


def test_bake_clip_by_name_or_index_and_all(two_clips, tmp_path, capsys):
    import numpy as np

    def baked(*extra, name="b.npz"):
        out = tmp_path / name
        assert main(["bake", str(two_clips), "--frames", "0:12", "--fps", "7", "-o", str(out),
                     *extra]) == 0
        return out

    with np.load(baked()) as default, np.load(baked("--clip", "smooth", name="s.npz")) as s:
        np.testing.assert_array_equal(default["positions"], s["positions"])
    with np.load(baked("--clip", "1", name="i.npz")) as i, \
            np.load(baked("--clip", "stepped", name="n.npz")) as n, \
            np.load(tmp_path / "s.npz") as s:
        np.testing.assert_array_equal(i["positions"], n["positions"])
        assert np.abs(n["positions"] - s["positions"]).max() > 1e-3  # another clip
    capsys.readouterr()
    baked("--clip", "all", name="all.npz")
    err = capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.glob("all.*.npz")) == ["all.smooth.npz",
                                                                  "all.stepped.npz"]
    assert "clip 'stepped'" in err
    with np.load(tmp_path / "all.stepped.npz") as a, np.load(tmp_path / "n.npz") as n:
        np.testing.assert_array_equal(a["positions"], n["positions"])


@pytest.mark.parametrize("argv, message", [
    (["bake", "GLTF", "--frames", "0:2", "--clip", "walk", "-o", "x.npz"],
     "--clip: no clip 'walk' in"),
    (["bake", "GLTF", "--frames", "0:2", "--clip", "7", "-o", "x.npz"], "(clips: 'smooth', "),
    (["render", "GLTF", "--clip", "all", "-o", "x.png"], "--clip all: only bake"),
    (["check", "BVH", "--clip", "run"], "no clip 'run' in the BVH files"),
    (["batch", "bake", "BVH", "--frames", "0:2", "--clip", "all", "--out", "o"],
     "a batch takes one clip"),
])
def test_a_clip_that_is_not_there_is_one_line(two_clips, data_dir, tmp_path, capsys,
                                              monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    swap = {"GLTF": str(two_clips), "BVH": str(data_dir / "bvh" / "cmu_01_01.bvh")}
    code, err = _refused([swap.get(a, a) for a in argv], capsys)
    assert code == 2 and message in err and err.count("\n") == 1, err


@pytest.mark.gl
def test_a_clip_of_a_scene_file_plays_that_motion(tmp_path, capsys):
    from engine.demo import motions
    from engine.pipeline.files import scene_from_files

    for name in ("walk", "wave"):
        (tmp_path / f"{name}.bvh").write_text(motions.motion_text(name))
    scene = tmp_path / "s.toml"
    scene.write_text('[motions]\nwalk = "walk.bvh"\nwave = "wave.bvh"\n'
                     '[[instance]]\nmotions = ["walk", "wave"]\n')
    assert len(scene_from_files([scene]).characters[0].motions) == 2
    for key in ("wave", "1"):
        (ch,) = scene_from_files([scene], clip=key).characters
        assert [m.source for m in ch.motions] == [str(tmp_path / "wave.bvh")], key
    assert main(["render", str(scene), "--clip", "wave", "--size", "32x24", "--samples", "0",
                 "-o", str(tmp_path / "w.png")]) == 0


def test_a_batch_task_plays_the_clip_it_is_given(two_clips, tmp_path):
    import numpy as np

    from engine.batch import tasks

    for clip in ("smooth", "stepped"):
        r = tasks.execute("bake", str(two_clips), str(tmp_path / f"{clip}.npz"),
                          {"frames": (0, 12, 1), "fps": 7.0, "clip": clip})
        assert r["status"] == "ok", r
    assert main(["bake", str(two_clips), "--frames", "0:12", "--fps", "7", "--clip",
                 "stepped", "-o", str(tmp_path / "alone.npz")]) == 0
    with np.load(tmp_path / "stepped.npz") as b, np.load(tmp_path / "alone.npz") as a:
        np.testing.assert_array_equal(a["positions"], b["positions"])


def test_docs_cli_names_every_command_and_option():
    import argparse
    from pathlib import Path

    from engine.cli import build_parser

    doc = (Path(__file__).resolve().parent.parent / "docs" / "cli.md").read_text()
    missing = []

    def walk(parser, where):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sub in a.choices.items():
                    if f"`gpuskin {where}{name}`" not in doc:
                        missing.append(f"{where}{name}")
                    walk(sub, f"{where}{name} ")
            elif not isinstance(a, argparse._HelpAction):
                missing.extend(f"{where}{o}" for o in a.option_strings if f"`{o}`" not in doc)

    walk(build_parser(), "")
    assert not missing, missing


@pytest.mark.gl
def test_an_fbx_plays_in_every_command_through_the_registry(data_dir, tmp_path, capsys):
    import numpy as np

    from engine.pipeline.files import extensions

    fbx = str(data_dir / "fbx" / "animation_with_skeleton.fbx")
    assert ".fbx" in extensions("asset")  # a registry line is all a format needs here
    assert main(["info", fbx, "--json"]) == 0
    (clip,) = json.loads(capsys.readouterr().out)["animations"]
    assert main(["check", fbx, "--frames", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    assert main(["render", fbx, "--size", "32x24", "--samples", "0", "-o",
                 str(tmp_path / "f.png")]) == 0
    assert main(["bake", fbx, "--frames", "0:3", "--clip", clip["name"], "-o",
                 str(tmp_path / "f.npz")]) == 0
    with np.load(tmp_path / "f.npz") as baked:
        assert baked["positions"].shape[0] == 3 and np.isfinite(baked["positions"]).all()


@pytest.mark.gl
def test_demo_headless_checks_its_framebuffer_first(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GPUSKIN_MEMORY_LIMIT", "1G")
    code, err = _refused(["demo", "--headless", "--size", "16384x16384", "--frames", "1",
                          "--output", str(tmp_path)], capsys)
    assert code == 2 and "--size: 16384x16384 pixels with 4 samples need about" in err
    assert "(GPUSKIN_MEMORY_LIMIT)" in err and err.strip().count("\n") <= 1
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("argv, message", [
    (["view", "BVH", "--seconds", "nan"], "--seconds: must be a finite number > 0"),
    (["view", "BVH", "--frames", "0"], "--frames: must be >= 1"),
    (["view", "BVH", "--fps-limit", "-3"], "--fps-limit: must be >= 0"),
    (["batch", "info", "BVH", "--workers", "100000"], "--workers: 100000 worker processes"),
])
def test_view_and_batch_numbers_are_checked_before_anything_starts(data_dir, capsys,
                                                                    monkeypatch, argv,
                                                                    message):
    monkeypatch.setenv("GPUSKIN_MEMORY_LIMIT", "8G")
    code, err = _refused([str(data_dir / "bvh" / "cmu_01_01.bvh") if a == "BVH" else a
                          for a in argv], capsys)
    assert code == 2 and message in err and err.count("\n") == 1, err
