"""Produce gpuskin's outputs on the test data at two revisions and compare them.

    python tools/compare_outputs.py [--base 7466699] [--head WORKTREE] [--out DIR]

For each revision (``--base`` a commit, checked out into a temporary git worktree;
``--head`` a source tree, default this one) a child process with that tree first
on ``PYTHONPATH`` writes, into ``DIR/<label>/``:

* ``bake`` of the demo scene (rigid, and smooth), of the spider OBJ playing the
  Mixamo BVH, and of every glTF in tests/data/gltf (.npz);
* ``check --json`` of the demo scene, of the spider + BVH and of every glTF
  (GPU-compared; needs a GL context, skipped with a note where there is none);
* the reference scenes of tests/render_scenes.py as PNGs.

Then every array is compared element by element (exact equality, else the largest
difference relative to the data's extent), every check report key by key and every
image pixel by pixel. The script prints one line per output and exits 1 when
something differs beyond ``--tolerance`` (relative; default 0: identical).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

CHILD = r'''
import io, json, os, sys, contextlib, warnings
from pathlib import Path
warnings.simplefilter("ignore")
out = Path(sys.argv[1]); data = Path(sys.argv[2]); tests = Path(sys.argv[3])
out.mkdir(parents=True, exist_ok=True)
sys.path.insert(0, str(tests))
from engine.cli import main
from engine.demo import build_demo, export_demo
demo_dir = out / "demo"
export_demo(demo_dir, build_demo(detail=0.3))
toml = (demo_dir / "scene.toml").read_text()
(demo_dir / "smooth.toml").write_text(toml.replace("[[instance]]\n",
                                                   "[[instance]]\nskin = \"smooth\"\n"))
spider = [str(data / "obj" / "spider" / "spider.obj"), str(data / "bvh" / "mixamo_freebvh.bvh")]
jobs = {
    "demo": [str(demo_dir / "scene.toml")],
    "demo_smooth": [str(demo_dir / "smooth.toml")],
    "spider": spider,
}
for g in sorted((data / "gltf").glob("*.gltf")):
    jobs["gltf_" + g.stem] = [str(g)]
def run(argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code
    return rc, buf.getvalue()
for name, files in jobs.items():
    frames = "0:40:3" if name != "demo_smooth" else "0:12:6"
    rc, _ = run(["bake", *files, "--frames", frames, "-o", str(out / f"bake_{name}.npz")])
    print(f"bake {name}: rc {rc}", file=sys.stderr)
gl = True
try:
    from engine.gpu.context import create_headless
    ctx = create_headless()
except Exception as e:
    gl = False
    (out / "no_gl.txt").write_text(str(e))
if gl:
    for name, files in jobs.items():
        if name == "demo_smooth":
            continue
        rc, text = run(["check", *files, "--frames", "20", "--json"])
        (out / f"check_{name}.json").write_text(json.dumps({"rc": rc, "report": json.loads(text)
                                                            if text.strip() else None}))
    import numpy as np
    from PIL import Image
    from render_scenes import SCENES, render
    for name in SCENES:
        Image.fromarray(render(ctx, name)).save(out / f"image_{name}.png")
'''

#: Report keys that measure time or the machine, not the result.
VOLATILE = ("seconds", "time", "ms", "fps", "elapsed", "gpu", "renderer", "device", "version")


def produce(tree: Path, out: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(tree))
    subprocess.run([sys.executable, "-c", CHILD, str(out), str(ROOT / "tests" / "data"),
                    str(tree / "tests")], check=True, env=env, cwd=tree)


def _strip(v):
    if isinstance(v, dict):
        return {k: _strip(x) for k, x in v.items()
                if not any(w in k.lower() for w in VOLATILE)}
    if isinstance(v, list):
        return [_strip(x) for x in v]
    return v


def _diff_json(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'head' if k in b else 'base'}")
            else:
                out += _diff_json(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in _diff_json(x, y, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {a!r} -> {b!r}"]


def compare(base: Path, head: Path, tolerance: float) -> int:
    from PIL import Image

    bad = 0
    names = sorted({p.name for p in base.iterdir()} | {p.name for p in head.iterdir()})
    for name in names:
        a, b = base / name, head / name
        if a.is_dir() or b.is_dir():
            continue
        if not a.exists() or not b.exists():
            print(f"DIFF {name}: only in {'head' if b.exists() else 'base'}")
            bad += 1
            continue
        if name.endswith(".npz"):
            da, db = np.load(a), np.load(b)
            lines = []
            for key in sorted(set(da.files) | set(db.files)):
                if key not in da.files or key not in db.files:
                    lines.append(f"{key} only in one")
                    continue
                x, y = da[key], db[key]
                if x.shape != y.shape:
                    lines.append(f"{key} shape {x.shape} -> {y.shape}")
                elif not np.array_equal(x, y):
                    extent = float(np.ptp(x.reshape(-1, x.shape[-1]), axis=0).max()) \
                        if x.size and x.ndim > 1 else 1.0
                    rel = float(np.abs(x.astype(np.float64) - y).max()) / max(extent, 1e-30)
                    if rel > tolerance:
                        lines.append(f"{key} max diff {rel:.3g} of the extent")
            status = "DIFF" if lines else "same"
            bad += bool(lines)
            print(f"{status} {name}" + (": " + "; ".join(lines) if lines else ""))
        elif name.endswith(".json"):
            ja, jb = _strip(json.loads(a.read_text())), _strip(json.loads(b.read_text()))
            d = _diff_json(ja, jb)
            bad += bool(d)
            print(("DIFF " if d else "same ") + name + (": " + "; ".join(d[:6]) if d else ""))
        elif name.endswith(".png"):
            ia = np.asarray(Image.open(a), np.int16)
            ib = np.asarray(Image.open(b), np.int16)
            same = ia.shape == ib.shape and np.array_equal(ia, ib)
            bad += not same
            print(("same " if same else "DIFF ") + name + ("" if same else
                  f": max pixel diff {np.abs(ia - ib).max() if ia.shape == ib.shape else 'size'}"))
        elif name == "no_gl.txt":
            print(f"note {name}: no GL context, check and images skipped")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="7466699", help="commit to compare against")
    ap.add_argument("--head", default=str(ROOT), help="source tree to compare (default: this)")
    ap.add_argument("--out", default=None, help="keep the outputs in this folder")
    ap.add_argument("--tolerance", type=float, default=0.0,
                    help="relative difference accepted in arrays (default 0)")
    args = ap.parse_args()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="gpuskin-compare-"))
    wt = Path(tempfile.mkdtemp(prefix="gpuskin-base-"))
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(wt),
                    args.base], check=True, capture_output=True)
    try:
        produce(wt, out / "base")
        produce(Path(args.head), out / "head")
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                       capture_output=True)
    print(f"outputs in {out}")
    return compare(out / "base", out / "head", args.tolerance)


if __name__ == "__main__":
    sys.exit(main())
