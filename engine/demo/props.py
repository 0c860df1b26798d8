"""The demo's static geometry, in metres: a chequered plaza on a lawn, a
fountain, a ring of fluted columns, crates and benches."""

from __future__ import annotations

import math

import numpy as np

from engine.demo import meshkit as mk

PLAZA_HALF = 12.0
TILE = 1.5
COLUMN_RING = 9.5


def ground_materials() -> dict[str, dict]:
    return {
        "tile_light": {"kd": (0.62, 0.58, 0.52), "ks": (0.08, 0.08, 0.08), "ns": 30.0},
        "tile_dark": {"kd": (0.22, 0.22, 0.25), "ks": (0.08, 0.08, 0.08), "ns": 30.0},
        "lawn": {"kd": (0.16, 0.30, 0.10), "ks": (0.0, 0.0, 0.0), "ns": 1.0},
    }


def build_ground() -> mk.MeshBuilder:
    """Chequered tiles over the plaza and a lawn around it (one group per material)."""
    b = mk.MeshBuilder("ground")
    n = int(round(2 * PLAZA_HALF / TILE))
    for (i, j), cell in mk.grid(-PLAZA_HALF, -PLAZA_HALF, PLAZA_HALF, PLAZA_HALF, n, n):
        mat = "tile_light" if (i + j) % 2 == 0 else "tile_dark"
        b.add("plaza", mat, cell)
    # The lawn is a frame of four quads around the plaza, slightly lower so it
    # never fights the tiles for depth.
    far, y = 30.0, -0.005
    for x0, z0, x1, z1 in ((-far, -far, far, -PLAZA_HALF), (-far, PLAZA_HALF, far, far),
                           (-far, -PLAZA_HALF, -PLAZA_HALF, PLAZA_HALF),
                           (PLAZA_HALF, -PLAZA_HALF, far, PLAZA_HALF)):
        for _, cell in mk.grid(x0, z0, x1, z1, 1, 1, y=y):
            b.add("lawn", "lawn", cell)
    return b


def prop_materials() -> dict[str, dict]:
    return {
        "marble": {"kd": (0.82, 0.80, 0.76), "ks": (0.35, 0.35, 0.35), "ns": 60.0},
        "stone": {"kd": (0.50, 0.48, 0.45), "ks": (0.10, 0.10, 0.10), "ns": 15.0},
        "water": {"kd": (0.10, 0.30, 0.55), "ks": (0.80, 0.80, 0.80), "ns": 120.0, "d": 0.75},
        "wood": {"kd": (0.55, 0.36, 0.18), "ks": (0.05, 0.05, 0.05), "ns": 8.0},
        "wood_dark": {"kd": (0.30, 0.18, 0.08), "ks": (0.05, 0.05, 0.05), "ns": 8.0},
        "bronze": {"kd": (0.45, 0.30, 0.12), "ks": (0.75, 0.55, 0.30), "ns": 80.0},
    }


def _column(b: mk.MeshBuilder, group: str, x: float, z: float, detail: float) -> None:
    seg = max(16, int(48 * detail))
    b.add(group, "stone", mk.box((x, 0.15, z), (1.1, 0.3, 1.1)))
    b.add(group, "marble", mk.cylinder((x, 0.3, z), 0.18, 0.44, segments=seg))
    b.add(group, "marble", mk.cylinder((x, 0.48, z), 3.3, 0.38, top_radius=0.33, segments=seg,
                                       rings=max(2, int(10 * detail)), flutes=16, flute_depth=0.08))
    b.add(group, "marble", mk.cylinder((x, 3.78, z), 0.22, 0.36, top_radius=0.48, segments=seg))
    b.add(group, "stone", mk.box((x, 4.1, z), (1.05, 0.2, 1.05)))


def _crate(b: mk.MeshBuilder, group: str, centre, size: float, yaw: float) -> None:
    """A crate: a box with boards along its twelve edges."""
    c = np.asarray(centre, dtype=np.float64)
    rot = np.array([[math.cos(yaw), 0.0, math.sin(yaw)], [0.0, 1.0, 0.0],
                    [-math.sin(yaw), 0.0, math.cos(yaw)]])
    b.add(group, "wood", mk.box(c, (size * 0.94,) * 3, rotation=rot))
    h, t = size / 2.0, size * 0.12
    for axis in range(3):
        for s1 in (-1.0, 1.0):
            for s2 in (-1.0, 1.0):
                off = np.zeros(3)
                dims = np.full(3, t)
                dims[axis] = size
                others = [a for a in range(3) if a != axis]
                off[others[0]] = s1 * (h - t / 2)
                off[others[1]] = s2 * (h - t / 2)
                b.add(group, "wood_dark", mk.box(c + rot @ off, dims, rotation=rot))


def _bench(b: mk.MeshBuilder, group: str, x: float, z: float, yaw: float) -> None:
    rot = np.array([[math.cos(yaw), 0.0, math.sin(yaw)], [0.0, 1.0, 0.0],
                    [-math.sin(yaw), 0.0, math.cos(yaw)]])
    c = np.array([x, 0.0, z])
    b.add(group, "wood", mk.box(c + rot @ (0, 0.45, 0), (1.8, 0.06, 0.45), rotation=rot))
    b.add(group, "wood", mk.box(c + rot @ (0, 0.75, -0.2), (1.8, 0.3, 0.05), rotation=rot))
    for sx in (-0.75, 0.75):
        b.add(group, "stone", mk.box(c + rot @ (sx, 0.21, 0), (0.12, 0.42, 0.42), rotation=rot))


def build_props(detail: float = 1.0) -> mk.MeshBuilder:
    """Fountain, columns, crates and benches (one group per prop)."""
    b = mk.MeshBuilder("props")
    seg = max(24, int(96 * detail))
    # The fountain: basin wall, rim, water, pedestal, bowl and a bronze finial.
    b.add("fountain", "stone", mk.cylinder((0, 0, 0), 0.45, 1.75, segments=seg, rings=2))
    b.add("fountain", "marble", mk.torus((0, 0.45, 0), 1.75, 0.13, segments=seg,
                                         sides=max(8, int(16 * detail))))
    # The water's surface lies 5 cm above the basin's floor (the wall's top cap at
    # 0.45) and under the rim's crest (0.58): seen, and held in.
    b.add("fountain", "water", mk.cylinder((0, 0.05, 0), 0.45, 1.66, segments=seg))
    b.add("fountain", "marble", mk.cylinder((0, 0.38, 0), 1.1, 0.22, top_radius=0.16,
                                            segments=seg // 2, rings=4, flutes=8))
    b.add("fountain", "marble", mk.ellipsoid((0, 1.55, 0), (0.75, 0.75, 0.16),
                                             segments=seg // 2, rings=max(8, int(16 * detail)),
                                             exponent=0.8))
    b.add("fountain", "bronze", mk.sphere((0, 1.9, 0), 0.2, segments=seg // 2,
                                          rings=max(8, int(16 * detail))))
    for k in range(8):
        a = 2.0 * math.pi * (k + 0.5) / 8.0
        _column(b, f"column{k}", COLUMN_RING * math.cos(a), COLUMN_RING * math.sin(a), detail)
    crates = [((-7.2, 0.4, -6.0), 0.8, 0.2), ((-6.3, 0.35, -6.4), 0.7, -0.3),
              ((-6.8, 1.15, -6.2), 0.7, 0.5), ((7.0, 0.45, 5.6), 0.9, 0.1),
              ((6.1, 0.3, 6.3), 0.6, 0.7), ((6.6, 1.2, 5.8), 0.6, -0.2)]
    for k, (c, s, yaw) in enumerate(crates):
        _crate(b, f"crate{k}", c, s, yaw)
    for k, (x, z, yaw) in enumerate(((0.0, -7.0, 0.0), (-4.9, 4.9, 2.36), (4.9, -4.9, -0.79))):
        _bench(b, f"bench{k}", x, z, yaw)
    return b
