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

import os
import random
import struct
from pathlib import Path

import pytest
from test_fuzz_files import run_cases

DATA = Path(__file__).parent / "data" / "fbx"
CASES_PER_SEED = int(os.environ.get("GPUSKIN_FUZZ_CASES", "24"))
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
    results = run_cases(paths, tmp_path, place=": ")  # a binary format: no line
    assert any(r["status"] == 2 for r in results)  # the mutations do break files
