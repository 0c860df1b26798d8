"""``unit_scale auto``: human skeletons at a common height; model/skeleton size mismatch."""

from __future__ import annotations

import warnings

import pytest

from engine import LoadWarning
from engine.animation.units import HUMAN_HEIGHT, detect_unit_scale, rest_height
from engine.formats import load_bvh


@pytest.mark.parametrize("clip", ["cmu_01_01.bvh", "mixamo_freebvh.bvh"])
def test_auto_brings_real_human_skeletons_to_a_common_height(data_dir, clip):
    motion = load_bvh(data_dir / "bvh" / clip)
    height = rest_height(motion) * detect_unit_scale(motion)
    assert 1.2 < height < 2.2  # a person, in metres, whatever the file's unit


def test_auto_keeps_metres_and_centimetres_exact_and_scales_other_units(data_dir):
    motion = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    h = rest_height(motion)
    from engine.animation.units import scale_motion

    assert detect_unit_scale(scale_motion(motion, 1.8 / h)) == 1.0       # metres
    assert detect_unit_scale(scale_motion(motion, 175 / h)) == 0.01      # centimetres
    inches = scale_motion(motion, 68 / h)
    assert detect_unit_scale(inches) == pytest.approx(HUMAN_HEIGHT / 68)
    mm = scale_motion(motion, 1750 / h)
    assert detect_unit_scale(mm) == pytest.approx(HUMAN_HEIGHT / 1750)


def test_cmu_beside_a_centimetre_skeleton_is_the_same_size(data_dir):
    from engine.demo.bonemesh import bone_mesh_scene

    scene = bone_mesh_scene([load_bvh(data_dir / "bvh" / "cmu_01_01.bvh"),
                             load_bvh(data_dir / "bvh" / "mixamo_freebvh.bvh")])
    heights = []
    for ch in scene.characters:
        lo, hi = ch.bounds()
        heights.append(hi[1] - lo[1])
    assert max(heights) / min(heights) < 1.5


def test_a_model_three_times_off_its_skeleton_is_warned_with_both_sizes(data_dir):
    spider = data_dir / "obj" / "spider" / "spider.obj"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from engine.commands._scene_args import scene_from_args

        class Args:
            files = [str(spider), str(data_dir / "bvh" / "cmu_01_01.bvh")]
            unit_scale = "auto"
            spacing = None

        scene_from_args(Args())
    sizes = [str(w.message) for w in caught if issubclass(w.category, LoadWarning)
             and "tall" in str(w.message)]
    assert len(sizes) == 1
    assert "spider.obj" in sizes[0] and "cmu_01_01.bvh" in sizes[0]
    assert "79.74" in sizes[0] and "25.65" in sizes[0]  # both heights

    # a model that fits its skeleton is not warned about
    mixamo = data_dir / "bvh" / "mixamo_freebvh.bvh"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")

        class Fits:
            files = [str(spider), str(mixamo)]
            unit_scale = "auto"
            spacing = None

        scene_from_args(Fits())
    assert not [w for w in caught if "tall" in str(w.message)]
