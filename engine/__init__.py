"""gpuskin: a GPU-compute skinning engine.

The pipeline, data flowing one way::

    files --(engine.formats)--> Model, Motion
          --(engine.animation)--> bone matrices per frame
          --(engine.skinning: numpy | engine.gpu: compute pass)--> skinned vertices
          --(engine.gpu: raster pass)--> pixels (window, PNG, video)

Only :mod:`engine.gpu` (and the viewer) import moderngl / glfw.
"""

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

__version__ = "0.1.0"

__all__ = [
    "GpuskinError",
    "LoadWarning",
    "Material",
    "Model",
    "Motion",
    "ParseError",
    "Part",
    "__version__",
    "load_bvh",
    "load_mtl",
    "load_obj",
    "parse_bvh",
    "parse_mtl",
    "parse_obj",
]
