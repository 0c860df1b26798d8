"""The scenes behind the reference images (tests/reference/*.png).

Shared by tests/test_render_reference.py and tests/make_references.py so the
test and the regenerate script draw exactly the same thing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from gpu_scenes import _box_triangles, joint_boxes_model

from engine.formats.model import Material, Model, Part

DATA = Path(__file__).parent / "data"
SIZE = (320, 240)


def boxes_model(boxes, materials) -> Model:
    """``boxes``: list of (material, center, half sizes); one part per material run."""
    pos, nrm, tri, parts = [], [], [], []
    for mat, center, half in boxes:
        corners = _box_triangles(np.asarray(center, float), np.asarray(half, float), np.eye(3))
        if not parts or parts[-1].material != mat:
            parts.append(Part(mat, len(tri), 0))
        parts[-1] = Part(mat, parts[-1].first, parts[-1].count + len(corners))
        for c in corners:
            n = np.cross(c[1] - c[0], c[2] - c[0])
            base = len(pos)
            pos.extend(c)
            nrm.extend([n / np.linalg.norm(n)] * 3)
            tri.append([base, base + 1, base + 2])
    pos = np.asarray(pos, np.float32)
    return Model(
        positions=pos, normals=np.asarray(nrm, np.float32),
        uvs=np.zeros((len(pos), 2), np.float32), triangles=np.asarray(tri, np.uint32),
        groups={"default": np.arange(len(tri))}, group_sets=[("default",)],
        triangle_group_set=np.zeros(len(tri), np.int32), materials=materials, parts=parts,
        source="<boxes>",
    )


def transparent_scene():
    """An opaque red box behind a half-transparent blue one and a faint green one."""
    from engine.scene import Scene

    materials = {
        "red": Material("red", kd=(0.8, 0.1, 0.1), ks=(0.3, 0.3, 0.3), ns=40),
        "glass": Material("glass", kd=(0.1, 0.2, 0.9), d=0.5),
        "mist": Material("mist", kd=(0.1, 0.9, 0.2), d=0.25, ke=(0.05, 0.1, 0.05)),
    }
    model = boxes_model([
        ("red", (0.0, 0.0, -1.0), (1.0, 1.0, 0.3)),
        ("glass", (0.4, 0.3, 0.6), (0.8, 0.6, 0.2)),
        ("mist", (-0.6, -0.4, 1.2), (0.5, 0.5, 0.1)),
    ], materials)
    scene = Scene()
    scene.add_static(model)
    return scene


def axes_scene():
    """A small grey cube at the origin, axes on."""
    from engine.scene import Scene

    model = boxes_model([("grey", (0.0, 0.0, 0.0), (0.2, 0.2, 0.2))],
                        {"grey": Material("grey", kd=(0.5, 0.5, 0.5))})
    scene = Scene()
    scene.add_static(model)
    return scene


def skinned_scene():
    """CMU 01_01 on joint boxes, two characters, posed at frame 120."""
    from engine.formats import load_bvh
    from engine.scene import Placement, Scene

    motion = load_bvh(DATA / "bvh" / "cmu_01_01.bvh")
    materials = {
        "body": Material("body", kd=(0.75, 0.6, 0.45), ks=(0.2, 0.2, 0.2), ns=30),
        "limb": Material("limb", kd=(0.2, 0.45, 0.75)),
    }

    def part_of(name):
        return "limb" if any(k in name for k in ("Arm", "Hand", "Leg", "Foot")) else "body"

    model = joint_boxes_model(motion, 2.0, materials, part_of)
    scene = Scene()
    scene.add_character(model, motion, Placement((0, 0, 0), (0, 30, 0)))
    scene.add_character(model, motion, Placement((30, 0, -10), (0, -60, 0), 0.8))
    scene.rewind()
    for _ in range(120):
        scene.next_frame()
    return scene


def spider_scene():
    """The textured spider (tests/data/obj/spider) as a static model."""
    from engine.formats import load_obj
    from engine.scene import Scene

    scene = Scene()
    scene.add_static(load_obj(DATA / "obj" / "spider" / "spider.obj"))
    return scene


def render(ctx, name: str) -> np.ndarray:
    """(H, W, 3) uint8 image of reference ``name``."""
    from engine.gpu.render import SceneRenderer

    scene = SCENES[name]()
    renderer = SceneRenderer(ctx, scene, SIZE)
    try:
        renderer.update()
        lo, hi = renderer.current_bounds()
        renderer.camera.frame_bounds(lo, hi)
        renderer.light_position = (lo + hi) / 2 + np.array([1.0, 2.0, 1.5]) * (hi - lo).max()
        if name == "axes":
            renderer.show_axes = True
            renderer.axes_length = 1.0
            renderer.camera.frame_bounds([-1, -1, -1], [1, 1, 1], direction=(1.0, 0.7, 0.9))
        if name == "skinned":
            renderer.show_skeleton = True
        return renderer.render_image()
    finally:
        renderer.release()


SCENES = {
    "transparent": transparent_scene,
    "axes": axes_scene,
    "skinned": skinned_scene,
    "spider": spider_scene,
}
