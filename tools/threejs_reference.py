"""Store three.js's posed vertices of glTF files as small .npz references.

    python tools/threejs_reference.py --node-path DIR/node_modules FILE... -o OUTDIR

runs ``tools/threejs_pose.mjs`` (three.js under Node) on each file and writes
``OUTDIR/<file stem>.npz`` with, per run ``k`` (each clip alone, then all clips
together where there are several; only that one for a file whose animations are all
unnamed, one a joint, as COLLADA2GLTF writes them): ``run{k}_name``, ``run{k}_durations`` (s),
``run{k}_times`` (S,) mixer times over three loops, and ``run{k}_n{node}_p{prim}``
(S, V, 3) float32 world positions of each mesh node's primitive; ``three`` is the
three.js revision. The tests compare gpuskin with these without running Node.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def reference(path: Path, node_path: str, samples: int, loops: int) -> dict[str, np.ndarray]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "pose.json"
        env = dict(os.environ, NODE_PATH=node_path)
        subprocess.run(["node", str(HERE / "threejs_pose.mjs"), str(path.resolve()), str(out),
                        str(samples), str(loops)], check=True, env=env,
                       cwd=str(Path(node_path).parent))
        doc = json.loads(out.read_text())
    arrays: dict[str, np.ndarray] = {"three": np.array(doc["three"])}
    runs = doc["clips"]
    if len(runs) > 2 and not any(r["named"] for r in runs[:-1]):
        runs = runs[-1:]  # unnamed animations, one a joint: only all of them together
    for k, run in enumerate(runs):
        arrays[f"run{k}_name"] = np.array(run["name"])
        arrays[f"run{k}_durations"] = np.array(run["durations"], np.float64)
        arrays[f"run{k}_times"] = np.array(run["times"], np.float64)
        for m, mesh in enumerate(doc["meshes"]):
            frames = [np.frombuffer(base64.b64decode(f[m]), np.float32).reshape(-1, 3)
                      for f in run["frames"]]
            arrays[f"run{k}_n{mesh['node']}_p{mesh['primitive']}"] = np.stack(frames)
    return arrays


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("-o", "--out", type=Path, required=True)
    ap.add_argument("--node-path", required=True, help="node_modules with three installed")
    ap.add_argument("--samples", type=int, default=16, help="times a loop (default 16)")
    ap.add_argument("--loops", type=int, default=3)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for f in args.files:
        arrays = reference(f, args.node_path, args.samples, args.loops)
        target = args.out / f"{f.stem}.npz"
        np.savez_compressed(target, **arrays)  # type: ignore[arg-type]
        print(f"{target}: {sum(a.nbytes for a in arrays.values())} bytes raw", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
