"""A crowd of the demo's characters on a larger plaza: ``gpuskin demo --crowd N``.

N characters (the demo's four body styles, about 10,400 triangles each, so
``N = 100`` is about a million triangles) stand on a jittered grid, each
playing the demo's motions in its own order, speed and phase, in place (no
root motion, so neighbours do not walk through each other). The plaza's
chequered tiles grow with the crowd; there are no props.

Usage::

    from engine.demo.crowd import build_crowd
    demo = build_crowd(100)       # an engine.demo.Demo: export_demo(dir, demo) writes it
    scene = demo.scene()
"""

from __future__ import annotations

import math

import numpy as np

from engine.demo import SKY, UNIT_SCALE, Demo, _parse_materials, build_demo, characters, meshkit
from engine.demo import props as demo_props
from engine.scenefile import CameraSpec, InstanceSpec, SceneSpec, StaticSpec

__all__ = ["SPACING", "build_crowd", "crowd_camera"]

#: Metres between neighbours on the grid.
SPACING = 2.6
_MOTIONS = ["walk", "run", "wave", "jump", "idle"]


def crowd_camera(n: int) -> CameraSpec:
    """A view over the whole crowd from its front edge, looking down at it."""
    half = _half_size(n)
    return CameraSpec(eye=(0.0, 2.0 + 0.55 * half, 1.55 * half + 4.0),
                      target=(0.0, 0.8, -0.15 * half), fov=50.0)


def _half_size(n: int) -> float:
    side = max(1, math.ceil(math.sqrt(max(n, 1))))
    return side * SPACING / 2.0


def _ground(half: float) -> meshkit.MeshBuilder:
    """Tiles of the demo's size over ``[-half, half]^2`` and a lawn frame around them."""
    b = meshkit.MeshBuilder("crowd_ground")
    n = max(2, int(round(2 * half / demo_props.TILE)))
    for (i, j), cell in meshkit.grid(-half, -half, half, half, n, n):
        b.add("plaza", "tile_light" if (i + j) % 2 == 0 else "tile_dark", cell)
    far, y = 2.5 * half + 10.0, -0.005
    for x0, z0, x1, z1 in ((-far, -far, far, -half), (-far, half, far, far),
                           (-far, -half, -half, half), (half, -half, far, half)):
        for _, cell in meshkit.grid(x0, z0, x1, z1, 1, 1, y=y):
            b.add("lawn", "lawn", cell)
    return b


def build_crowd(n: int, *, detail: float = 1.0, seed: int = 0) -> Demo:
    """The demo's characters, ``n`` of them, on a plaza sized to hold them.

    Args:
        n: number of characters, >= 1.
        detail: the characters' tessellation factor (as :func:`engine.demo.build_demo`).
        seed: the placement jitter, orientation, speed and phase draw.
    """
    if n < 1:
        raise ValueError(f"n: expected >= 1 characters, got {n}")
    base = build_demo(detail=detail)
    rng = np.random.default_rng(seed)
    half = _half_size(n)
    side = max(1, math.ceil(math.sqrt(n)))
    spec = SceneSpec(camera=crowd_camera(n), background=SKY,
                     light=(0.4 * half, 2.0 * half + 8.0, 0.8 * half), source="<crowd>")
    demo = Demo(spec=spec)
    styles = [s.name for s in characters.STYLES]
    for name in styles:
        demo.builders[name] = base.builders[name]
        demo.models[name] = base.models[name]
        demo.mtl_texts[name] = base.mtl_texts[name]
        spec.models[name] = f"{name}.obj"
    ground = _ground(half)
    mtl = meshkit.mtl_text(demo_props.ground_materials(),
                           header="gpuskin crowd: materials of the plaza")
    demo.builders["crowd_ground"] = ground
    demo.mtl_texts["crowd_ground"] = mtl
    demo.models["crowd_ground"] = ground.build(
        _parse_materials(mtl, "demo:crowd_ground.mtl"), source="demo:crowd_ground.obj")
    spec.models["crowd_ground"] = "crowd_ground.obj"
    demo.bvh_texts = dict(base.bvh_texts)
    demo.motions = dict(base.motions)
    spec.motions = {m: f"{m}.bvh" for m in demo.bvh_texts}
    for k in range(n):
        row, col = divmod(k, side)
        jitter = rng.uniform(-0.25, 0.25, 2) * SPACING
        x = (col + 0.5) * SPACING - half + jitter[0]
        z = (row + 0.5) * SPACING - half + jitter[1]
        first = int(rng.integers(len(_MOTIONS)))
        order = _MOTIONS[first:] + _MOTIONS[:first]
        spec.instances.append(InstanceSpec(
            motions=order, model=styles[k % len(styles)], name=f"c{k:04d}",
            position=(round(float(x), 3), 0.0, round(float(z), 3)),
            rotation=(0.0, round(float(rng.uniform(-180.0, 180.0)), 1), 0.0),
            scale=round(float(rng.uniform(0.88, 1.1)), 3), unit_scale=UNIT_SCALE,
            speed=round(float(rng.uniform(0.85, 1.15)), 3),
            phase=round(float(rng.uniform(0.0, 1.0)), 3), root_motion=False,
        ))
    spec.statics.append(StaticSpec(model="crowd_ground", name="ground"))
    return demo
