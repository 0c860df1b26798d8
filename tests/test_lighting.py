"""The raster pass's lighting: which side of a surface is lit, and a continuous highlight."""

from __future__ import annotations

import numpy as np
import pytest

from engine.formats.model import Material, Model, Part
from engine.gpu.render import SceneRenderer
from engine.scene import Scene

pytestmark = pytest.mark.gl


def quad(normal_z: float, clockwise: bool, material: Material) -> Model:
    """A 2x2 square in z = 0, seen from +Z, with vertex normals (0, 0, normal_z)."""
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    tri = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)  # counter-clockwise from +Z
    if clockwise:
        tri = tri[:, ::-1].copy()
    return Model(
        positions=pos, normals=np.tile(np.float32([0, 0, normal_z]), (4, 1)),
        uvs=np.zeros((4, 2), np.float32), triangles=tri, groups={"default": np.arange(2)},
        group_sets=[("default",)], triangle_group_set=np.zeros(2, np.int32),
        materials={material.name: material}, parts=[Part(material.name, 0, 2)],
        source="<quad>")


def centre_brightness(ctx, model: Model, light) -> float:
    scene = Scene()
    scene.add_static(model)
    renderer = SceneRenderer(ctx, scene, (32, 32), samples=0)
    try:
        renderer.camera.look_at((0.0, 0.0, 4.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
        renderer.light_position = np.asarray(light, np.float64)
        renderer.update()
        image = renderer.render_image()
        return float(image[12:20, 12:20].astype(float).mean())
    finally:
        renderer.release()


@pytest.mark.parametrize("clockwise", [False, True])
def test_a_surface_facing_the_viewer_is_lit_whatever_its_winding(ctx, clockwise):
    grey = Material("grey", kd=(0.8, 0.8, 0.8))
    lit = centre_brightness(ctx, quad(+1.0, clockwise, grey), (0.0, 0.0, 4.0))
    dark = centre_brightness(ctx, quad(+1.0, clockwise, grey), (0.0, 0.0, -4.0))
    assert lit > 150 and dark < 100  # lit from the front, not from the inside


def test_the_back_of_a_sheet_is_lit_from_the_side_we_see(ctx):
    grey = Material("grey", kd=(0.8, 0.8, 0.8))
    # normals point away from the viewer: the side we see is their back
    assert centre_brightness(ctx, quad(-1.0, False, grey), (0.0, 0.0, 4.0)) > 150


def test_specular_with_ns_0_has_no_edge_at_the_terminator(ctx):
    shiny = Material("shiny", kd=(0.0, 0.0, 0.0), ks=(1.0, 1.0, 1.0), ns=0.0)
    # a distant light just above and just below the plane: N.L = +-0.002
    above = centre_brightness(ctx, quad(1.0, False, shiny), (1000.0, 0.0, 2.0))
    below = centre_brightness(ctx, quad(1.0, False, shiny), (1000.0, 0.0, -2.0))
    assert abs(above - below) < 8
