"""Compute pass read-back against float64 references (numbers before pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.formats.model import Part
from engine.gpu.skin import SkinPass, pack_normals, unpack_normals
from engine.skinning.layout import RigidLayout, SkinLayout

pytestmark = pytest.mark.gl

NAN_WORD = 0x7FC00000


def random_layout(rng: np.random.Generator, num_vertices: int, num_joints: int) -> SkinLayout:
    """A slot-contiguous layout with random rest vertices (no triangles needed here)."""
    slot = np.sort(rng.integers(0, num_joints + 1, num_vertices)).astype(np.uint32)
    normals = rng.normal(size=(num_vertices, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    starts = np.searchsorted(slot, np.arange(num_joints + 1), side="left")
    stops = np.searchsorted(slot, np.arange(num_joints + 1), side="right")
    return RigidLayout(
        rest_positions=rng.uniform(-50, 50, (num_vertices, 3)).astype(np.float32),
        rest_normals=normals.astype(np.float32),
        uvs=np.zeros((num_vertices, 2), np.float32),
        bone_index=slot,
        bone_ranges=np.stack([starts, stops], 1).astype(np.int64),
        triangles=np.zeros((0, 3), np.uint32),
        parts=[Part("default", 0, 0)],
        vertex_source=np.arange(num_vertices),
        num_joints=num_joints,
    )


def random_rigid(rng: np.random.Generator, shape: tuple[int, ...], scale: float = 1.0):
    """(*shape, 4, 4) float64 rigid transforms (rotation, translation), times ``scale``."""
    q = rng.normal(size=(*shape, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.zeros((*shape, 4, 4))
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )
    for i, row in enumerate(rows):
        m[..., i, :3] = np.stack(row, -1)
    m[..., :3, :3] *= scale
    m[..., :3, 3] = rng.uniform(-100, 100, (*shape, 3))
    m[..., 3, 3] = 1
    return m


def reference_absolute(layout: SkinLayout, palettes: np.ndarray):
    """float64: positions (N, V, 3) = S v, normals = normalise(R n)."""
    m = palettes.astype(np.float64)[:, layout.bone_index]  # (N, V, 4, 4)
    p = np.einsum("nvij,vj->nvi", m[..., :3, :3], layout.rest_positions.astype(np.float64))
    p += m[..., :3, 3]
    n = np.einsum("nvij,vj->nvi", m[..., :3, :3], layout.rest_normals.astype(np.float64))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return p, n


@pytest.mark.parametrize("options", [{}, {"palette_texture": False},
                                     {"packed_normals": True}])
def test_absolute_matches_float64_reference_across_batches(ctx, options):
    # {}: palette and rest data read as texel fetches; palette_texture=False: the SSBOs
    rng = np.random.default_rng(1)
    layouts = [random_layout(rng, 1000, 7), random_layout(rng, 333, 3)]
    counts = [3, 2]
    skin = SkinPass(ctx, layouts, counts, **options)
    try:
        assert skin.palette_texture == options.get("palette_texture", True)
        pals = [random_rigid(rng, (n, lay.num_slots), scale=1.5)
                for lay, n in zip(layouts, counts, strict=True)]
        skin.run([p.astype(np.float32) for p in pals])
        for b, lay in enumerate(layouts):
            p_ref, n_ref = reference_absolute(lay, pals[b])
            extent = np.ptp(p_ref.reshape(-1, 3), axis=0).max()
            assert np.abs(skin.read_positions(b) - p_ref).max() <= 1e-5 * extent
            tol = 4e-3 if options.get("packed_normals") else 1e-5
            assert np.abs(skin.read_normals(b) - n_ref).max() <= tol
    finally:
        skin.release()


@pytest.mark.parametrize("workgroup_size", [1, 32, 64, 256])
def test_poisoned_output_is_fully_written(ctx, workgroup_size):
    rng = np.random.default_rng(2)
    layouts = [random_layout(rng, 517, 5), random_layout(rng, 64, 2), random_layout(rng, 1, 1)]
    counts = [2, 3, 1]
    skin = SkinPass(ctx, layouts, counts, workgroup_size=workgroup_size)
    try:
        skin.fill_output(NAN_WORD)
        pals = [random_rigid(rng, (n, lay.num_slots)).astype(np.float32)
                for lay, n in zip(layouts, counts, strict=True)]
        skin.run(pals)
        raw = np.frombuffer(skin.output.read(), np.float32)
        assert raw.size == skin.num_vertices * 6
        assert np.isfinite(raw).all()
        for b, lay in enumerate(layouts):
            p_ref, _ = reference_absolute(lay, pals[b])
            np.testing.assert_allclose(skin.read_positions(b), p_ref, atol=1e-3)
    finally:
        skin.release()


@pytest.mark.parametrize("palette_texture", [True, False])
def test_incremental_applies_increments_in_place_with_the_seeds_normal_rule(ctx,
                                                                           palette_texture):
    rng = np.random.default_rng(3)
    lay = random_layout(rng, 400, 4)
    skin = SkinPass(ctx, [lay], [2], palette_texture=palette_texture)
    try:
        p0 = rng.uniform(-10, 10, (2, lay.num_vertices, 3))
        n0 = rng.normal(size=(2, lay.num_vertices, 3))
        n0 /= np.linalg.norm(n0, axis=-1, keepdims=True)
        skin.write_vertices(0, p0, n0)
        p, n = p0.copy(), n0.copy()
        for _ in range(5):
            inc = random_rigid(rng, (2, lay.num_slots))
            inc[..., :3, 3] *= 0.01
            skin.run([inc.astype(np.float32)], form="incremental")
            m = inc.astype(np.float32).astype(np.float64)[:, lay.bone_index]
            tip = p + n
            p = np.einsum("nvij,nvj->nvi", m[..., :3, :3], p) + m[..., :3, 3]
            n = np.einsum("nvij,nvj->nvi", m[..., :3, :3], tip) + m[..., :3, 3] - p
        assert np.abs(skin.read_positions(0) - p).max() <= 1e-5 * 20
        assert np.abs(skin.read_normals(0) - n).max() <= 1e-5
    finally:
        skin.release()


def test_packed_normals_round_trip_and_skin(ctx):
    rng = np.random.default_rng(4)
    n = rng.normal(size=(1000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.abs(unpack_normals(pack_normals(n)) - n).max() <= 0.5 / 511 + 1e-7
    lay = random_layout(rng, 300, 3)
    skin = SkinPass(ctx, [lay], [2], packed_normals=True)
    try:
        pal = random_rigid(rng, (2, lay.num_slots))
        skin.run([pal.astype(np.float32)])
        p_ref, n_ref = reference_absolute(lay, pal)
        assert np.abs(skin.read_positions(0) - p_ref).max() <= 1e-5 * 200
        assert np.abs(skin.read_normals(0) - n_ref).max() <= 4e-3
    finally:
        skin.release()


def test_bad_arguments_name_themselves(ctx):
    rng = np.random.default_rng(5)
    lay = random_layout(rng, 10, 1)
    with pytest.raises(ValueError, match="counts"):
        SkinPass(ctx, [lay], [1, 2])
    skin = SkinPass(ctx, [lay], [1])
    try:
        with pytest.raises(ValueError, match=r"palettes\[0\]"):
            skin.upload_palettes([np.zeros((2, 2, 4, 4), np.float32)])
        with pytest.raises(ValueError, match="form"):
            skin.dispatch("relative")
        with pytest.raises(ValueError, match="positions"):
            skin.write_vertices(0, np.zeros((1, 9, 3)), np.zeros((1, 10, 3)))
    finally:
        skin.release()


@pytest.mark.parametrize("weighted", [False, True])
def test_a_gpu_vertex_order_is_invisible_to_readers_and_writers(ctx, weighted):
    """With ``orders`` the pass keeps vertices in another order on the GPU; what it
    skins, reads back and takes from the CPU path is in the layout's order."""
    from engine.skinning.weighted import rigid_as_weighted

    rng = np.random.default_rng(7)
    layouts = [random_layout(rng, 700, 6), random_layout(rng, 130, 2)]
    if weighted:
        layouts = [rigid_as_weighted(lay, 4) for lay in layouts]
    counts = [3, 2]
    orders = [rng.permutation(700), None]
    pals = [random_rigid(rng, (n, lay.num_slots)).astype(np.float32)
            for lay, n in zip(layouts, counts, strict=True)]
    plain = SkinPass(ctx, layouts, counts)
    moved = SkinPass(ctx, layouts, counts, orders=orders)
    try:
        plain.run(pals)
        moved.run(pals)
        for b in range(2):
            np.testing.assert_array_equal(moved.read_positions(b), plain.read_positions(b))
            np.testing.assert_array_equal(moved.read_normals(b), plain.read_normals(b))
        # on the GPU the first batch really is permuted
        raw = np.frombuffer(moved.output.read(size=700 * 24), np.float32).reshape(700, 6)
        np.testing.assert_array_equal(raw[:, :3], plain.read_positions(0)[0][orders[0]])
        p = rng.normal(size=(3, 700, 3)).astype(np.float32)
        n = rng.normal(size=(3, 700, 3)).astype(np.float32)
        moved.write_vertices(0, p, n)
        np.testing.assert_array_equal(moved.read_positions(0), p)
        np.testing.assert_array_equal(moved.read_normals(0), n)
    finally:
        plain.release()
        moved.release()


@pytest.mark.parametrize("workgroup_size", [1, 64, 100])
def test_needed_prefixes_skin_those_vertices_and_leave_the_rest(ctx, workgroup_size):
    rng = np.random.default_rng(8)
    layouts = [random_layout(rng, 517, 5), random_layout(rng, 64, 2)]
    counts = [4, 2]
    order = rng.permutation(517)
    skin = SkinPass(ctx, layouts, counts, workgroup_size=workgroup_size,
                    orders=[order, None])
    try:
        full_groups = skin.num_groups
        skin.fill_output(NAN_WORD)
        needed = [np.array([0, 517, 1, 200]), np.array([64, 0])]
        skin.set_needed(needed)
        assert skin.partial and skin.num_active_groups < full_groups
        pals = [random_rigid(rng, (n, lay.num_slots)).astype(np.float32)
                for lay, n in zip(layouts, counts, strict=True)]
        skin.run(pals)
        for b, lay in enumerate(layouts):
            p_ref, _ = reference_absolute(lay, pals[b].astype(np.float64))
            got = skin.read_positions(b)
            gpu_order = order if b == 0 else np.arange(lay.num_vertices)
            for i, need in enumerate(needed[b]):
                done = gpu_order[:need]     # layout vertices that are GPU vertices < need
                left = gpu_order[need:]
                np.testing.assert_allclose(got[i, done], p_ref[i, done], atol=1e-3)
                assert np.isnan(got[i, left]).all()
        # all again: every vertex skinned
        skin.set_needed(None)
        assert not skin.partial and skin.num_active_groups == full_groups
        skin.dispatch()
        for b, lay in enumerate(layouts):
            p_ref, _ = reference_absolute(lay, pals[b].astype(np.float64))
            np.testing.assert_allclose(skin.read_positions(b), p_ref, atol=1e-3)
        # the incremental form always runs every vertex
        skin.set_needed([np.zeros(4, np.int64), np.zeros(2, np.int64)])
        assert skin.num_active_groups == 0
        skin.dispatch("incremental")
        assert skin.num_active_groups == full_groups
    finally:
        skin.release()


def test_orders_and_needed_are_checked(ctx):
    rng = np.random.default_rng(9)
    lay = random_layout(rng, 50, 2)
    with pytest.raises(ValueError, match="permutation"):
        SkinPass(ctx, [lay], [1], orders=[np.zeros(50, np.int64)])
    with pytest.raises(ValueError, match="slot_groups"):
        SkinPass(ctx, [lay], [1], orders=[np.arange(50)], slot_groups=True)
    skin = SkinPass(ctx, [lay], [2])
    try:
        with pytest.raises(ValueError, match="needed"):
            skin.set_needed([np.zeros(3, np.int64)])
    finally:
        skin.release()
