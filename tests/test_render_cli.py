"""``gpuskin render`` through engine.cli.main: PNG, GIF and MP4, headless."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from test_check_cli import cmu_files  # noqa: F401 - the fixture

from engine.cli import main

pytestmark = pytest.mark.gl


def test_render_png_frame(cmu_files, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "still.png"
    assert main(["render", *cmu_files, "--frame", "60", "--size", "160x90", "-o", str(out),
                 "--axes"]) == 0
    image = np.asarray(Image.open(out))
    assert image.shape == (90, 160, 3)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20  # not blank
    assert "wrote" in capsys.readouterr().err


def test_render_frames_differ_as_the_motion_plays(cmu_files, tmp_path):  # noqa: F811
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["render", *cmu_files, "--frame", "0", "--size", "96x64", "-o", str(a)]) == 0
    assert main(["render", *cmu_files, "--frame", "400", "--size", "96x64", "-o", str(b)]) == 0
    assert np.abs(np.asarray(Image.open(a), int) - np.asarray(Image.open(b), int)).mean() > 0.5


def test_render_gif_with_progress(cmu_files, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "clip.gif"
    assert main(["render", *cmu_files, "--frames", "0:6", "--size", "64x48", "--fps", "10",
                 "-o", str(out)]) == 0
    with Image.open(out) as gif:
        assert gif.n_frames == 6
        assert gif.size == (64, 48)
    assert "6/6" in capsys.readouterr().err


def test_render_mp4(cmu_files, tmp_path):  # noqa: F811
    import imageio_ffmpeg

    out = tmp_path / "clip.mp4"
    assert main(["render", *cmu_files, "--frames", "10:14", "--size", "65x49", "-o",
                 str(out)]) == 0
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    meta = next(imageio_ffmpeg.read_frames(str(out)))
    assert frames == 4 and tuple(meta["size"]) == (64, 48)  # cropped to even for yuv420p


def test_render_wrong_suffix_is_exit_2(cmu_files, tmp_path, capsys):  # noqa: F811
    assert main(["render", *cmu_files, "--frames", "0:3", "-o", str(tmp_path / "x.png")]) == 2
    assert ".mp4 or .gif" in capsys.readouterr().err


def test_a_scene_files_camera_and_light_are_where_rendering_starts(ctx, tmp_path):
    from engine.gpu.render import SceneRenderer
    from engine.scenefile import parse_scene

    (tmp_path / "box.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    text = ('[camera]\neye = [4.0, 3.0, 9.0]\ntarget = [0.5, 0.5, 0.0]\nfov = 30.0\n'
            '[light]\nposition = [-2.0, 8.0, 1.0]\n'
            '[models]\nbox = "box.obj"\n[[static]]\nmodel = "box"\n')
    scene = parse_scene(text, source="s.toml", base_dir=tmp_path)
    renderer = SceneRenderer(ctx, scene, (32, 32))
    try:
        assert renderer.apply_scene_view(scene)
        np.testing.assert_allclose(renderer.camera.eye, [4, 3, 9])
        np.testing.assert_allclose(renderer.camera.target, [0.5, 0.5, 0])
        assert renderer.camera.fov_y == 30.0
        np.testing.assert_allclose(renderer.light_position, [-2, 8, 1])
        assert renderer.camera.near < renderer.camera.distance < renderer.camera.far
        # With no [camera] the renderer is left for the caller to frame.
        plain = parse_scene('[models]\nbox = "box.obj"\n[[static]]\nmodel = "box"\n',
                            source="p.toml", base_dir=tmp_path)
        assert not renderer.apply_scene_view(plain)
    finally:
        renderer.release()


@pytest.mark.gl
def test_render_honours_each_instances_phase(ctx, data_dir):
    """Frame N is what the viewer shows N frame times after loading: a phase-shifted
    instance starts where its phase puts it, not rewound to its first frame."""
    from gpu_scenes import joint_boxes_model

    from engine.formats import load_bvh
    from engine.gpu.render import SceneRenderer
    from engine.pipeline import render
    from engine.scene import Scene

    motion = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    scene = Scene()
    model = joint_boxes_model(motion, 2.0)
    plain = scene.add_character(model, motion)
    shifted = scene.add_character(model, motion, phase=0.5, speed=2.0)
    start = shifted.player.time
    assert start > 0
    renderer = SceneRenderer(ctx, scene, (32, 32), samples=0)
    try:
        clock = render.Clock(scene)
        scene.advance(1.0)  # wherever the scene was, frame N starts from the load state
        render.go_to(clock, renderer, 30, "absolute")
        ft = motion.frame_time
        assert plain.player.time == pytest.approx(30 * ft)
        assert shifted.player.time == pytest.approx(start + 2 * 30 * ft)
        pos = renderer.read_positions(0)
        assert np.abs(pos[0] - pos[1]).max() > 1.0  # two different poses
    finally:
        renderer.release()
