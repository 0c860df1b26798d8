"""Mutational fuzzing of the FBX loader on the real files in tests/data/fbx.

Mutations of binary and ASCII FBX: byte flips, 32-bit fields (array counts,
lengths, offsets) set to huge or zero values, truncation, deleted and repeated
spans, splices of another file. Each case goes through ``gpuskin info`` in the
fuzz worker of tests/test_fuzz_files.py (tests/fuzz_worker.py), in a child
process with a timeout and a memory cap, so a hang or a blow-up fails this test;
every case must end in exit 0, or in exit 2 with one ``path: reason`` line (a
binary format has no line number), never in a traceback.
"""

from __future__ import annotations

import json
import os
import random
import re
import resource
import struct
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
DATA = HERE / "data" / "fbx"
CASES_PER_SEED = int(os.environ.get("GPUSKIN_FUZZ_CASES", "24"))
TIMEOUT_S = 240
MEMORY_CAP = 2 << 30
SEEDS = ["huesitos.fbx", "zup_cm_character.fbx", "box_orphant_embedded_texture.fbx",
         "animation_with_skeleton.fbx"]
HUGE = [0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 0x3FFFFFFF, 0x10000000, 0]

def mutate(data: bytes, rng: random.Random, others: list[bytes]) -> bytes:
    buf = bytearray(data)
    for _ in range(rng.choice([1, 1, 2, 3])):
        if len(buf) < 8:
            buf += rng.choice(others)[:64]
        op = rng.choice(["flip", "flip", "int", "int", "int", "truncate", "delete",
                         "repeat", "splice"])
        at = rng.randrange(len(buf) - 4)
        if op == "flip":
            for _ in range(rng.choice([1, 2, 8])):
                buf[rng.randrange(len(buf))] = rng.randrange(256)
        elif op == "int":  # most binary FBX fields are 32-bit little-endian
            struct.pack_into("<I", buf, at, rng.choice(HUGE))
        elif op == "truncate":
            del buf[at:]
        elif op == "delete":
            del buf[at:at + rng.randint(1, 64)]
        elif op == "repeat":
            piece = bytes(buf[at:at + rng.randint(1, 64)])
            buf[at:at] = piece * rng.choice([1, 2, 100])
        else:
            other = rng.choice(others)
            a = rng.randrange(len(other))
            buf[at:at] = other[a:a + rng.randint(1, 300)]
    return bytes(buf)


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


@pytest.mark.parametrize("seed_name", SEEDS)
def test_mutated_fbx_ends_in_an_asset_or_one_error_line(tmp_path, seed_name):
    seed = (DATA / seed_name).read_bytes()
    others = [(DATA / n).read_bytes() for n in SEEDS if n != seed_name]
    rng = random.Random(f"{seed_name}:{CASES_PER_SEED}")
    paths = []
    for k in range(CASES_PER_SEED):
        path = tmp_path / f"fuzz{k:03d}.fbx"
        path.write_bytes(mutate(seed, rng, others))
        paths.append(str(path))
    listing = tmp_path / "cases.txt"
    listing.write_text("\n".join(paths) + "\n", encoding="utf-8")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(HERE.parent))
    try:
        got = subprocess.run([sys.executable, str(HERE / "fuzz_worker.py"), str(listing)],
                             capture_output=True, text=True, timeout=TIMEOUT_S,
                             preexec_fn=_cap, env=env, cwd=str(HERE.parent))
        out = got.stdout
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        got = None
    records = [json.loads(line) for line in out.splitlines() if line.strip()]
    started = [r["start"] for r in records if "start" in r]
    results = [r for r in records if "start" not in r]
    if got is None or len(results) < len(paths):
        last = started[-1] if started else "(none)"
        why = "timed out" if got is None else f"died (status {got.returncode})"
        pytest.fail(f"the worker {why} on {last}: {got.stderr[-2000:] if got else ''}")
    for r in results:
        path = r["path"]
        assert r["traceback"] is None, f"{path}: {r['traceback']}"
        assert r["status"] in (0, 2), f"{path}: exit {r['status']}"
        lines = r["stderr"].splitlines()
        if r["status"] == 2:
            assert lines and re.fullmatch(re.escape(path) + r": \S.*", lines[-1]), (
                f"{path}: {r['stderr']!r}")
            lines = lines[:-1]
        assert all(line.startswith("warning: ") for line in lines), f"{path}: {lines}"
    assert any(r["status"] == 2 for r in results)  # the mutations do break files
