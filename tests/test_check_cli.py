"""``gpuskin check`` through engine.cli.main."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gpu_scenes import joint_boxes_model, placements

from engine.cli import main
from engine.formats import load_bvh
from engine.scene import Scene

pytestmark = pytest.mark.gl


@pytest.fixture
def cmu_files(monkeypatch, data_dir):
    """Route SCENE_OR_FILES to CMU 01_01 on joint boxes (the OBJ loader is not needed)."""
    motion = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    model = joint_boxes_model(motion, 2.0)

    def scene_from_args(args):
        scene = Scene()
        for pl in placements(2, 40.0):
            scene.add_character(model, motion, pl)
        return scene

    monkeypatch.setattr("engine.commands._scene_args.scene_from_args", scene_from_args)
    return ["scene.toml"]


def test_check_json_reports_both_forms_and_passes(cmu_files, capsys):
    assert main(["check", *cmu_files, "--frames", "30", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True
    assert [r["form"] for r in report["results"]] == ["absolute", "incremental"]
    assert all(r["frames"] == 30 for r in report["results"])
    assert report["results"][0]["position_error"] <= 1e-5
    assert report["results"][1]["drift"] is not None
    assert "llvmpipe" in report["device"]["renderer"] or report["device"]["renderer"]


def test_check_text_output(cmu_files, capsys):
    assert main(["check", *cmu_files, "--frames", "5", "--form", "absolute"]) == 0
    out = capsys.readouterr()
    assert "absolute" in out.out and "of extent" in out.out and "ok:" in out.out
    assert "check [" in out.err  # the progress bar


def test_check_exits_1_when_gpu_and_cpu_disagree(cmu_files, monkeypatch, capsys):
    from engine.gpu import skin

    original = skin.SkinPass.upload_palettes

    def corrupt(self, palettes=None):
        self.palette_staging[5, 1, 3] += 1.0
        original(self, palettes)

    monkeypatch.setattr(skin.SkinPass, "upload_palettes", corrupt)
    assert main(["check", *cmu_files, "--frames", "3", "--form", "absolute"]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_check_bad_input_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.txt" in err[0] and "not a scene file (.toml)" in err[0]
    assert main(["check", str(tmp_path / "absent.obj")]) == 2


# -- honesty: agreement apart from drift, real clips, injected faults -----------------------

@pytest.mark.parametrize("clip", ["cmu_01_01.bvh", "mixamo_freebvh.bvh"])
def test_check_passes_10000_frames_on_real_clips(data_dir, clip, monkeypatch, capsys):
    """Each path's own float32 rounding grows over 10,000 incremental frames; that is
    drift (judged against its bound), not disagreement. (Joint boxes: a light mesh on
    the real skeleton and motion; the rounding is the motion's, the cost the mesh's.)"""
    motion = load_bvh(data_dir / "bvh" / clip)
    model = joint_boxes_model(motion, 2.0)

    def scene_from_args(args):
        scene = Scene()
        for pl in placements(2, 40.0):
            scene.add_character(model, motion, pl, unit_scale="auto")
        return scene

    monkeypatch.setattr("engine.commands._scene_args.scene_from_args", scene_from_args)
    assert main(["check", "scene.toml", "--frames", "10000", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    absolute, incremental = report["results"]
    assert absolute["frames"] == incremental["frames"] == 10000
    for r in (absolute, incremental):
        # 1e-6 of the extent, or two float32 ulps of a far instance's coordinates
        assert r["agrees"] and r["position_error"] <= r["position_tolerance"] <= 1e-5
    assert 0 < incremental["drift"] <= incremental["drift_bound"]
    assert incremental["drift_per_1000"] is not None
    # the extent is each animated instance's, not the scene's
    assert len(report["extents"]) == 2 and min(report["extents"]) > 0


def test_check_obj_and_bvh_pair_passes(data_dir, capsys):
    spider = data_dir / "obj" / "spider" / "spider.obj"
    assert main(["check", str(spider), str(data_dir / "bvh" / "mixamo_freebvh.bvh"),
                 "--frames", "2000", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True


def test_a_wrong_increment_both_paths_share_is_caught_by_the_drift_bound(cmu_files,
                                                                         monkeypatch, capsys):
    """Agreement cannot see an error both paths make; the drift bound does."""
    from engine.skinning import incremental

    original = incremental.increments

    def scaled(*args, **kwargs):
        out = original(*args, **kwargs)
        out[..., :3, :3] *= np.float32(1 + 1e-5)  # not rigid any more
        return out

    monkeypatch.setattr(incremental, "increments", scaled)
    assert main(["check", *cmu_files, "--frames", "200", "--form", "incremental",
                 "--json"]) == 1
    result = json.loads(capsys.readouterr().out)["results"][0]
    assert result["agrees"] is True and result["drift_ok"] is False
    assert result["drift"] > result["drift_bound"]


@pytest.mark.parametrize("bug", [
    ("vec4 tip = vec4(v + n, 1.0);", "vec4 tip = vec4(v + 1.001 * n, 1.0);"),  # normals
    ("vec3 p = vec3(dot(m[0], vec4(v, 1.0)),", "vec3 p = vec3(dot(m[0], vec4(v, 1.0001)),"),
])
def test_check_fails_on_an_injected_shader_bug(cmu_files, monkeypatch, tmp_path, bug, capsys):
    import shutil

    from engine.gpu import shaders

    root = tmp_path / "shaders"
    shutil.copytree(shaders.shader_root(), root)
    comp = root / "compute" / "skin.comp"
    text = comp.read_text()
    assert text.count(bug[0]) == 1
    comp.write_text(text.replace(bug[0], bug[1]))
    monkeypatch.setattr(shaders, "shader_root", lambda: root)
    assert main(["check", *cmu_files, "--frames", "20", "--form", "incremental"]) == 1
    out = capsys.readouterr().out
    assert "DISAGREE" in out and "FAIL: GPU and CPU disagree" in out


def test_nan_in_the_motion_is_a_failure_with_frame_and_vertex(monkeypatch, data_dir, capsys):
    import dataclasses

    motion = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    frames = np.array(motion.frames)
    frames[7, 4] = np.nan
    motion = dataclasses.replace(motion, frames=frames)
    model = joint_boxes_model(motion, 2.0)

    def scene_from_args(args):
        scene = Scene()
        scene.add_character(model, motion)
        return scene

    monkeypatch.setattr("engine.commands._scene_args.scene_from_args", scene_from_args)
    assert main(["check", "scene.toml", "--frames", "20", "--json"]) == 1
    results = json.loads(capsys.readouterr().out)["results"]
    for r in results:
        assert r["ok"] is False
        assert r["nonfinite"].startswith("frame 7, instance 0, vertex ")
        assert "GPU position is nan" in r["nonfinite"]


def test_two_skeletons_on_one_model_is_one_line_exit_2(data_dir, tmp_path, capsys):
    spider = str(data_dir / "obj" / "spider" / "spider.obj")
    cmu, mixamo = (str(data_dir / "bvh" / f) for f in ("cmu_01_01.bvh", "mixamo_freebvh.bvh"))
    for command in (["check", spider, cmu, mixamo],
                    ["render", spider, cmu, mixamo, "-o", str(tmp_path / "x.png")]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "different skeleton" in err[0] and "mixamo" in err[0]
