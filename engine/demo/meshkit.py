"""The demo's mesh primitives: :mod:`engine.formats.meshkit`, beside the Model they
build (the skeleton code's bone meshes use them too), under the demo's name."""

from engine.formats.meshkit import (
    MeshBuilder,
    Piece,
    box,
    capsule,
    cylinder,
    ellipsoid,
    frame_along,
    grid,
    lathe,
    mtl_text,
    smooth_normals,
    sphere,
    torus,
)

__all__ = ["MeshBuilder", "Piece", "box", "capsule", "cylinder", "ellipsoid", "frame_along",
           "grid", "lathe", "mtl_text", "smooth_normals", "sphere", "torus"]
