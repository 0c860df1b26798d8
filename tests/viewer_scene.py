"""Helpers for the real-window viewer tests.

``small_scene()`` is ~1,600 triangles (a capsule per bone of the CMU 01_01
skeleton from tests/data, bound by joint name, on a floor), so llvmpipe draws
a 320x240 frame in milliseconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"
SIZE = (320, 240)
SKIN_KD = (0.85, 0.45, 0.25)


def small_scene():
    """A fresh small animated scene: a floor and one character playing CMU 01_01
    (twice: two animations)."""
    from engine.demo import meshkit as mk
    from engine.formats import load_bvh
    from engine.formats.model import Material
    from engine.scene import Placement, Scene

    motion = load_bvh(DATA / "bvh" / "cmu_01_01.bvh")
    rest = np.zeros((motion.num_joints, 3))
    for j, p in enumerate(motion.parents):
        rest[j] = motion.offsets[j] + (rest[p] if p >= 0 else 0.0)
    bones = mk.MeshBuilder("bones")
    for j, p in enumerate(motion.parents):
        length = float(np.linalg.norm(rest[j] - rest[p])) if p >= 0 else 0.0
        if length > 1e-6:  # a capsule from the parent joint to this one, in the parent's group
            bones.add(motion.joint_names[p], "skin",
                      mk.capsule(rest[p], rest[j], 0.9, 0.7, segments=8, cap_rings=2))
    materials = {
        "skin": Material("skin", kd=SKIN_KD),
        "floor": Material("floor", kd=(0.35, 0.4, 0.45)),
    }
    scene = Scene()
    # Two animations (the same file twice), so Tab has somewhere to go.
    scene.add_character(bones.build(materials), [motion, motion], Placement(), unit_scale=1.0)
    floor = mk.MeshBuilder("floor")
    floor.add("floor", "floor", mk.box((0.0, -0.25, 0.0), (50.0, 0.5, 50.0)))
    scene.add_static(floor.build(materials))
    return scene


def pump_until(v, condition: Callable[[], bool], timeout: float = 5.0) -> None:
    """Run frames until ``condition()`` holds (events from the X server have
    arrived and been handled); fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("the viewer did not react within the timeout")
        v.step()
