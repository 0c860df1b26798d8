"""Skinning: the shared vertex layout, bone palettes and the numpy CPU path."""

from engine.skinning.cpu import CpuSkinner, skin
from engine.skinning.layout import RigidLayout, SkinLayout, build_layout
from engine.skinning.palette import (
    FORMS,
    Form,
    absolute_palette,
    incremental_palette,
    increments,
    normal_matrices,
)

__all__ = [
    "FORMS",
    "Form",
    "CpuSkinner",
    "RigidLayout",
    "SkinLayout",
    "absolute_palette",
    "build_layout",
    "incremental_palette",
    "increments",
    "normal_matrices",
    "skin",
]
