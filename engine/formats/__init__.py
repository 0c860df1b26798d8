"""Pure parsers: text -> dataclasses. Nothing here imports moderngl or glfw."""

from engine.formats.bvh import load_bvh, parse_bvh
from engine.formats.errors import GpuskinError, LoadWarning, ParseError
from engine.formats.model import Material, Model, Part
from engine.formats.motion import Motion
from engine.formats.mtl import load_mtl, parse_mtl
from engine.formats.obj import load_obj, parse_obj

__all__ = [
    "GpuskinError",
    "LoadWarning",
    "Material",
    "Model",
    "Motion",
    "ParseError",
    "Part",
    "load_bvh",
    "load_mtl",
    "load_obj",
    "parse_bvh",
    "parse_mtl",
    "parse_obj",
]
