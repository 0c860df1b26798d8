"""gpuskin: a GPU-compute skinning engine.

The pipeline, data flowing one way::

    files --(engine.formats)--> Model, Motion
          --(engine.animation)--> bone matrices per frame
          --(engine.skinning: numpy | engine.gpu: compute pass)--> skinned vertices
          --(engine.gpu: raster pass)--> pixels (window, PNG, video)

Only :mod:`engine.gpu` (and the viewer) import moderngl / glfw: importing
``engine`` does not; ``engine.SceneRenderer`` and ``engine.create_headless``
import the GPU layer when first asked for.

    from engine import CpuSceneSkinner, Placement, Scene, load, load_bvh, load_obj

``engine.load(path)`` reads any format gpuskin knows (OBJ, BVH, glTF/GLB, FBX) into the
format-neutral :class:`engine.asset.Asset`.
"""

import typing as _typing

from engine.formats import (
    GpuskinError,
    LoadWarning,
    Material,
    Model,
    Motion,
    ParseError,
    Part,
    load_bvh,
    load_mtl,
    load_obj,
    parse_bvh,
    parse_mtl,
    parse_obj,
)
from engine.formats.registry import load
from engine.scene import CpuSceneSkinner, Placement, Scene
from engine.scenefile import load_scene

if _typing.TYPE_CHECKING:
    from engine.gpu.context import create_headless
    from engine.gpu.render import SceneRenderer

__version__ = "0.2.0"

# The GPU names, imported on first use (they import moderngl).
_LAZY = {"SceneRenderer": "engine.gpu.render", "create_headless": "engine.gpu.context"}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'engine' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = [
    "CpuSceneSkinner",
    "GpuskinError",
    "LoadWarning",
    "Material",
    "Model",
    "Motion",
    "ParseError",
    "Part",
    "Placement",
    "Scene",
    "SceneRenderer",
    "__version__",
    "create_headless",
    "load",
    "load_bvh",
    "load_mtl",
    "load_obj",
    "load_scene",
    "parse_bvh",
    "parse_mtl",
    "parse_obj",
]


def __dir__() -> list[str]:
    # The public names only: not the subpackages imported on the way, nor helpers.
    return sorted(__all__)
