"""Morph targets in the compute pass (``MORPH 1``): the morphed, skinned vertices read
back against the numpy path (apply_morph, then linear blend / DQS), per instance with
its own weights, only the active targets blended, with a vertex order and a partial
dispatch; and a real file (AnimatedMorphCube, a skinned morph document)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from test_gpu_weighted import lbs_reference, random_weighted

from engine.asset import MorphTargets
from engine.gpu.skin import SkinPass
from engine.skinning.morph import apply_morph, morphed_layout
from engine.skinning.weighted import skin_weighted

pytestmark = pytest.mark.gl
DATA = Path(__file__).parent / "data" / "gltf"


def random_morph(rng, nv: int, t: int) -> MorphTargets:
    return MorphTargets(names=tuple(f"t{i}" for i in range(t)),
                        positions=rng.normal(0, 2, (t, nv, 3)).astype(np.float32),
                        normals=rng.normal(0, 0.3, (t, nv, 3)).astype(np.float32),
                        default_weights=np.zeros(t))


def reference(layout, morph, weights, pal):
    ml = morphed_layout(layout, morph, weights)
    return lbs_reference(ml, pal[None])


@pytest.mark.parametrize("k", [4, 8])
def test_morphed_instances_match_numpy(ctx, k):
    rng = np.random.default_rng(5 + k)
    lay_a = random_weighted(rng, 300, 9, k)
    lay_b = random_weighted(rng, 90, 3, min(k, 4))
    morph_a = random_morph(rng, lay_a.num_vertices, 5)
    counts = [3, 2]
    order = rng.permutation(lay_a.num_vertices)
    sp = SkinPass(ctx, [lay_a, lay_b], counts, morphs=[morph_a, None], orders=[order, None])
    try:
        assert sp.morphing
        weights = np.array([[0.0, 0.5, 0.0, -1.0, 0.0],  # two active targets
                            [0.0, 0.0, 0.0, 0.0, 0.0],   # none: the rest pose
                            [1.0, 1.0, 0.25, 2.0, -0.5]])
        sp.set_morph_weights(0, weights)
        pals = [np.tile(np.eye(4, dtype=np.float32), (n, lay.num_slots, 1, 1))
                for n, lay in zip(counts, [lay_a, lay_b], strict=True)]
        for pal in pals:
            pal[:, :, :3, 3] = rng.uniform(-3, 3, pal.shape[:2] + (3,))
        sp.run(pals)
        for f in range(2):  # and again after the weights change
            got = sp.read_positions(0).reshape(counts[0], -1, 3)
            normals = sp.read_normals(0).reshape(counts[0], -1, 3)
            for i in range(counts[0]):
                p, n = reference(lay_a, morph_a, weights[i], pals[0][i])
                extent = np.ptp(p[0], axis=0).max()
                assert np.abs(got[i] - p[0]).max() <= 2e-6 * extent, (f, i)
                assert np.abs(normals[i] - n[0]).max() <= 2e-5
            got_b = sp.read_positions(1).reshape(counts[1], -1, 3)
            p, _ = lbs_reference(lay_b, pals[1])
            assert np.abs(got_b - p).max() <= 2e-6 * np.ptp(p[0], axis=0).max()
            weights = weights[::-1].copy()
            sp.set_morph_weights(0, weights)
            sp.dispatch()
        # a partial dispatch keeps each group's instance
        sp.set_needed([np.array([300, 0, 150]), np.array([90, 90])])
        sp.dispatch()
        got = sp.read_positions(0).reshape(counts[0], -1, 3)
        p, _ = reference(lay_a, morph_a, weights[2], pals[0][2])
        first = order.argsort()[:150]  # the layout vertices of GPU positions 0..149
        np.testing.assert_allclose(got[2][first], p[0][first], atol=2e-6 * np.ptp(p[0]))
    finally:
        sp.release()


def test_weights_of_the_wrong_shape_are_refused(ctx):
    rng = np.random.default_rng(3)
    lay = random_weighted(rng, 40, 4, 4)
    sp = SkinPass(ctx, [lay], [2], morphs=[random_morph(rng, lay.num_vertices, 3)])
    try:
        with pytest.raises(ValueError, match=r"weights: expected \(2, 3\)"):
            sp.set_morph_weights(0, np.zeros((2, 4)))
        with pytest.raises(ValueError, match="not finite"):
            sp.set_morph_weights(0, [np.nan, 0, 0])
    finally:
        sp.release()
    with pytest.raises(ValueError, match=r"expected \(T, 40, 3\)"):
        SkinPass(ctx, [lay], [1], morphs=[random_morph(rng, 41, 2)])


@pytest.mark.parametrize("name", ["morph/AnimatedMorphCube.gltf", "RiggedFigure.gltf"])
def test_a_real_file_morphs_on_the_gpu_as_bake_does(ctx, name):
    from engine.formats.gltf import load_gltf
    from engine.pipeline.bake import bake_gltf
    from engine.skinning.weighted import build_weighted_layout

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        asset = load_gltf(DATA / name)
        baked = bake_gltf(str(DATA / name), (0, 120, 17), 30.0)
    p = asset.palette_nodes.shape[0]
    lay = build_weighted_layout(asset.model, asset.joints, asset.weights, p)
    morph = asset.morph
    sp = SkinPass(ctx, [lay], [1], morphs=[morph])
    try:
        clip = asset.clips[0]
        for f, t in enumerate(baked["times"]):
            tc = float(t) % clip.end  # three.js's LoopRepeat: absolute time, period = end
            pal = np.tile(np.eye(4, dtype=np.float32), (1, p + 1, 1, 1))
            pal[0, :p] = asset.skin_matrices(clip, tc)
            if morph is not None:
                sp.set_morph_weights(0, asset.morph_weights(clip, tc))
            sp.run([pal])
            got = sp.read_positions(0)
            extent = np.ptp(baked["positions"][f], axis=0).max()
            assert np.abs(got - baked["positions"][f]).max() <= 1e-5 * extent, f
    finally:
        sp.release()


def test_apply_morph_blends_only_the_active_targets():
    rng = np.random.default_rng(1)
    m = random_morph(rng, 10, 3)
    base = np.zeros((10, 3), np.float32)
    nrm = np.tile(np.float32([0, 0, 1]), (10, 1))
    p, n = apply_morph(base, nrm, m, [0.0, 2.0, 0.0])
    np.testing.assert_allclose(p, 2.0 * m.positions[1], rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-6)
    p0, n0 = apply_morph(base, nrm, m, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(p0, base)
    with pytest.raises(ValueError, match="expected 3 morph weights"):
        apply_morph(base, nrm, m, [1.0])
    assert skin_weighted  # the numpy path the GPU is compared with
