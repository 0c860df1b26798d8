"""Writes tests/data/fbx/zup_cm_humanoid.fbx: an ASCII FBX 7.4 humanoid made for the
retargeting tests, from tests/data/bvh/mixamo_freebvh.bvh:

* the BVH's joint tree (its ``mixamorig:`` names, its OFFSETs as the rest
  translations, rest rotations zero), turned from the BVH's Y up into the file's
  Z up (``UpAxis`` 2; a point ``(x, y, z)`` becomes ``(x, -z, y)``), centimetres
  (``UnitScaleFactor`` 1) as the BVH's lengths are;
* a skinned mesh: one 3 cm box at every joint, weight 1 to that joint;
* one animation stack (``Take``) of the BVH's first FRAMES frames, keyed at the
  BVH's frame times: the hips' translation and every joint's rotation as Euler
  curves. The BVH's ``Zrotation Yrotation Xrotation`` is ``Rz Ry Rx``; turned
  into Z up that is ``Ry(-z) Rz(y) Rx(x)``, FBX's ``eEulerXZY`` (``RotationOrder``
  1), so the curves carry the BVH's own angles, unrounded.

``python tests/make_fbx_humanoid.py`` rewrites the file; ``test_fbx_retarget.py``
checks that the stored file is what this script writes.
"""

from __future__ import annotations

from pathlib import Path

from make_fbx import KTIME, fbx_header

HERE = Path(__file__).parent
BVH = HERE / "data" / "bvh" / "mixamo_freebvh.bvh"
OUT = HERE / "data" / "fbx" / "zup_cm_humanoid.fbx"
FRAMES = 40
HALF = 1.5  # the boxes' half size (cm)


def num(v: float) -> str:
    s = f"{v:.10g}"
    return "0" if s == "-0" else s


def arr(name: str, values: list, ints: bool = False, depth: int = 2) -> str:
    body = ",".join(str(int(v)) for v in values) if ints else ",".join(num(v) for v in values)
    t = "\t" * depth
    return f"{t}{name}: *{len(values)} {{\n{t}\ta: {body}\n{t}}}\n"


def zup(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """A BVH (Y up) vector in the file's Z up."""
    x, y, z = v
    return (x, -z, y)


def read_bvh(path: Path = BVH):
    """(joints, frame_time, frames): joints as (name, parent index, offset, channels)
    in file order (End Sites left out), frames as lists of floats."""
    tokens = path.read_text(encoding="utf-8").split()
    joints: list[tuple[str, int, tuple[float, float, float], list[str]]] = []
    stack: list[int] = []
    i = 0
    end_site = False
    while tokens[i] != "MOTION":
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            joints.append((tokens[i + 1], stack[-1] if stack else -1, (0.0, 0.0, 0.0), []))
            i += 2
        elif tok == "End":
            end_site = True
            i += 2
        elif tok == "{":
            stack.append(-2 if end_site else len(joints) - 1)
            end_site = False
            i += 1
        elif tok == "}":
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            off = (float(tokens[i + 1]), float(tokens[i + 2]), float(tokens[i + 3]))
            if stack[-1] >= 0:
                name, parent, _, ch = joints[stack[-1]]
                joints[stack[-1]] = (name, parent, off, ch)
            i += 4
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]][3].extend(tokens[i + 2:i + 2 + n])
            i += 2 + n
        else:
            i += 1
    frames_n = int(tokens[i + 2])
    frame_time = float(tokens[i + 5])
    width = sum(len(j[3]) for j in joints)
    values = [float(v) for v in tokens[i + 6:i + 6 + frames_n * width]]
    frames = [values[k * width:(k + 1) * width] for k in range(frames_n)]
    return joints, frame_time, frames


def curve(uid: int, ticks: list[int], values: list[float]) -> str:
    return (f'\tAnimationCurve: {uid}, "AnimCurve::", "" {{\n\t\tDefault: {num(values[0])}\n'
            "\t\tKeyVer: 4008\n" + arr("KeyTime", ticks, ints=True)
            + arr("KeyValueFloat", values)
            + arr("KeyAttrFlags", [0x4 | 0x100], ints=True)  # linear, tangent auto
            + arr("KeyAttrDataFloat", [0, 0, 0, 0])
            + arr("KeyAttrRefCount", [len(ticks)], ints=True) + "\t}\n")


def header() -> str:
    # three.js's FBXLoader tells ASCII from binary by 20 characters at fixed places of
    # the file's start: none may match its binary magic's (so keep this text as is)
    return fbx_header("written by gpuskin tests/make_fbx_humanoid.py",
                      "gpuskin tests/make_fbx_humanoid.py")


def build() -> str:
    joints, frame_time, frames = read_bvh()
    frames = frames[:FRAMES]
    world: list[tuple[float, float, float]] = []
    for _, parent, off, _ in joints:
        t = zup(off)
        pw = world[parent] if parent >= 0 else (0.0, 0.0, 0.0)
        world.append((pw[0] + t[0], pw[1] + t[1], pw[2] + t[2]))

    # the mesh: a box per joint (8 corners, 6 quads)
    verts: list[float] = []
    polys: list[int] = []
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    for j, (x, y, z) in enumerate(world):
        for c in range(8):
            verts += [x + (HALF if c & 1 else -HALF), y + (HALF if c & 2 else -HALF),
                      z + (HALF if c & 4 else -HALF)]
        for q in quads:
            polys += [8 * j + q[0], 8 * j + q[1], 8 * j + q[2], ~(8 * j + q[3])]
    objects = [
        '\tGeometry: 1000, "Geometry::Body", "Mesh" {\n'
        + arr("Vertices", verts) + arr("PolygonVertexIndex", polys, ints=True)
        + "\t\tGeometryVersion: 124\n\t}\n",
        '\tModel: 2000, "Model::Body", "Mesh" {\n\t\tVersion: 232\n'
        '\t\tProperties70:  {\n\t\t}\n\t\tShading: T\n\t\tCulling: "CullingOff"\n\t}\n',
        '\tDeformer: 5000, "Deformer::Skin", "Skin" {\n\t\tVersion: 101\n'
        '\t\tLink_DeformAcuracy: 50\n\t}\n',
    ]
    connections = ['\tC: "OO",2000,0\n', '\tC: "OO",1000,2000\n', '\tC: "OO",5000,1000\n']
    for j, (name, parent, off, _) in enumerate(joints):
        uid = 10000 + 10 * j
        objects.append(f'\tModel: {uid}, "Model::{name}", "LimbNode" {{\n\t\tVersion: 232\n'
                       '\t\tProperties70:  {\n'
                       '\t\t\tP: "RotationActive", "bool", "", "",1\n'
                       '\t\t\tP: "RotationOrder", "enum", "", "",1\n'
                       '\t\t\tP: "Lcl Translation", "Lcl Translation", "", "A",'
                       + ",".join(num(v) for v in zup(off)) + "\n"
                       '\t\t}\n\t\tShading: Y\n\t\tCulling: "CullingOff"\n\t}\n')
        objects.append(f'\tNodeAttribute: {uid + 1}, "NodeAttribute::", "LimbNode" {{\n'
                       '\t\tTypeFlags: "Skeleton"\n\t}\n')
        x, y, z = world[j]
        objects.append(f'\tDeformer: {uid + 2}, "SubDeformer::{name}", "Cluster" {{\n'
                       '\t\tVersion: 100\n\t\tUserData: "", ""\n'
                       + arr("Indexes", list(range(8 * j, 8 * j + 8)), ints=True)
                       + arr("Weights", [1.0] * 8)
                       + arr("Transform", [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -x, -y, -z, 1])
                       + arr("TransformLink", [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, x, y, z, 1])
                       + "\t}\n")
        puid = 0 if parent < 0 else 10000 + 10 * parent
        connections += [f'\tC: "OO",{uid},{puid}\n', f'\tC: "OO",{uid + 1},{uid}\n',
                        f'\tC: "OO",{uid + 2},5000\n', f'\tC: "OO",{uid},{uid + 2}\n']

    # the stack
    ticks = [round(k * frame_time * KTIME) for k in range(len(frames))]
    stop = ticks[-1]
    objects.append('\tAnimationStack: 7000, "AnimStack::Take", "" {\n\t\tProperties70:  {\n'
                   f'\t\t\tP: "LocalStart", "KTime", "Time", "",0\n'
                   f'\t\t\tP: "LocalStop", "KTime", "Time", "",{stop}\n'
                   f'\t\t\tP: "ReferenceStart", "KTime", "Time", "",0\n'
                   f'\t\t\tP: "ReferenceStop", "KTime", "Time", "",{stop}\n\t\t}}\n\t}}\n')
    objects.append('\tAnimationLayer: 7001, "AnimLayer::BaseLayer", "" {\n\t}\n')
    connections.append('\tC: "OO",7001,7000\n')
    column = 0
    uid = 100000
    for j, (_, _, _, channels) in enumerate(joints):
        cols = {c: column + k for k, c in enumerate(channels)}
        column += len(channels)
        nodes = []
        if "Xposition" in cols:
            bvh_t = [(f[cols["Xposition"]], f[cols["Yposition"]], f[cols["Zposition"]])
                     for f in frames]
            tz = [zup(t) for t in bvh_t]
            nodes.append(("T", "Lcl Translation", [[t[a] for t in tz] for a in range(3)]))
        if "Xrotation" in cols:
            # eEulerXZY: file X = BVH X, file Y = -(BVH Z), file Z = BVH Y
            nodes.append(("R", "Lcl Rotation",
                          [[f[cols["Xrotation"]] for f in frames],
                           [-f[cols["Zrotation"]] for f in frames],
                           [f[cols["Yrotation"]] for f in frames]]))
        for kind, prop, values in nodes:
            objects.append(f'\tAnimationCurveNode: {uid}, "AnimCurveNode::{kind}", "" {{\n'
                           '\t\tProperties70:  {\n'
                           + "".join(f'\t\t\tP: "d|{a}", "Number", "", "A",{num(v[0])}\n'
                                     for a, v in zip("XYZ", values, strict=True))
                           + '\t\t}\n\t}\n')
            connections += [f'\tC: "OO",{uid},7001\n',
                            f'\tC: "OP",{uid},{10000 + 10 * j},"{prop}"\n']
            for axis in range(3):
                objects.append(curve(uid + 1 + axis, ticks, values[axis]))
                connections.append(f'\tC: "OP",{uid + 1 + axis},{uid},"d|{"XYZ"[axis]}"\n')
            uid += 10
    return (header() + "Objects:  {\n" + "".join(objects) + "}\n"
            + "Connections:  {\n" + "".join(connections) + "}\n")


if __name__ == "__main__":
    OUT.write_text(build(), encoding="utf-8", newline="\n")
    print(f"wrote {OUT}")
