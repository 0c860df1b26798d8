"""A stand-in for engine/formats/fbx_child.py that uses the ufbx binding the way
that crashes it (tests/test_fbx_stress.py): ``python ufbx_crash_child.py PATH
MEMORY`` with GPUSKIN_UFBX_PATTERN naming the pattern. The loader must report
the crash as the file's error and live on."""

from __future__ import annotations

import gc
import os
import sys

import ufbx


def refetch(scene):
    """The known defect: one wrapper fetched twice from a list, one reference dropped."""
    nodes = scene.nodes
    a = nodes[1]
    b = nodes[1]
    del a
    return nodes[1].name, b


def loop(scene):
    """A plain loop over a list (each wrapper released when the next is fetched)."""
    return [n.parent.name if n.parent else None for n in scene.nodes] * 2


def evaluated(scene):
    """An evaluated scene freed while wrappers of it live, then a collection."""
    out = []
    for _ in range(20):
        ev = scene.evaluate(scene.anim, 0.5)
        keep = [ev.nodes[i] for i in range(len(ev.nodes))]
        ev.free()
        out.append(keep)
        gc.collect()
    return out


def main() -> None:
    scene = ufbx.load_file(sys.argv[1])
    for _ in range(50):
        {"refetch": refetch, "loop": loop, "evaluated": evaluated}[
            os.environ["GPUSKIN_UFBX_PATTERN"]](scene)
        gc.collect()
    del scene
    gc.collect()
    sys.stdout.write("no crash")  # not the reader's container: an error all the same


if __name__ == "__main__":
    main()
