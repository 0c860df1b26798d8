"""The runtime scene: placements, characters, batches, playback, bounds, CPU skinning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from anim_helpers import arm_model, arm_motion, make_motion, segmented_model

from engine.animation.pose import world_matrices
from engine.animation.units import (
    detect_unit_scale,
    rest_height,
    scale_motion,
    without_root_motion,
)
from engine.scene import (
    CpuSceneSkinner,
    IncrementalPalettes,
    Placement,
    Scene,
    StaticInstance,
    euler_xyz,
    skin_scene_cpu,
)

FT = 0.1


@pytest.fixture
def walk():
    return arm_motion([[10 * f, -10 * f] for f in range(4)], FT)


@pytest.fixture
def wave():
    return arm_motion([[0, 90], [45, 45]], FT)


def test_placement_matrix():
    g = Placement(position=(1, 2, 3), rotation=(0, 0, 90), scale=2.0).matrix()
    assert g.shape == (4, 4) and g.dtype == np.float64
    np.testing.assert_allclose(g @ [1, 0, 0, 1], [1, 4, 3, 1], atol=1e-12)
    r = euler_xyz((30, 40, 50))
    c, s = math.cos, math.sin
    a, b, z = map(math.radians, (30, 40, 50))
    rx = np.array([[1, 0, 0], [0, c(a), -s(a)], [0, s(a), c(a)]])
    ry = np.array([[c(b), 0, s(b)], [0, 1, 0], [-s(b), 0, c(b)]])
    rz = np.array([[c(z), -s(z), 0], [s(z), c(z), 0], [0, 0, 1]])
    np.testing.assert_allclose(r, rx @ ry @ rz, atol=1e-15)
    with pytest.raises(ValueError, match="scale"):
        Placement(scale=0)
    with pytest.raises(ValueError, match="position"):
        Placement(position=(1, 2))


def test_characters_sharing_model_share_a_batch(walk, wave):
    arm, other = arm_model(), arm_model()
    scene = Scene()
    a = scene.add_character(arm, [walk, wave])
    b = scene.add_character(arm, [walk], Placement((3, 0, 0)), speed=2.0)
    c = scene.add_character(other, walk)
    scene.add_static(segmented_model([(("floor",), [[[0, 0, 0], [4, 0, 0], [0, 0, 4]]])]))
    batches = scene.batches()
    assert [bt.characters for bt in batches] == [[a, b], [c]]
    assert batches[0].layout is a.layout is b.layout
    assert batches[0].materials is arm.materials
    assert scene.batches() is batches  # cached
    d = scene.add_character(arm, [walk])
    assert scene.batches() is not batches and scene.batches()[0].characters == [a, b, d]
    assert len(scene.statics) == 1 and isinstance(scene.statics[0], StaticInstance)
    assert scene.num_triangles == 4 * 2 + 1
    assert scene.num_vertices == 4 * 6 + 3


def test_palettes_absolute_and_rest(walk):
    scene = Scene()
    pl = Placement((1, 0, 0), (0, 90, 0))
    ch = scene.add_character(arm_model(), [walk], pl)
    scene.add_character(arm_model(), [walk])
    scene.advance(FT)
    (batch, _) = scene.batches()
    pal = batch.palettes()
    assert pal.shape == (1, 3, 4, 4) and pal.dtype == np.float32
    w = world_matrices(walk)[1]
    rest_inv = np.linalg.inv(ch.player.rest_world)
    np.testing.assert_allclose(pal[0, :2], pl.matrix() @ w @ rest_inv, atol=1e-6)
    np.testing.assert_allclose(pal[0, 2], pl.matrix(), atol=1e-7)
    out = np.zeros_like(pal)
    assert batch.palettes(out, rest=True) is out
    np.testing.assert_allclose(out[0], np.broadcast_to(pl.matrix(), (3, 4, 4)), atol=1e-7)
    with pytest.raises(ValueError, match="out"):
        batch.palettes(out=np.zeros((2, 3, 4, 4), np.float32))


def test_incremental_palettes_chain_to_absolute(walk):
    scene = Scene()
    ch = scene.add_character(arm_model(), [walk], Placement((0, 0, 2), (0, 0, 30)))
    (batch,) = scene.batches()
    inc = IncrementalPalettes([batch], reanchor_every=None)
    pal = [np.empty((1, 3, 4, 4), np.float32)]
    inc.start(pal)
    acc = pal[0][0].astype(np.float64)
    for _ in range(5):
        scene.advance(FT)
        assert inc.next(pal) == "incremental"
        acc = pal[0][0].astype(np.float64) @ acc
        np.testing.assert_allclose(acc, ch.palette(), atol=1e-5)
    inc.start(pal)  # the vertices are back at G · rest
    inc.next(pal)
    np.testing.assert_allclose(pal[0][0] @ ch.G, ch.palette(), atol=1e-5)


def test_incremental_consumers_own_their_state(walk):
    # Two consumers of one scene: each chains to the absolute pose on its own.
    scene = Scene()
    scene.add_character(arm_model(), [walk], Placement((1, 0, 0)))
    batches = scene.batches()
    a, b = (IncrementalPalettes(batches, reanchor_every=None) for _ in range(2))
    pa, pb = [np.empty((1, 3, 4, 4), np.float32)], [np.empty((1, 3, 4, 4), np.float32)]
    a.start(pa)
    b.start(pb)
    acc_a, acc_b = pa[0].astype(np.float64), pb[0].astype(np.float64)
    for step in range(3):
        scene.advance(0.4 * FT)
        a.next(pa)
        acc_a = pa[0].astype(np.float64) @ acc_a
        if step % 2 == 0:  # b is asked every other frame only
            b.next(pb)
            acc_b = pb[0].astype(np.float64) @ acc_b
    scene.advance(0.0)
    b.next(pb)
    acc_b = pb[0].astype(np.float64) @ acc_b
    want = batches[0].palettes()
    np.testing.assert_allclose(acc_a, want, atol=1e-5)
    np.testing.assert_allclose(acc_b, want, atol=1e-5)


def test_incremental_reanchors_at_loop_wraps_and_every_n_frames(walk):
    scene = Scene()
    ch = scene.add_character(arm_model(), [walk], Placement((0, 1, 0)))
    batches = scene.batches()
    pal = [np.empty((1, 3, 4, 4), np.float32)]
    every = IncrementalPalettes(batches, reanchor_every=2)
    pure = IncrementalPalettes(batches, reanchor_every=None)
    pure_pal = [np.empty_like(pal[0])]
    every.start(pal)
    pure.start(pure_pal)
    forms, pure_forms = [], []
    for _ in range(9):
        scene.advance(FT)
        forms.append(every.next(pal))
        pure_forms.append(pure.next(pure_pal))
        if forms[-1] == "absolute":  # re-anchored: the palette is the absolute one
            np.testing.assert_array_equal(pal[0][0], ch.palette())
    assert pure_forms == ["incremental"] * 9
    # 4 frames a loop at one frame a step: the loop wraps at steps 4 and 8.
    assert forms == ["incremental", "incremental", "absolute",  # after 2 increments
                     "absolute",  # the loop wraps (frame 3 -> 0)
                     "incremental", "incremental", "absolute", "absolute", "incremental"]
    with pytest.raises(ValueError, match="reanchor_every"):
        IncrementalPalettes(batches, reanchor_every=0)


def test_scene_playback_controls(walk, wave):
    scene = Scene()
    a = scene.add_character(arm_model(), [walk, wave])
    b = scene.add_character(arm_model(), [walk, wave], speed=0.5)
    scene.speed = 2.0
    scene.advance(FT)
    assert a.player.frame == 2 and b.player.frame == 1
    scene.rest_pose()
    np.testing.assert_array_equal(a.world_matrices(), a.player.rest_world)
    scene.rewind()
    assert a.player.frame == 0 and not a.player.at_rest
    scene.next_animation()
    assert a.player.index == 1 and a.player.at_rest
    scene.advance(FT)
    np.testing.assert_array_equal(a.world_matrices(), world_matrices(wave)[0])
    scene.next_animation(crossfade=FT)
    assert a.player.fading and a.player.index == 0


def test_bounds_and_extent(walk):
    scene = Scene()
    assert scene.extent() == 0.0
    scene.add_character(arm_model(), [walk], Placement((10, 0, 0), scale=2.0))
    scene.add_static(segmented_model([(("box",), [[[-1, -1, -1], [0, 0, 0], [0, 1, 0]]])]))
    lo, hi = scene.bounds()
    np.testing.assert_allclose(lo, [-1, -1, -1])
    np.testing.assert_allclose(hi, [10 + 2 * 1.8, 1, 0])  # y: the static's top
    assert scene.extent() == pytest.approx(np.linalg.norm(hi - lo))


def test_cpu_scene_skinner_follows_the_scene(walk):
    scene = Scene()
    pl = Placement((0, 5, 0))
    scene.add_character(arm_model(), [walk], pl)
    sk = CpuSceneSkinner(scene)
    (res,) = sk.skin()
    assert res.positions.shape == (1, 6, 3) and res.positions.dtype == np.float32
    assert res.normals.shape == (1, 6, 3) and res.batch is scene.batches()[0]
    rest = scene.batches()[0].layout.rest_positions
    np.testing.assert_allclose(res.positions[0], rest + [0, 5, 0], atol=1e-6)
    scene.add_character(arm_model(), [walk])
    outs = sk.skin()  # rebuilt for the new batch
    assert len(outs) == 2
    np.testing.assert_allclose(outs[1].positions[0], scene.batches()[1].layout.rest_positions)
    one_shot = skin_scene_cpu(scene)
    for a, b in zip(one_shot, outs, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.normals, b.normals)
    with pytest.raises(ValueError, match="form"):
        sk.skin("rest")  # type: ignore[arg-type]


def test_cpu_scene_skinner_incremental_stays_near_absolute(walk):
    scene = Scene()
    scene.add_character(arm_model(), [walk], Placement((0, 5, 0), (0, 30, 0)))
    inc = CpuSceneSkinner(scene, reanchor_every=2)
    ab = CpuSceneSkinner(scene)
    for _ in range(7):
        scene.advance(0.3 * FT)
        (i,) = inc.skin("incremental")
        (a,) = ab.skin("absolute")
        np.testing.assert_allclose(i.positions, a.positions, atol=1e-5)
        np.testing.assert_allclose(i.normals, a.normals, atol=1e-5)


def test_explicit_binding_and_mapping(walk):
    from engine.animation.binding import Binding

    scene = Scene()
    model = arm_model()
    b = Binding.from_triangle_slot(np.array([1, 1]), 2, how="nearest bone")
    ch = scene.add_character(model, [walk], binding=b)
    assert ch.binding is b
    np.testing.assert_array_equal(ch.layout.bone_index, [1] * 6)
    ch2 = scene.add_character(model, [walk], mapping={"Upper": "Lower"})
    assert ch2.binding.how["Upper"] == "mapping"
    with pytest.raises(ValueError, match="binding"):
        scene.add_character(model, [walk], binding=Binding.from_triangle_slot([0, 0], 5))


def test_from_files(data_dir, tmp_path):
    motion = data_dir / "bvh" / "cmu_01_01.bvh"
    obj = tmp_path / "hips.obj"
    obj.write_text("g Hips\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\ng LeftUpLeg\nf 1 3 2\n")
    scene = Scene.from_files([str(obj), str(obj)], [str(motion)])
    assert len(scene.characters) == 2 and len(scene.batches()) == 2
    assert scene.characters[1].placement.position[0] > 0
    assert scene.characters[0].binding.unbound == []
    statics = Scene.from_files([str(obj)])
    assert len(statics.statics) == 1 and not statics.characters


def test_from_files_autobinds_an_unsegmented_obj(data_dir, tmp_path):
    from engine import LoadWarning, load_bvh
    from engine.animation.pose import rest_world_matrices

    motion_path = data_dir / "bvh" / "cmu_01_01.bvh"
    rest = rest_world_matrices(load_bvh(motion_path))[:, :3, 3]
    head, foot = rest[16], rest[4]  # two far-apart joints of the CMU skeleton
    lines = ["g body"]
    for centre in (head, foot):
        for dx, dy in ((0, 0), (0.3, 0), (0, 0.3)):
            lines.append(f"v {centre[0] + dx} {centre[1] + dy} {centre[2]}")
    lines += ["f 1 2 3", "f 4 5 6"]
    obj = tmp_path / "blob.obj"
    obj.write_text("\n".join(lines) + "\n")
    with pytest.warns(LoadWarning, match="nearest bone"):
        scene = Scene.from_files([str(obj)], [str(motion_path)])
    slots = scene.characters[0].binding.triangle_slot
    # Each triangle follows a joint (none left static), and not the same one.
    assert (slots < 31).all() and slots[0] != slots[1]


# -- units and root motion ------------------------------------------------------------


def tall(height):
    return make_motion(["hips", "head"], [-1, 0], [[0, 0, 0], [0, height, 0]],
                       [("Xposition", "Yposition", "Zposition"), ("Xrotation",)],
                       [[3, height / 2, 4, 10]])


def test_unit_detection_and_scaling(data_dir):
    from engine import load_bvh

    assert detect_unit_scale(tall(170)) == 0.01
    assert detect_unit_scale(tall(1.8)) == 1.0
    cmu = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    mixamo = load_bvh(data_dir / "bvh" / "mixamo_freebvh.bvh")
    # CMU's unit is no known one: brought to a person's height
    assert 20 < rest_height(cmu) < 30
    assert rest_height(cmu) * detect_unit_scale(cmu) == pytest.approx(1.7)
    assert rest_height(mixamo) > 100 and detect_unit_scale(mixamo) == 0.01
    m = tall(170)
    s = scale_motion(m, 0.01)
    np.testing.assert_allclose(s.offsets[1], [0, 1.7, 0])
    np.testing.assert_allclose(s.frames[0], [0.03, 0.85, 0.04, 10])  # rotations unchanged
    np.testing.assert_allclose(world_matrices(s)[0, :, :3, 3], world_matrices(m)[0, :, :3, 3]
                               * 0.01)
    assert m.offsets[1, 1] == 170  # the original is untouched
    scene = Scene()
    model = segmented_model([(("head",), [[[0, 160, 0], [10, 170, 0], [0, 170, 10]]])])
    ch = scene.add_character(model, [m], unit_scale="auto")
    assert ch.unit_scale == 0.01
    assert scene.bounds()[1][1] == pytest.approx(1.7)


def test_without_root_motion():
    m = tall(2)
    fixed = without_root_motion(m)
    np.testing.assert_allclose(world_matrices(fixed)[0, 0, :3, 3], [0, 1, 0])
    np.testing.assert_allclose(world_matrices(m)[0, 0, :3, 3], [3, 1, 4])


def test_batched_palettes_equal_per_character(walk, wave):
    scene = Scene()
    model = arm_model()
    chars = [
        scene.add_character(model, [walk, wave], Placement((i, 0, 0), (0, 10 * i, 0)),
                            speed=s, phase=ph)
        for i, (s, ph) in enumerate([(1, 0), (0.5, 0.3), (-1, 0.6), (1.7, 0.9), (1, 0.1)])
    ]
    chars[1].player.rest_pose()
    chars[2].player.root_motion = False
    chars[3].player.interpolate = False
    (batch,) = scene.batches()
    for step in range(6):
        if step == 2:
            chars[4].player.switch(1, crossfade=0.25)
        scene.advance(0.37 * FT)
        pal = batch.palettes()
        for i, ch in enumerate(chars):
            np.testing.assert_allclose(pal[i], ch.palette(), atol=1e-6,
                                       err_msg=f"character {i}, step {step}")
    # Incremental: the batch's products chain to each character's absolute palette.
    inc = IncrementalPalettes([batch], reanchor_every=None)
    out = [np.empty((5, 3, 4, 4), np.float32)]
    inc.start(out)
    acc = out[0].astype(np.float64)
    for _ in range(4):
        scene.advance(0.29 * FT)
        inc.next(out)
        acc = out[0].astype(np.float64) @ acc
        for i, ch in enumerate(chars):
            np.testing.assert_allclose(acc[i], ch.palette(), atol=1e-5)


def test_pose_cache_follows_players_driven_directly(walk, wave):
    scene = Scene()
    a = scene.add_character(arm_model(), [walk, wave])
    b = scene.add_character(segmented_model([(("Upper",), [[[0, 0, 0], [1, 0, 0], [0, 1, 0]]])]),
                            [walk])
    first, second = scene.batches()
    np.testing.assert_allclose(first.palettes()[0], a.palette(), atol=1e-7)
    a.player.advance(0.5 * FT)  # not through the scene
    np.testing.assert_allclose(first.palettes()[0], a.palette(), atol=1e-7)
    b.player.root_motion = False
    b.player.next_frame()
    np.testing.assert_allclose(second.palettes()[0], b.palette(), atol=1e-7)
    a.placement = Placement((3, 0, 0))
    np.testing.assert_allclose(first.palettes()[0, 2], a.placement.matrix(), atol=1e-7)
    a.player.switch(1, crossfade=FT)
    a.player.advance(0.5 * FT)
    np.testing.assert_allclose(first.palettes()[0], a.palette(), atol=1e-7)
