"""Skinning: the shared vertex layout and the numpy CPU path."""

from engine.skinning.layout import SkinLayout, build_layout

__all__ = ["SkinLayout", "build_layout"]
