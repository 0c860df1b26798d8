"""Drawing less without changing the picture: back-face and frustum culling.

The decisions are tested on plain arrays first (closed and outward surfaces,
frustum planes, runs); then the renderer: a camera sweep around and inside the
demo and a crowd, each view rendered with culling and without, must give the
same pixels.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.demo import meshkit
from engine.gpu.camera import Camera
from engine.gpu.culling import closed_outward, frustum_planes, runs, spheres_visible

# -- closed, consistently wound, outward ------------------------------------------------


def _box():
    piece = meshkit.box((0.0, 0.0, 0.0), (1.0, 2.0, 3.0))
    return piece.positions, piece.triangles


def test_a_closed_box_wound_outward_may_be_culled():
    p, t = _box()
    assert closed_outward(p, t)


def test_an_inside_out_box_may_not():
    p, t = _box()
    assert not closed_outward(p, t[:, ::-1])


def test_an_open_box_may_not():
    p, t = _box()
    assert not closed_outward(p, t[2:])


def test_one_flipped_triangle_makes_the_winding_inconsistent():
    p, t = _box()
    t = t.copy()
    t[0] = t[0, ::-1]
    assert not closed_outward(p, t)


def test_a_plane_may_not_and_a_doubled_surface_may_not():
    cells = [c for _, c in meshkit.grid(-1, -1, 1, 1, 2, 2)]
    p = np.concatenate([c.positions for c in cells])
    t = np.concatenate([c.triangles + 4 * i for i, c in enumerate(cells)])
    assert not closed_outward(p, t)
    bp, bt = _box()
    assert not closed_outward(bp, np.concatenate([bt, bt]))  # every edge used twice


def test_smooth_pieces_and_two_of_them_together_may_be_culled():
    a = meshkit.sphere((0.0, 0.0, 0.0), 1.0, segments=16, rings=8)
    b = meshkit.box((3.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    p = np.concatenate([a.positions, b.positions])
    t = np.concatenate([a.triangles, b.triangles + len(a.positions)])
    assert closed_outward(p, t)


def test_a_mirror_turns_a_closed_piece_inside_out():
    p, t = _box()
    assert not closed_outward(p * np.array([-1.0, 1.0, 1.0]), t)


# -- the frustum ----------------------------------------------------------------------------


def test_frustum_planes_keep_what_projects_inside_and_drop_what_does_not():
    cam = Camera()
    cam.look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0))
    cam.near, cam.far = 0.5, 20.0
    vp = cam.view_projection(16 / 9)
    planes = frustum_planes(vp)
    rng = np.random.default_rng(3)
    pts = rng.uniform(-25, 25, (4000, 3))
    clip = np.c_[pts, np.ones(len(pts))] @ vp.T
    inside = np.all(np.abs(clip[:, :3]) <= clip[:, 3:4], axis=1) & (clip[:, 3] > 0)
    got = spheres_visible(planes, pts, np.zeros(len(pts)))
    assert np.array_equal(got, inside)
    assert inside.sum() > 50  # the sample did reach inside


def test_a_sphere_that_reaches_into_the_view_is_kept():
    cam = Camera()
    cam.look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0))
    cam.near, cam.far = 0.5, 20.0
    planes = frustum_planes(cam.view_projection(1.0))
    # just behind the eye: outside, unless its radius reaches past the near plane
    centre = np.array([[0.0, 0.0, 5.2]])
    assert not spheres_visible(planes, centre, np.array([0.5]))[0]
    assert spheres_visible(planes, centre, np.array([0.8]))[0]


def test_runs_of_a_mask():
    starts, stops = runs(np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], bool))
    assert starts.tolist() == [0, 3, 6] and stops.tolist() == [2, 4, 9]
    assert [len(a) for a in runs(np.zeros(4, bool))] == [0, 0]


# -- the renderer: culled == unculled, everywhere -----------------------------------------

SWEEP_SIZE = (320, 180)


def _sweep(extent: float, height: float):
    """(eye, target) pairs: around the scene, above it, and inside it at eye height,
    looking every way (never inside a closed piece: eyes stand between them)."""
    views = []
    for k in range(8):  # around, from outside
        a = 2 * math.pi * k / 8
        views.append(((extent * math.cos(a), height, extent * math.sin(a)), (0.0, 1.0, 0.0)))
    views.append(((0.3, 3.0 * extent, 0.4), (0.0, 0.0, 0.0)))  # from above
    for k in range(8):  # inside, at eye height, turning round
        a = 2 * math.pi * k / 8 + 0.3
        eye = np.array([0.35 * extent * math.cos(1.3 * k), 1.6, 0.35 * extent * math.sin(1.3 * k)])
        views.append((tuple(eye), tuple(eye + [4 * math.cos(a), -0.6, 4 * math.sin(a)])))
    views.append(((0.2, 0.05, 13.0), (0.0, 1.5, 0.0)))  # at the ground, looking up
    return views


def _eye_distance(r, depth: np.ndarray) -> np.ndarray:
    """(H, W) distance from the eye of what each pixel shows (inf: nothing)."""
    h, w = depth.shape
    ys, xs = np.mgrid[0:h, 0:w]
    ndc = np.stack([(xs + 0.5) / w * 2 - 1, 1 - (ys + 0.5) / h * 2, depth * 2.0 - 1.0,
                    np.ones_like(depth)], axis=-1)
    world = ndc @ np.linalg.inv(r.camera.view_projection(w / h)).T
    dist = np.linalg.norm(world[..., :3] / world[..., 3:] - r.camera.eye, axis=-1)
    return np.where(depth < 1.0, dist, np.inf)


def _culled_vs_unculled(ctx, scene, views, near=0.05):
    """Render every view with culling and without; returns the fractions drawn.

    Pixels must agree within one level, except where a back face and the front
    face it shares an edge with come out at the same depth (interpolated to
    within rounding) and the back face won the tie in the unculled image: there
    the pixel shows the same surface, at the same distance (to 0.1%: 2 cm at 20 m), and
    culling only removes a speck of the wrong side's shading. Any pixel that
    culling dropped (a part culled that was in view) would show something
    farther away, or the clear colour.
    """
    from engine.gpu.render import SceneRenderer

    r = SceneRenderer(ctx, scene, SWEEP_SIZE, samples=0)
    drawn = []
    try:
        for eye, target in views:
            r.camera.look_at(eye, target, (0.0, 1.0, 0.0))
            r.camera.near, r.camera.far = near, 400.0
            r.culling = False
            full = r.render_image().astype(np.int16)
            full_at = _eye_distance(r, r.read_depth())
            assert r.stats["drawn"] == r.stats["submitted"]
            r.culling = True
            culled = r.render_image().astype(np.int16)
            culled_at = _eye_distance(r, r.read_depth())
            drawn.append(r.stats["drawn"] / r.stats["submitted"])
            off = np.abs(full - culled).max(axis=2) > 1
            assert off.mean() < 5e-4, f"view from {eye}: {off.sum()} pixels differ"
            assert np.all(np.isfinite(culled_at[off])), f"view from {eye}: a hole"
            gap = np.abs(full_at[off] - culled_at[off]) / culled_at[off]
            assert np.all(gap < 1e-3), f"view from {eye}: a surface lost ({gap.max():.2g})"
    finally:
        r.release()
    return drawn


@pytest.mark.gl
def test_culling_changes_no_pixel_around_and_inside_the_demo(ctx):
    from engine.demo import build_demo_scene

    scene = build_demo_scene()
    scene.advance(1.3)
    drawn = _culled_vs_unculled(ctx, scene, _sweep(22.0, 4.0))
    # and it did draw less: views from inside leave most of the scene behind the eye
    assert min(drawn) < 0.6


@pytest.mark.gl
def test_culling_changes_no_pixel_in_a_crowd(ctx):
    from engine.demo.crowd import build_crowd

    scene = build_crowd(30).scene()
    scene.advance(0.7)
    drawn = _culled_vs_unculled(ctx, scene, _sweep(20.0, 6.0))
    assert min(drawn) < 0.6


@pytest.mark.gl
def test_closed_parts_are_culled_and_open_ones_stay_two_sided(ctx):
    from engine.demo import build_demo_scene
    from engine.gpu.render import SceneRenderer

    scene = build_demo_scene(detail=0.5)
    r = SceneRenderer(ctx, scene, SWEEP_SIZE, samples=0)
    try:
        by_material: dict[str, set[bool]] = {}
        for d in r.draw_list.opaque:
            by_material.setdefault(d.material.name, set()).add(d.cull)
    finally:
        r.release()
    for name in ("skin", "shirt", "pants", "shoes", "marble", "stone", "wood"):
        assert by_material[name] == {True}, name  # the demo's pieces are all closed
    for name in ("tile_light", "tile_dark", "lawn"):
        assert by_material[name] == {False}, name  # the ground is a plane


@pytest.mark.gl
def test_a_view_away_from_everything_draws_nothing_and_shows_the_clear(ctx):
    from engine.demo import build_demo_scene
    from engine.gpu.render import SceneRenderer

    scene = build_demo_scene(detail=0.5)
    r = SceneRenderer(ctx, scene, SWEEP_SIZE, samples=0)
    try:
        r.camera.look_at((0.0, 80.0, 0.0), (0.0, 120.0, 0.01))  # up into the sky
        r.camera.near, r.camera.far = 0.1, 30.0
        image = r.render_image()
        assert r.stats["drawn"] == 0 and r.stats["submitted"] == scene.num_triangles
        r.culling = False
        assert np.array_equal(r.render_image(), image)
    finally:
        r.release()


@pytest.mark.gl
def test_the_untextured_program_gives_the_textured_programs_pixels(ctx):
    from engine.demo import build_demo_scene
    from engine.gpu.render import SceneRenderer

    scene = build_demo_scene(detail=0.5)
    scene.advance(0.4)
    r = SceneRenderer(ctx, scene, SWEEP_SIZE, samples=0)
    try:
        r.camera.look_at((0.0, 3.9, 12.0), (0.0, 1.0, 0.0))
        r.shader_variants = False  # every material samples (a white texture where none)
        one = r.render_image()
        r.shader_variants = True
        assert np.array_equal(r.render_image(), one)
    finally:
        r.release()


@pytest.mark.gl
def test_wireframe_keeps_back_edges_culling_or_not(ctx):
    from engine.demo import build_demo_scene
    from engine.gpu.render import SceneRenderer

    scene = build_demo_scene(detail=0.5)
    scene.advance(0.4)
    r = SceneRenderer(ctx, scene, SWEEP_SIZE, samples=0)
    try:
        r.camera.look_at((0.0, 3.9, 12.0), (0.0, 1.0, 0.0))
        r.camera.near, r.camera.far = 0.1, 150.0
        r.wireframe = True
        r.culling = False
        full = r.render_image()
        r.culling = True  # back faces' edges show through a wireframe: none culled
        assert np.array_equal(r.render_image(), full)
    finally:
        r.release()
