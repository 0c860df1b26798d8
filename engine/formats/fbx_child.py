"""The FBX reader's child process: ``python -I fbx_child.py PATH MEMORY_BYTES [RATE]``
(RATE: baked keys per second, default the file's frame rate).

It reads PATH with the ``ufbx`` library and writes everything gpuskin uses to
stdout as one container (see :func:`write`): a JSON header (names, the node
tree, materials, the clips' tracks) and the arrays it points at, raw. It imports
only ufbx and the standard library: no numpy, no ``engine``, so it starts fast.

Why a child process. The ``ufbx`` Python binding (0.0.5) hands out element
wrappers without owning them: a list's ``__getitem__`` returns the context's
cached wrapper without adding a reference, an attribute that returns an element
stores it without one, ``Scene.free`` leaves a dangling table that the cyclic
collector then walks, and a context collected as garbage can be cleared before
its elements. Each is a crash of the whole process, not an exception. So this
process obeys three rules that no wrapper can break, and the caller survives
whatever happens here anyway:

* the cyclic collector is off for the whole run (``gc.disable``);
* every wrapper fetched is kept in :data:`PINS` until the end, so none is ever
  deallocated;
* the process ends with ``os._exit`` after the output is flushed: no wrapper,
  list or scene is ever released, so no destructor runs.

A file ufbx rejects ends with a header ``{"error": ...}`` and exit status 0; a
crash, the memory cap (``RLIMIT_AS``) or the caller's timeout end the process
otherwise, and the caller reports that as the file's error.
"""

from __future__ import annotations

import array
import errno
import gc
import json
import os
import struct
import sys
from typing import Any

MAGIC = b"GSFBX\x01\n"

#: Every wrapper this process has fetched (see the module docstring).
PINS: list[Any] = []


def pin(obj: Any) -> Any:
    PINS.append(obj)
    return obj


def items(lst: Any) -> list[Any]:
    """The elements of a ufbx element list, each fetched once and pinned."""
    return [pin(lst[i]) for i in range(len(lst))]


class Out:
    """The arrays written after the header: name -> (typecode, shape, bytes)."""

    def __init__(self) -> None:
        self.arrays: list[tuple[str, str, tuple[int, ...], bytes]] = []

    def add(self, name: str, typecode: str, shape: tuple[int, ...], data: bytes) -> str:
        self.arrays.append((name, typecode, shape, data))
        return name

    def buffer(self, name: str, lst: Any, typecode: str, width: int) -> str:
        """A ufbx list that exposes its memory (Vec2/Vec3List 'd', FaceList 'I')."""
        mv = pin(memoryview(pin(lst)))
        data = mv.tobytes()
        n = len(data) // (struct.calcsize(typecode) * width)
        return self.add(name, typecode, (n, width) if width > 1 else (n,), data)

    def seq(self, name: str, lst: Any, typecode: str) -> str:
        """A ufbx list of plain numbers (Uint32List, RealList): copied item by item."""
        a = array.array(typecode, pin(lst))
        return self.add(name, typecode, (len(a),), a.tobytes())


def matrix(m: Any) -> list[float]:
    """A ufbx Matrix (four column Vec3s) as the 12 numbers of a 3x4, row-major."""
    c = [m.c0, m.c1, m.c2, m.c3]
    return [c[j][i] for i in range(3) for j in range(4)]


def transform(t: Any) -> list[float]:
    """A ufbx Transform as translation (3), rotation (w, x, y, z), scale (3)."""
    r = t.rotation
    return [*t.translation, r.w, r.x, r.y, r.z, *t.scale]


def material_map(mm: Any) -> dict[str, Any]:
    tex = pin(mm.texture)
    return {"has_value": bool(mm.has_value), "value": list(mm.value_vec4),
            "texture": None if tex is None else int(tex.typed_id),
            "texture_enabled": bool(mm.texture_enabled)}


def read(path: str, out: Out, rate: float = 0.0) -> dict[str, Any]:
    import ufbx

    scene = pin(ufbx.load_file(
        path,
        target_axes=ufbx.axes_right_handed_y_up,
        target_unit_meters=1.0,
        space_conversion=ufbx.SpaceConversion.MODIFY_GEOMETRY,
        generate_missing_normals=True,
        ignore_missing_external_files=True,
    ))
    settings = pin(scene.settings)
    meta = pin(scene.metadata)
    head: dict[str, Any] = {
        "creator": meta.creator, "version": int(meta.version), "ascii": bool(meta.ascii),
        "unit_meters": float(settings.original_unit_meters),
        "original_up": str(settings.original_axis_up.name),
        "fps": float(settings.frames_per_second),
        "warnings": [f"{w.description} (x{w.count})" if w.count > 1 else w.description
                     for w in items(pin(meta.warnings))],
    }

    nodes = items(pin(scene.nodes))
    head["nodes"] = [{
        "name": n.name,
        "parent": -1 if pin(n.parent) is None else int(pin(n.parent).typed_id),
        "root": bool(n.is_root),
        "local": transform(n.local_transform),
        "geometry_to_node": matrix(n.geometry_to_node),
        "node_to_world": matrix(n.node_to_world),
        "mesh": -1 if pin(n.mesh) is None else int(pin(n.mesh).typed_id),
    } for n in nodes]

    head["textures"] = []
    for t in items(pin(scene.textures)):
        content = t.content
        name = f"textures[{t.typed_id}]"
        head["textures"].append({
            "name": t.name, "filename": t.filename, "relative_filename": t.relative_filename,
            "absolute_filename": t.absolute_filename,
            "content": out.add(name, "B", (len(content),), content) if content else None,
            "wrap_u": str(t.wrap_u.name), "wrap_v": str(t.wrap_v.name)})

    head["materials"] = []
    for m in items(pin(scene.materials)):
        fbx, pbr = pin(m.fbx), pin(m.pbr)
        head["materials"].append({
            "name": m.name,
            "diffuse_color": material_map(pin(fbx.diffuse_color)),
            "diffuse_factor": material_map(pin(fbx.diffuse_factor)),
            "base_color": material_map(pin(pbr.base_color)),
            "specular_color": material_map(pin(fbx.specular_color)),
            "specular_exponent": material_map(pin(fbx.specular_exponent)),
            "emission_color": material_map(pin(fbx.emission_color)),
            "transparency_factor": material_map(pin(fbx.transparency_factor)),
            "opacity": material_map(pin(pbr.opacity)),
        })

    head["meshes"] = []
    for mi, m in enumerate(items(pin(scene.meshes))):
        key = f"meshes[{mi}]"
        vn, vuv = pin(m.vertex_normal), pin(m.vertex_uv)
        entry: dict[str, Any] = {
            "name": m.name,
            "instances": [int(n.typed_id) for n in items(pin(m.instances))],
            "vertices": out.buffer(f"{key}.vertices", m.vertices, "d", 3),
            "vertex_indices": out.seq(f"{key}.vertex_indices", m.vertex_indices, "I"),
            "faces": out.buffer(f"{key}.faces", m.faces, "I", 2),
            "face_material": out.seq(f"{key}.face_material", m.face_material, "I"),
            "materials": [int(x.typed_id) for x in items(pin(m.materials))],
            "normals": None, "uvs": None, "skins": [], "blends": [],
        }
        if vn.exists:
            entry["normals"] = [out.buffer(f"{key}.normal_values", vn.values, "d", 3),
                                out.seq(f"{key}.normal_indices", vn.indices, "I")]
        if vuv.exists:
            entry["uvs"] = [out.buffer(f"{key}.uv_values", vuv.values, "d", 2),
                            out.seq(f"{key}.uv_indices", vuv.indices, "I")]
        for si, skin in enumerate(items(pin(m.skin_deformers))):
            clusters = []
            for ci, c in enumerate(items(pin(skin.clusters))):
                bone = pin(c.bone_node)
                ck = f"{key}.skins[{si}].clusters[{ci}]"
                clusters.append({
                    "name": c.name, "bone": -1 if bone is None else int(bone.typed_id),
                    "geometry_to_bone": matrix(c.geometry_to_bone),
                    "vertices": out.seq(f"{ck}.vertices", c.vertices, "I"),
                    "weights": out.seq(f"{ck}.weights", c.weights, "d")})
            entry["skins"].append({"name": skin.name, "method": str(skin.skinning_method.name),
                                   "clusters": clusters})
        for bi, blend in enumerate(items(pin(m.blend_deformers))):
            channels = []
            for ci, ch in enumerate(items(pin(blend.channels))):
                keys = []
                for ki, kf in enumerate(items(pin(ch.keyframes))):
                    shape = pin(kf.shape)
                    sk = f"{key}.blends[{bi}].channels[{ci}].keys[{ki}]"
                    keys.append({
                        "target_weight": float(kf.target_weight),
                        "vertices": out.seq(f"{sk}.vertices", shape.offset_vertices, "I"),
                        "positions": out.buffer(f"{sk}.positions", shape.position_offsets,
                                                "d", 3),
                        "normals": (out.buffer(f"{sk}.normals", shape.normal_offsets, "d", 3)
                                    if len(pin(shape.normal_offsets)) else None)})
                channels.append({"name": ch.name, "element": int(ch.element_id),
                                 "weight": float(ch.weight), "keys": keys})
            entry["blends"].append({"name": blend.name, "channels": channels})
        head["meshes"].append(entry)

    fps = head["fps"] if 0.0 < head["fps"] <= 1000.0 else 30.0  # NaN and absurd rates too
    if rate > 0.0:
        fps = rate
    head["stacks"] = []
    for si, st in enumerate(items(pin(scene.anim_stacks))):
        anim = pin(st.anim)
        # A rate asked for resamples curves keyed at least as densely too (ufbx leaves
        # curves keyed at 19.5/s or more as they are, not to resample an exporter's bake)
        dense = {"minimum_sample_rate": rate} if rate > 0.0 else {}
        baked = pin(ufbx.bake_anim(scene, anim, resample_rate=fps, trim_start_time=False,
                                   key_reduction_enabled=False, **dense))
        tracks = []
        for bn in items(pin(baked.nodes)):
            for path, keys, width in (("translation", bn.translation_keys, 3),
                                      ("rotation", bn.rotation_keys, 4),
                                      ("scale", bn.scale_keys, 3)):
                ks = pin(keys)
                times = array.array("d")
                values = array.array("d")
                for k in ks:
                    times.append(k.time)
                    v = k.value
                    values.extend((v.w, v.x, v.y, v.z) if width == 4 else v)
                tk = f"stacks[{si}].nodes[{bn.typed_id}].{path}"
                tracks.append({"node": int(bn.typed_id), "path": path,
                               "times": out.add(tk + ".times", "d", (len(times),),
                                                times.tobytes()),
                               "values": out.add(tk + ".values", "d", (len(times), width),
                                                 values.tobytes())})
        props = []
        for be in items(pin(baked.elements)):
            for bp in items(pin(be.props)):
                if bp.name != "DeformPercent":
                    continue
                times = array.array("d")
                values = array.array("d")
                for k in pin(bp.keys):
                    times.append(k.time)
                    values.append(k.value.x)
                pk = f"stacks[{si}].elements[{be.element_id}].{bp.name}"
                props.append({"element": int(be.element_id), "name": bp.name,
                              "times": out.add(pk + ".times", "d", (len(times),),
                                               times.tobytes()),
                              "values": out.add(pk + ".values", "d", (len(times),),
                                                values.tobytes())})
        head["stacks"].append({"name": st.name, "time_begin": float(st.time_begin),
                               "time_end": float(st.time_end),
                               "playback_begin": float(baked.playback_time_begin),
                               "playback_end": float(baked.playback_time_end),
                               "tracks": tracks, "props": props})
    return head


def write(stream: Any, head: dict[str, Any], out: Out) -> None:
    """MAGIC, the header's length (8 bytes, little-endian), the JSON header (with
    ``arrays``: name, typecode, shape, byte length, in order), then the bytes."""
    head["arrays"] = [[name, code, list(shape), len(data)] for name, code, shape, data
                      in out.arrays]
    text = json.dumps(head).encode("utf-8")
    stream.write(MAGIC + struct.pack("<Q", len(text)) + text)
    for _, _, _, data in out.arrays:
        stream.write(data)
    stream.flush()


def main(argv: list[str]) -> None:
    gc.disable()
    path, memory = argv[1], int(argv[2])
    rate = float(argv[3]) if len(argv) > 3 else 0.0
    if memory > 0:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    out = Out()
    try:
        head = read(path, out, rate)
    except MemoryError:
        head, out = {"error": "out of memory", "kind": "memory"}, Out()
    except ImportError as exc:
        head, out = {"error": f"{exc}", "kind": "import"}, Out()
    except Exception as exc:  # noqa: BLE001 - ufbx's errors and any binding error alike
        ufbx = sys.modules.get("ufbx")  # not imported again: that may be what failed
        if isinstance(exc, OSError) and exc.errno == errno.ENOMEM or ufbx is not None and (
                isinstance(exc, (ufbx.OutOfMemoryError, ufbx.MemoryLimitError,
                                 ufbx.AllocationLimitError))):
            head = {"error": "out of memory", "kind": "memory"}
        elif ufbx is not None and isinstance(exc, ufbx.UfbxError):
            text = str(exc).strip().splitlines()
            head = {"error": (text[0] if text else type(exc).__name__),
                    "kind": type(exc).__name__}
        else:
            head = {"error": f"{type(exc).__name__}: {exc}", "kind": "internal"}
        out = Out()
    write(sys.stdout.buffer, head, out)
    os._exit(0)


if __name__ == "__main__":
    main(sys.argv)
