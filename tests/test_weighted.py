"""Weighted skinning (LBS and DQS) against float64 formulas written here."""

from __future__ import annotations

import numpy as np
import pytest

from engine.formats.errors import LoadWarning
from engine.formats.model import Material, Model, Part
from engine.skinning.weighted import WeightedSkinner, build_weighted_layout, skin_weighted


def make_model(positions: np.ndarray, triangles: np.ndarray,
               normals: np.ndarray | None = None) -> Model:
    p = np.asarray(positions, np.float32)
    n = np.zeros_like(p) if normals is None else np.asarray(normals, np.float32)
    if normals is None:
        n[:, 2] = 1.0
    t = np.asarray(triangles, np.uint32).reshape(-1, 3)
    return Model(positions=p, normals=n, uvs=np.zeros((len(p), 2), np.float32), triangles=t,
                 groups={"all": np.arange(len(t))}, group_sets=[("all",)],
                 triangle_group_set=np.zeros(len(t), np.int32),
                 materials={"default": Material("default")}, parts=[Part("default", 0, len(t))])


def tube(n_along: int = 21, n_around: int = 16, radius: float = 0.3,
         length: float = 2.0) -> tuple[Model, np.ndarray]:
    """A tube along x from 0 to ``length``; returns the model and each ring's x."""
    x = np.linspace(0.0, length, n_along)
    a = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    X, A = np.meshgrid(x, a, indexing="ij")
    p = np.stack([X, radius * np.cos(A), radius * np.sin(A)], -1).reshape(-1, 3)
    nrm = np.stack([np.zeros_like(A), np.cos(A), np.sin(A)], -1).reshape(-1, 3)
    tris = []
    for i in range(n_along - 1):
        for j in range(n_around):
            a0, a1 = i * n_around + j, i * n_around + (j + 1) % n_around
            b0, b1 = a0 + n_around, a1 + n_around
            tris += [(a0, a1, b1), (a0, b1, b0)]
    return make_model(p, np.array(tris), nrm), p[:, 0]


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def two_bone_weights(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w1 = np.clip(x - 0.5, 0.0, 1.0)  # 0 up to x = 0.5, 1 from x = 1.5
    joints = np.tile([0, 1], (x.shape[0], 1))
    return joints, np.stack([1 - w1, w1], 1)


def palette(*mats: np.ndarray) -> np.ndarray:
    """(S, 4, 4) float32 with the static slot (identity) appended."""
    return np.array([*mats, np.eye(4)], np.float32)


@pytest.mark.parametrize("angle", [np.pi * 0.9, np.pi * 0.5])
def test_twist_dqs_keeps_volume_lbs_collapses(angle: float) -> None:
    model, x = tube()
    j, w = two_bone_weights(x.astype(np.float64))
    layout = build_weighted_layout(model, j, w, num_joints=2)
    pal = palette(np.eye(4), rot_x(angle))
    p64 = model.positions.astype(np.float64)
    r0 = np.hypot(p64[:, 1], p64[:, 2])
    lbs_p, lbs_n = skin_weighted(layout, pal, "lbs")
    dqs_p, dqs_n = skin_weighted(layout, pal, "dqs")
    w0, w1 = w[:, 0], w[:, 1]
    # LBS, written out: p' = (w0 I + w1 R) p, n' = normalise((w0 I + w1 R) n)
    m = w0[:, None, None] * np.eye(3) + w1[:, None, None] * rot_x(angle)[:3, :3]
    ref_p = np.einsum("vij,vj->vi", m, p64)
    ref_n = np.einsum("vij,vj->vi", m, model.normals.astype(np.float64))
    ref_n /= np.linalg.norm(ref_n, axis=1, keepdims=True)
    assert np.abs(lbs_p - ref_p).max() <= 1e-5
    assert np.abs(lbs_n - ref_n).max() <= 1e-5
    # DQS of two rotations about the same axis through the origin: a rotation about x by
    # phi = 2 atan2(w1 sin(a/2), w0 + w1 cos(a/2)) (the normalised quaternion blend).
    phi = 2 * np.arctan2(w1 * np.sin(angle / 2), w0 + w1 * np.cos(angle / 2))
    c, s = np.cos(phi), np.sin(phi)
    ref_dq = np.stack([p64[:, 0], c * p64[:, 1] - s * p64[:, 2],
                       s * p64[:, 1] + c * p64[:, 2]], 1)
    assert np.abs(dqs_p - ref_dq).max() <= 1e-5
    # behaviours: DQS keeps every ring's radius, LBS shrinks the middle one
    r_dqs = np.hypot(dqs_p[:, 1], dqs_p[:, 2])
    r_lbs = np.hypot(lbs_p[:, 1], lbs_p[:, 2])
    assert np.abs(r_dqs - r0).max() <= 1e-5
    mid = np.isclose(w1, 0.5)
    assert mid.any()
    assert r_lbs[mid].max() <= r0[mid].min() * np.cos(angle / 2) + 1e-5
    assert r_lbs[mid].max() < 0.75 * r0[mid].min()
    np.testing.assert_allclose(np.linalg.norm(dqs_n, axis=1), 1.0, atol=1e-5)


def random_rigid(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = rng.normal(size=3)
    return m


def test_single_influence_matches_the_matrix_both_methods() -> None:
    rng = np.random.default_rng(3)
    model, x = tube(6, 8)
    nv = model.num_vertices
    j = rng.integers(0, 3, size=(nv, 1))
    layout = build_weighted_layout(model, j, np.ones((nv, 1)), num_joints=3)
    mats = [random_rigid(rng) for _ in range(3)]
    pal = palette(*mats)
    p64 = np.c_[model.positions.astype(np.float64), np.ones(nv)]
    ref = np.einsum("vij,vj->vi", np.array(mats)[j[:, 0]], p64)[:, :3]
    for method in ("lbs", "dqs"):
        p, n = skin_weighted(layout, pal, method)
        assert np.abs(p - ref).max() <= 1e-5, method
        ref_n = np.einsum("vij,vj->vi", np.array(mats)[j[:, 0], :3, :3],
                          model.normals.astype(np.float64))
        assert np.abs(n - ref_n).max() <= 1e-5, method


def test_dqs_same_rotation_blends_translations_linearly() -> None:
    rng = np.random.default_rng(5)
    model, x = tube(5, 6)
    nv = model.num_vertices
    a = random_rigid(rng)
    b = a.copy()
    b[:3, 3] += (0.5, -1.0, 2.0)
    w = rng.uniform(0, 1, nv)
    layout = build_weighted_layout(model, np.tile([0, 1], (nv, 1)), np.c_[w, 1 - w], 2)
    p, _ = skin_weighted(layout, palette(a, b), "dqs")
    ref = (model.positions.astype(np.float64) @ a[:3, :3].T
           + w[:, None] * a[:3, 3] + (1 - w)[:, None] * b[:3, 3])
    assert np.abs(p - ref).max() <= 1e-5


def test_dqs_uniform_scale_exact_and_nonuniform_falls_back_with_warning() -> None:
    model, x = tube(11, 8)
    j, w = two_bone_weights(x.astype(np.float64))
    layout = build_weighted_layout(model, j, w, num_joints=2)
    g = np.diag([2.5, 2.5, 2.5, 1.0])
    g[:3, 3] = (1, 2, 3)
    pal = palette(g, g @ rot_x(1.0))
    pal[-1] = g
    p_scaled, _ = skin_weighted(layout, pal, "dqs")
    p_plain, _ = skin_weighted(layout, palette(np.eye(4), rot_x(1.0)), "dqs")
    ref = p_plain.astype(np.float64) * 2.5 + (1, 2, 3)
    assert np.abs(p_scaled - ref).max() <= 1e-5 * 2.5 * 3
    squash = np.diag([1.0, 2.0, 1.0, 1.0])
    pal2 = palette(squash, rot_x(1.0))
    sk = WeightedSkinner(layout, 1, "dqs", name="squashed")
    with pytest.warns(LoadWarning, match="falls back to linear blend"):
        sk.skin(pal2[None])
    lbs_p, _ = skin_weighted(layout, pal2, "lbs")
    np.testing.assert_allclose(sk.positions[0], lbs_p, atol=1e-6)


def test_layout_top4_renormalised_and_instances_independent() -> None:
    rng = np.random.default_rng(9)
    model, _ = tube(4, 5)
    nv = model.num_vertices
    j = np.tile(np.arange(6), (nv, 1))
    w = rng.uniform(0.01, 1, (nv, 6))
    layout = build_weighted_layout(model, j, w, num_joints=6)
    assert layout.joints.shape == (nv, 4)
    np.testing.assert_allclose(layout.weights.sum(1), 1.0, atol=1e-6)
    top = np.sort(w, axis=1)[:, ::-1][:, :4]
    np.testing.assert_allclose(layout.weights, top / top.sum(1, keepdims=True), atol=1e-6)
    mats = [random_rigid(rng) for _ in range(6)]
    pals = np.stack([palette(*mats), palette(*mats[::-1])])
    sk = WeightedSkinner(layout, 2, "lbs")
    sk.skin(pals)
    for i in range(2):
        m = np.einsum("vk,vkij->vij", layout.weights.astype(np.float64),
                      pals[i].astype(np.float64)[layout.joints.astype(np.int64)])
        ref = np.einsum("vij,vj->vi", m, np.c_[model.positions, np.ones(nv)])[:, :3]
        assert np.abs(sk.positions[i] - ref).max() <= 1e-5
    with pytest.raises(ValueError, match="palettes"):
        sk.skin(pals[:1])
