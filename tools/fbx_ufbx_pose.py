"""ufbx's own skinning of an FBX, as a second reference beside three.js's.

    python tools/fbx_ufbx_pose.py tests/data/fbx/NAME.fbx [--times 7]

three.js keeps 4 influences a vertex, so its reference cannot check the
5th-8th; ufbx's ``ufbx_evaluate_scene(..., evaluate_skinning=True)`` skins with
all of them (in its own C code, from the clusters and the evaluated node
transforms: not the baked keys and the palette gpuskin builds). This writes
``NAME.ufbx.npz`` beside the file: ``rest`` (N, 3), the world position of each
mesh control point, and per clip ``frames_c`` (T, N, 3) at ``times_c`` (frame
times: where the loader's baked keys are; ``--between`` compares half a frame
later instead, where its keys are interpolated, and stores nothing), with
``clip_names`` and ``unit_scale`` = 1 (ufbx converts to metres, Y up, as the
loader asks it to). The same comparison as the three.js references reads it
(tests/fbx_compare.py). Runs ufbx in a child process, under the loader's rules
(engine/formats/fbx_child.py: collector off, every wrapper pinned, os._exit).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import gc, json, os, sys
gc.disable()
sys.path.insert(0, sys.argv[3])
from fbx_child import pin, items  # the loader's pinning rules
import ufbx

path, n_times, shift = sys.argv[1], int(sys.argv[2]), float(sys.argv[4])
opts = dict(target_axes=ufbx.axes_right_handed_y_up, target_unit_meters=1.0,
            space_conversion=ufbx.SpaceConversion.MODIFY_GEOMETRY,
            generate_missing_normals=True)
scene = pin(ufbx.load_file(path, evaluate_skinning=True, **opts))
fps = scene.settings.frames_per_second or 30.0

def positions(sc):
    out = []
    for m in items(pin(sc.meshes)):
        sp = pin(m.skinned_position)
        vals = pin(sp.values)
        pts = [list(pin(vals[i])) for i in range(len(vals))]
        if m.skinned_is_local:  # mesh space: to world by the (first) instance
            inst = items(pin(m.instances))[0]
            g = inst.geometry_to_world
            c = [g.c0, g.c1, g.c2, g.c3]
            pts = [[c[0][r] * p[0] + c[1][r] * p[1] + c[2][r] * p[2] + c[3][r]
                    for r in range(3)] for p in pts]
        out += pts
    return out

result = {"rest": positions(scene), "clips": []}
for st in items(pin(scene.anim_stacks)):
    anim = pin(st.anim)
    t0, t1 = st.time_begin, st.time_end
    # frame times spread over the stack (the baked keys), or half a frame after them
    times = [round((t0 + (t1 - t0) * k / max(n_times - 1, 1)) * fps) / fps + shift / fps
             for k in range(n_times)]
    times = [min(t, t1) for t in times]
    frames = []
    for t in times:
        ev = pin(ufbx.evaluate_scene(scene, anim, t, evaluate_skinning=True))
        frames.append(positions(ev))
    result["clips"].append({"name": st.name, "times": times, "frames": frames})
sys.stdout.write(json.dumps(result))
sys.stdout.flush()
os._exit(0)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--times", type=int, default=7)
    ap.add_argument("--between", action="store_true",
                    help="half a frame after the frame times (compare only: nothing stored)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))
    sys.path.insert(0, str(ROOT))
    from fbx_compare import compare

    from engine.formats.fbx import load_fbx

    for fbx in args.files:
        done = subprocess.run([sys.executable, "-I", "-c", CHILD, str(fbx), str(args.times),
                               str(ROOT / "engine" / "formats"),
                               "0.5" if args.between else "0"],
                              capture_output=True, check=True)
        got = json.loads(done.stdout)
        arrays = {"rest": np.array(got["rest"], np.float32).reshape(-1, 3),
                  "unit_scale": np.array(1.0),
                  "clip_names": np.array([c["name"] for c in got["clips"]])}
        for c, clip in enumerate(got["clips"]):
            arrays[f"times_{c}"] = np.array(clip["times"], np.float64)
            arrays[f"frames_{c}"] = np.array(clip["frames"], np.float32).reshape(
                len(clip["times"]), -1, 3)
        label = "half a frame after frame times" if args.between else "at frame times"
        if args.between:
            ref = arrays
        else:
            dest = fbx.with_name(fbx.stem + ".ufbx.npz")
            np.savez_compressed(dest, **arrays)  # type: ignore[arg-type]
            ref = dict(np.load(dest))
            label += f" -> {dest.name}"
        report = compare(load_fbx(fbx), ref, influences=None)
        print(f"{fbx.name} [all weights, against ufbx's own skinning, {label}]")
        for line in report.lines():
            print("   ", line)


if __name__ == "__main__":
    main()
