"""The weighted compute variant (LBS and DQS) read back against the numpy path and float64."""

from __future__ import annotations

import numpy as np
import pytest
from test_gpu_skin import random_layout, random_rigid
from test_weighted import make_model

from engine.formats.errors import LoadWarning
from engine.gpu.skin import SkinPass
from engine.skinning.weighted import WeightedSkinner, build_weighted_layout

pytestmark = pytest.mark.gl


def random_weighted(rng: np.random.Generator, nv: int, nj: int, k: int):
    p = rng.uniform(-20, 20, (nv, 3))
    n = rng.normal(size=(nv, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    model = make_model(p, np.zeros((0, 3)), n)
    j = np.stack([rng.choice(nj + 1, k, replace=False) for _ in range(nv)])
    w = rng.uniform(0, 1, (nv, k)) ** 2
    w[rng.uniform(size=(nv, k)) < 0.3] = 0.0  # some unused influences
    return build_weighted_layout(model, j, w, nj, max_influences=8 if k > 4 else 4)


def lbs_reference(layout, pal):
    m = np.einsum("vk,nvkij->nvij", layout.weights.astype(np.float64),
                  pal.astype(np.float64)[:, layout.joints.astype(np.int64)])
    p = np.einsum("nvij,vj->nvi", m[..., :3, :3], layout.rest_positions.astype(np.float64))
    p += m[..., :3, 3]
    n = np.einsum("nvij,vj->nvi", m[..., :3, :3], layout.rest_normals.astype(np.float64))
    return p, n / np.linalg.norm(n, axis=-1, keepdims=True)


@pytest.mark.parametrize("k", [4, 8])
def test_weighted_lbs_and_dqs_match_numpy_across_batches(ctx, k):
    rng = np.random.default_rng(11 + k)
    layouts = [random_weighted(rng, 700, 9, k), random_weighted(rng, 130, 4, min(k, 4)),
               random_layout(rng, 257, 3)]  # a rigid batch in the same dispatch
    counts = [3, 2, 2]
    methods = ["lbs", "dqs", "lbs"]
    skin = SkinPass(ctx, layouts, counts, methods=methods)
    try:
        assert skin.weighted and skin.influences == k
        skin.fill_output(0x7FC00000)
        pals = [random_rigid(rng, (n, lay.num_slots), scale=1.3).astype(np.float32)
                for lay, n in zip(layouts, counts, strict=True)]
        skin.run(pals)
        for b in range(2):
            cpu = WeightedSkinner(layouts[b], counts[b], methods[b])
            cpu.skin(pals[b])
            extent = np.ptp(cpu.positions.reshape(-1, 3), axis=0).max()
            assert np.abs(skin.read_positions(b) - cpu.positions).max() <= 1e-5 * extent
            assert np.abs(skin.read_normals(b) - cpu.normals).max() <= 1e-5
        p_ref, n_ref = lbs_reference(layouts[0], pals[0])
        extent = np.ptp(p_ref.reshape(-1, 3), axis=0).max()
        assert np.abs(skin.read_positions(0) - p_ref).max() <= 1e-5 * extent
        assert np.abs(skin.read_normals(0) - n_ref).max() <= 1e-5
        # the rigid batch: weight 1 on its slot
        rigid = layouts[2]
        m = pals[2].astype(np.float64)[:, rigid.bone_index]
        p = np.einsum("nvij,vj->nvi", m[..., :3, :3], rigid.rest_positions.astype(np.float64))
        p += m[..., :3, 3]
        assert np.abs(skin.read_positions(2) - p).max() <= 1e-5 * np.ptp(p, axis=1).max()
    finally:
        skin.release()


def test_dqs_instance_with_scale_falls_back_to_lbs_on_the_gpu(ctx):
    rng = np.random.default_rng(21)
    lay = random_weighted(rng, 300, 5, 4)
    skin = SkinPass(ctx, [lay], [2], methods=["dqs"], names=["squashed"])
    try:
        pal = random_rigid(rng, (2, lay.num_slots)).astype(np.float32)
        pal[1, :, :3, 0] *= 2.0  # instance 1: non-uniform scale
        with pytest.warns(LoadWarning, match="squashed.*falls back"):
            skin.run([pal])
        p_lbs, _ = lbs_reference(lay, pal)
        dq = WeightedSkinner(lay, 1, "dqs")
        dq.skin(pal[:1])
        got = skin.read_positions(0)
        extent = np.ptp(p_lbs.reshape(-1, 3), axis=0).max()
        assert np.abs(got[1] - p_lbs[1]).max() <= 1e-5 * extent
        assert np.abs(got[0] - dq.positions[0]).max() <= 1e-5 * extent
        # and back to DQS once the scale is gone
        pal[1] = random_rigid(rng, (lay.num_slots,)).astype(np.float32)
        skin.run([pal])
        dq2 = WeightedSkinner(lay, 2, "dqs")
        dq2.skin(pal)
        assert np.abs(skin.read_positions(0) - dq2.positions).max() <= 1e-5 * extent
    finally:
        skin.release()
