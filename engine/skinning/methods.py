"""The skin methods, in one table: what ``--skin``, a scene file's ``skin = "..."``,
the layouts, the numpy path and the compute shader all read.

=========  ==========  ============  ===================  ===============
name       layout      CPU blend     palette encoding     shader flag
=========  ==========  ============  ===================  ===============
rigid      rigid       one slot      matrix (3 rows)      none
smooth     weighted    ``lbs``       matrix (3 rows)      none
dqs        weighted    ``dqs``       dual quaternion      ``SKIN_FLAG_DQS``
=========  ==========  ============  ===================  ===============

* *name*: the user's word (CLI ``--skin``, scene files, ``Scene.add_character``).
* *layout*: the :class:`~engine.skinning.layout.SkinLayout` kind it needs: ``rigid``
  (each vertex follows one palette slot) or ``weighted`` (up to 4 or 8 weighted
  slots a vertex).
* *CPU blend*: the weighted layout's ``method`` (``WeightedLayout.method``) and the
  blend :class:`~engine.skinning.weighted.WeightedSkinner` runs: linear blend of
  the matrices, or dual quaternions (Kavan et al. 2007).
* *palette encoding*: what a palette row holds on the GPU: the top three rows of
  the 4x4 matrix, or ``[real, dual, (scale, 0, 0, 0)]``.
* *shader flag*: the bit a workgroup's vertex count carries (``groups[].y``) for
  the shader to take that blend; injected into GLSL as ``#define`` lines by
  :func:`shader_defines`, so the number is written here only.

Adding a method is one row here plus its CPU blend and its branch in
``shaders/compute/skin.comp``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

LayoutKind = Literal["rigid", "weighted"]
Encoding = Literal["matrix", "dual_quaternion"]


@dataclass(frozen=True)
class SkinMethod:
    """One row of the table (see the module docstring).

    Attributes:
        name: ``rigid``, ``smooth`` or ``dqs``.
        layout: the layout kind it skins.
        blend: the weighted layout's method (``lbs``, ``dqs``), None for rigid.
        encoding: the GPU palette row's encoding.
        flag: the workgroup flag bit the shader tests (0: none), above the 16 bits of
            the workgroup's vertex count.
        define: the GLSL name of ``flag`` (None: no flag).
        summary: one line for ``--help`` and the docs.
    """

    name: str
    layout: LayoutKind
    blend: str | None
    encoding: Encoding
    flag: int
    define: str | None
    summary: str


#: Bits 0-15 of ``groups[].y`` count the workgroup's vertices; flags live above.
COUNT_MASK = 0xFFFF

METHODS: dict[str, SkinMethod] = {m.name: m for m in (
    SkinMethod("rigid", "rigid", None, "matrix", 0, None,
               "each triangle follows its group's joint (segmented skinning)"),
    SkinMethod("smooth", "weighted", "lbs", "matrix", 0, None,
               "weighted joints, linear blend of the matrices"),
    SkinMethod("dqs", "weighted", "dqs", "dual_quaternion", 0x10000, "SKIN_FLAG_DQS",
               "weighted joints, dual quaternion blend (keeps volume at twists)"),
)}

#: The user's names, in table order (CLI choices, scene-file validation).
NAMES: tuple[str, ...] = tuple(METHODS)
#: The weighted layouts' blends (``WeightedLayout.method``).
BLENDS: tuple[str, ...] = tuple(m.blend for m in METHODS.values() if m.blend is not None)


def method(name: str) -> SkinMethod:
    """The row named ``name``; ValueError naming the choices otherwise."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise ValueError(f"skin: expected one of {', '.join(NAMES)}, got {name!r}") from None


def by_blend(blend: str) -> SkinMethod:
    """The row whose weighted blend is ``blend`` (``lbs`` -> smooth, ``dqs`` -> dqs)."""
    for m in METHODS.values():
        if m.blend == blend:
            return m
    raise ValueError(f"method: expected one of {', '.join(BLENDS)}, got {blend!r}")


def blend_of(name: str) -> str:
    """The weighted blend a weighted method uses (``smooth`` -> ``lbs``); ValueError for
    ``rigid``, which has none."""
    m = method(name)
    if m.blend is None:
        raise ValueError(f"skin: {name!r} is not a weighted method")
    return m.blend


def shader_flag(blend: str) -> int:
    """The workgroup flag of a weighted blend (0 for linear blend)."""
    return by_blend(blend).flag


def shader_defines() -> dict[str, str]:
    """``{"SKIN_FLAG_DQS": "0x10000u", "SKIN_COUNT_MASK": "0xffffu"}``: the flags as GLSL
    unsigned literals, for the compute shader's defines."""
    out = {m.define: f"{m.flag:#x}u" for m in METHODS.values() if m.define}
    out["SKIN_COUNT_MASK"] = f"{COUNT_MASK:#x}u"
    return out


def help_text() -> str:
    """The methods and their summaries, for ``--skin``'s help."""
    return "; ".join(f"{m.name}: {m.summary}" for m in METHODS.values())
