"""A scene playing BVH files on generated bone meshes
(:func:`engine.animation.bonemesh.bone_mesh`, one per skeleton)."""

from __future__ import annotations

import numpy as np

from engine.animation.bonemesh import RADIUS_FRACTION, bone_mesh
from engine.animation.clock import same_skeleton
from engine.animation.units import detect_unit_scale
from engine.formats.motion import Motion
from engine.scene import Placement, Scene

__all__ = ["RADIUS_FRACTION", "bone_mesh", "bone_mesh_scene"]


def bone_mesh_scene(motions, *, unit_scale: float | str = "auto", spacing: float | None = None):
    """A scene playing BVH files on generated bone meshes.

    Motions with the same skeleton share one character (its animations, in
    order); each other skeleton gets its own, side by side along X.
    """
    motions = list(motions)
    if not motions:
        raise ValueError("motions: need at least one")
    groups: list[list[Motion]] = []
    for m in motions:
        for g in groups:
            if same_skeleton(g[0], m):
                g.append(m)
                break
        else:
            groups.append([m])
    scene = Scene()
    x = 0.0
    for g in groups:
        model = bone_mesh(g[0])
        us = detect_unit_scale(g[0]) if unit_scale == "auto" else float(unit_scale)
        width = float(np.ptp(model.positions[:, 0])) * us if model.num_vertices else 1.0
        step = spacing if spacing is not None else 1.5 * max(width, 1e-6)
        scene.add_character(model, g, Placement(position=(x, 0.0, 0.0)), unit_scale=us,
                            name=str(g[0].source))
        x += step
    return scene
