"""Outputs written safely (engine.outputs) and the commands that write them."""

from __future__ import annotations

import errno
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_check_cli import cmu_files  # noqa: F401 - the fixture

from engine.cli import main
from engine.outputs import (
    GifStream,
    OutputError,
    check_target,
    gif_schedule,
    safe_output,
    write_text,
)

REPO = Path(__file__).resolve().parents[1]


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if ".partial" in p.name
                  or p.name.startswith(".gpuskin-check"))


# -- safe_output ------------------------------------------------------------------------------

@pytest.mark.parametrize("error", [RuntimeError("encoder died"), KeyboardInterrupt()])
def test_a_failed_write_keeps_the_old_file_and_leaves_no_partial(tmp_path, error):
    target = tmp_path / "clip.mp4"
    target.write_bytes(b"the old clip")
    with pytest.raises(type(error)), safe_output(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4" and tmp != target
        tmp.write_bytes(b"half of a new clip")
        raise error
    assert target.read_bytes() == b"the old clip"
    assert _leftovers(tmp_path) == []


def test_a_finished_write_replaces_the_file_with_normal_permissions(tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("old")
    write_text(target, "new")
    assert target.read_text() == "new"
    assert target.stat().st_mode & 0o777 == 0o666 & ~_umask()
    assert _leftovers(tmp_path) == []


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_missing_directory_is_created_and_named(tmp_path, capsys):
    target = tmp_path / "a" / "b" / "x.txt"
    write_text(target, "hi")
    assert target.read_text() == "hi"
    assert f"created directory {target.parent}" in capsys.readouterr().err


@pytest.mark.parametrize("where, reason", [
    ("under_file", "is a file, not a directory"),
    ("long_name", "name too long"),
    ("/proc", "not a place for files"),
    ("/sys", "not a place for files"),
    ("directory", "is a directory"),
])
def test_unwritable_targets_are_one_line_errors(tmp_path, where, reason):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir.png").mkdir()
    path = {"under_file": tmp_path / "file" / "x.png",
            "long_name": tmp_path / ("n" * 300 + ".png"),
            "/proc": Path("/proc/gpuskin-test.png"),
            "/sys": Path("/sys/gpuskin-test.png"),
            "directory": tmp_path / "dir.png"}[where]
    with pytest.raises(OutputError) as info:
        check_target(path)
    message = str(info.value)
    assert "\n" not in message and reason in message and message.startswith(str(path))


@pytest.mark.parametrize("code, reason", [(errno.EACCES, "permission denied"),
                                          (errno.EROFS, "read-only file system")])
def test_permission_and_read_only_errors_are_named(tmp_path, monkeypatch, code, reason):
    # (As root, permission bits do not stop a write, and no read-only mount can be made
    # in a test: the OS error is injected where the temporary file is created.)
    import tempfile

    def refuse(*args, **kwargs):
        raise (PermissionError if code == errno.EACCES else OSError)(code, os.strerror(code))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(OutputError, match=reason):
        check_target(tmp_path / "x.png")


@pytest.mark.gl
def test_render_to_an_unwritable_place_is_exit_2_before_rendering(cmu_files, tmp_path,  # noqa: F811
                                                                  capsys):
    (tmp_path / "file").write_text("x")
    for out in (tmp_path / "file" / "x.png", "/proc/x.mp4", tmp_path / ("n" * 300 + ".gif")):
        args = ["render", *cmu_files, "-o", str(out)]
        if str(out).endswith((".mp4", ".gif")):
            args += ["--frames", "0:3"]
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot write" in err[0]


# -- render: range, ffmpeg, GIF ----------------------------------------------------------------

@pytest.mark.gl
def test_frames_beyond_the_clip_are_an_error_with_its_length(cmu_files, tmp_path, capsys):  # noqa: F811
    assert main(["render", *cmu_files, "--frame", "2752", "-o", str(tmp_path / "x.png")]) == 2
    assert "2752 frames" in capsys.readouterr().err
    assert main(["render", *cmu_files, "--frames", "2700:2800", "-o",
                 str(tmp_path / "x.gif")]) == 2
    assert "beyond the clip, which has 2752 frames" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.gif").exists()


@pytest.mark.gl
def test_a_failing_ffmpeg_is_exit_2_and_the_old_clip_survives(cmu_files, tmp_path,  # noqa: F811
                                                              monkeypatch, capsys):
    out = tmp_path / "clip.mp4"
    out.write_bytes(b"old clip")
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", "/bin/false")
    assert main(["render", *cmu_files, "--frames", "0:4", "--size", "64x48", "-o",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert "ffmpeg failed" in err and "wrote" not in err
    assert out.read_bytes() == b"old clip" and _leftovers(tmp_path) == []


def test_gif_schedule_keeps_real_speed_with_delays_of_at_least_2_cs():
    for fps in (10, 24, 30, 50, 60, 100, 120, 240):
        n = 480
        schedule = gif_schedule(n, fps)
        delays = [d for _, d in schedule]
        assert min(delays) >= 2 and all(isinstance(d, int) for d in delays)
        assert abs(sum(delays) - 100 * n / fps) <= 1  # the clip's duration, in cs
        assert len(schedule) <= n and (fps > 50) == (len(schedule) < n)
    assert [d for _, d in gif_schedule(6, 30)] == [3, 4, 3, 3, 4, 3]
    assert {d for _, d in gif_schedule(240, 120)} == {2}  # resampled to 50 fps


def _gif_delays(data: bytes) -> list[int]:
    with Image.open(io.BytesIO(data)) as gif:
        delays = []
        for k in range(gif.n_frames):
            gif.seek(k)
            delays.append(gif.info["duration"])
    return delays


def test_gif_stream_holds_one_frame_and_writes_a_valid_gif():
    buf = io.BytesIO()
    stream = GifStream(buf, (40, 30), 120, 120.0)
    kept = 0
    for k in range(120):
        image = np.zeros((30, 40, 3), np.uint8)
        image[:, k % 40] = (255, 128, 0)
        if stream.wants(k):
            kept += 1
        stream.add(k, image)
        assert stream.frames_written == max(0, kept - 1)  # one frame held, no more
    stream.close()
    delays = _gif_delays(buf.getvalue())
    assert len(delays) == kept == 50 and set(delays) == {20}  # ms: 2 cs each, 1 s in all
    with Image.open(io.BytesIO(buf.getvalue())) as gif:
        assert gif.size == (40, 30) and gif.info.get("loop") == 0
        gif.seek(10)
        frame = np.asarray(gif.convert("RGB"))
        assert frame[:, 24].mean(axis=0)[0] > 200  # frame 24 (kept as the 11th)


@pytest.mark.gl
def test_render_gif_of_a_120_fps_clip_plays_at_real_speed(cmu_files, tmp_path):  # noqa: F811
    out = tmp_path / "clip.gif"
    # CMU 01_01 is 120 fps: 60 frames are half a second, 25 GIF frames of 2 cs
    assert main(["render", *cmu_files, "--frames", "0:60", "--size", "48x32", "-o",
                 str(out)]) == 0
    delays = _gif_delays(out.read_bytes())
    assert sum(delays) == 500 and min(delays) >= 20 and len(delays) == 25


# -- SIGINT mid-write ----------------------------------------------------------------------

@pytest.mark.gl
def test_sigint_mid_mp4_leaves_the_old_file_intact(data_dir, tmp_path):
    out = tmp_path / "x.mp4"
    out.write_bytes(b"the clip from yesterday")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "engine.cli", "render", str(data_dir / "bvh" / "cmu_01_01.bvh"),
         "--frames", "0:2000", "--size", "160x120", "-o", str(out)],
        cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    try:
        # wait until frames are being encoded into the temporary file
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            if "render x.mp4 [" in line and not line.split("] ")[1].startswith("0/"):
                partial = [p for p in tmp_path.iterdir() if ".partial" in p.name]
                if partial and partial[0].stat().st_size > 0:
                    break
        assert proc.poll() is None, "the render ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, rest
    assert "Traceback" not in rest and "wrote" not in rest
    assert out.read_bytes() == b"the clip from yesterday"
    assert _leftovers(tmp_path) == []


# -- demo ------------------------------------------------------------------------------------

@pytest.mark.gl
def test_demo_headless_never_overwrites_without_force(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    (tmp_path / "gpuskin-demo.png").write_bytes(b"my picture")
    args = [sys.executable, "-m", "engine.cli", "demo", "--frames", "1", "--size", "64x36",
            "--detail", "0.2"]
    done = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=180)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "gpuskin-demo.png").read_bytes() == b"my picture"
    assert Image.open(tmp_path / "gpuskin-demo-2.png").size == (64, 36)
    assert "--force" in done.stderr and "gpuskin-demo-2.png" in done.stdout
    done = subprocess.run(args + ["--force"], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert Image.open(tmp_path / "gpuskin-demo.png").size == (64, 36)
    assert not (tmp_path / "gpuskin-demo-3.png").exists()


def test_bench_out_to_an_unwritable_place_fails_before_measuring(tmp_path, monkeypatch,
                                                                 capsys):
    from engine.benchmarks import suite

    def measure(*args, **kwargs):
        raise AssertionError("the benchmark ran although its --out cannot be written")

    monkeypatch.setattr(suite, "run", measure)
    (tmp_path / "file").write_text("x")
    assert main(["bench", "--quick", "--out", str(tmp_path / "file" / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0]


def test_demo_export_to_an_unwritable_place_is_one_line(capsys):
    assert main(["demo", "--export", "/proc/gpuskin-demo", "--detail", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0] and "/proc" in err[0]


@pytest.mark.gl
def test_export_writes_every_file_safely(tmp_path, capsys):
    out = tmp_path / "new" / "demo"
    assert main(["demo", "--export", str(out), "--detail", "0.1"]) == 0
    assert (out / "scene.toml").is_file() and _leftovers(out) == []
    assert f"created directory {out}" in capsys.readouterr().err
