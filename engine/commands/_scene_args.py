"""Scene arguments shared by ``render``, ``check``, ``view`` and ``bench``.

``SCENE_OR_FILES`` is one scene file (``.toml``, read by
:func:`engine.scenefile.load_scene`) or OBJ and BVH files: every OBJ becomes a
character playing every BVH (side by side), an OBJ with no BVH a static model,
and a BVH with no OBJ plays on a generated bone mesh.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from engine.formats.errors import GpuskinError


def parse_size(text: str) -> tuple[int, int]:
    """``--size WxH`` -> (width, height), both > 0 (an argparse ``type=``)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH, e.g. 1280x720, got {text!r}") from None
    if not (0 < w <= 16384 and 0 < h <= 16384):  # GL_MAX_RENDERBUFFER_SIZE is rarely above
        raise argparse.ArgumentTypeError(f"width and height must be 1..16384, got {text!r}")
    return w, h


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``SCENE_OR_FILES`` and the options that shape a scene built from files."""
    parser.add_argument("files", nargs="+", metavar="SCENE_OR_FILES",
                        help="a scene .toml, or .obj and .bvh files")
    parser.add_argument("--unit-scale", default="auto", metavar="S|auto",
                        help="scale of BVH units to the scene's (default auto: 0.01 for "
                             "centimetre skeletons); files only")
    parser.add_argument("--spacing", type=float, default=None, metavar="D",
                        help="distance between characters built from files (default: 1.2 "
                             "times the widest model)")
    parser.add_argument("--skin", choices=("rigid", "smooth", "dqs"), default=None,
                        help="characters built from files: rigid (OBJ groups follow their "
                             "joints; the default for OBJ + BVH), smooth (automatic weights, "
                             "linear blend; the default for glTF) or dqs (dual quaternions); "
                             "a scene file says it per [[instance]]")


def _unit_scale(text: str) -> float | str:
    if text == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise GpuskinError(f"--unit-scale: expected a number or 'auto', got {text!r}") from None
    if not value > 0:
        raise GpuskinError(f"--unit-scale: must be > 0, got {text!r}")
    return value


def scene_from_args(args: argparse.Namespace):
    """The :class:`engine.scene.Scene` the arguments name (loading every file)."""
    files = [str(f) for f in args.files]
    for f in files:
        if not Path(f).exists() and not Path(f).is_symlink():  # a loop: the loader says so
            raise GpuskinError(f"{f}: no such file")
    tomls = [f for f in files if f.lower().endswith(".toml")]
    skin = getattr(args, "skin", None)
    if tomls:
        if len(files) != 1:
            raise GpuskinError(f"{tomls[0]}: give one scene file, or OBJ and BVH files, not both")
        if skin is not None:
            raise GpuskinError(f"--skin: {tomls[0]} sets skin = \"...\" per [[instance]]; "
                               "--skin is for characters built from files")
        from engine.scenefile import load_scene

        return load_scene(tomls[0])
    objs = [f for f in files if f.lower().endswith(".obj")]
    bvhs = [f for f in files if f.lower().endswith(".bvh")]
    gltfs = [f for f in files if f.lower().endswith((".gltf", ".glb"))]
    other = [f for f in files if f not in objs and f not in bvhs and f not in gltfs]
    if other:
        raise GpuskinError(f"{other[0]}: not a .toml, .obj or .bvh file, nor a .gltf or .glb")
    unit_scale = _unit_scale(getattr(args, "unit_scale", "auto"))
    spacing = getattr(args, "spacing", None)
    from engine.scene import Scene

    if gltfs:
        if objs:
            raise GpuskinError(f"{gltfs[0]}: give glTF files with BVH files (retargeted onto "
                               "their skins by joint name) or on their own, not with OBJ files")
        return _gltf_scene(gltfs, bvhs, skin or "smooth", spacing)
    if objs:
        _same_skeletons(bvhs)
        scene = Scene.from_files(objs, bvhs, spacing=spacing, unit_scale=unit_scale,
                                 skin=skin or "rigid")
        if bvhs:
            _warn_size_mismatch(scene, objs, bvhs[0])
        return scene
    return _bone_mesh_scene(bvhs, unit_scale)


def _same_skeletons(bvhs: list[str]) -> None:
    """Every OBJ plays every BVH: they must share one skeleton (else one line, exit 2)."""
    if len(bvhs) < 2:
        return
    from engine.animation.clock import same_skeleton
    from engine.formats import load_bvh

    motions = [load_bvh(p) for p in bvhs]
    for path, m in zip(bvhs[1:], motions[1:], strict=True):
        if not same_skeleton(motions[0], m):
            raise GpuskinError(
                f"{path}: a different skeleton from {bvhs[0]} ({m.num_joints} joints against "
                f"{motions[0].num_joints}); a model plays motions of one skeleton: give them "
                f"with separate models in a scene file")


def _gltf_scene(paths: list[str], bvhs: list[str], skin: str, spacing: float | None):
    """Each glTF file as a character playing its animations (or the BVHs, retargeted by
    joint name), side by side along X."""
    import numpy as np

    from engine.formats import load_bvh
    from engine.formats.gltf import load_gltf
    from engine.scene import Placement, Scene

    assets = [load_gltf(p) for p in paths]
    motions = [load_bvh(p) for p in bvhs]
    if spacing is None:
        widths = [float(np.ptp(a.model.positions[:, 0])) if a.model.num_vertices else 1.0
                  for a in assets]
        spacing = 1.2 * max(widths, default=1.0)
    scene = Scene()
    for i, asset in enumerate(assets):
        try:
            scene.add_gltf(asset, Placement(position=(i * spacing, 0.0, 0.0)), skin=skin,
                           motions=motions)
        except ValueError as exc:  # no joint names in common
            raise GpuskinError(str(exc)) from None
    return scene


def _warn_size_mismatch(scene, objs: list[str], bvh: str) -> None:
    """One warning per model more than 3x taller or shorter than its skeleton (same
    file units: a unit mix-up, and the mesh flies off its bones), with both sizes."""
    import warnings

    import numpy as np

    from engine.animation.units import SIZE_MISMATCH, rest_height, size_mismatch
    from engine.formats.errors import LoadWarning

    for path, ch in zip(objs, scene.characters, strict=False):
        p = ch.model.positions
        model_h = float(np.ptp(p[:, 1])) if len(p) else 0.0
        skel_h = rest_height(ch.motions[0])
        if size_mismatch(model_h, skel_h):
            warnings.warn(LoadWarning(
                f"{path}: the model is {model_h:.4g} units tall, its skeleton {skel_h:.4g} "
                f"({bvh}), more than {SIZE_MISMATCH:g}x apart: are they in the same unit? "
                f"(scale the OBJ, or it will not follow its bones)"), stacklevel=2)


def _bone_mesh_scene(bvhs: list[str], unit_scale: float | str):
    from engine.demo.bonemesh import bone_mesh_scene
    from engine.formats import load_bvh

    return bone_mesh_scene([load_bvh(p) for p in bvhs], unit_scale=unit_scale)
