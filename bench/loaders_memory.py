"""Peak memory of loading a big OBJ, as a ratio to the file's size; and the time
of triangulating one very large face, as a ratio to the same corners given as
triangles.

Run ``python bench/loaders_memory.py [--patches N] [--json]`` from the
repository root. It writes the generated OBJ of ``bench/loaders_obj.py``
(``--patches 44``: ~13 MB; ``--patches 300``: ~90 MB) into a temporary
folder, then loads it in a fresh child process per loader and reads the
child's peak resident set (``VmHWM``, the high-water mark ``ru_maxrss``
reports, but reset by exec) before and after the load: the ratio is
``(peak - peak before the load) / file size``. tinyobjloader is
measured the same way when it is installed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from engine.benchmarks.collector import median_ms
from engine.benchmarks.loaders import write_big_obj

# The peak resident set of this process image: VmHWM, which exec resets (the
# getrusage ru_maxrss of a child keeps the high-water mark of the parent it
# was forked from).
_CHILD = """
import sys, warnings
import numpy as np
def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
{imports}
before = hwm()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    result = {load}
print(before, hwm())
"""

LOADERS = {
    "gpuskin": ("import engine", "engine.load_obj(sys.argv[1])"),
    "tinyobjloader": (
        "import tinyobjloader\nr = tinyobjloader.ObjReader()\n"
        "c = tinyobjloader.ObjReaderConfig()\nc.triangulate = True",
        "r.ParseFromFile(sys.argv[1], c)"),
}


def peak_memory(path: Path, loader: str, src: str | None = None) -> dict[str, float] | None:
    """Bytes resident before the load and at its peak, in a fresh process; None
    when the loader is not installed. ``src``: a source tree whose ``engine``
    to load instead of the installed one (to compare two versions in one run)."""
    imports, load = LOADERS[loader]
    code = _CHILD.format(imports=imports, load=load)
    env = {"OPENBLAS_NUM_THREADS": "1", "PATH": ""}
    if src is not None:
        env["PYTHONPATH"] = src
    got = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, env=env)
    if got.returncode != 0:
        if "ModuleNotFoundError" in got.stderr:
            return None
        raise RuntimeError(got.stderr)
    before, after = (float(v) for v in got.stdout.split())
    size = path.stat().st_size
    return {"before_mb": before / 1e6, "peak_mb": after / 1e6,
            "ratio": (after - before) / size}


def _relative_faces(path: Path) -> None:
    """Rewrite the faces of a generated OBJ with negative (relative) indices."""
    out = []
    nv = 0
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                nv += 1
            elif line.startswith("f "):
                line = "f " + " ".join("/".join(str(int(i) - nv - 1) for i in c.split("/"))
                                       for c in line.split()[1:]) + "\n"
            out.append(line)
    path.write_text("".join(out))


FACES = ("convex", "wavy", "spiky", "random", "random_off", "comb", "spiral", "selfx_random",
         "two_rings")


def big_face_ms(n: int = 100_000) -> dict[str, float]:
    """Median ms of parse_obj on one face of n corners (the shapes of FACES), and
    on the same corners as n - 2 triangles (the baseline)."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)

    def ring(r: np.ndarray, a: np.ndarray) -> np.ndarray:
        return np.c_[r * np.cos(a), r * np.sin(a)]

    # Radius 1000 so that %.6f rounding leaves the convex one convex. "wavy": a
    # cap with 50 concave stretches; "spiky": 50k spikes.
    # "random": radii at random, the angles not quite even (star-shaped from the
    # origin, a thin kernel that misses its centroid); "random_off": the same
    # moved off the origin (a kernel of radius ~1e-5 round the offset centre);
    # "comb": 25k tapered teeth of random heights, star-shaped from no point.
    rng = np.random.default_rng(0)
    a = np.sort(rng.random(n)) * 2 * np.pi
    r_random = 1000.0 + 1000.0 * rng.random(n)
    teeth = (n - 2) // 4
    xs = np.arange(teeth) * 4.0
    h = 1.0 + 9.0 * rng.random(teeth)
    zero = np.zeros(teeth)
    comb = np.stack([np.c_[xs, zero], np.c_[xs + 1, h], np.c_[xs + 2, h], np.c_[xs + 3, zero]],
                    axis=1).reshape(-1, 2)
    comb = np.r_[comb, [[xs[-1] + 3, -1.0], [0.0, -1.0]]][::-1]  # 99,998 corners
    # "spiral": two interleaved arms of 20 turns (40 pi), out along one and back
    # along the other, simple but neither star-shaped nor monotone; "selfx_random":
    # n random points (crossing itself everywhere); "two_rings": two overlapping
    # circles one after the other as one ring (crossing itself twice).
    s = np.linspace(0.0, 40 * np.pi, n // 2)
    arm = 1.0 + s
    spiral = np.r_[ring(arm, s), ring(arm + 3.0, s)[::-1]] * 100.0
    half = t[::2][: n // 2]
    two_rings = np.r_[ring(np.full(half.size, 1000.0), half),
                      ring(np.full(half.size, 1000.0), half) + [700.0, 0.0]]
    shapes = {"spiky": ring(1000.0 + 400.0 * (np.arange(n) % 2), t),
              "wavy": ring(1000.0 + 100.0 * np.sin(50 * t), t),
              "random": ring(r_random, a),
              "random_off": ring(r_random, a) + [300.0, -200.0],
              "comb": comb,
              "convex": ring(np.full(n, 1000.0), t),
              "spiral": spiral,
              "selfx_random": 1000.0 * rng.random((n, 2)),
              "two_rings": two_rings}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the self-intersecting faces' load warning)
        return _time_faces(shapes, n)


def _time_faces(shapes: dict[str, np.ndarray], n: int) -> dict[str, float]:
    import engine

    out: dict[str, float] = {}
    for name, xy in shapes.items():
        verts = "".join(f"v {x:.6f} {y:.6f} 0\n" for x, y in xy)
        face = "f " + " ".join(map(str, range(1, len(xy) + 1))) + "\n"
        tris = "".join(f"f 1 {i} {i + 1}\n" for i in range(2, n))
        out[f"{name}_face_ms"] = median_ms(lambda v=verts, f=face: engine.parse_obj(v + f),
                                           repeat=5)
        if name == "convex":
            out["triangles_ms"] = median_ms(lambda v=verts, f=tris: engine.parse_obj(v + f),
                                            repeat=5)
    return out


def _faces_src(src: str) -> dict[str, float]:
    """big_face_ms of the engine package of another source tree, in a child."""
    got = subprocess.run([sys.executable, __file__, "--faces-only", "--json"],
                         capture_output=True, text=True, check=True,
                         env={"OPENBLAS_NUM_THREADS": "1", "PATH": "", "PYTHONPATH": src})
    return dict(json.loads(got.stdout)["big_face"])


def _faces_only(args: argparse.Namespace) -> int:
    runs = {"this tree": big_face_ms()}
    if args.compare_src:
        runs[args.compare_src] = _faces_src(args.compare_src)
    if args.json:
        print(json.dumps({"big_face": runs["this tree"], "runs": runs}, indent=2))
        return 0
    _print_faces(runs)
    return 0


def _print_faces(runs: dict[str, dict[str, float]]) -> None:
    print("one face of 100k corners (median ms of parse_obj, and / the same corners as "
          "99,998 triangles in that tree):")
    print(f"  {'face':<18}" + "".join(f"{name:>30}" for name in runs))
    for key in (*(f"{f}_face_ms" for f in FACES), "triangles_ms"):
        cells = (f"{faces[key]:>20.1f} ms {faces[key] / faces['triangles_ms']:>5.2f}x"
                 for faces in runs.values())
        print(f"  {key[:-3]:<18}" + "".join(cells))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--patches", type=int, default=44, help="grid patches (44: ~13 MB)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--layout", choices=("plain", "relative"), default="plain",
                   help="relative: faces with negative indices, the layout the bulk reader "
                        "reads byte by byte (not by its exporter shortcut)")
    p.add_argument("--compare-src", metavar="DIR",
                   help="also measure the engine package of another source tree (e.g. an "
                        "older version exported with git archive)")
    p.add_argument("--memory-only", action="store_true", help="skip the large-face timing")
    p.add_argument("--faces-only", action="store_true",
                   help="only the large-face timing (of --compare-src too)")
    args = p.parse_args(argv)
    if args.faces_only:
        return _faces_only(args)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "big.obj"
        counts = write_big_obj(path, patches=args.patches)
        if args.layout == "relative":
            _relative_faces(path)
        size_mb = path.stat().st_size / 1e6
        memory = {name: peak_memory(path, name) for name in LOADERS}
        if args.compare_src:
            memory[f"gpuskin ({args.compare_src})"] = peak_memory(path, "gpuskin",
                                                                  args.compare_src)
    faces = {} if args.memory_only else big_face_ms()
    if args.json:
        print(json.dumps({"file_mb": size_mb, **counts, "memory": memory, "big_face": faces},
                         indent=2))
        return 0
    print(f"OBJ {size_mb:.1f} MB ({args.layout} faces), {counts['faces']} faces "
          f"({counts['triangles']} triangles)")
    print(f"{'loader':<16}{'before MB':>10}{'peak MB':>10}{'(peak-before)/file':>20}")
    for name, m in memory.items():
        if m is None:
            print(f"{name:<16}{'not installed':>10}")
        else:
            print(f"{name:<16}{m['before_mb']:>10.0f}{m['peak_mb']:>10.0f}{m['ratio']:>19.2f}x")
    print("(peak - before) / file size; before = resident after the imports")
    if not faces:
        return 0
    _print_faces({"this tree": faces})
    return 0


if __name__ == "__main__":
    sys.exit(main())
