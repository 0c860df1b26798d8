"""``gpuskin check`` through engine.cli.main."""

from __future__ import annotations

import json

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
    assert len(err) == 1 and "notes.txt" in err[0] and "not a .toml, .obj or .bvh" in err[0]
    assert main(["check", str(tmp_path / "absent.obj")]) == 2
