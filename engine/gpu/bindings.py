"""Every binding index the shaders use, in one place.

Python injects these into each shader as ``#define`` lines (see
:func:`defines`), so a shader never hard-codes a number that Python must match.
"""

from __future__ import annotations

# -- compute pass (shaders/compute/skin.comp): shader storage buffer bindings --
#: rest positions and palette slot: (V, 4) float32, w holds the slot's uint bits.
SSBO_REST = 0
#: rest normals, tightly packed xyz float32 (or packed, see ``NORMAL_PACKING``).
SSBO_REST_NORMALS = 1
#: per workgroup: uvec4(first rest vertex, vertex count, first output vertex, first matrix).
SSBO_GROUPS = 3
#: (instances * slots) mat4 palette, the only per-frame upload.
SSBO_PALETTE = 4
#: skinned vertices, also bound as the raster pass's VBO.
SSBO_OUT = 5
#: weighted layouts: per vertex 4 (or 8) palette slots, 16 bits each.
SSBO_JOINTS = 6
#: weighted layouts: per vertex 4 (or 8) float32 weights.
SSBO_WEIGHTS = 7
#: morph targets: position and normal delta (vec4 pairs) of every target and vertex.
SSBO_MORPH_DELTAS = 8
#: morph targets, per frame: each group's instance, per instance its active list's
#: header, the active (target, weight) entries.
SSBO_MORPH_TABLE = 9

# -- raster pass: vertex attribute locations --
ATTR_POSITION = 0
ATTR_NORMAL = 1
ATTR_UV = 2
ATTR_COLOR = 3

# -- raster pass: texture units --
TEXTURE_DIFFUSE = 0


def defines() -> dict[str, int]:
    """The bindings above as ``{"BINDING_NAME": index}``, for shader defines."""
    return {
        f"BINDING_{name}": value
        for name, value in globals().items()
        if name.isupper() and isinstance(value, int)
    }
