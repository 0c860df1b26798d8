"""Alias kept for :mod:`engine.commands._scene_args`, which imports the bone-mesh
scene from here; the generator lives in :mod:`engine.demo.bonemesh`."""

from engine.demo.bonemesh import bone_mesh, bone_mesh_scene

__all__ = ["bone_mesh", "bone_mesh_scene"]
