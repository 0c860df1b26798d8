"""Make (or check) the three.js references of FBX files.

    npm install --prefix /tmp/three three
    THREE_DIR=/tmp/three/node_modules/three python tools/fbx_reference.py \
        tests/data/fbx/NAME.fbx [...] [--times 7] [--check]

For each file: runs ``tools/fbx_threejs.mjs`` (three.js's FBXLoader under Node),
stores its posed vertices as ``NAME.three.npz`` beside the file (float32, in
three.js's frame and unit), and prints how far gpuskin's posed vertices are from
them (tests/fbx_compare.py). With ``--check`` it only compares against the stored
``.npz``.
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
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

from fbx_compare import compare  # noqa: E402

from engine.formats.fbx import load_fbx  # noqa: E402


def make(fbx: Path, times: int) -> Path:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "three.json"
        subprocess.run(["node", str(ROOT / "tools" / "fbx_threejs.mjs"), str(fbx), str(out),
                        str(times)], check=True)
        got = json.loads(out.read_text())
    arrays: dict[str, np.ndarray] = {
        "rest": np.array(got["rest"], np.float32).reshape(-1, 3),
        "unit_scale": np.array(got["unitScaleFactor"] / 100.0),
        "clip_names": np.array([c["name"] for c in got["clips"]]),
        "three_revision": np.array(got["three"]),
    }
    for c, clip in enumerate(got["clips"]):
        arrays[f"times_{c}"] = np.array(clip["times"], np.float64)
        arrays[f"frames_{c}"] = np.array(clip["frames"], np.float32).reshape(
            len(clip["times"]), -1, 3)
    dest = fbx.with_name(fbx.stem + ".three.npz")
    np.savez_compressed(dest, **arrays)  # type: ignore[arg-type]
    return dest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--times", type=int, default=7)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    if not args.check and not os.environ.get("THREE_DIR"):
        sys.exit("set THREE_DIR (see the docstring)")
    for fbx in args.files:
        dest = fbx.with_name(fbx.stem + ".three.npz") if args.check else make(fbx, args.times)
        ref = dict(np.load(dest))
        asset = load_fbx(fbx)
        for influences in (4, None):
            report = compare(asset, ref, influences)
            label = "top-4 weights (as three.js)" if influences else "all weights"
            print(f"{fbx.name} [{label}, three r{ref['three_revision']}]")
            for line in report.lines():
                print("   ", line)


if __name__ == "__main__":
    main()
