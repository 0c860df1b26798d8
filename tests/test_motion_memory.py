"""A big motion is posed frame by frame: nothing evaluates more than a caller asks for.

A 240 KB BVH of 1,000 joints and 100,000 frames has 12.8 GB of world matrices.
Loading it, playing it and asking for a few frames' matrices must stay within a
small address-space cap (in a child process under ``RLIMIT_AS``), and asking for
all of them is refused with the size, not attempted.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

resource = pytest.importorskip("resource")  # POSIX


def write_big_bvh(path, joints=1000, frames=100_000):
    lines = ["HIERARCHY", "ROOT Hips", "{", "  OFFSET 0 0 0", "  CHANNELS 1 Yrotation"]
    for j in range(1, joints):  # every other joint hangs from the root, with no channels
        lines += [f"  JOINT j{j}", "  {", f"    OFFSET 0 {j % 7 + 1} 0", "    CHANNELS 0",
                  "    End Site", "    {", "      OFFSET 0 1 0", "    }", "  }"]
    lines += ["}", "MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"]
    lines += ["5" if f % 2 else "0" for f in range(frames)]
    path.write_text("\n".join(lines) + "\n")


CHILD = textwrap.dedent("""
    import resource, sys
    cap = 1536 << 20
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    import numpy as np
    from engine import GpuskinError, load_bvh
    from engine.animation import Player, world_matrices
    m = load_bvh(sys.argv[1])
    assert (m.num_joints, m.num_frames) == (1000, 100_000)
    w = world_matrices(m, [0, 1, 99_999])
    assert w.shape == (3, 1000, 4, 4)
    assert np.allclose(w[1], w[2]) and not np.allclose(w[0], w[1])
    try:
        world_matrices(m)
    except GpuskinError as e:
        print("refused:", e)
    p = Player([m])
    for _ in range(5):
        p.advance(0.05)
        s = p.skin_matrices()
    assert s.shape == (1000, 4, 4) and np.isfinite(s).all()
    print("ok")
""")


def test_a_huge_motion_is_posed_lazily_and_a_huge_result_refused(tmp_path):
    bvh = tmp_path / "wide.bvh"
    write_big_bvh(bvh)
    assert bvh.stat().st_size < 300_000
    run = subprocess.run([sys.executable, "-c", CHILD, str(bvh)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    refused, ok = run.stdout.strip().splitlines()[-2:]
    assert ok == "ok"
    assert "100000 frames x 1000 joints" in refused and "12.8 GB" in refused
