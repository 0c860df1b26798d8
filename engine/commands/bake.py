"""``gpuskin bake``: the posed meshes of a frame range, as arrays, for validation and other tools.

``gpuskin bake SCENE_OR_FILES --frames A:B[:STEP] [--fps F] [--skin rigid|smooth|dqs]
-o out.npz`` writes

* ``positions`` (F, V, 3) and ``normals`` (F, V, 3) float32: every frame's skinned
  vertices (all characters of a scene, one after the other, as the renderer draws them);
* ``rest_positions`` (V, 3) float32 and ``triangles`` (T, 3) uint32;
* ``times`` (F,) float64, seconds of scene time.

A glTF file's first animation is played at ``--fps`` (default 30) frames a second at
its absolute time, looping with period = its last key time (three.js's ``LoopRepeat``), with
its weights (``--skin smooth``, the default: linear blend; ``dqs``; ``rigid``: the
heaviest influence alone); a scene's frames are its motions' frames (the ``render
--frame`` numbering), each character skinned as the scene or ``--skin`` says. The numpy
path computes the vertices; the file is written to a temporary name in the target
folder and renamed, so a half-written file never carries the final name.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from engine.formats.errors import GpuskinError

SKINS = ("rigid", "smooth", "dqs")


def register(subparsers) -> None:
    from engine.commands._scene_args import add_scene_arguments

    p = subparsers.add_parser(
        "bake",
        help="write the posed meshes of a frame range to an .npz",
        description="Skin a frame range on the numpy path and write positions, normals, "
                    "rest positions, triangles and times to an .npz file.",
    )
    add_scene_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.npz",
                   help="the .npz to write, or DIR/frame_%%04d.obj for one OBJ a frame")
    p.add_argument("--frames", type=frame_range, required=True, metavar="A:B[:STEP]",
                   help="frames A to B-1, every STEP-th (default 1)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="sampling rate of a glTF animation (default 30)")
    p.set_defaults(func=run)


def frame_range(text: str) -> tuple[int, int, int]:
    """``A:B[:STEP]`` -> (a, b, step) with 0 <= a < b and step >= 1 (an argparse ``type=``)."""
    try:
        parts = [int(v) for v in text.split(":")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A:B[:STEP], e.g. 0:120:2, got {text!r}"
                                         ) from None
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected A:B[:STEP], got {text!r}")
    a, b = parts[:2]
    step = parts[2] if len(parts) == 3 else 1
    if a < 0 or b <= a or step < 1:
        raise argparse.ArgumentTypeError(f"need 0 <= A < B and STEP >= 1, got {text!r}")
    return a, b, step


def write_npz_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` into a temporary file beside ``path``, then renamed to ``path``
    (:func:`engine.outputs.safe_open`)."""
    from engine.outputs import safe_open

    with safe_open(path, "wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]


def bake_gltf(path: str, frames: tuple[int, int, int], fps: float,
              skin: str = "smooth") -> dict[str, np.ndarray]:
    """The arrays of ``gpuskin bake`` for a glTF file (see the module docstring): the
    scene's own playback (:meth:`~engine.scene.Scene.add_asset`), so ``bake`` and
    view/render/check pose one time alike."""
    from engine.formats.registry import load
    from engine.scene import Scene

    if not fps > 0:
        raise GpuskinError(f"--fps: must be > 0, got {fps}")
    scene = Scene()
    scene.add_asset(load(path), skin=skin, fps=fps, name=os.path.basename(path))
    return bake_scene(scene, frames)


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


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    sequence = out.suffix.lower() == ".obj"
    if sequence:
        try:
            if str(out) % 0 == str(out) % 1:
                raise TypeError
        except (TypeError, ValueError):
            raise GpuskinError(f"{out}: an OBJ sequence needs a frame number pattern, e.g. "
                               "out/frame_%04d.obj") from None
    elif out.suffix.lower() != ".npz":
        raise GpuskinError(f"{out}: bake writes an .npz file (or DIR/frame_%04d.obj)")
    files = [str(f) for f in args.files]
    gltfs = [f for f in files if f.lower().endswith((".gltf", ".glb"))]
    if gltfs and len(files) == 1:
        if not Path(gltfs[0]).exists():
            raise GpuskinError(f"{gltfs[0]}: no such file")
        arrays = bake_gltf(gltfs[0], args.frames, args.fps, args.skin or "smooth")
    else:
        from engine.commands._scene_args import scene_from_args

        scene = scene_from_args(args)
        arrays = bake_scene(scene, args.frames)
    if sequence:
        write_obj_sequence(str(out), arrays)
    else:
        write_npz_atomic(out, arrays)
    f, v = arrays["positions"].shape[:2]
    print(f"wrote {out} ({f} frames, {v} vertices, {arrays['triangles'].shape[0]} triangles)",
          file=sys.stderr)
    return 0


def _layout_for(batch, skin: str | None):
    """The layout ``batch`` is baked with: its own, or for ``skin`` smooth/dqs the
    bone-heat weights of a rigid batch (a weighted batch keeps its weights)."""
    if skin is None or skin == "rigid":
        return batch.layout
    from engine.skinning.autoweights import player_rest_frame, smooth_layout

    lay = batch.layout if batch.weighted else smooth_layout(
        batch.model, batch.characters[0].motions[0],
        player_rest_frame(batch.characters[0].player))
    return lay.with_method("dqs" if skin == "dqs" else "lbs")


def bake_scene(scene, frames: tuple[int, int, int],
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
