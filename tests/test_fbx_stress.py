"""The FBX loader under stress: the ufbx binding's crashes stay in the reader's
child process, and loading many files, again and again, in threads, under
collector storms and in a long-lived worker, gives the same assets in bounded
memory.

Why a child process (engine/formats/fbx_child.py): ufbx 0.0.5's Python binding
crashes the interpreter on ordinary use (tests/ufbx_crash_child.py has the
patterns). These tests run those patterns where the reader would run, and the
loader's real child many times over.
"""

from __future__ import annotations

import gc
import hashlib
import os
import struct
import subprocess
import sys
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from engine.formats import fbx
from engine.formats.errors import LoadWarning
from engine.formats.fbx import FbxError, load_fbx

HERE = Path(__file__).parent
DATA = HERE / "data" / "fbx"
FILES = sorted(p for p in DATA.iterdir() if p.suffix.lower() == ".fbx")
pytestmark = pytest.mark.filterwarnings("ignore::engine.formats.errors.LoadWarning")


def digest(asset) -> str:
    """A hash of everything a loaded asset holds that a renderer or player reads."""
    h = hashlib.sha256()
    for sk in asset.skeletons:
        h.update(repr(sk.names).encode())
        for a in (sk.parents, sk.translation, sk.rotation, sk.scale):
            h.update(np.ascontiguousarray(a).tobytes())
    for m in asset.meshes:
        for a in (m.model.positions, m.model.normals, m.model.uvs, m.model.triangles,
                  m.joints, m.weights, m.skin_joints, m.inverse_bind):
            h.update(np.ascontiguousarray(a).tobytes())
        if m.morph is not None:
            h.update(m.morph.positions.tobytes())
    for c in asset.clips:
        h.update(f"{c.name}:{c.start}:{c.end}".encode())
        for t in c.tracks:
            h.update(f"{t.joint}{t.path}".encode() + t.times.tobytes() + t.values.tobytes())
    return h.hexdigest()


def load_quiet(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LoadWarning)
        return load_fbx(path)


@pytest.mark.parametrize("pattern", ["refetch", "loop", "evaluated"])
def test_the_bindings_crashes_end_as_the_files_error(monkeypatch, pattern):
    """The known defect (``a = l[i]; b = l[i]; del a; l[i].name``), a plain loop over
    a list and a freed evaluated scene, run where the reader runs: the loader
    reports the file as unreadable and this process goes on."""
    monkeypatch.setattr(fbx, "CHILD", HERE / "ufbx_crash_child.py")
    monkeypatch.setenv("GPUSKIN_UFBX_PATTERN", pattern)
    path = DATA / "huesitos.fbx"
    with pytest.raises(FbxError) as info:
        load_fbx(path)
    text = str(info.value)
    assert text.startswith(f"{path}: the FBX reader ")
    if pattern in ("refetch", "loop"):  # ufbx 0.0.5 dies on these every time
        assert text == f"{path}: the FBX reader failed (killed by signal 11)"
    monkeypatch.undo()
    assert load_quiet(path).clips[0].name == "Armature|Action"  # and the real reader works


def test_repeated_loads_under_collector_storms_give_the_same_assets():
    first = {p.name: digest(load_quiet(p)) for p in FILES}
    old = gc.get_threshold()
    gc.set_threshold(1, 1, 1)  # a collection at nearly every allocation
    try:
        for _ in range(3):
            for p in FILES:
                assert digest(load_quiet(p)) == first[p.name], p.name
                gc.collect()
    finally:
        gc.set_threshold(*old)


def test_threads_loading_at_once_give_the_same_assets():
    want = {p.name: digest(load_quiet(p)) for p in FILES}
    jobs = FILES * 2
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda p: (p.name, digest(load_quiet(p))), jobs))
    for name, d in got:
        assert d == want[name], name


WORKER = r"""
import gc, os, sys, warnings
warnings.simplefilter("ignore")
from engine.formats.fbx import load_fbx
files = sys.argv[2:]
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
for i in range(int(sys.argv[1])):
    for f in files:
        a = load_fbx(f)
        assert a.skeletons[0].num_joints > 0
    del a
    gc.collect()
    if i == 4:
        base = rss()
print(base, rss(), "ufbx" in sys.modules)
"""


def test_a_long_lived_worker_loads_many_files_in_bounded_memory():
    """Like a batch worker: one process loading files for a long time. Its resident
    memory after 98 loads is within a few MiB of what it was after 35, and it never
    holds the binding itself."""
    files = [str(DATA / n) for n in ("huesitos.fbx", "zup_cm_character.fbx",
                                     "box_orphant_embedded_texture.fbx",
                                     "cubes_with_mirroring_and_pivot.fbx",
                                     "box_ascii_zup_inch.FBX",
                                     "maxPbrMaterial_metalRough.fbx",
                                     "animation_with_skeleton.fbx")]
    got = subprocess.run([sys.executable, "-c", WORKER, "14", *files], capture_output=True,
                         text=True, check=True, cwd=str(HERE.parent), timeout=600,
                         env=dict(os.environ, PYTHONPATH=str(HERE.parent)))
    base, end, imported = got.stdout.split()
    assert imported == "False"
    assert int(end) - int(base) < 8 << 20, (int(base) >> 20, int(end) >> 20)


def test_a_file_claiming_a_huge_array_fails_within_the_memory_cap(tmp_path):
    """A binary FBX whose vertex array claims 2^30 doubles (8 GiB): the reader runs
    out of memory under its cap, quickly, and says so."""
    data = bytearray((DATA / "huesitos.fbx").read_bytes())
    at = data.index(b"Vertices") + len(b"Vertices")
    assert data[at:at + 1] == b"d"  # a double array: count, encoding, byte length
    struct.pack_into("<I", data, at + 1, 0x3FFFFFFF)
    path = tmp_path / "huge.fbx"
    path.write_bytes(bytes(data))
    with pytest.raises(FbxError) as info:
        load_fbx(path, memory=256 << 20)
    assert str(info.value) == f"{path}: the FBX reader ran out of memory (its cap: 256 MiB)"
