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
