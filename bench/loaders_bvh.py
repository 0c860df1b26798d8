"""BVH loader benchmark: ``engine.load_bvh`` (and + all-frame world matrices) against
pybvh and bvhio on the same CMU-size file, in the same run.

Run ``python bench/loaders_bvh.py [--frames N] [--repeat R] [--json OUT]`` from the
repository root. It writes a CMU-size BVH with the generator the shipped
``gpuskin bench`` uses (``engine.benchmarks.loaders.write_big_bvh``: the 31-joint
CMU skeleton, 4500 frames by default, ~3.3 MB) into a temporary folder and
prints the median of several runs of each:

* ``gpuskin read``: ``engine.load_bvh(path)``;
* ``gpuskin read+world``: ``world_matrices(engine.load_bvh(path))``, every
  frame's (F, J, 4, 4) world matrices (only where engine.animation.pose exists);
* ``pybvh read+positions``: ``pybvh.read_bvh_file(path).joint_positions()``,
  every frame's (F, J, 3) joint world positions;
* ``bvhio read`` and ``bvhio read+positions``: ``bvhio.readAsHierarchy(path)``,
  then ``loadPose(f)`` and ``PositionWorld`` of every joint for every frame
  (slow: one run).

A peer that is not importable reports ``None``. The world positions of each
peer are compared with the engine's and the largest difference is printed.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from engine.animation import world_matrices
from engine.benchmarks.collector import median_ms
from engine.benchmarks.loaders import write_big_bvh


def time_gpuskin_read(path: str, repeat: int = 9) -> float:
    """Median ms of ``engine.load_bvh(path)``."""
    import engine

    return median_ms(lambda: engine.load_bvh(path), repeat=repeat)


def time_gpuskin_world(path: str, repeat: int = 9) -> float | None:
    """Median ms of read + every frame's world matrices; None without engine.animation.pose."""
    if importlib.util.find_spec("engine.animation.pose") is None:
        return None
    import engine

    return median_ms(lambda: world_matrices(engine.load_bvh(path)), repeat=repeat)


def gpuskin_positions(path: str) -> np.ndarray | None:
    """(F, J, 3) joint world positions from the engine, or None without the pose module."""
    if importlib.util.find_spec("engine.animation.pose") is None:
        return None
    import engine

    return world_matrices(engine.load_bvh(path))[..., :3, 3]


def _pybvh_positions(path: str) -> np.ndarray:
    import pybvh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(pybvh.read_bvh_file(path, world_up="+y").joint_positions())


def time_pybvh(path: str, repeat: int = 5) -> float | None:
    """Median ms of pybvh read + every frame's joint world positions; None if not installed."""
    if importlib.util.find_spec("pybvh") is None:
        return None
    return median_ms(lambda: _pybvh_positions(path), repeat=repeat)


def _bvhio_read(path: str):
    import bvhio

    return bvhio.readAsHierarchy(path)


def _bvhio_positions(root, frames: int) -> np.ndarray:
    layout = [joint for joint, _, _ in root.layout()]
    out = np.empty((frames, len(layout), 3))
    for f in range(frames):
        root.loadPose(f)
        out[f] = [tuple(joint.PositionWorld) for joint in layout]
    return out


def time_bvhio(path: str, frames: int) -> tuple[float, float, np.ndarray] | None:
    """(read ms, read + positions ms, positions (F, J, 3)) of one bvhio run; None if absent.

    One run only: bvhio takes seconds.
    """
    if importlib.util.find_spec("bvhio") is None:
        return None
    t0 = time.perf_counter()
    root = _bvhio_read(path)
    t1 = time.perf_counter()
    positions = _bvhio_positions(root, frames)
    t2 = time.perf_counter()
    return (t1 - t0) * 1e3, (t2 - t0) * 1e3, positions


def _max_diff(a: np.ndarray | None, b: np.ndarray | None) -> float | None:
    if a is None or b is None or a.shape != b.shape:
        return None
    return float(np.abs(a - b).max())


def run(frames: int = 4500, repeat: int = 9, bvhio: bool = True) -> dict[str, object]:
    """Write the file, time everything, return the results (ms, None where not run)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "cmu_size.bvh")
        info: dict[str, int] = dict(write_big_bvh(path, frames=frames))
        info["bytes"] = os.path.getsize(path)
        ours = gpuskin_positions(path)
        results: dict[str, object] = {"file": info}
        results["gpuskin read"] = time_gpuskin_read(path, repeat)
        results["gpuskin read+world"] = time_gpuskin_world(path, repeat)
        results["pybvh read+positions"] = time_pybvh(path, max(3, repeat // 2))
        if results["pybvh read+positions"] is not None:
            results["pybvh max |diff|"] = _max_diff(ours, _pybvh_positions(path))
        got = time_bvhio(path, frames) if bvhio else None
        results["bvhio read"] = None if got is None else got[0]
        results["bvhio read+positions"] = None if got is None else got[1]
        if got is not None:
            results["bvhio max |diff|"] = _max_diff(ours, got[2])
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=4500)
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--no-bvhio", action="store_true", help="skip bvhio (seconds per run)")
    ap.add_argument("--json", metavar="OUT", help="also write the results as JSON")
    args = ap.parse_args(argv)
    res = run(args.frames, args.repeat, bvhio=not args.no_bvhio)
    info = res["file"]
    print(f"BVH: {info['frames']} frames x {info['channels']} channels, "
          f"{info['bytes'] / 1e6:.2f} MB (CMU skeleton, {info['joints']} joints)")
    print(f"{'case':<24} {'median ms':>10}")
    for key, value in res.items():
        if key == "file" or "diff" in key:
            continue
        if value is None:
            shown = "skipped" if key.startswith("bvhio") and args.no_bvhio else "not installed"
        else:
            shown = f"{value:10.1f}"
        print(f"{key:<24} {shown:>10}")
    for key in ("pybvh max |diff|", "bvhio max |diff|"):
        if res.get(key) is not None:
            print(f"{key}: {res[key]:.2e} (world positions against the engine's)")
    ours, peer = res["gpuskin read+world"], res["pybvh read+positions"]
    if ours and peer:
        print(f"pybvh / gpuskin read+world: {peer / ours:.1f}x")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
