"""Mesh primitives and a builder that turns them into a :class:`engine.Model`.

The demo's characters and props, and the bone meshes for a BVH on its own, are
made of closed pieces (capsules, ellipsoids, boxes, cylinders, a torus), each in
one OBJ group with one material. :class:`MeshBuilder` collects them and produces
both a :class:`~engine.formats.model.Model` (what the engine draws) and the OBJ
text a user can open elsewhere (``gpuskin demo --export``); both hold the same
triangles, groups and materials.

Every primitive returns a :class:`Piece` whose triangles wind counter-clockwise
seen from outside (normals point out). Smooth pieces share vertices around
their seam and poles, so each is closed by index (every edge in exactly two
triangles); flat-faced pieces (boxes, cylinder caps) are closed by position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from engine.formats.model import Material, Model, Part


@dataclass
class Piece:
    """One closed surface.

    Attributes:
        positions: (V, 3) float64.
        triangles: (T, 3) int64, counter-clockwise seen from outside.
        normals: (V, 3) float64 or None (then computed, area-weighted, smooth).
        uvs: (V, 2) float64 or None (zeros).
    """

    positions: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None

    def transformed(self, matrix: np.ndarray, translation=(0.0, 0.0, 0.0)) -> Piece:
        """This piece under ``x -> matrix @ x + translation`` (normals follow)."""
        m = np.asarray(matrix, dtype=np.float64)
        pos = self.positions @ m.T + np.asarray(translation, dtype=np.float64)
        tris = self.triangles
        if np.linalg.det(m) < 0:  # a mirror would turn the piece inside out
            tris = tris[:, ::-1].copy()
        normals = None
        if self.normals is not None:
            normals = _unit(self.normals @ np.linalg.inv(m))
        return Piece(pos, tris, normals, self.uvs)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def smooth_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, (V, 3) float64 unit vectors."""
    p = positions[triangles]
    face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # length = 2 * area
    n = np.zeros_like(positions)
    for k in range(3):
        np.add.at(n, triangles[:, k], face)
    return _unit(n)


def frame_along(axis, hint=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(3, 3) rotation whose third column is ``axis`` (normalised) and whose
    first column is ``hint`` made perpendicular to it."""
    z = np.asarray(axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    h = np.asarray(hint, dtype=np.float64)
    x = h - z * (h @ z)
    if np.linalg.norm(x) < 1e-6:  # hint parallel to the axis: take any perpendicular
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def lathe(z: np.ndarray, r: np.ndarray, segments: int, *, wobble=None) -> Piece:
    """Surface of revolution about +Z, closed at both ends by a pole vertex.

    ``z`` and ``r`` (n,) give the profile from the bottom pole to the top pole;
    ``r[0]`` and ``r[-1]`` are ignored (poles). ``wobble(u) -> (segments,)``
    optionally scales the radius around the axis (flutes).
    """
    z = np.asarray(z, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    rings = len(z) - 2
    if rings < 1 or segments < 3:
        raise ValueError("lathe: need at least 3 profile points and 3 segments")
    u = np.arange(segments) * (2.0 * math.pi / segments)
    scale = np.ones(segments) if wobble is None else np.asarray(wobble(u), dtype=np.float64)
    ring_pos = np.empty((rings, segments, 3))
    ring_pos[..., 0] = r[1:-1, None] * np.cos(u) * scale
    ring_pos[..., 1] = r[1:-1, None] * np.sin(u) * scale
    ring_pos[..., 2] = z[1:-1, None]
    pos = np.concatenate(
        [[[0.0, 0.0, z[0]]], ring_pos.reshape(-1, 3), [[0.0, 0.0, z[-1]]]], axis=0
    )
    bottom, top = 0, 1 + rings * segments
    i = np.arange(segments)
    i1 = (i + 1) % segments

    def ring(j, k):
        return 1 + j * segments + k

    tris = [np.stack([np.full(segments, bottom), ring(0, i1), ring(0, i)], axis=1)]
    for j in range(rings - 1):
        a, b, c, d = ring(j, i), ring(j, i1), ring(j + 1, i1), ring(j + 1, i)
        tris.append(np.stack([a, b, c], axis=1))
        tris.append(np.stack([a, c, d], axis=1))
    tris.append(np.stack([ring(rings - 1, i), ring(rings - 1, i1), np.full(segments, top)], axis=1))
    return Piece(pos, np.concatenate(tris).astype(np.int64))


def capsule(
    a, b, r0: float, r1: float | None = None, *, segments: int = 16, cap_rings: int = 4,
    body_rings: int = 2, squash: tuple[float, float] = (1.0, 1.0), hint=(0.0, 0.0, 1.0),
) -> Piece:
    """A tapered capsule: a sphere of radius ``r0`` at ``a``, one of ``r1`` at ``b``,
    joined by a cone. Because each end is a sphere centred on its point, a
    capsule rotating about either end keeps covering it (rigid limbs meet
    without gaps at their joints). ``squash`` scales the cross-section along
    the frame's first and second axes (first axis = ``hint``)."""
    r1 = r0 if r1 is None else r1
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    length = float(np.linalg.norm(b - a))
    alpha0 = np.linspace(-math.pi / 2, 0.0, cap_rings + 1)
    alpha1 = np.linspace(0.0, math.pi / 2, cap_rings + 1)
    zs = [r0 * np.sin(alpha0)]
    rs = [r0 * np.cos(alpha0)]
    if body_rings > 1:
        t = np.linspace(0.0, 1.0, body_rings + 1)[1:-1]
        zs.append(t * length)
        rs.append(r0 + (r1 - r0) * t)
    zs.append(length + r1 * np.sin(alpha1))
    rs.append(r1 * np.cos(alpha1))
    piece = lathe(np.concatenate(zs), np.concatenate(rs), segments)
    if length < 1e-9:
        axis = np.asarray((0.0, 1.0, 0.0))
    else:
        axis = (b - a) / length
    m = frame_along(axis, hint) @ np.diag([squash[0], squash[1], 1.0])
    piece = Piece(piece.positions, piece.triangles)
    return piece.transformed(m, a)


def ellipsoid(
    center, radii, *, segments: int = 16, rings: int = 10, axis=(0.0, 1.0, 0.0),
    hint=(0.0, 0.0, 1.0), exponent: float = 1.0,
) -> Piece:
    """An ellipsoid (a superellipsoid when ``exponent`` < 1: flatter sides).

    ``radii`` = (along hint, along axis x hint, along axis).
    """
    theta = np.linspace(0.0, math.pi, rings + 1)
    c, s = np.cos(theta), np.sin(theta)
    e = exponent
    z = -np.sign(c) * np.abs(c) ** e
    r = np.abs(s) ** e
    piece = lathe(z, r, segments)
    m = frame_along(axis, hint) @ np.diag([radii[0], radii[1], radii[2]])
    return piece.transformed(m, center)


def sphere(center, radius: float, *, segments: int = 12, rings: int = 8) -> Piece:
    return ellipsoid(center, (radius, radius, radius), segments=segments, rings=rings)


def box(center, size, *, rotation=None) -> Piece:
    """An axis-aligned box (then rotated by the (3, 3) ``rotation``), flat faces."""
    hx, hy, hz = (0.5 * float(v) for v in size)
    corners = np.array(
        [[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)], dtype=np.float64
    )
    # Each face: four corner indices counter-clockwise seen from outside, its normal.
    faces = [
        ((0, 1, 3, 2), (-1, 0, 0)), ((4, 6, 7, 5), (1, 0, 0)),
        ((0, 4, 5, 1), (0, -1, 0)), ((2, 3, 7, 6), (0, 1, 0)),
        ((0, 2, 6, 4), (0, 0, -1)), ((1, 5, 7, 3), (0, 0, 1)),
    ]
    pos: list[np.ndarray] = []
    nrm: list[tuple[int, int, int]] = []
    uvs: list[tuple[float, float]] = []
    tris: list[tuple[int, int, int]] = []
    for f, (quad, n) in enumerate(faces):
        pos.extend(corners[list(quad)])
        nrm.extend([n] * 4)
        uvs.extend([(0, 0), (1, 0), (1, 1), (0, 1)])
        base = 4 * f
        tris.extend([(base, base + 1, base + 2), (base, base + 2, base + 3)])
    piece = Piece(np.array(pos), np.array(tris, dtype=np.int64), np.array(nrm, float),
                  np.array(uvs, float))
    return piece.transformed(np.eye(3) if rotation is None else rotation, center)


def cylinder(
    base, height: float, radius: float, *, segments: int = 24, rings: int = 1,
    top_radius: float | None = None, flutes: int = 0, flute_depth: float = 0.05,
) -> Piece:
    """A vertical (+Y) cylinder or cone frustum standing on ``base``, with flat caps.

    ``flutes`` > 0 carves that many grooves round it (a column's shaft).
    """
    top_radius = radius if top_radius is None else top_radius
    u = np.arange(segments) * (2.0 * math.pi / segments)
    wob = np.ones(segments)
    if flutes:
        wob = 1.0 - flute_depth * (0.5 + 0.5 * np.cos(flutes * u)) ** 2
    t = np.linspace(0.0, 1.0, rings + 1)
    rad = radius + (top_radius - radius) * t
    side = np.empty((rings + 1, segments, 3))
    side[..., 0] = rad[:, None] * np.cos(u) * wob
    side[..., 2] = -rad[:, None] * np.sin(u) * wob
    side[..., 1] = (t * height)[:, None]
    i = np.arange(segments)
    i1 = (i + 1) % segments
    tris = []
    for j in range(rings):
        a, b = j * segments + i, j * segments + i1
        c, d = (j + 1) * segments + i1, (j + 1) * segments + i
        tris += [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    side_pos = side.reshape(-1, 3)
    side_tris = np.concatenate(tris)
    side_nrm = smooth_normals(side_pos, side_tris)
    n_side = len(side_pos)
    # Caps keep their own vertices so their normals stay flat.
    bot = np.concatenate([[[0.0, 0.0, 0.0]], side[0]])
    top = np.concatenate([[[0.0, height, 0.0]], side[-1]])
    bot_tris = np.stack([np.zeros(segments, int), 1 + i1, 1 + i], 1) + n_side
    top_tris = np.stack([np.zeros(segments, int), 1 + i, 1 + i1], 1) + n_side + segments + 1
    pos = np.concatenate([side_pos, bot, top])
    nrm = np.concatenate([side_nrm, np.tile([0.0, -1.0, 0.0], (segments + 1, 1)),
                          np.tile([0.0, 1.0, 0.0], (segments + 1, 1))])
    tri = np.concatenate([side_tris, bot_tris, top_tris]).astype(np.int64)
    return Piece(pos + np.asarray(base, dtype=np.float64), tri, nrm)


def torus(center, major: float, minor: float, *, segments: int = 48, sides: int = 12) -> Piece:
    """A torus lying in the XZ plane around ``center``."""
    u = np.arange(segments) * (2.0 * math.pi / segments)
    v = np.arange(sides) * (2.0 * math.pi / sides)
    cu, su = np.cos(u)[:, None], np.sin(u)[:, None]
    cv, sv = np.cos(v)[None, :], np.sin(v)[None, :]
    rr = major + minor * cv
    pos = np.stack([rr * cu, minor * sv * np.ones_like(cu), -rr * su], axis=-1).reshape(-1, 3)
    nrm = np.stack([cv * cu, sv * np.ones_like(cu), -cv * su], axis=-1).reshape(-1, 3)
    i = np.arange(segments)[:, None]
    j = np.arange(sides)[None, :]
    i1, j1 = (i + 1) % segments, (j + 1) % sides
    a, b, c, d = i * sides + j, i1 * sides + j, i1 * sides + j1, i * sides + j1
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)])
    return Piece(pos + np.asarray(center, dtype=np.float64), tris.astype(np.int64), nrm)


def grid(x0: float, z0: float, x1: float, z1: float, nx: int, nz: int, y: float = 0.0):
    """Cells of a horizontal grid facing +Y: yields ((i, j), Piece) for each cell."""
    xs = np.linspace(x0, x1, nx + 1)
    zs = np.linspace(z0, z1, nz + 1)
    for i in range(nx):
        for j in range(nz):
            pos = np.array([[xs[i], y, zs[j]], [xs[i], y, zs[j + 1]],
                            [xs[i + 1], y, zs[j + 1]], [xs[i + 1], y, zs[j]]])
            uvs = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])
            tris = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
            yield (i, j), Piece(pos, tris, np.tile([0.0, 1.0, 0.0], (4, 1)), uvs)


@dataclass
class _Chunk:
    group: str
    material: str
    piece: Piece


@dataclass
class MeshBuilder:
    """Collects pieces by (group, material) and builds a Model or OBJ text.

    Groups keep the order in which they were first used; triangles are sorted
    by material (in order of first use) so each material is one contiguous part.
    """

    name: str = "model"
    chunks: list[_Chunk] = field(default_factory=list)

    def add(self, group: str, material: str, piece: Piece) -> None:
        self.chunks.append(_Chunk(group, material, piece))

    @property
    def num_triangles(self) -> int:
        return sum(len(c.piece.triangles) for c in self.chunks)

    def _ordered(self) -> list[_Chunk]:
        mats = list(dict.fromkeys(c.material for c in self.chunks))
        return sorted(self.chunks, key=lambda c: mats.index(c.material))  # stable

    def build(self, materials: dict[str, Material], *, source: str | None = None) -> Model:
        """The Model: (V, 3) float32 positions/normals, (T, 3) uint32 triangles."""
        source = source or f"<{self.name}>"
        group_names = list(dict.fromkeys(c.group for c in self.chunks))
        pos, nrm, uvs, tris, gset = [], [], [], [], []
        base = 0
        parts: list[Part] = []
        first = 0
        for chunk in self._ordered():
            p = chunk.piece
            n = p.normals if p.normals is not None else smooth_normals(p.positions, p.triangles)
            pos.append(p.positions)
            nrm.append(n)
            uvs.append(p.uvs if p.uvs is not None else np.zeros((len(p.positions), 2)))
            tris.append(p.triangles + base)
            gset.append(np.full(len(p.triangles), group_names.index(chunk.group), np.int32))
            base += len(p.positions)
            count = len(p.triangles)
            if parts and parts[-1].material == chunk.material:
                parts[-1] = Part(chunk.material, parts[-1].first, parts[-1].count + count)
            else:
                parts.append(Part(chunk.material, first, count))
            first += count
        tri_gset = np.concatenate(gset) if gset else np.zeros(0, np.int32)
        groups = {g: np.flatnonzero(tri_gset == k).astype(np.int64)
                  for k, g in enumerate(group_names)}
        missing = [p.material for p in parts if p.material not in materials]
        if missing:
            raise ValueError(f"materials: no definition for {sorted(set(missing))}")
        return Model(
            positions=np.concatenate(pos).astype(np.float32),
            normals=_unit(np.concatenate(nrm)).astype(np.float32),
            uvs=np.concatenate(uvs).astype(np.float32),
            triangles=np.concatenate(tris).astype(np.uint32),
            groups=groups,
            group_sets=[(g,) for g in group_names],
            triangle_group_set=tri_gset,
            materials={p.material: materials[p.material] for p in parts},
            parts=parts,
            source=source,
        )

    def obj_text(self, mtllib: str | None = None, *, header: str = "") -> str:
        """Wavefront OBJ of the same triangles: ``g`` per group, ``usemtl`` per part."""
        out: list[str] = []
        if header:
            out.extend(f"# {line}" if line else "#" for line in header.splitlines())
        if mtllib:
            out.append(f"mtllib {mtllib}")
        base = 1  # v and vn are written together; vt only for pieces that have uvs
        vt_base = 1
        for chunk in self.chunks:
            p = chunk.piece
            n = p.normals if p.normals is not None else smooth_normals(p.positions, p.triangles)
            out.append(f"g {chunk.group}")
            out.append(f"usemtl {chunk.material}")
            out.extend(_rows("v", p.positions, "%.5f"))
            out.extend(_rows("vn", _unit(n), "%.5f"))
            t = (p.triangles + base).tolist()
            if p.uvs is not None:
                out.extend(_rows("vt", p.uvs, "%.5f"))
                u = (p.triangles + vt_base).tolist()
                out.extend(f"f {a}/{ua}/{a} {b}/{ub}/{b} {c}/{uc}/{c}"
                           for (a, b, c), (ua, ub, uc) in zip(t, u, strict=True))
                vt_base += len(p.uvs)
            else:
                out.extend(f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in t)
            base += len(p.positions)
        return "\n".join(out) + "\n"


def _rows(tag: str, arr: np.ndarray, fmt: str) -> list[str]:
    line = tag + (" " + fmt) * arr.shape[1]
    return [line % tuple(row) for row in arr.tolist()]


def mtl_text(materials: dict[str, dict], *, header: str = "") -> str:
    """MTL text for ``{name: {"kd": (r, g, b), "ks": ..., "ns": ..., ...}}``."""
    out: list[str] = []
    if header:
        out.extend(f"# {line}" if line else "#" for line in header.splitlines())
    for name, m in materials.items():
        out.append(f"newmtl {name}")
        kd = m["kd"]
        ka = m.get("ka", tuple(0.25 * c for c in kd))

        def rgb(v) -> str:
            return " ".join(f"{float(c):.4f}" for c in v)

        out.append(f"Ka {rgb(ka)}")
        out.append(f"Kd {rgb(kd)}")
        out.append(f"Ks {rgb(m.get('ks', (0.1, 0.1, 0.1)))}")
        out.append(f"Ns {float(m.get('ns', 20.0)):.1f}")
        if "ke" in m:
            out.append(f"Ke {rgb(m['ke'])}")
        if "d" in m:
            out.append(f"d {float(m['d']):.3f}")
        out.append("illum 2")
        if "map_kd" in m:
            out.append(f"map_Kd {m['map_kd']}")
        out.append("")
    return "\n".join(out)
