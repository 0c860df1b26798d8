"""Skinning: the shared vertex layout, bone palettes and the numpy CPU path."""

from engine.skinning.cpu import CpuSkinner, skin
from engine.skinning.layout import SkinLayout, build_layout
from engine.skinning.palette import absolute_palette, incremental_palette, normal_matrices

__all__ = [
    "CpuSkinner",
    "SkinLayout",
    "absolute_palette",
    "build_layout",
    "incremental_palette",
    "normal_matrices",
    "skin",
]
