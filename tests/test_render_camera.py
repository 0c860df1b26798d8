"""``render``'s camera over a clip: the characters stay in view (``path``, ``follow``),
or the camera stays where frame 0 put it (``fixed``), or where ``--eye``/``--target``
say."""

from __future__ import annotations

import numpy as np
import pytest

from engine.cli import main
from engine.demo import motions
from engine.pipeline.files import scene_from_files
from engine.pipeline.render import Aim, Clock, RenderOptions, clip_frames, go_to


@pytest.fixture(scope="module")
def walk_bvh(tmp_path_factory):
    path = tmp_path_factory.mktemp("walk") / "walk.bvh"
    path.write_text(motions.motion_text("walk"))
    return path


def _in_view(ctx, path, camera, frames=None, **options):
    """Per frame, the share of skinned vertices inside the picture, and the eyes."""
    from engine.gpu.render import SceneRenderer

    scene = scene_from_files([path])
    n = frames or clip_frames(scene)
    renderer = SceneRenderer(ctx, scene, (64, 48), samples=0)
    shares, eyes = [], []
    try:
        clock = Clock(scene)
        go_to(clock, renderer, 0, "absolute")
        aim = Aim(scene, renderer, RenderOptions(camera=camera, frames=(0, n), **options),
                  clock, 0, n)
        for f in range(n):
            if f:
                clock.step()
                renderer.update("absolute")
                aim.update()
            p = np.concatenate([renderer.read_positions(b).reshape(-1, 3)
                                for b in range(len(renderer.batches))]).astype(np.float64)
            clip = np.c_[p, np.ones(len(p))] @ renderer.camera.view_projection(64 / 48).T
            ndc = clip[:, :3] / clip[:, 3:]
            inside = (clip[:, 3] > 0) & (np.abs(ndc) <= 1.0).all(axis=1)
            shares.append(float(inside.mean()))
            eyes.append(renderer.camera.eye.copy())
    finally:
        renderer.release()
    return np.array(shares), np.array(eyes)


@pytest.mark.gl
def test_path_and_follow_keep_a_walker_in_view_where_fixed_loses_it(ctx, walk_bvh):
    path, path_eyes = _in_view(ctx, walk_bvh, "path")
    assert path.min() == 1.0  # every vertex of every frame in the picture
    assert np.ptp(path_eyes, axis=0).max() == 0.0  # and the camera did not move
    follow, follow_eyes = _in_view(ctx, walk_bvh, "follow")
    assert follow.min() > 0.99
    assert np.ptp(follow_eyes, axis=0).max() > 1.0  # it went with the walker
    fixed, _ = _in_view(ctx, walk_bvh, "fixed")
    assert fixed[0] == 1.0 and fixed.min() < 0.5  # frame 0 only: the walker walks off


@pytest.mark.gl
def test_eye_and_target_place_the_camera(ctx, walk_bvh):
    _, eyes = _in_view(ctx, walk_bvh, None, frames=3, eye=(0.0, 1.0, 9.0),
                       target=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(eyes, [[0.0, 1.0, 9.0]] * 3)


@pytest.mark.parametrize("argv, message", [
    (["--eye", "0,1,5"], "--eye and --target: give both"),
    (["--eye", "0,1,5", "--target", "0,1,5"], "must be different points"),
])
def test_camera_options_are_checked_in_one_line(walk_bvh, tmp_path, capsys, argv, message):
    assert main(["render", str(walk_bvh), "-o", str(tmp_path / "x.png"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_a_bad_point_is_an_argument_error(walk_bvh, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["render", str(walk_bvh), "-o", str(tmp_path / "x.png"), "--eye", "1,2"])
    assert exc.value.code == 2 and "expected X,Y,Z" in capsys.readouterr().err
