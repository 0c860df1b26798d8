"""The generated demo: size, binding, motions that parse, loop and stand on the ground,
export that round-trips, and ``gpuskin demo`` headless."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest

import engine
from engine.animation.pose import axis_rotations, world_matrices
from engine.demo import build_demo, export_demo, motions
from engine.demo.motions import _CONTACTS, euler_from_matrix, forward_kinematics

# The ``xvfb`` fixture (a session X server) for the one test that opens a window.
pytest_plugins = ("xvfb",)


@pytest.fixture(scope="module")
def demo():
    return build_demo()


@pytest.fixture(scope="module")
def scene(demo):
    return demo.scene()


def test_about_80k_triangles(scene):
    assert 70_000 <= scene.num_triangles <= 90_000
    assert len(scene.characters) >= 5 and len(scene.statics) >= 2
    # Different placements, speeds and phases.
    assert len({tuple(np.round(c.G[:3, 3], 3)) for c in scene.characters}) == len(
        scene.characters)
    assert len({c.placement.scale for c in scene.characters}) > 2
    assert len({c.player.speed for c in scene.characters}) > 1
    assert len({round(c.player.time, 6) for c in scene.characters}) > 2


def test_every_character_group_binds(scene):
    for ch in scene.characters:
        assert ch.binding.unbound == [], ch.name
        assert ch.binding.triangles_per_slot()[-1] == 0, ch.name
        assert set(ch.binding.group_to_joint.values()) == set(ch.motions[0].joint_names)
        assert all(how == "exact" for how in ch.binding.how.values())


def test_materials_come_from_the_mtl_text(demo):
    for name, model in demo.models.items():
        text_names = [line.split()[1] for line in demo.mtl_texts[name].splitlines()
                      if line.startswith("newmtl")]
        assert sorted(model.materials) == sorted(text_names)
        assert len({m.kd for m in model.materials.values()}) == len(model.materials)
    assert demo.models["props"].materials["water"].d < 1.0  # one transparent part


def test_motions_parse_with_several_rotation_orders(demo):
    for name, motion in demo.motions.items():
        assert motion.joint_names == motions.JOINT_NAMES, name
        assert motion.channels[0][:3] == ("Xposition", "Yposition", "Zposition")
        assert len(motion.channels[0]) == 6
        assert motion.num_frames > 30 and motion.frame_time == pytest.approx(1 / 30, rel=0.01)
    orders = {"".join(c[0] for c in ch if c.endswith("rotation"))
              for ch in demo.motions["walk"].channels}
    assert len(orders) >= 4


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("XYZ")])
def test_euler_decomposition_inverts_the_engines_composition(order):
    rng = np.random.default_rng(3)
    angles = rng.uniform(-170, 170, size=(200, 3))
    angles[:, 1] = rng.uniform(-85, 85, size=200)
    axes = np.array(["XYZ".index(a) for a in order])
    r = axis_rotations(axes[None], angles)
    m = r[:, 0] @ r[:, 1] @ r[:, 2]
    np.testing.assert_allclose(euler_from_matrix(m, order), angles, atol=1e-9)


def test_engine_pose_matches_the_generators_kinematics(demo):
    # The file, read back by the parser and posed by the engine, is the motion
    # the generator meant (decomposition, channel orders and text precision).
    for name, gen in motions.GENERATORS.items():
        pos, rot, _ = gen()
        _, want = forward_kinematics(pos, rot)
        got = world_matrices(demo.motions[name])[:, :, :3, 3]
        np.testing.assert_allclose(got, want, atol=0.02, err_msg=name)


def _contacts(motion) -> np.ndarray:
    w = world_matrices(motion)
    names = motion.joint_names
    return np.array([(w[:, names.index(j), :3, :3] @ np.asarray(o))[:, 1]
                     + w[:, names.index(j), 1, 3] for j, o in _CONTACTS]).min(axis=0)


@pytest.mark.parametrize("name", sorted(motions.GENERATORS))
def test_motions_loop_and_stand_on_the_ground(demo, name):
    motion = demo.motions[name]
    w = world_matrices(motion)[:, :, :3, 3]
    steps = np.linalg.norm(np.diff(w, axis=0), axis=2).max(axis=1)
    wrap = np.linalg.norm(w[0] - w[-1], axis=1).max()
    # The player blends the last frame into the first: that step is like the others.
    assert wrap <= 1.2 * steps.max(), name
    lowest = _contacts(motion)
    assert lowest.min() > -0.05, name  # cm: never through the floor
    if name in ("walk", "wave", "idle"):
        np.testing.assert_allclose(lowest, 0.0, atol=0.05, err_msg=name)  # always touching
    else:  # running and jumping leave the ground, and come back to it
        assert lowest.max() > 2.0 and np.mean(lowest < 0.05) > 0.4, name


@pytest.mark.parametrize("name", ["walk", "run"])
def test_planted_foot_does_not_slide(demo, name):
    motion = demo.motions[name]
    w = world_matrices(motion)
    names = motion.joint_names
    pts = np.array([(w[:, names.index(j), :3, :3] @ np.asarray(o)) + w[:, names.index(j), :3, 3]
                    for j, o in _CONTACTS])  # (C, F, 3)
    low = np.argmin(pts[..., 1], axis=0)
    frames = np.arange(len(low) - 1)
    step = pts[low[:-1], frames + 1] - pts[low[:-1], frames]  # the lowest point, one frame on
    on_ground = pts[low[:-1], frames, 1] < 0.3
    slide = np.linalg.norm(step[on_ground][:, [0, 2]], axis=1)
    root = np.linalg.norm(np.diff(w[:, 0, [0, 2], 3], axis=0), axis=1)
    assert np.median(slide) < 0.15 * np.median(root)
    # ... while the body goes round a closed circle.
    assert np.ptp(w[:, 0, 0, 3]) > 300.0


def test_export_round_trips(demo, scene, tmp_path):
    from engine.scene import skin_scene_cpu
    from engine.scenefile import load_scene

    path = export_demo(tmp_path, demo)
    names = {p.name for p in tmp_path.iterdir()}
    assert {"scene.toml", "walk.bvh", "alex.obj", "alex.mtl", "props.obj"} <= names
    with warnings.catch_warnings():
        warnings.simplefilter("error", engine.LoadWarning)
        loaded = load_scene(path)
    assert loaded.num_triangles == scene.num_triangles
    fresh = demo.scene()
    assert [c.name for c in loaded.characters] == [c.name for c in fresh.characters]
    for a, b in zip(fresh.characters, loaded.characters, strict=True):
        np.testing.assert_allclose(a.G, b.G, atol=1e-9)
        assert a.player.speed == b.player.speed and a.player.time == pytest.approx(b.player.time)
        assert list(a.model.groups) == list(b.model.groups)
        assert b.binding.unbound == []
    for s in (fresh, loaded):
        s.advance(0.7)
    for a, b in zip(skin_scene_cpu(fresh), skin_scene_cpu(loaded), strict=True):
        pa, pb = a.positions, b.positions
        # Vertex order may differ after the OBJ round trip; the point sets may not.
        a = np.sort(pa.reshape(-1, 3).astype(np.float64), axis=0)
        b = np.sort(pb.reshape(-1, 3).astype(np.float64), axis=0)
        np.testing.assert_allclose(a, b, atol=1e-4)


def test_cli_export(tmp_path, capsys):
    from engine.cli import main

    assert main(["demo", "--export", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "scene.toml").is_file()
    assert "scene.toml" in capsys.readouterr().out


def _gpuskin(*args: str, cwd, env=None):
    import os
    import subprocess
    import sys

    # A process of its own, as a user runs it. (Opening a glfw window in a
    # process that has made an EGL context fails with BadAccess from GLX, so
    # the headless and window runs stay out of the test process.)
    return subprocess.run([sys.executable, "-m", "engine.cli", *args], cwd=cwd,
                          env=env or dict(os.environ), capture_output=True, text=True,
                          timeout=120)


@pytest.mark.gl
def test_cli_demo_headless_writes_clip_and_still(tmp_path):
    import os

    from PIL import Image

    # No display: plain `gpuskin demo` must fall back to rendering headless.
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = _gpuskin("demo", "--frames", "4", "--size", "96x54", "--output", "out",
                    "--detail", "0.3", cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    clip, still = tmp_path / "out" / "gpuskin-demo.mp4", tmp_path / "out" / "gpuskin-demo.png"
    assert clip.stat().st_size > 0
    assert f"wrote {Path('out') / clip.name}" in done.stdout and str(Path("out") / still.name) \
        in done.stdout
    assert "no display" in done.stderr
    image = np.asarray(Image.open(still))
    assert image.shape == (54, 96, 3)
    # A scene, not a blank: sky above, ground below, many colours.
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50
    assert image[:5].mean(axis=(0, 1))[2] > image[-5:].mean(axis=(0, 1))[2]


@pytest.mark.viewer
def test_cli_demo_opens_the_viewer_when_there_is_a_display(xvfb, tmp_path):
    done = _gpuskin("demo", "--frames", "3", "--size", "320x180", "--detail", "0.3",
                    cwd=tmp_path, env=xvfb.env())
    assert done.returncode == 0, done.stderr
    assert "demo: 3 frames drawn" in done.stderr and "headless" not in done.stderr
    assert list(tmp_path.iterdir()) == []  # nothing rendered to files


def test_cli_demo_rejects_bad_options(capsys):
    from engine.cli import main

    assert main(["demo", "--frames", "0"]) == 2
    assert "--frames" in capsys.readouterr().err
