"""Export: a scene, or one glTF file, as the neutral asset model that
:func:`engine.formats.gltf_write.write_gltf` writes (``gpuskin export``).

* One glTF or FBX file on its own is taken from the neutral asset model
  (:func:`engine.formats.registry.load`): its node tree, skin, clips (keys as they
  are), morph targets and materials.
* Anything else gpuskin plays (OBJ + BVH, a scene ``.toml``, a glTF with BVH motions
  retargeted onto it) is taken from the scene (:func:`scene_asset`): each character is
  a skeleton under a root joint that holds its placement, a skin (an OBJ's rigid groups
  as weight-1 influences, ``--skin smooth`` the automatic weights, a glTF's own
  weights) and one clip per motion whose keys are the motion's frames (LINEAR: the
  scene slerps between frames as glTF does); static models are meshes placed in the
  world. Characters' motions of one name become one glTF animation.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from engine.asset import Asset
from engine.formats.errors import GpuskinError
from engine.formats.model import Model

if TYPE_CHECKING:
    from engine.scene import Scene
    from engine.skinning.layout import SkinLayout


def export_file(files: Sequence[str | os.PathLike[str]], output: str | os.PathLike[str], *,
                unit_scale: float | str = "auto", spacing: float | None = None,
                skin: str | None = None) -> tuple[Asset, int]:
    """Write the export of ``files`` to ``output`` (.glb or .gltf): (the asset, bytes).
    The target is checked first, so an unwritable one fails before any loading."""
    from engine.formats.gltf_write import EXTENSIONS, write_gltf
    from engine.outputs import check_target

    if Path(output).suffix.lower() not in EXTENSIONS:
        raise GpuskinError(f"{output}: export writes .glb or .gltf")
    check_target(output, quiet=True)
    asset = export_asset(files, unit_scale=unit_scale, spacing=spacing, skin=skin)
    return asset, write_gltf(asset, output)


def _placement_trs(g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A placement ``T · R · s`` (uniform s) as translation, (w, x, y, z), scale."""
    from engine.asset import quat

    a = g[:3, :3]
    s = float(np.cbrt(np.linalg.det(a)))
    r = a / s
    return g[:3, 3].copy(), quat.from_matrices(r), np.full(3, s)


def _layout_model(layout: SkinLayout, model: Model) -> Model:
    """The layout's vertices as a :class:`Model` (rest pose, parts, materials)."""
    return Model(positions=np.asarray(layout.rest_positions, np.float32),
                 normals=np.asarray(layout.rest_normals, np.float32),
                 uvs=np.asarray(layout.uvs, np.float32),
                 triangles=np.asarray(layout.triangles, np.uint32), groups={},
                 group_sets=[], triangle_group_set=np.zeros(len(layout.triangles), np.int32),
                 materials=dict(model.materials), parts=list(layout.parts),
                 source=model.source)


def scene_asset(scene: Scene, name: str = "scene") -> Asset:
    """The scene's characters and statics in the neutral model, as
    :func:`~engine.formats.gltf_write.write_gltf` writes it (see the module docstring).

    Exact at the motions' frames: joint ``j``'s world is ``G · W_j(frame)`` and its inverse
    bind matrix ``W_rest_j^-1``, so every joint matrix is the scene's palette entry
    ``G · W_j · W_rest_j^-1``; the static slot follows the placement root."""
    from engine.asset import Clip, Interpolation, JointTrack, Skeleton, SkinnedMesh
    from engine.skinning.weighted import WeightedLayout

    asset = Asset(source=name)
    clip_tracks: dict[str, list[tuple[int, list, float, float]]] = {}
    models: dict[int, Model] = {}
    for b, batch in enumerate(scene.batches()):
        layout = batch.layout
        key = id(layout)
        if key not in models:
            models[key] = _layout_model(layout, batch.model)
        nj = layout.num_joints
        if isinstance(layout, WeightedLayout):
            joints, weights = np.asarray(layout.joints, np.int64), np.asarray(layout.weights)
        else:
            joints = np.asarray(layout.bone_index, np.int64)[:, None]
            weights = np.ones((joints.shape[0], 1), np.float32)
        for i, ch in enumerate(batch.characters):
            player = ch.player
            track0 = player.tracks[0]
            motion = player.motions[0]
            label = ch.name or Path(batch.model.source).stem or f"character{b}"
            t0, r0, s0 = _placement_trs(np.asarray(ch.G, np.float64))
            q, t, s = track0.rest_local
            nsk = track0.num_joints  # the skeleton's joints (a skin's palette may differ)
            palette = (np.arange(nj) if track0.skin_joints is None
                       else np.asarray(track0.skin_joints, np.int64))
            names = [f"{label}#{i}" if len(batch.characters) > 1 else label] + [
                str(n) for n in motion.joint_names]
            parents = np.r_[-1, np.where(motion.parents >= 0, motion.parents + 1, 0)]
            sk = Skeleton(names=tuple(names), parents=parents,
                          translation=np.r_[[t0], t],
                          rotation=np.r_[[r0], q],
                          scale=np.r_[[s0], np.ones((nsk, 3)) if s is None else s],
                          source=label)
            k = len(asset.skeletons)
            asset.skeletons.append(sk)
            ibm = np.concatenate([np.asarray(track0.rest_inverse, np.float64),
                                  np.eye(4)[None]])
            asset.meshes.append(SkinnedMesh(
                model=models[key], skeleton=k, joints=joints, weights=weights,
                skin_joints=np.r_[palette + 1, 0].astype(np.int32),
                inverse_bind=ibm, name=names[0]))
            for m, (tr, mo) in enumerate(zip(player.tracks, player.motions, strict=True)):
                frames = max(tr.num_frames, 1)
                qs, ts, ss = [], [], []
                for f in range(frames):
                    qf, tf, sf = tr.local(f, player.root_motion)
                    qs.append(qf)
                    ts.append(tf)
                    ss.append(sf)
                times = np.arange(frames) * float(mo.frame_time)
                interp: Interpolation = "LINEAR" if player.interpolate else "STEP"
                tracks = []
                for j in range(nsk):
                    tracks.append(JointTrack(j + 1, "rotation", interp, times,
                                             np.array([x[j] for x in qs])))
                    tracks.append(JointTrack(j + 1, "translation", interp, times,
                                             np.array([x[j] for x in ts])))
                    if ss[0] is not None:
                        tracks.append(JointTrack(j + 1, "scale", interp, times,
                                                 np.array([x[j] for x in ss
                                                           if x is not None])))
                clip_name = Path(mo.source).stem or f"motion{m}"
                clip_tracks.setdefault(clip_name, []).append(
                    (k, tracks, 0.0, float(times[-1])))
    for clip_name, entries in clip_tracks.items():
        for k, tracks, start, end in entries:
            asset.clips.append(Clip(name=clip_name, skeleton=k, tracks=tuple(tracks),
                                    start=start, end=end))
    for st in getattr(scene, "statics", []):
        g = np.asarray(st.G, np.float64)
        model = st.model
        p = np.asarray(model.positions, np.float64) @ g[:3, :3].T + g[:3, 3]
        n = np.asarray(model.normals, np.float64) @ np.linalg.inv(g[:3, :3])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        placed = Model(positions=p.astype(np.float32), normals=n.astype(np.float32),
                       uvs=model.uvs, triangles=model.triangles, groups=model.groups,
                       group_sets=model.group_sets,
                       triangle_group_set=model.triangle_group_set,
                       materials=model.materials, parts=model.parts, source=model.source)
        asset.meshes.append(SkinnedMesh(model=placed, name=Path(model.source).stem or "static"))
    return asset


def export_asset(files: Sequence[str | os.PathLike[str]], *, unit_scale: float | str = "auto",
                 spacing: float | None = None, skin: str | None = None) -> Asset:
    """The asset ``gpuskin export`` writes for ``files`` (and the scene options of
    :func:`engine.pipeline.files.scene_from_files`)."""
    from engine.pipeline.files import kind_of

    files = [os.fspath(f) for f in files]
    if len(files) == 1 and kind_of(files[0]) == "asset" and skin in (None, "smooth"):
        # one skinned file (glTF, FBX): its own tree, skins, clips and morph targets
        if not Path(files[0]).exists():
            raise GpuskinError(f"{files[0]}: no such file")
        from engine.formats.registry import load

        return load(files[0])
    from engine.pipeline.files import scene_from_files

    scene = scene_from_files(files, unit_scale=unit_scale, spacing=spacing, skin=skin)
    if not scene.batches():
        raise GpuskinError("export: the scene has no animated character")
    if skin == "dqs":
        import warnings

        from engine.formats.errors import LoadWarning

        warnings.warn("glTF skins blend linearly: the dqs weights are exported, to be "
                      "played as linear blend", LoadWarning, stacklevel=2)
    return scene_asset(scene, name=Path(files[0]).stem)


