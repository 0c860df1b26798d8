"""Baking: the posed meshes of a frame range, as arrays, for validation and other tools
(``gpuskin bake``, ``gpuskin batch bake``).

:func:`bake_files` returns

* ``positions`` (F, V, 3) and ``normals`` (F, V, 3) float32: every frame's skinned
  vertices (all characters of a scene, one after the other, as the renderer draws them);
* ``rest_positions`` (V, 3) float32 and ``triangles`` (T, 3) uint32;
* ``times`` (F,) float64, seconds of scene time.

A glTF file's first animation plays at ``fps`` (default 30) frames a second at its
absolute time, looping with period = its last key time (three.js's ``LoopRepeat``), with
its weights (``smooth``, the default: linear blend; ``dqs``; ``rigid``: the heaviest
influence alone); a scene's frames are its motions' frames (the ``render --frame``
numbering), each character skinned as the scene or ``skin`` says. The numpy path
computes the vertices. :func:`write_npz` and :func:`write_obj_sequence` write to
temporary names in the target folder and rename, so a half-written file never carries
the final name.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from engine.formats.errors import GpuskinError
from engine.skinning import methods

if TYPE_CHECKING:
    from engine.scene import Scene

#: The skin methods' names (``--skin``).
SKINS = methods.NAMES


def check_frames(frames: Sequence[int]) -> tuple[int, int, int]:
    """``(a, b[, step])`` -> (a, b, step) with 0 <= a < b and step >= 1; GpuskinError
    otherwise."""
    f = tuple(int(v) for v in frames)
    if len(f) not in (2, 3):
        raise GpuskinError(f"--frames: expected A:B[:STEP], got {frames}")
    a, b = f[:2]
    step = f[2] if len(f) == 3 else 1
    if a < 0 or b <= a or step < 1:
        raise GpuskinError(f"--frames: need 0 <= A < B and STEP >= 1, got {frames}")
    return a, b, step


def check_fps(fps: float, option: str = "--fps") -> float:
    """A finite frame rate > 0 and <= 1e6; GpuskinError otherwise."""
    if not (math.isfinite(fps) and 0 < fps <= 1e6):
        raise GpuskinError(f"{option}: must be a finite number > 0 and <= 1e6, got {fps:g}")
    return float(fps)


def bake_files(files: Sequence[str | os.PathLike[str]], frames: Sequence[int], *,
               fps: float = 30.0, skin: str | None = None, unit_scale: float | str = "auto",
               spacing: float | None = None) -> dict[str, np.ndarray]:
    """The arrays of ``gpuskin bake`` for ``files`` (see the module docstring): a single
    glTF file is sampled at ``fps``; anything else is built into a scene
    (:func:`engine.pipeline.files.scene_from_files`) and stepped frame by frame."""
    from engine.pipeline.files import kind_of, scene_from_files

    span = check_frames(frames)
    paths = [os.fspath(f) for f in files]
    if len(paths) == 1 and kind_of(paths[0]) == "asset":
        if not Path(paths[0]).exists():
            raise GpuskinError(f"{paths[0]}: no such file")
        return bake_gltf(paths[0], span, fps, methods.method(skin or "smooth").name)
    scene = scene_from_files(paths, unit_scale=unit_scale, spacing=spacing, skin=skin)
    return bake_scene(scene, span)


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` into a temporary file beside ``path``, then renamed to ``path``
    (:func:`engine.outputs.safe_open`)."""
    from engine.outputs import safe_open

    with safe_open(path, "wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]


def bake_gltf(path: str, frames: tuple[int, int, int], fps: float,
              skin: str = "smooth") -> dict[str, np.ndarray]:
    """The arrays of ``gpuskin bake`` for a glTF file (see the module docstring), by the
    scene's own playback (:meth:`~engine.scene.Scene.add_asset`): ``bake`` and
    view/render/check give one pose for one time."""
    from engine.formats.registry import load
    from engine.scene import Scene
    from engine.skinning.weighted import WeightedLayout, WeightedSkinner

    check_fps(fps)
    asset = load(path)
    scene = Scene()
    chars = scene.add_asset(asset, skin=skin, fps=fps, name=os.path.basename(path))
    morph = asset.meshes[0].morph if asset.meshes else None
    if morph is None or not chars:
        return bake_scene(scene, frames)
    # morph targets: each frame's own morphed rest pose, skinned with that frame's palette
    from engine.skinning.morph import morphed_layout

    ch, batch = chars[0], scene.batches()[0]
    layout = batch.layout
    assert isinstance(layout, WeightedLayout)  # a skin's layout
    blend = "lbs" if skin == "rigid" else methods.blend_of(skin)
    wanted = list(range(*frames))
    positions = np.empty((len(wanted), layout.num_vertices, 3), np.float32)
    normals = np.empty_like(positions)
    scene.rewind()
    k = 0
    for f, frame in enumerate(wanted):
        while k < frame:
            scene.next_frame()
            k += 1
        weights = ch.player.morph_weights(0)
        sk = WeightedSkinner(morphed_layout(layout, morph, morph.default_weights
                                            if weights is None else weights), 1, blend,
                             name=os.path.basename(path))
        sk.skin(batch.palettes())
        positions[f], normals[f] = sk.positions[0], sk.normals[0]
    return {"positions": positions, "normals": normals,
            "rest_positions": layout.rest_positions.copy(),
            "triangles": layout.triangles.copy(),
            "times": np.array(wanted, np.float64) * ch.player.track.frame_time}


def write_obj_sequence(pattern: str, arrays: dict[str, np.ndarray]) -> list[Path]:
    """One OBJ a frame (``v``, ``vn``, ``f v//vn``), named by ``pattern % frame_index``,
    each written under a temporary name and renamed."""
    from engine.outputs import write_text

    tri = arrays["triangles"].astype(np.int64) + 1
    faces = "".join(f"f {a}//{a} {b}//{b} {c}//{c}\n" for a, b, c in tri.tolist())
    written = []
    for f in range(arrays["positions"].shape[0]):
        path = Path(pattern % f)
        body = [f"# gpuskin bake: frame {f}, t = {arrays['times'][f]:.6f} s\n"]
        body += [f"v {x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in arrays["positions"][f].tolist()]
        body += [f"vn {x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in arrays["normals"][f].tolist()]
        write_text(path, "".join(body) + faces, quiet=f > 0)  # a created folder is said once
        written.append(path)
    return written


def _layout_for(batch, skin: str | None):
    """The layout ``batch`` is baked with: its own, or for ``skin`` smooth/dqs the
    bone-heat weights of a rigid batch (a weighted batch keeps its weights)."""
    if skin is None or skin == "rigid":
        return batch.layout
    from engine.skinning.autoweights import player_rest_frame, smooth_layout

    lay = batch.layout if batch.weighted else smooth_layout(
        batch.model, batch.characters[0].motions[0],
        player_rest_frame(batch.characters[0].player))
    return lay.with_method(methods.blend_of(skin))


def bake_scene(scene: Scene, frames: tuple[int, int, int],
               skin: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of ``gpuskin bake`` for a scene's characters on the numpy path, each
    skinned as the scene says (rigid, smooth, dqs) or as ``skin`` overrides; statics are
    not included. Frame k is the scene after k steps of its motions' frame time."""
    from engine.skinning.cpu import CpuSkinner

    batches = scene.batches()
    if not batches:
        raise GpuskinError("bake: the scene has no animated character")
    if skin is not None and skin not in SKINS:
        raise GpuskinError(f"--skin: expected one of {', '.join(SKINS)}, got {skin!r}")
    layouts = [_layout_for(b, skin) for b in batches]
    skinners = [CpuSkinner(lay, b.num_instances)
                for lay, b in zip(layouts, batches, strict=True)]
    rest, tris = [], []
    base = 0
    for b, lay in zip(batches, layouts, strict=True):
        for _ in range(b.num_instances):
            rest.append(lay.rest_positions)
            tris.append(lay.triangles.astype(np.int64) + base)
            base += lay.num_vertices
    a, stop, step = frames
    wanted = list(range(a, stop, step))
    ft = min(ch.player.motion.frame_time for ch in scene.characters)
    positions = np.empty((len(wanted), base, 3), np.float32)
    normals = np.empty_like(positions)
    scene.rewind()
    k = 0
    for f, frame in enumerate(wanted):
        while k < frame:
            scene.next_frame()
            k += 1
        start = 0
        for b, sk in zip(batches, skinners, strict=True):
            sk.absolute(b.palettes())
            v = sk.positions.shape[0] * sk.positions.shape[1]
            positions[f, start:start + v] = sk.positions.reshape(-1, 3)
            normals[f, start:start + v] = sk.normals.reshape(-1, 3)
            start += v
    return {"positions": positions, "normals": normals,
            "rest_positions": np.concatenate(rest).astype(np.float32),
            "triangles": np.concatenate(tris).astype(np.uint32),
            "times": np.array(wanted, np.float64) * ft}
