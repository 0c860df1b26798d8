"""Scenes built from files: what ``render``, ``check``, ``view``, ``bake``, ``bench``
and ``batch`` are given.

The files are one scene file (``.toml``, read by :func:`engine.scenefile.load_scene`)
or model and motion files: every OBJ becomes a character playing every BVH (side by
side), an OBJ with no BVH a static model, a BVH with no OBJ plays on a generated bone
mesh, and a glTF file is a character playing its own animations (or the BVHs,
retargeted by joint name).

What a file is comes from its extension through the loader registry
(:mod:`engine.formats.registry`), in one place: :func:`kind_of`.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from engine.formats.errors import GpuskinError, LoadWarning
from engine.scenefile import MAX_VALUE
from engine.skinning import methods

if TYPE_CHECKING:
    from engine.animation.bindpose import ModelOptions
    from engine.asset import Asset
    from engine.formats.motion import Motion
    from engine.scene import Scene

FileRole = Literal["scene", "model", "motion", "asset", "materials"]

#: Formats of the loader registry that carry less than a whole asset: an OBJ is a mesh
#: (a model characters are built from), a BVH a skeleton and its motion. Every other
#: format the registry reads (glTF, GLB, and any added later) is an ``asset``: meshes
#: with their own skins and animations.
_PARTIAL: dict[str, FileRole] = {".obj": "model", ".bvh": "motion"}
#: Files that are not assets: scene files and MTL libraries.
_OTHER: dict[str, FileRole] = {".toml": "scene", ".mtl": "materials"}


def kind_of(path: str | os.PathLike[str]) -> FileRole | None:
    """What ``path`` holds by its extension (any letter case): a ``scene`` file, a
    ``model`` (OBJ), a ``motion`` (BVH), an ``asset`` with its own skin and animations
    (every other format of the loader registry, :mod:`engine.formats.registry`),
    ``materials`` (MTL), or None for an extension gpuskin does not read."""
    from engine.formats.registry import LOADERS

    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext in _OTHER:
        return _OTHER[ext]
    if ext in LOADERS:
        return _PARTIAL.get(ext, "asset")
    return None


def extensions(*kinds: FileRole) -> tuple[str, ...]:
    """The extensions of files of ``kinds`` (all kinds when none is given), sorted."""
    from engine.formats.registry import LOADERS

    every = sorted({*LOADERS, *_OTHER})
    return tuple(ext for ext in every if not kinds or kind_of("x" + ext) in kinds)


def parse_unit_scale(value: float | str) -> float | str:
    """``--unit-scale``: ``"auto"`` or a finite number in (0, 1e9]; GpuskinError otherwise."""
    if value == "auto":
        return "auto"
    try:
        scale = float(value)
    except (TypeError, ValueError):
        raise GpuskinError(f"--unit-scale: expected a number or 'auto', got {value!r}") from None
    if not (math.isfinite(scale) and 0 < scale <= MAX_VALUE):
        raise GpuskinError(f"--unit-scale: must be a finite number > 0 and <= {MAX_VALUE:g}, "
                           f"got {value!r}")
    return scale


def check_spacing(value: float | None) -> float | None:
    """``--spacing``: None (the default) or a finite distance in [0, 1e9]."""
    if value is None:
        return None
    if not (math.isfinite(value) and 0 <= value <= MAX_VALUE):
        raise GpuskinError(f"--spacing: must be a finite number >= 0 and <= {MAX_VALUE:g}, "
                           f"got {value:g}")
    return float(value)


def check_skin(value: str | None) -> str | None:
    """``--skin``: None or one of the skin methods table's names."""
    if value is None:
        return None
    try:
        return methods.method(value).name
    except ValueError as exc:
        raise GpuskinError(f"--{exc}") from None


def scene_from_files(files: Sequence[str | os.PathLike[str]], *, unit_scale: float | str = "auto",
                     spacing: float | None = None, skin: str | None = None,
                     model: ModelOptions | None = None,
                     clip: str | int | None = None) -> Scene:
    """The :class:`engine.scene.Scene` that ``files`` name (loading every file).

    Args:
        files: one scene ``.toml``, or OBJ, BVH, glTF/GLB files (see the module docstring).
        unit_scale: BVH units to the scene's, or ``"auto"`` (files only).
        spacing: distance between characters built from files (default: 1.2 times the
            widest model).
        skin: a skin method's name (:mod:`engine.skinning.methods`); default rigid for
            OBJ + BVH, smooth for glTF. A scene file says it per instance.
        model: how an OBJ meets its BVH's skeleton: bind pose, model transforms,
            automatic alignment (:mod:`engine.animation.bindpose`; default: automatic).
        clip: the one clip every character plays, by name or index (``--clip``): a glTF
            file's animation (:meth:`engine.asset.Asset.clip`), one of the BVH files
            (each is a clip, named after its file), or in a scene file one of each
            instance's motions (by its ``[motions]`` name, or its place in the
            instance's list). None: every clip, the first playing first.

    Raises:
        GpuskinError: a missing file, an unknown extension, a mix that cannot be played.
    """
    paths = [os.fspath(f) for f in files]
    if not paths:
        raise GpuskinError("give a scene file, or model and motion files")
    for f in paths:
        if not Path(f).exists() and not Path(f).is_symlink():  # a loop: the loader says so
            raise GpuskinError(f"{f}: no such file")
    by_kind: dict[FileRole | None, list[str]] = {}
    for f in paths:
        by_kind.setdefault(kind_of(f), []).append(f)
    skin = check_skin(skin)
    scale = parse_unit_scale(unit_scale)
    gap = check_spacing(spacing)
    tomls = by_kind.get("scene", [])
    if tomls:
        if len(paths) != 1:
            raise GpuskinError(f"{tomls[0]}: give one scene file, or OBJ and BVH files, not both")
        if skin is not None:
            raise GpuskinError(f"--skin: {tomls[0]} sets skin = \"...\" per [[instance]]; "
                               "--skin is for characters built from files")
        from engine.scenefile import load_scene

        _check_instances(tomls[0])
        if clip is None:
            return load_scene(tomls[0])
        return _scene_file_clip(tomls[0], clip)
    other = [f for k, fs in by_kind.items() if k not in ("model", "motion", "asset")
             for f in fs]
    if other:
        raise GpuskinError(f"{other[0]}: not a scene file (.toml) nor a model or motion file "
                           f"({', '.join(extensions('model', 'motion', 'asset'))})")
    objs, bvhs, gltfs = (by_kind.get(k, []) for k in ("model", "motion", "asset"))
    from engine.scene import Scene

    if clip is not None and bvhs:
        bvhs = [_bvh_clip(bvhs, clip)]
        clip = None if gltfs else clip

    if gltfs:
        if objs:
            raise GpuskinError(f"{gltfs[0]}: give glTF files with BVH files (retargeted onto "
                               "their skins by joint name) or on their own, not with OBJ files")
        return _gltf_scene(gltfs, bvhs, skin or "smooth", gap, clip)
    if objs:
        _same_skeletons(bvhs)
        from engine.animation.bindpose import prepare

        scene = Scene.from_files(objs, bvhs, spacing=gap, unit_scale=scale,
                                 skin=skin or "rigid",
                                 fit=lambda m, motion: prepare(m, motion, model))
        if bvhs:
            _warn_size_mismatch(scene, objs, bvhs[0])
        return scene
    from engine.demo.bonemesh import bone_mesh_scene
    from engine.formats import load_bvh

    return bone_mesh_scene([load_bvh(p) for p in bvhs], unit_scale=scale)


def _quiet_load(path: str | os.PathLike[str]) -> Asset:
    """``engine.load(path)`` without its warnings (the scene's own load gives them)."""
    from engine.formats.registry import load

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LoadWarning)
        return load(path)


def clip_names(path: str | os.PathLike[str]) -> list[str]:
    """The clips a file holds, in order (a BVH: one, named after the file)."""
    return [c.name for c in _quiet_load(path).clips]


def clips_of(files: Sequence[str | os.PathLike[str]]) -> list[str]:
    """The names of the clips ``files`` can play (``--clip all``): a glTF file's
    animations, the BVH files' stems, a scene file's ``[motions]`` names."""
    paths = [os.fspath(f) for f in files]
    kinds = [kind_of(p) for p in paths]
    if "scene" in kinds:
        from engine.scenefile import read_spec

        return list(read_spec(paths[kinds.index("scene")]).motions)
    bvhs = [p for p, k in zip(paths, kinds, strict=True) if k == "motion"]
    if bvhs:
        return [os.path.splitext(os.path.basename(p))[0] for p in bvhs]
    assets = [p for p, k in zip(paths, kinds, strict=True) if k == "asset"]
    return clip_names(assets[0]) if assets else []


def clip_index(path: str | os.PathLike[str], key: str | int) -> int:
    """The index of clip ``key`` (a name, or an index) of ``path``'s asset
    (:meth:`engine.asset.Asset.clip`); GpuskinError naming the clips otherwise."""
    asset = _quiet_load(path)
    try:
        chosen = asset.clip(key)
    except KeyError as exc:
        raise GpuskinError(f"--clip: {exc.args[0]}") from None
    return next(i for i, c in enumerate(asset.clips) if c is chosen)


def _bvh_clip(bvhs: list[str], key: str | int) -> str:
    """The BVH file that is clip ``key``: each BVH file is one clip, named after it."""
    names = [os.path.splitext(os.path.basename(p))[0] for p in bvhs]
    text = str(key)
    if text.isdigit() and int(text) < len(bvhs):
        return bvhs[int(text)]
    if text in names:
        return bvhs[names.index(text)]
    listed = ", ".join(repr(n) for n in names)
    raise GpuskinError(f"--clip: no clip {text!r} in the BVH files (clips: {listed}; or "
                       f"0..{len(bvhs) - 1})")


def _scene_file_clip(path: str, key: str | int) -> Scene:
    """A scene file's scene, each instance playing only its motion ``key`` (its
    ``[motions]`` name, or its place in the instance's list)."""
    from engine.scenefile import read_spec

    spec = read_spec(path)
    text = str(key)
    for inst in spec.instances:
        if text in inst.motions:
            inst.motions = [text]
        elif text.isdigit() and int(text) < len(inst.motions):
            inst.motions = [inst.motions[int(text)]]
        else:
            who = inst.name or inst.model or inst.motions[0]
            raise GpuskinError(f"--clip: instance {who!r} of {path} has no motion {text!r} "
                               f"(its motions: {', '.join(inst.motions)})")
    played = {m for inst in spec.instances for m in inst.motions}
    spec.motions = {k: v for k, v in spec.motions.items() if k in played}  # no "never played"
    return spec.build()


def _check_instances(path: str) -> None:
    """Refuse a scene file of more than :data:`~engine.pipeline.limits.MAX_INSTANCES`
    instances before reading it (its tables are counted in the raw text; reading and
    building 100,000 instances would take minutes and gigabytes first)."""
    import re

    from engine.pipeline.limits import MAX_INSTANCES

    if not os.path.isfile(path):
        return  # not a regular file: the scene reader says what it is
    with open(path, "rb") as f:
        text = f.read(64 << 20)
    count = len(re.findall(rb"^[ \t]*\[\[[ \t]*(?:instance|static)[ \t]*\]\]", text,
                           re.MULTILINE))
    if count > MAX_INSTANCES:
        raise GpuskinError(f"{path}: {count} instances, more than gpuskin builds in one scene "
                           f"({MAX_INSTANCES}); split it into smaller scenes")


def _same_skeletons(bvhs: list[str]) -> None:
    """Every OBJ plays every BVH: they must share one skeleton (else one line, exit 2)."""
    if len(bvhs) < 2:
        return
    from engine.animation.clock import same_skeleton
    from engine.formats import load_bvh

    motions: list[Motion] = [load_bvh(p) for p in bvhs]
    for path, m in zip(bvhs[1:], motions[1:], strict=True):
        if not same_skeleton(motions[0], m):
            raise GpuskinError(
                f"{path}: a different skeleton from {bvhs[0]} ({m.num_joints} joints against "
                f"{motions[0].num_joints}); a model plays motions of one skeleton: give them "
                f"with separate models in a scene file")


def _gltf_scene(paths: list[str], bvhs: list[str], skin: str, gap: float | None,
                clip: str | int | None = None) -> Scene:
    """Each asset file (glTF, GLB, FBX ... read through the loader registry) as a
    character playing its animations (or the BVHs, retargeted by joint name; or only its
    animation ``clip``), side by side along X."""
    import numpy as np

    from engine.formats import load_bvh
    from engine.formats.registry import load
    from engine.scene import Placement, Scene

    assets = [load(p) for p in paths]
    chosen: list[list[int] | None] = [None] * len(assets)
    if clip is not None:
        for k, asset in enumerate(assets):
            try:
                picked = asset.clip(clip)
            except KeyError as exc:
                raise GpuskinError(f"--clip: {exc.args[0]}") from None
            chosen[k] = [next(i for i, c in enumerate(asset.clips) if c is picked)]
    motions = [load_bvh(p) for p in bvhs]
    if gap is None:
        widths = []
        for a in assets:
            points = [m.model.positions for m in a.meshes if m.model.num_vertices]
            widths.append(float(np.ptp(np.concatenate(points)[:, 0])) if points else 1.0)
        gap = 1.2 * max(widths, default=1.0)
    scene = Scene()
    for i, (asset, clips) in enumerate(zip(assets, chosen, strict=True)):
        try:
            scene.add_asset(asset, Placement(position=(i * gap, 0.0, 0.0)), skin=skin,
                            motions=motions, clips=clips)
        except ValueError as exc:  # no joint names in common
            raise GpuskinError(str(exc)) from None
    return scene


def _warn_size_mismatch(scene: Scene, objs: list[str], bvh: str) -> None:
    """One warning per model more than 3x taller or shorter than its skeleton (same
    file units: a unit mix-up, and the mesh flies off its bones), with both sizes."""
    import numpy as np

    from engine.animation.units import SIZE_MISMATCH, rest_height, size_mismatch

    for path, ch in zip(objs, scene.characters, strict=False):
        p = ch.model.positions
        model_h = float(np.ptp(p[:, 1])) if len(p) else 0.0
        skel_h = rest_height(ch.motions[0])
        if size_mismatch(model_h, skel_h):
            warnings.warn(LoadWarning(
                f"{path}: the model is {model_h:.4g} units tall, its skeleton {skel_h:.4g} "
                f"({bvh}), more than {SIZE_MISMATCH:g}x apart: are they in the same unit? "
                f"(--model-scale scales the OBJ, or it will not follow its bones)"), stacklevel=2)
