"""CPU-side mesh data: what the OBJ/MTL parsers return. No GL handles here."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class EmbeddedImage:
    """An image stored inside the model file (a glTF bufferView or data URI), undecoded.

    Attributes:
        data: the encoded bytes as stored (PNG, JPEG, ...); decoded in the GPU layer.
        mime_type: the declared type, e.g. ``"image/png"`` (``""`` when not given).
        name: what messages call it, e.g. ``"images[0]"`` or the image's own name.
        source: the file it came from.
    """

    data: bytes = field(repr=False)
    mime_type: str = ""
    name: str = "image"
    source: str = "<model>"

    def __repr__(self) -> str:
        return (f"EmbeddedImage({self.name!r}, {self.mime_type or 'unknown type'}, "
                f"{len(self.data)} bytes, source={self.source!r})")


#: Sampler values are OpenGL's enums, as glTF writes them.
NEAREST, LINEAR = 9728, 9729
LINEAR_MIPMAP_LINEAR = 9987
REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT = 10497, 33071, 33648


@dataclass(frozen=True)
class TextureSampler:
    """How a texture is filtered and wrapped (glTF's ``sampler``), as OpenGL enums.

    ``None`` filters mean "the renderer's choice" (trilinear, anisotropic where possible).
    """

    mag_filter: int | None = None
    min_filter: int | None = None
    wrap_s: int = REPEAT
    wrap_t: int = REPEAT


@dataclass
class Material:
    """One ``newmtl`` block, values as written (texture paths unresolved).

    Colours are linear RGB triples in [0, 1] as the file gives them.

    Attributes:
        name: the ``newmtl`` name.
        ka, kd, ks, ke: ambient, diffuse, specular and emissive colours.
        ns: specular exponent (``Ns``).
        d: opacity, 1 = opaque (``d``, or ``1 - Tr``; ``d`` wins when both are given).
        illum: the ``illum`` model number as written (informational).
        map_kd: the diffuse texture's file name as written, options stripped and
            Windows separators turned into ``/``; ``None`` when absent.
        map_kd_options: the ``map_Kd`` options as written, e.g. ``{"-s": ("1", "1", "1")}``.
        base_dir: the folder the MTL file was in, to resolve ``map_kd`` against;
            ``None`` for text parsed without a path.
        map_kd_image: the diffuse texture when the file embeds it (glTF bufferView or
            data URI), undecoded; ``None`` otherwise. Takes the place of ``map_kd``.
        map_kd_sampler: the diffuse texture's filtering and wrapping; ``None``: the
            renderer's default (trilinear, repeat).
        texture_missing: the loader found no file for ``map_kd`` and has warned about
            it (the GPU layer draws the part in its colour without a second warning).
    """

    name: str
    ka: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kd: tuple[float, float, float] = (0.8, 0.8, 0.8)
    ks: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ke: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ns: float = 10.0
    d: float = 1.0
    illum: int = 2
    map_kd: str | None = None
    map_kd_options: dict[str, tuple[str, ...]] = field(default_factory=dict)
    base_dir: str | None = None
    map_kd_image: EmbeddedImage | None = None
    map_kd_sampler: TextureSampler | None = None
    texture_missing: bool = False

    @property
    def transparent(self) -> bool:
        return self.d < 1.0

    def texture_path(self) -> str | None:
        """``map_kd`` resolved against ``base_dir`` (not checked for existence)."""
        if self.map_kd is None:
            return None
        import os

        if self.base_dir is None or os.path.isabs(self.map_kd):
            return self.map_kd
        return os.path.normpath(os.path.join(self.base_dir, self.map_kd))


DEFAULT_MATERIAL_NAME = "default"


@dataclass(frozen=True)
class Part:
    """A run of triangles drawn with one material: ``Model.triangles[first:first + count]``."""

    material: str
    first: int
    count: int


@dataclass
class Model:
    """A triangulated OBJ model.

    Vertices are unique (position, uv, normal, group set) combinations, so a
    vertex never belongs to two groups: a rigid part keeps its own vertices and
    normals.

    Attributes:
        positions: (V, 3) float32.
        normals: (V, 3) float32, unit length (computed area-weighted per group
            set where the file has none).
        uvs: (V, 2) float32, zeros where the file has none.
        triangles: (T, 3) uint32 indices into the vertex arrays, sorted so each
            material's triangles are contiguous (see ``parts``).
        groups: group name -> (n,) int64 indices into ``triangles``, in order of
            first appearance. A face under ``g a b`` is listed in both ``a`` and ``b``.
        group_sets: the distinct ``g`` statements' name tuples, in order of
            first appearance (``("default",)`` for faces before any ``g``).
        triangle_group_set: (T,) int32 index into ``group_sets`` for each triangle.
        materials: name -> Material, every name used by a part included
            (a default material stands in for undefined ones).
        parts: list of Part over ``triangles``, in order, covering all of them.
        source: the file path or ``source=`` name.
    """

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    triangles: np.ndarray
    groups: dict[str, np.ndarray]
    group_sets: list[tuple[str, ...]]
    triangle_group_set: np.ndarray
    materials: dict[str, Material]
    parts: list[Part]
    source: str = "<model>"

    @property
    def num_vertices(self) -> int:
        return int(self.positions.shape[0])

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) corners of the positions, float64 (3,) each; zeros when empty."""
        if self.num_vertices == 0:
            return np.zeros(3), np.zeros(3)
        p = self.positions.astype(np.float64)
        return p.min(axis=0), p.max(axis=0)
