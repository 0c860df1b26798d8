"""The compute pass over real scenes, read back and compared with the numpy path."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from anim_helpers import random_mesh_for, random_motion
from gpu_scenes import joint_boxes_model, placements

from engine import LoadWarning
from engine.formats import load_bvh
from engine.gpu.render import SceneRenderer
from engine.gpu.verify import POSITION_TOLERANCE, compare
from engine.scene import Scene, skin_scene_cpu
from engine.skinning.cpu import CpuSkinner

pytestmark = pytest.mark.gl

FRAMES = 500
EPS32 = float(np.finfo(np.float32).eps)


@pytest.fixture(scope="module")
def cmu_scene(data_dir):
    motion = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    model = joint_boxes_model(motion, 2.0)
    scene = Scene()
    for pl in placements(3, 40.0):
        scene.add_character(model, motion, pl)
    return scene


def synthetic_scene(seed=7):
    rng = np.random.default_rng(seed)
    motion = random_motion(rng, num_joints=12, num_frames=FRAMES, frame_time=1 / 30)
    # Smooth, mocap-like channels (sines of random amplitude, frequency and phase):
    # random jumps every frame would make the incremental form's float32 drift,
    # which each path accumulates its own way, the thing measured.
    t = np.arange(FRAMES)[:, None] / 30.0
    amp = rng.uniform(5, 30, motion.num_channels)
    freq = rng.uniform(0.1, 0.8, motion.num_channels)
    phase = rng.uniform(0, 2 * np.pi, motion.num_channels)
    motion = dataclasses.replace(motion, frames=amp * np.sin(2 * np.pi * freq * t + phase))
    model = random_mesh_for(motion, rng, tris_per_joint=20)
    other = random_mesh_for(motion, rng, tris_per_joint=5, extra_groups=())
    scene = Scene()
    # the "props" group binds to no joint: it rides the static slot (G alone)
    with pytest.warns(LoadWarning, match="props"):
        scene.add_character(model, motion, placements(3, 8.0)[0])
    for pl in placements(3, 8.0)[1:]:
        scene.add_character(model, motion, pl)
    scene.add_character(other, motion, placements(2, 5.0)[1])
    return scene


def _max_speed(scene):
    """Largest |vertex| in the scene's rest bounds (scales float32 rounding)."""
    lo, hi = scene.bounds()
    return float(np.abs(np.r_[lo, hi]).max())


@pytest.mark.parametrize("make", ["synthetic", "cmu"])
def test_gpu_equals_cpu_over_500_frames_both_forms(ctx, make, cmu_scene):
    scene = synthetic_scene() if make == "synthetic" else cmu_scene
    assert len(scene.characters) >= 3
    report = compare(ctx, scene, FRAMES)
    assert [r.form for r in report.results] == ["absolute", "incremental"]
    absolute, incremental = report.results
    assert absolute.frames == incremental.frames == FRAMES
    assert absolute.position_error <= POSITION_TOLERANCE
    assert absolute.normal_error <= 1e-5
    assert incremental.position_error <= POSITION_TOLERANCE
    # The seed's normal rule rounds |v| * eps a frame, differently on each path.
    assert incremental.normal_error <= FRAMES * EPS32 * _max_speed(scene) * 4
    assert 0 < incremental.drift < 1e-4
    assert report.ok


def test_check_catches_a_wrong_gpu_result(ctx, cmu_scene, monkeypatch):
    """The comparison can fail: corrupt one palette matrix on its way to the GPU."""
    from engine.gpu import skin as skin_module

    original = skin_module.SkinPass.upload_palettes

    def corrupt(self, palettes=None):
        self.palette_staging[3, 0, 3] += 0.01 * cmu_scene.extent()
        original(self, palettes)

    monkeypatch.setattr(skin_module.SkinPass, "upload_palettes", corrupt)
    report = compare(ctx, cmu_scene, 3, ("absolute",))
    assert not report.ok
    assert report.results[0].position_error > 100 * POSITION_TOLERANCE


def test_renderer_update_and_cpu_switch_write_the_same_vbo(ctx, cmu_scene):
    renderer = SceneRenderer(ctx, cmu_scene, (64, 48))
    try:
        cmu_scene.rewind()
        for _ in range(40):
            cmu_scene.next_frame()
        renderer.update()
        (cpu,) = skin_scene_cpu(cmu_scene)
        p_cpu, n_cpu = cpu.positions, cpu.normals
        extent = cmu_scene.extent()
        assert np.abs(renderer.read_positions(0) - p_cpu).max() <= POSITION_TOLERANCE * extent
        renderer.skin.fill_output(0x7FC00000)
        renderer.skinning = "cpu"
        renderer.update()
        np.testing.assert_array_equal(renderer.read_positions(0), p_cpu)
        np.testing.assert_array_equal(renderer.read_normals(0), n_cpu)
    finally:
        renderer.release()
        cmu_scene.rewind()


@pytest.mark.parametrize("reanchor_every", [None, 25])
def test_renderer_incremental_follows_absolute_and_survives_a_path_flip(ctx, cmu_scene,
                                                                       reanchor_every):
    # None: the seed's pure form; 25: re-anchored from the rest pose twice in the 60 frames.
    renderer = SceneRenderer(ctx, cmu_scene, (64, 48), reanchor_every=reanchor_every)
    try:
        cmu_scene.rewind()
        batch = cmu_scene.batches()[0]
        extent = cmu_scene.extent()
        for frame in range(60):
            if frame:
                cmu_scene.next_frame()
            renderer.skinning = "cpu" if 20 <= frame < 40 else "gpu"
            renderer.update("incremental")
        reference = CpuSkinner(batch.layout, batch.num_instances)
        reference.absolute(batch.palettes())
        assert np.abs(renderer.read_positions(0) - reference.positions).max() <= 1e-5 * extent
    finally:
        renderer.release()
        cmu_scene.rewind()


@pytest.mark.parametrize("options", [{"slot_groups": True, "workgroup_size": 16},
                                     {"packed_normals": True, "workgroup_size": 128}])
def test_the_other_layouts_agree_with_the_cpu_too(ctx, cmu_scene, options):
    report = compare(ctx, cmu_scene, 60, **options)
    for result in report.results:
        assert result.position_error <= POSITION_TOLERANCE
    if options.get("packed_normals"):
        assert report.results[0].normal_error <= 2.5e-3  # 10-bit normals
    else:
        assert report.ok


def test_default_plan_covers_every_animation_through_the_rest_pose(ctx):
    from engine.gpu.verify import default_frames

    rng = np.random.default_rng(11)
    walk = random_motion(rng, num_joints=6, num_frames=30)
    random_motion(rng, num_joints=6, num_frames=20)  # keeps the generator's sequence
    wave = dataclasses.replace(walk, frames=rng.uniform(-40, 40, (20, walk.num_channels)))
    walk = dataclasses.replace(walk, frames=rng.uniform(-40, 40, (30, walk.num_channels)))
    scene = Scene()
    model = random_mesh_for(walk, rng, extra_groups=())
    for pl in placements(2, 6.0):
        scene.add_character(model, [walk, wave], pl)
    assert default_frames(scene) == 30 + 20  # the switch frame stands for the new frame 0
    report = compare(ctx, scene)
    assert report.ok and all(r.frames == 50 for r in report.results)
    assert all(ch.player.index == 0 and ch.player.frame == 0 for ch in scene.characters)
