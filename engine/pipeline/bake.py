"""Baking: the posed meshes of a frame range, as arrays, for validation and other tools
(``gpuskin bake``, ``gpuskin batch bake``).

:func:`bake_files` returns

* ``positions`` (F, V, 3) and ``normals`` (F, V, 3) float32: every frame's skinned
  vertices (all characters of a scene, one after the other, as the renderer draws them);
* ``rest_positions`` (V, 3) float32: the rest pose in the same units and placement as
  ``positions`` (a scene's characters skinned with their rest palettes, ``G`` included;
  a glTF file's mesh posed by its nodes' rest transforms and default morph weights);
* ``triangles`` (T, 3) uint32 and ``uvs`` (V, 2) float32 (v up, as OBJ);
* ``part_first``, ``part_count`` (P,) int64 and ``part_material`` (P,) str: the
  triangle ranges of each material;
* ``frames`` (F,) int64, the source frame of each row (what an OBJ sequence is
  numbered by), and ``times`` (F,) float64, seconds of scene time.

The materials themselves (for the OBJ sequence's MTL) travel under ``_materials``, which
:func:`write_npz` leaves out (it writes arrays only).

A glTF file's first animation plays at ``fps`` (default 30) frames a second at its
absolute time, looping with period = its last key time (three.js's ``LoopRepeat``), with
its weights (``smooth``, the default: linear blend; ``dqs``; ``rigid``: the heaviest
influence alone); a scene's frames are its motions' frames (the ``render --frame``
numbering), each character skinned as the scene or ``skin`` says. The numpy path
computes the vertices. :func:`write_npz` writes to a temporary name in the target
folder and renames; :func:`write_obj_sequence` writes the whole sequence (OBJs, their
MTL and embedded textures) into a temporary folder first (see there for what is
guaranteed), so a half-written file never carries a final name.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from engine.formats.errors import GpuskinError
from engine.skinning import methods

if TYPE_CHECKING:
    from engine.formats.model import Material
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


def _check_bake_memory(frames: int, vertices: int) -> None:
    """The baked arrays (frames x vertices x 24 bytes) against the memory limit."""
    from engine.pipeline.limits import BAKE_BYTES_PER_VERTEX, check_memory

    check_memory("--frames", f"{frames} frames of {vertices} vertices",
                 float(frames) * vertices * BAKE_BYTES_PER_VERTEX)


def bake_files(files: Sequence[str | os.PathLike[str]], frames: Sequence[int], *,
               fps: float = 30.0, skin: str | None = None, unit_scale: float | str = "auto",
               spacing: float | None = None, model: Any = None,
               clip: str | int | None = None) -> dict[str, np.ndarray]:
    """The arrays of ``gpuskin bake`` for ``files`` (see the module docstring): a single
    glTF file is sampled at ``fps``; anything else is built into a scene
    (:func:`engine.pipeline.files.scene_from_files`) and stepped frame by frame.
    ``clip``: the clip played, by name or index (default: the first)."""
    from engine.pipeline.files import clip_index, kind_of, scene_from_files

    span = check_frames(frames)
    paths = [os.fspath(f) for f in files]
    if len(paths) == 1 and kind_of(paths[0]) == "asset":
        if not Path(paths[0]).exists():
            raise GpuskinError(f"{paths[0]}: no such file")
        index = 0 if clip is None else clip_index(paths[0], clip)
        arrays = bake_gltf(paths[0], span, fps, methods.method(skin or "smooth").name, index)
    else:
        scene = scene_from_files(paths, unit_scale=unit_scale, spacing=spacing, skin=skin,
                                 model=model, clip=clip)
        arrays = bake_scene(scene, span)
    refuse_nonfinite(arrays, paths[0] if len(paths) == 1 else ", ".join(paths))
    return arrays


def refuse_nonfinite(arrays: dict[str, np.ndarray], source: str) -> None:
    """GpuskinError (one line, exit 2) where a baked position or normal is NaN or inf:
    a pose no file should give (a rotation key of length 0, a translation or scale
    beyond float range), never written out as data."""
    for name in ("positions", "normals"):
        a = arrays[name]
        bad = ~np.isfinite(a)
        if bad.any():
            f, v, _ = (int(x) for x in np.argwhere(bad)[0])
            count = int(bad.any(axis=-1).sum())
            raise GpuskinError(
                f"{source}: frame {f}, vertex {v}: the posed {name[:-1]} is "
                f"{a[f, v][bad[f, v]][0]} ({count} of {bad.shape[0] * bad.shape[1]} "
                f"vertex {name} not finite; a rotation key of length 0, or a translation or "
                f"scale beyond float range?); nothing written")


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` into a temporary file beside ``path``, then renamed to ``path``
    (:func:`engine.outputs.safe_open`)."""
    from engine.outputs import safe_open

    with safe_open(path, "wb") as fh:
        np.savez(fh, **{k: v for k, v in arrays.items()  # type: ignore[arg-type]
                        if not k.startswith("_")})


def _parts(parts, base: int, materials: dict[str, Material], taken: dict[str, Material]
           ) -> tuple[list[int], list[int], list[str]]:
    """Part ranges offset by ``base`` triangles, with material names unique across
    models (``taken``: name -> the material already using it)."""
    first, count, names = [], [], []
    for p in parts:
        mat = materials.get(p.material)
        name = p.material
        k = 1
        while name in taken and mat is not None and taken[name] is not mat:
            name = f"{p.material}.{k}"
            k += 1
        if mat is not None:
            taken.setdefault(name, mat)
        first.append(base + p.first)
        count.append(p.count)
        names.append(name)
    return first, count, names


def _walk(scene: Scene, wanted: Iterable[int]) -> Iterator[int]:
    """Step ``scene`` from its first frame to each of the increasing frame numbers
    ``wanted`` in turn, yielding each one's index in ``wanted`` when the scene is there."""
    scene.rewind()
    k = 0
    for f, frame in enumerate(wanted):
        while k < frame:
            scene.next_frame()
            k += 1
        yield f


def bake_gltf(path: str, frames: tuple[int, int, int], fps: float,
              skin: str = "smooth", clip: int = 0) -> dict[str, np.ndarray]:
    """The arrays of ``gpuskin bake`` for a glTF file, or any other asset the loader
    registry reads (FBX), see the module docstring; its animation ``clip`` (an index)
    played. The poses are the scene's own playback
    (:meth:`~engine.scene.Scene.add_asset`), so ``bake`` and view/render/check give one
    pose for one time."""
    from engine.asset.sample import skin_matrices
    from engine.formats.registry import load
    from engine.scene import Scene
    from engine.skinning.weighted import WeightedLayout, WeightedSkinner

    check_fps(fps)
    neutral = load(path)  # a glTF, an FBX: any asset the loader registry reads
    scene = Scene()
    chars = scene.add_asset(neutral, skin=skin, fps=fps, name=os.path.basename(path),
                            clips=[clip] if neutral.clips else None)
    if not chars:
        raise GpuskinError(f"{path}: no mesh to bake")
    ch, batch = chars[0], scene.batches()[0]
    layout = batch.layout
    assert isinstance(layout, WeightedLayout)  # a skin's layout
    mesh = neutral.meshes[0]
    model, morph = mesh.model, mesh.morph
    defaults = np.zeros(0) if morph is None else morph.default_weights
    p = int(mesh.skin_joints.shape[0])
    a, b, step = frames
    wanted = list(range(a, b, step))
    _check_bake_memory(len(wanted), model.num_vertices)
    times = np.array(wanted, np.float64) * ch.player.track.frame_time
    pal = np.empty((len(wanted), p + 1, 4, 4), np.float32)
    morph_weights = []
    for f in _walk(scene, wanted):
        pal[f] = batch.palettes()[0]
        w = ch.player.morph_weights(0)
        morph_weights.append(defaults if w is None else w)
    blend = "lbs" if skin == "rigid" else methods.blend_of(skin)
    if morph is not None:  # morph targets: each frame's own morphed rest pose
        from engine.skinning.morph import morphed_layout

        positions = np.empty((len(times), layout.num_vertices, 3), np.float32)
        normals = np.empty_like(positions)
        for f, weights in enumerate(morph_weights):
            sk = WeightedSkinner(morphed_layout(layout, morph, weights), 1, blend,
                                 name=os.path.basename(path))
            sk.skin(pal[f:f + 1])
            positions[f], normals[f] = sk.positions[0], sk.normals[0]
    else:
        sk = WeightedSkinner(layout, len(times), blend, name=os.path.basename(path))
        sk.skin(pal)
        positions, normals = sk.positions, sk.normals
    # the rest pose where the posed one is: the nodes' rest transforms, default weights
    rest_pal = np.tile(np.eye(4, dtype=np.float32), (1, p + 1, 1, 1))
    rest_pal[0, :p] = skin_matrices(neutral.skeletons[0], mesh.skin_joints, mesh.inverse_bind)
    rest_layout = layout
    if morph is not None:
        from engine.skinning.morph import morphed_layout

        rest_layout = morphed_layout(layout, morph, defaults)
    rest = WeightedSkinner(rest_layout, 1, "lbs", name=os.path.basename(path))
    rest.skin(rest_pal)
    taken: dict[str, Material] = {}
    first, count, names = _parts(layout.parts, 0, model.materials, taken)
    return {"positions": np.ascontiguousarray(positions),
            "normals": np.ascontiguousarray(normals),
            "rest_positions": np.ascontiguousarray(rest.positions[0]),
            "triangles": layout.triangles.copy(), "uvs": layout.uvs.astype(np.float32),
            "part_first": np.array(first, np.int64), "part_count": np.array(count, np.int64),
            "part_material": np.array(names, dtype=str),
            "frames": np.array(wanted, np.int64), "times": times,
            "_materials": taken}  # type: ignore[dict-item]


def _mtl(materials: dict[str, Material], folder: Path, final: Path) -> tuple[str, dict]:
    """The MTL text of ``materials`` for an OBJ set that will live in ``final``, and the
    textures to write beside it (file name -> bytes): embedded images, and copies of
    external ones (loaders read an OBJ's textures from its own folder only)."""
    lines = ["# gpuskin bake\n"]
    images: dict[str, bytes] = {}
    for name, m in materials.items():
        lines.append(f"\nnewmtl {name}\n")
        lines.append("Kd {:.6g} {:.6g} {:.6g}\n".format(*m.kd))
        lines.append("Ka {:.6g} {:.6g} {:.6g}\n".format(*m.ka))
        lines.append("Ks {:.6g} {:.6g} {:.6g}\n".format(*m.ks))
        if any(m.ke):
            lines.append("Ke {:.6g} {:.6g} {:.6g}\n".format(*m.ke))
        lines.append(f"Ns {m.ns:.6g}\nd {m.d:.6g}\nillum {m.illum}\n")
        if m.map_kd_image is not None:
            ext = {"image/png": ".png", "image/jpeg": ".jpg"}.get(m.map_kd_image.mime_type,
                                                                   ".png")
            file = "".join(c if c.isalnum() or c in "-_." else "_" for c in name) + ext
            images[file] = m.map_kd_image.data
            lines.append(f"map_Kd {file}\n")
        elif m.map_kd:
            # copied into the set: an OBJ's textures are read from its own folder only
            tex = Path(m.map_kd.replace("\\", "/"))
            if not tex.is_absolute() and m.base_dir:
                tex = Path(m.base_dir) / tex
            file = "".join(c if c.isalnum() or c in "-_." else "_" for c in tex.name)
            if file not in images:
                try:
                    images[file] = tex.read_bytes()
                except OSError:
                    import warnings

                    from engine.formats.errors import LoadWarning

                    warnings.warn(f"{m.name}: texture {tex.name} cannot be read; the OBJ "
                                  "sequence's material has no map_Kd", LoadWarning,
                                  stacklevel=3)
                    continue
            lines.append(f"map_Kd {file}\n")
    return "".join(lines), images


def write_obj_sequence(pattern: str, arrays: dict[str, np.ndarray]) -> list[Path]:
    """One OBJ a frame (``v``, ``vt``, ``vn``, ``mtllib``, ``usemtl`` a part,
    ``f v/vt/vn``), named by ``pattern % source_frame``, with one MTL beside them
    (``<name>.mtl``) and its textures copied beside them (embedded ones written out).

    Written as a set: every file goes into a temporary folder first. Where the target
    folder does not exist yet, that folder is renamed to it, so the whole set appears at
    once (one rename) or not at all. Where it exists, the files are moved in one by one
    (each a rename) only after all of them are written: a failure while writing leaves
    the folder as it was; only a failure between those renames (unlikely: one file
    system) can leave part of the new set beside the old files, each file whole.
    """
    import re
    import shutil
    import tempfile

    from engine.outputs import check_target, output_error

    frames = arrays.get("frames", np.arange(arrays["positions"].shape[0]))
    names = [Path(pattern % int(f)) for f in frames]
    final = names[0].parent
    if any(p.parent != final for p in names):
        raise GpuskinError(f"{pattern}: the frame number must be in the file name, not in "
                           "its folder")
    stem = re.sub(r"%[-+ #0-9.]*d", "", Path(pattern).name)
    mtl_name = (Path(stem).stem.rstrip("_-. ") or "bake") + ".mtl"
    exists = final.is_dir()
    # creates the folder (empty) and its parents, saying so; a rename may replace an
    # empty folder
    check_target(final / mtl_name, quiet=exists)
    host = final if exists else final.parent
    try:
        tmp = Path(tempfile.mkdtemp(dir=host, prefix=".gpuskin-bake-"))
    except OSError as exc:
        raise output_error(final, exc) from None
    try:
        mtl, images = _mtl(arrays.get("_materials", {}), tmp, final)  # type: ignore[arg-type]
        (tmp / mtl_name).write_text(mtl, encoding="utf-8")
        for file, data in images.items():
            (tmp / file).write_bytes(data)
        tri = arrays["triangles"].astype(np.int64) + 1
        uvs = arrays.get("uvs")
        vt = ("" if uvs is None else
              "".join(f"vt {u:.6g} {v:.6g}\n" for u, v in uvs.tolist()))
        ref = (lambda a: f"{a}/{a}/{a}") if uvs is not None else (lambda a: f"{a}//{a}")
        faces = []
        parts: Iterable[tuple[int, int, str]]
        if "part_first" in arrays:
            parts = zip(arrays["part_first"].tolist(), arrays["part_count"].tolist(),
                        arrays["part_material"].tolist(), strict=True)
        else:
            parts = iter([(0, len(tri), "default")])
        for first, count, material in parts:
            faces.append(f"usemtl {material}\n")
            faces += [f"f {ref(a)} {ref(b)} {ref(c)}\n"
                      for a, b, c in tri[first:first + count].tolist()]
        tail = vt + "".join(faces)
        for f, path in enumerate(names):
            body = [f"# gpuskin bake: frame {int(frames[f])}, t = {arrays['times'][f]:.6f} s\n",
                    f"mtllib {mtl_name}\n"]
            body += [f"v {x:.6g} {y:.6g} {z:.6g}\n"
                     for x, y, z in arrays["positions"][f].tolist()]
            body += [f"vn {x:.6g} {y:.6g} {z:.6g}\n"
                     for x, y, z in arrays["normals"][f].tolist()]
            body.append(tail)
            (tmp / path.name).write_text("".join(body), encoding="utf-8")
        if not exists:
            os.replace(tmp, final)
        else:
            for child in sorted(tmp.iterdir()):
                os.replace(child, final / child.name)
            tmp.rmdir()
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise output_error(final, exc) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return names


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
    rest, tris, uvs = [], [], []
    first: list[int] = []
    count: list[int] = []
    names: list[str] = []
    taken: dict[str, Material] = {}
    base = 0
    n_tris = 0
    for b, lay, sk in zip(batches, layouts, skinners, strict=True):
        # the rest pose in the world, as the posed one: each character's rest palette
        sk.absolute(b.palettes(rest=True))
        for i in range(b.num_instances):
            rest.append(sk.positions[i].copy())
            tris.append(lay.triangles.astype(np.int64) + base)
            uvs.append(lay.uvs)
            f_, c_, n_ = _parts(lay.parts, n_tris, b.model.materials, taken)
            first += f_
            count += c_
            names += n_
            base += lay.num_vertices
            n_tris += lay.num_triangles
    a, stop, step = frames
    wanted = range(a, stop, step)
    _check_bake_memory(len(wanted), base)
    ft = min(ch.player.motion.frame_time for ch in scene.characters)
    positions = np.empty((len(wanted), base, 3), np.float32)
    normals = np.empty_like(positions)
    for f in _walk(scene, wanted):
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
            "uvs": np.concatenate(uvs).astype(np.float32),
            "part_first": np.array(first, np.int64), "part_count": np.array(count, np.int64),
            "part_material": np.array(names, dtype=str),
            "frames": np.array(wanted, np.int64),
            "times": np.array(wanted, np.float64) * ft,
            "_materials": taken}  # type: ignore[dict-item]
