"""Animation and CPU-skinning timings (issue 3's speed targets).

Each function returns a dict of numbers (medians over repeats, via
``time.perf_counter``); :func:`main` prints them. Run::

    python bench/anim_cases.py            # or: python -m bench.anim_cases

* ``pose_all_frames``: every frame's world matrices of a CMU-size file, at load (ms);
* ``pose_palette``: per frame, per character, pose lookup + palette build (us),
  on whole frames (table lookup) and between frames (slerp + hierarchy);
* ``cpu_skin``: numpy skinning of a ~240k-vertex crowd against numpy copying the
  same 48 bytes a vertex once (the floor), and their ratio;
* ``drift``: how far 10,000 frames of incremental float32 playback move from
  the absolute form (fraction of the scene extent).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from engine.benchmarks.collector import median_ms
from engine.formats.model import Material, Model, Part
from engine.formats.motion import Motion

CMU = Path(__file__).resolve().parent.parent / "tests" / "data" / "bvh" / "cmu_01_01.bvh"


def median_time(fn: Callable[[], object], repeat: int = 20, warmup: int = 2) -> float:
    """Median seconds of ``fn()`` over ``repeat`` runs after ``warmup`` untimed ones
    (the suite's collector does the timing)."""
    return median_ms(fn, repeat=repeat, warmup=warmup) / 1e3

def load_cmu() -> Motion:
    from engine import load_bvh

    return load_bvh(CMU)


def crowd_model(motion: Motion, triangles: int, seed: int = 0) -> Model:
    """A segmented mesh of ``triangles`` triangles (3 own vertices each), spread over the
    joints' groups, each piece near its joint's rest position."""
    from engine.animation.pose import rest_world_matrices

    rng = np.random.default_rng(seed)
    nj = motion.num_joints
    joint_of = np.sort(np.arange(triangles) % nj)
    centre = rest_world_matrices(motion)[:, :3, 3][joint_of]
    corners = centre[:, None, :] + rng.uniform(-1, 1, size=(triangles, 3, 3))
    pos = corners.reshape(-1, 3).astype(np.float32)
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    nrm = np.repeat(n, 3, axis=0).astype(np.float32)
    groups = {name: np.flatnonzero(joint_of == j) for j, name in enumerate(motion.joint_names)}
    return Model(
        positions=pos,
        normals=nrm,
        uvs=np.zeros((pos.shape[0], 2), np.float32),
        triangles=np.arange(3 * triangles, dtype=np.uint32).reshape(-1, 3),
        groups=groups,
        group_sets=[(name,) for name in motion.joint_names],
        triangle_group_set=joint_of.astype(np.int32),
        materials={"default": Material("default")},
        parts=[Part("default", 0, triangles)],
        source="<crowd>",
    )


def crowd_scene(motion: Motion, characters: int, vertices: int):
    """``characters`` instances of one model, ``vertices`` skinned vertices in all."""
    from engine.scene import Placement, Scene

    model = crowd_model(motion, max(1, vertices // (3 * characters)))
    scene = Scene()
    side = int(np.ceil(np.sqrt(characters)))
    for i in range(characters):
        row, col = divmod(i, side)
        scene.add_character(model, [motion], Placement((40.0 * col, 0, 40.0 * row), (0, 17 * i, 0)),
                            phase=(0.137 * i) % 1.0)
    return scene


def pose_all_frames(motion: Motion | None = None, repeat: int = 10) -> dict[str, float]:
    """ms to pose every frame: world matrices, and the whole per-motion table build."""
    from engine.animation import pose
    from engine.animation.track import Track

    motion = load_cmu() if motion is None else motion
    world = median_time(lambda: pose.world_matrices(motion), repeat)

    def build() -> None:
        Track(motion)

    track = median_time(build, repeat)
    return {
        "frames": motion.num_frames,
        "joints": motion.num_joints,
        "world_matrices_ms": world * 1e3,
        "track_build_ms": track * 1e3,
    }


def pose_palette(motion: Motion | None = None, characters: int = 64,
                 repeat: int = 50) -> dict[str, float]:
    """us per character per frame for ``Scene.advance`` + ``SkinBatch.palettes``."""
    motion = load_cmu() if motion is None else motion
    scene = crowd_scene(motion, characters, 3 * motion.num_joints * characters)
    (batch,) = scene.batches()
    out = np.empty((characters, batch.layout.num_slots, 4, 4), np.float32)
    res: dict[str, float] = {"characters": characters}
    steps = (("whole_frame", motion.frame_time), ("between_frames", 0.37 * motion.frame_time))
    for label, dt in steps:
        scene.rewind()

        def step(dt=dt) -> None:
            scene.advance(dt)
            batch.palettes(out)

        res[f"{label}_us"] = median_time(step, repeat) / characters * 1e6
    return res


def cpu_skin(motion: Motion | None = None, vertices: int = 240_000, characters: int = 20,
             repeat: int = 30) -> dict[str, float]:
    """ms of numpy skinning of ``vertices`` vertices vs the copy floor (48 B a vertex)."""
    from engine.benchmarks.peer import copy_floor, floor_arrays
    from engine.skinning.cpu import CpuSkinner

    motion = load_cmu() if motion is None else motion
    scene = crowd_scene(motion, characters, vertices)
    scene.advance(0.5)
    skinners, pals = [], []
    for b in scene.batches():
        skinners.append(CpuSkinner(b.layout, b.num_instances))
        pals.append(b.palettes())
    nv = sum(s.vertices.shape[0] * s.vertices.shape[1] for s in skinners)
    arrays = floor_arrays(nv)

    def skin_all() -> None:
        for s, p in zip(skinners, pals, strict=True):
            s.absolute(p)

    def skin_inc() -> None:
        for s, p in zip(skinners, pals, strict=True):
            s.incremental(p)

    # Interleave the two so machine noise hits both alike.
    floor, skin = [], []
    for _ in range(3):
        floor.append(median_time(lambda: copy_floor(*arrays), repeat))
        skin.append(median_time(skin_all, repeat))
    f, s = float(np.median(floor)), float(np.median(skin))
    return {
        "vertices": nv,
        "characters": characters,
        "floor_ms": f * 1e3,
        "absolute_ms": s * 1e3,
        "ratio": s / f,
        "incremental_ms": median_time(skin_inc, max(3, repeat // 3)) * 1e3,
    }


def drift(motion: Motion | None = None, frames: int = 10_000) -> dict[str, float]:
    """Incremental vs absolute after ``frames`` frames of float32 playback."""
    from engine.scene import CpuSceneSkinner

    motion = load_cmu() if motion is None else motion
    scene = crowd_scene(motion, 1, 3 * 2 * motion.num_joints)
    # the seed's pure form: the drift it accumulates is what is measured
    inc, ab = CpuSceneSkinner(scene, reanchor_every=None), CpuSceneSkinner(scene)
    for _ in range(frames):
        scene.advance(motion.frame_time)
        inc.skin("incremental")
    (i,) = inc.outputs()
    (a,) = ab.skin("absolute")
    pi, ni, pa, na = i.positions, i.normals, a.positions, a.normals
    return {
        "frames": frames,
        "position_drift_of_extent": float(np.abs(pi - pa).max()) / scene.extent(),
        "normal_drift": float(np.abs(ni - na).max()),
    }


def main() -> int:
    motion = load_cmu()
    for name, fn in (("pose_all_frames", pose_all_frames), ("pose_palette", pose_palette),
                     ("cpu_skin", cpu_skin), ("drift", drift)):
        res = fn(motion)
        print(name + ": " + ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in res.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
