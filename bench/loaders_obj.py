"""OBJ loader benchmark: ``engine.load_obj`` against tinyobjloader (C++) and trimesh.

Run ``python -m bench.loaders_obj`` (or ``python bench/loaders_obj.py``) from the
repository root. It writes a generated ~13 MB OBJ (grid patches with ``v``/``vt``/
``vn``, quads and triangles, one ``g`` group and ``usemtl`` per patch, an MTL
beside it) into a temporary folder and prints the median of several loads for
each loader. The peers are optional: a loader that is not importable gets
``None``.

Measured on the 2-core development machine (busy with other work, so medians
vary by +-30%): gpuskin ~230 ms, tinyobjloader 2.0.0rc13 ~90 ms, trimesh 5.2.4
~650 ms. After the loader's bulk shortcuts (one translate per layout check,
unique vertices without a sort, fan triangulation), in one run, CPU time, best
of 30: gpuskin 176 -> 148 ms, tinyobjloader 90 ms. What is left is spread over
~40 numpy passes of 1-5 ms each, plus numpy's integer reader itself (~25 ms for
the face indices, ~13 ms for the fixed-decimal coordinates), which bounds a
numpy-only reader.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import warnings
from pathlib import Path

from engine.benchmarks.collector import median_ms

# The generator lives in the wheel (gpuskin bench's load_obj case uses it); this script
# keeps its own timing loop and report.
from engine.benchmarks.loaders import MATERIALS, write_big_obj  # noqa: F401


def time_engine(path: str | os.PathLike, repeat: int = 7) -> float:
    """Median milliseconds of ``engine.load_obj(path)`` (parse + build the Model)."""
    import engine

    def run() -> object:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return engine.load_obj(path)

    return median_ms(run, repeat=repeat)


def time_tinyobjloader(path: str | os.PathLike, repeat: int = 7) -> float | None:
    """Median milliseconds of tinyobjloader's ``ObjReader.ParseFromFile`` (triangulating),
    or ``None`` when the ``tinyobjloader`` module is not installed."""
    try:
        import tinyobjloader
    except ImportError:
        return None

    def run() -> object:
        reader = tinyobjloader.ObjReader()
        config = tinyobjloader.ObjReaderConfig()
        config.triangulate = True
        if not reader.ParseFromFile(str(path), config):
            raise RuntimeError(reader.Error())
        return reader

    return median_ms(run, repeat=repeat)


def time_trimesh(path: str | os.PathLike, repeat: int = 5) -> float | None:
    """Median milliseconds of ``trimesh.load(path, process=False)``, or ``None``
    when trimesh is not installed."""
    try:
        import trimesh
    except ImportError:
        return None

    def run() -> object:
        return trimesh.load(str(path), process=False, force="mesh")

    return median_ms(run, repeat=repeat)


def run_all(path: str | os.PathLike) -> dict[str, float | None]:
    """Milliseconds per loader on ``path`` (None for a loader not installed)."""
    return {
        "gpuskin": time_engine(path),
        "tinyobjloader": time_tinyobjloader(path),
        "trimesh": time_trimesh(path),
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    as_json = "--json" in argv
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "big.obj"
        counts = write_big_obj(path)
        size_mb = path.stat().st_size / 1e6
        results = run_all(path)
    if as_json:
        print(json.dumps({"file_mb": size_mb, **counts, "ms": results}, indent=2))
        return 0
    print(f"OBJ {size_mb:.1f} MB, {counts['faces']} faces ({counts['triangles']} triangles), "
          f"{counts['positions']} positions, {counts['groups']} groups")
    print(f"{'loader':<16}{'median ms':>10}")
    for name, ms in results.items():
        print(f"{name:<16}{'not installed' if ms is None else f'{ms:.1f}':>10}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
