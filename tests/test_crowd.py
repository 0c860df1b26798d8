"""``gpuskin demo --crowd N``: the demo's characters on a larger plaza."""

from __future__ import annotations

import numpy as np
import pytest

from engine.demo.crowd import SPACING, build_crowd


def test_a_crowd_has_n_characters_of_the_demo_with_varied_motions_and_phases():
    demo = build_crowd(12)
    scene = demo.scene()
    assert len(scene.characters) == 12
    assert {i.model for i in demo.spec.instances} == {"alex", "bea", "chen", "dara"}
    firsts = {i.motions[0] for i in demo.spec.instances}
    assert len(firsts) >= 3
    assert len({i.phase for i in demo.spec.instances}) == 12
    assert all(not i.root_motion for i in demo.spec.instances)  # in place
    # on a grid, none on top of another
    pos = np.array([i.position for i in demo.spec.instances])
    gaps = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2) + np.eye(12) * 1e9
    assert gaps.min() > 0.4 * SPACING
    lo, hi = scene.bounds()
    assert np.all(lo[[0, 2]] < pos[:, [0, 2]].min(axis=0))  # the plaza holds them
    assert np.all(hi[[0, 2]] > pos[:, [0, 2]].max(axis=0))


def test_a_hundred_is_about_a_million_triangles():
    scene = build_crowd(100).scene()
    assert 950_000 <= scene.num_triangles <= 1_150_000


def test_the_crowd_rejects_nobody():
    with pytest.raises(ValueError, match="n:"):
        build_crowd(0)


def test_demo_crowd_export_writes_a_scene_file_that_loads_back(tmp_path, capsys):
    from engine.cli import main
    from engine.scenefile import load_scene

    assert main(["demo", "--crowd", "5", "--export", str(tmp_path)]) == 0
    assert "scene.toml" in capsys.readouterr().out
    scene = load_scene(tmp_path / "scene.toml")
    built = build_crowd(5).scene()
    assert len(scene.characters) == 5
    assert scene.num_triangles == built.num_triangles
    scene.advance(0.5)
    built.advance(0.5)
    for a, b in zip(scene.characters, built.characters, strict=True):
        np.testing.assert_allclose(a.world_matrices(), b.world_matrices(), atol=1e-4)


def test_demo_crowd_out_of_range_is_one_line_and_exit_2(capsys):
    from engine.cli import main

    assert main(["demo", "--crowd", "0", "--headless"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--crowd" in err[0]
