"""Writes tests/data/fbx/zup_cm_character.fbx: a small ASCII FBX 7.4 character made
for the FBX tests, with what the third-party files lack in one place:

* Z up and centimetres (``UpAxis`` 2, ``UnitScaleFactor`` 1): 180 units tall
  along Z in the file, so it must load standing 1.8 m tall along Y;
* Mixamo's joint names (``mixamorig:Hips`` ...), a three-bone skin whose weights
  blend across rings;
* a blend shape channel (``Smile``) whose ``DeformPercent`` one clip animates;
* two animation stacks, one starting after zero (``Wave``, 0.5 s to 2 s), keys at
  every frame (30 fps) as Mixamo bakes them.

``python tests/make_fbx.py`` rewrites the file; ``test_fbx.py`` checks that the
stored file is what this script writes.
"""

from __future__ import annotations

import math
from pathlib import Path

KTIME = 46186158000  # FBX ticks per second
FPS = 30
OUT = Path(__file__).parent / "data" / "fbx" / "zup_cm_character.fbx"

RINGS = [0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0]  # heights (cm, along Z)
HALF = 15.0
BONES = [  # name, parent, local translation (cm), blend range of heights
    ("mixamorig:Hips", None, (0.0, 0.0, 90.0)),
    ("mixamorig:Spine", "mixamorig:Hips", (0.0, 0.0, 30.0)),
    ("mixamorig:Head", "mixamorig:Spine", (0.0, 0.0, 40.0)),
]


def fmt(values: list[float]) -> str:
    return ",".join(f"{v:.6g}" for v in values)


def arr(name: str, values: list[float], ints: bool = False, depth: int = 2) -> str:
    body = ",".join(str(int(v)) for v in values) if ints else fmt(values)
    t = "\t" * depth
    return f"{t}{name}: *{len(values)} {{\n{t}\ta: {body}\n{t}}}\n"


def geometry() -> tuple[list[float], list[int], list[float]]:
    """A square column: 4 corners per ring, quads between rings, caps as quads."""
    corners = [(-HALF, -HALF), (HALF, -HALF), (HALF, HALF), (-HALF, HALF)]
    verts: list[float] = []
    for z in RINGS:
        for x, y in corners:
            verts += [x, y, z]
    polys: list[int] = []
    for r in range(len(RINGS) - 1):
        for c in range(4):
            a, b = r * 4 + c, r * 4 + (c + 1) % 4
            polys += [a, b, b + 4, ~(a + 4)]
    top = (len(RINGS) - 1) * 4
    polys += [3, 2, 1, ~0, top, top + 1, top + 2, ~(top + 3)]
    return verts, polys, [v for v in verts]


def weights(z: float) -> list[float]:
    """Hips below 60, Spine 60-120, Head above 150, blended linearly between."""
    def ramp(a: float, b: float) -> float:
        return min(max((z - a) / (b - a), 0.0), 1.0)
    spine = ramp(60.0, 100.0) * (1.0 - ramp(130.0, 160.0))
    head = ramp(130.0, 160.0)
    return [1.0 - spine - head, spine, head]


def curve(uid: int, times: list[float], values: list[float]) -> str:
    ticks = [round(t * KTIME) for t in times]
    return (f'\tAnimationCurve: {uid}, "AnimCurve::", "" {{\n\t\tDefault: {values[0]:.6g}\n'
            f"\t\tKeyVer: 4008\n" + arr("KeyTime", ticks, ints=True)
            + arr("KeyValueFloat", values)
            + arr("KeyAttrFlags", [0x4 | 0x100], ints=True)  # linear, tangent auto
            + arr("KeyAttrDataFloat", [0, 0, 0, 0])
            + arr("KeyAttrRefCount", [len(times)], ints=True) + "\t}\n")


def fbx_header(comment: str, creator: str) -> str:
    """The ASCII FBX 7.4 header and GlobalSettings these generated files share: Z up,
    centimetres (``UnitScaleFactor`` 1), 30 fps. ``comment`` is the file's second line;
    three.js tells ASCII from binary by characters at fixed places near the start, so
    keep it plain words."""
    return (
        f"; FBX 7.4.0 project file\n; {comment}\n\n"
        "FBXHeaderExtension:  {\n\tFBXHeaderVersion: 1003\n\tFBXVersion: 7400\n"
        f'\tCreator: "{creator}"\n}}\n'
        "GlobalSettings:  {\n\tVersion: 1000\n\tProperties70:  {\n"
        '\t\tP: "UpAxis", "int", "Integer", "",2\n'
        '\t\tP: "UpAxisSign", "int", "Integer", "",1\n'
        '\t\tP: "FrontAxis", "int", "Integer", "",1\n'
        '\t\tP: "FrontAxisSign", "int", "Integer", "",-1\n'
        '\t\tP: "CoordAxis", "int", "Integer", "",0\n'
        '\t\tP: "CoordAxisSign", "int", "Integer", "",1\n'
        '\t\tP: "OriginalUpAxis", "int", "Integer", "",2\n'
        '\t\tP: "OriginalUpAxisSign", "int", "Integer", "",1\n'
        '\t\tP: "UnitScaleFactor", "double", "Number", "",1\n'
        '\t\tP: "OriginalUnitScaleFactor", "double", "Number", "",1\n'
        '\t\tP: "TimeMode", "enum", "", "",6\n'
        '\t\tP: "CustomFrameRate", "double", "Number", "",-1\n\t}\n}\n')


def build() -> str:
    verts, polys, _ = geometry()
    nv = len(verts) // 3
    corners_normals: list[float] = []
    uv: list[float] = []
    uv_index: list[int] = []
    # per polygon vertex normals: the face normal of each quad (Direct)
    start = 0
    faces = []
    for i, v in enumerate(polys):
        if v < 0:
            faces.append(polys[start:i + 1])
            start = i + 1
    for f in faces:
        idx = [v if v >= 0 else ~v for v in f]
        p = [verts[3 * k:3 * k + 3] for k in idx]
        u = [p[1][j] - p[0][j] for j in range(3)]
        w = [p[2][j] - p[0][j] for j in range(3)]
        n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
        length = math.sqrt(sum(c * c for c in n))
        for _ in idx:
            corners_normals += [c / length for c in n]
        for k, q in enumerate(idx):
            uv_index.append(len(uv) // 2)
            uv += [(k in (1, 2)) * 1.0, verts[3 * q + 2] / 180.0]
    objects = []
    objects.append(
        '\tGeometry: 1000, "Geometry::Body", "Mesh" {\n'
        + arr("Vertices", verts) + arr("PolygonVertexIndex", polys, ints=True)
        + "\t\tGeometryVersion: 124\n"
        + '\t\tLayerElementNormal: 0 {\n\t\t\tVersion: 101\n\t\t\tName: ""\n'
        '\t\t\tMappingInformationType: "ByPolygonVertex"\n'
        '\t\t\tReferenceInformationType: "Direct"\n'
        + arr("Normals", corners_normals, depth=3) + "\t\t}\n"
        + '\t\tLayerElementUV: 0 {\n\t\t\tVersion: 101\n\t\t\tName: "UVMap"\n'
        '\t\t\tMappingInformationType: "ByPolygonVertex"\n'
        '\t\t\tReferenceInformationType: "IndexToDirect"\n'
        + arr("UV", uv, depth=3) + arr("UVIndex", uv_index, ints=True, depth=3) + "\t\t}\n"
        + '\t\tLayerElementMaterial: 0 {\n\t\t\tVersion: 101\n\t\t\tName: ""\n'
        '\t\t\tMappingInformationType: "AllSame"\n'
        '\t\t\tReferenceInformationType: "IndexToDirect"\n'
        + arr("Materials", [0], ints=True, depth=3) + "\t\t}\n"
        + '\t\tLayer: 0 {\n\t\t\tVersion: 100\n'
        + "".join(f'\t\t\tLayerElement:  {{\n\t\t\t\tType: "LayerElement{kind}"\n'
                  '\t\t\t\tTypedIndex: 0\n\t\t\t}\n' for kind in ("Normal", "UV", "Material"))
        + '\t\t}\n\t}\n')
    objects.append('\tModel: 2000, "Model::Body", "Mesh" {\n\t\tVersion: 232\n'
                   '\t\tProperties70:  {\n\t\t}\n\t\tShading: T\n\t\tCulling: "CullingOff"\n\t}\n')
    objects.append('\tMaterial: 3000, "Material::Skin", "" {\n\t\tVersion: 102\n'
                   '\t\tShadingModel: "phong"\n\t\tProperties70:  {\n'
                   '\t\t\tP: "DiffuseColor", "Color", "", "A",0.8,0.5,0.3\n'
                   '\t\t\tP: "DiffuseFactor", "Number", "", "A",1\n\t\t}\n\t}\n')
    world = {}
    for b, (name, parent, t) in enumerate(BONES):
        uid = 4000 + 10 * b
        pw = world[parent] if parent else (0.0, 0.0, 0.0)
        world[name] = tuple(pw[i] + t[i] for i in range(3))
        objects.append(f'\tModel: {uid}, "Model::{name}", "LimbNode" {{\n\t\tVersion: 232\n'
                       '\t\tProperties70:  {\n'
                       f'\t\t\tP: "Lcl Translation", "Lcl Translation", "", "A",{fmt(list(t))}\n'
                       '\t\t}\n\t\tShading: Y\n\t\tCulling: "CullingOff"\n\t}\n')
        objects.append(f'\tNodeAttribute: {uid + 1}, "NodeAttribute::", "LimbNode" {{\n'
                       '\t\tTypeFlags: "Skeleton"\n\t}\n')
    objects.append('\tDeformer: 5000, "Deformer::Skin", "Skin" {\n\t\tVersion: 101\n'
                   '\t\tLink_DeformAcuracy: 50\n\t}\n')
    for b, (name, _, _) in enumerate(BONES):
        idx, w = [], []
        for k in range(nv):
            wk = weights(verts[3 * k + 2])[b]
            if wk > 0:
                idx.append(k)
                w.append(wk)
        x, y, z = world[name]
        link = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, x, y, z, 1]
        objects.append(f'\tDeformer: {5010 + b}, "SubDeformer::{name}", "Cluster" {{\n'
                       '\t\tVersion: 100\n\t\tUserData: "", ""\n'
                       + arr("Indexes", idx, ints=True) + arr("Weights", w)
                       # as FBX SDK and Blender write it: the mesh in the bone's bind space
                       + arr("Transform", [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -x, -y, -z, 1])
                       + arr("TransformLink", link) + "\t}\n")
    # the blend shape: the top two rings widen and rise
    shape_idx = [k for k in range(nv) if verts[3 * k + 2] >= 150.0]
    shape_d: list[float] = []
    for k in shape_idx:
        x, y, z = verts[3 * k:3 * k + 3]
        shape_d += [0.4 * x, 0.4 * y, 10.0 if z >= 180.0 else 4.0]
    objects.append('\tDeformer: 6000, "Deformer::Face", "BlendShape" {\n\t\tVersion: 100\n\t}\n')
    objects.append('\tDeformer: 6010, "SubDeformer::Smile", "BlendShapeChannel" {\n'
                   '\t\tVersion: 100\n\t\tDeformPercent: 0\n'
                   + arr("FullWeights", [100]) + "\t}\n")
    objects.append('\tGeometry: 6020, "Geometry::Smile", "Shape" {\n\t\tVersion: 100\n'
                   + arr("Indexes", shape_idx, ints=True) + arr("Vertices", shape_d)
                   + arr("Normals", [0.0] * len(shape_d)) + "\t}\n")
    connections = ['\tC: "OO",2000,0\n', '\tC: "OO",1000,2000\n', '\tC: "OO",3000,2000\n',
                   '\tC: "OO",5000,1000\n', '\tC: "OO",6000,1000\n', '\tC: "OO",6010,6000\n',
                   '\tC: "OO",6020,6010\n']
    for b, (_, parent, _) in enumerate(BONES):
        uid = 4000 + 10 * b
        puid = 0 if parent is None else 4000 + 10 * [n for n, _, _ in BONES].index(parent)
        connections += [f'\tC: "OO",{uid},{puid}\n', f'\tC: "OO",{uid + 1},{uid}\n',
                        f'\tC: "OO",{5010 + b},5000\n', f'\tC: "OO",{uid},{5010 + b}\n']
    def curve_node(uid: int, kind: str, times: list[float], values: list[list[float]],
                   layer: int, model: int, prop: str) -> None:
        """A curve node ``kind`` (R, T) animating ``model``'s ``prop`` with one curve
        per axis, in ``layer``; its defaults are the first keys."""
        objects.append(f'\tAnimationCurveNode: {uid}, "AnimCurveNode::{kind}", "" {{\n'
                       '\t\tProperties70:  {\n'
                       + "".join(f'\t\t\tP: "d|{a}", "Number", "", "A",{v[0]:.6g}\n'
                                 for a, v in zip("XYZ", values, strict=True))
                       + '\t\t}\n\t}\n')
        connections.extend([f'\tC: "OO",{uid},{layer}\n', f'\tC: "OP",{uid},{model},"{prop}"\n'])
        for axis in range(3):
            objects.append(curve(uid + 1 + axis, times, values[axis]))
            connections.append(f'\tC: "OP",{uid + 1 + axis},{uid},"d|{"XYZ"[axis]}"\n')

    # two stacks; uid blocks of 100 per stack
    stacks = [("Walk", 0.0, 1.0), ("Wave", 0.5, 2.0)]
    for s, (name, t0, t1) in enumerate(stacks):
        base = 7000 + 1000 * s
        objects.append(f'\tAnimationStack: {base}, "AnimStack::{name}", "" {{\n'
                       '\t\tProperties70:  {\n'
                       f'\t\t\tP: "LocalStart", "KTime", "Time", "",{round(t0 * KTIME)}\n'
                       f'\t\t\tP: "LocalStop", "KTime", "Time", "",{round(t1 * KTIME)}\n'
                       f'\t\t\tP: "ReferenceStart", "KTime", "Time", "",{round(t0 * KTIME)}\n'
                       f'\t\t\tP: "ReferenceStop", "KTime", "Time", "",{round(t1 * KTIME)}\n'
                       '\t\t}\n\t}\n')
        objects.append(f'\tAnimationLayer: {base + 1}, "AnimLayer::BaseLayer", "" {{\n\t}}\n')
        connections.append(f'\tC: "OO",{base + 1},{base}\n')
        n = round((t1 - t0) * FPS)
        times = [t0 + k / FPS for k in range(n + 1)]
        uid = base + 10
        for b in range(len(BONES)):
            amp = [(20.0, 10.0, 5.0), (35.0, -15.0, 25.0)][s][b]
            rot = [[amp * math.sin(2 * math.pi * (t - t0) / (t1 - t0) + b + axis)
                    * (1.0 if axis != 2 else 0.5) for t in times] for axis in range(3)]
            curve_node(uid, "R", times, rot, base + 1, 4000 + 10 * b, "Lcl Rotation")
            uid += 10
        if s == 0:  # Walk also moves the hips forward (Y, the file's front) and smiles
            tr = [[0.0 for _ in times], [40.0 * (t - t0) for t in times], [90.0 for _ in times]]
            curve_node(uid, "T", times, tr, base + 1, 4000, "Lcl Translation")
            uid += 10
            smile = [100.0 * math.sin(math.pi * (t - t0) / (t1 - t0)) ** 2 for t in times]
            objects.append(f'\tAnimationCurveNode: {uid}, "AnimCurveNode::DeformPercent", "" {{\n'
                           '\t\tProperties70:  {\n'
                           '\t\t\tP: "d|DeformPercent", "Number", "", "A",0\n\t\t}\n\t}\n')
            connections += [f'\tC: "OO",{uid},{base + 1}\n',
                            f'\tC: "OP",{uid},6010,"DeformPercent"\n',
                            f'\tC: "OP",{uid + 1},{uid},"d|DeformPercent"\n']
            objects.append(curve(uid + 1, times, smile))
    header = fbx_header("written by tests/make_fbx.py (gpuskin)", "gpuskin tests/make_fbx.py")
    return (header + "Objects:  {\n" + "".join(objects) + "}\n"
            + "Connections:  {\n" + "".join(connections) + "}\n")


if __name__ == "__main__":
    OUT.write_text(build(), encoding="utf-8", newline="\n")
    print(f"wrote {OUT}")
