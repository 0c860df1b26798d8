"""``view`` and ``render`` frame a glTF character whole: the box they aim at holds
the skinned vertices (RiggedFigure's mesh is Z-up under a Y-up root, so its bind-space
box is lying down), and every posed vertex of the clip projects inside the picture."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data" / "gltf"


def scene_of(name: str):
    from engine.pipeline.files import scene_from_files

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return scene_from_files([str(DATA / name)])


def posed_frames(scene, count: int = 12) -> list[np.ndarray]:
    from engine.skinning.weighted import skin_weighted

    batch = scene.batches()[0]
    ch = batch.characters[0]
    n = ch.player.tracks[0].num_frames
    out = []
    scene.rewind()
    k = 0
    for f in np.linspace(0, n - 1, count).astype(int):
        while k < f:
            scene.next_frame()
            k += 1
        out.append(skin_weighted(batch.layout, batch.palettes()[0])[0])
    scene.rewind()
    return out


@pytest.mark.parametrize("name", ["RiggedFigure.gltf", "RiggedSimple.gltf",
                                  "RiggedFigure_q.glb"])
def test_the_scene_box_holds_the_skinned_character(name: str) -> None:
    scene = scene_of(name)
    lo, hi = scene.bounds()
    first = posed_frames(scene, 1)[0]
    size = float(np.ptp(first, axis=0).max())
    assert np.all(first >= lo - 1e-6 * size) and np.all(first <= hi + 1e-6 * size)
    # and it is that character's box, not a much larger one
    assert np.all(hi - lo <= np.ptp(first, axis=0) + 1e-6 * size)


@pytest.mark.parametrize("name", ["RiggedFigure.gltf", "RiggedSimple.gltf"])
@pytest.mark.parametrize("aspect", [16 / 9, 4 / 3])
def test_every_posed_vertex_is_in_the_picture(name: str, aspect: float) -> None:
    """The renderer's framing (``frame_bounds(scene.bounds())``) and the viewer's
    (``path_bounds``: the box made round and swept along the root's path)."""
    from engine.gpu.camera import Camera
    from engine.viewer.window import path_bounds

    scene = scene_of(name)
    frames = posed_frames(scene)
    for box in (scene.bounds(), path_bounds(scene)):
        cam = Camera()
        cam.frame_bounds(*box)
        vp = cam.view_projection(aspect)
        for p in frames:
            clip = np.c_[p, np.ones(len(p))] @ vp.T
            ndc = clip[:, :3] / clip[:, 3:4]
            assert np.all(clip[:, 3] > 0)
            assert np.abs(ndc[:, :2]).max() <= 1.0, (box, np.abs(ndc[:, :2]).max())
