"""Mutational fuzzing of every reader on the real files in tests/data.

Seeds: the third-party OBJ, MTL and BVH files (the big BVH cut to its first
frames) and a scene file naming them. Mutations: byte flips, token deletion and
duplication, huge and non-finite numbers, truncation, splicing with another
seed. Each case goes through ``gpuskin info`` (the scene loader for ``.toml``)
in a child process with a timeout and a memory cap, so a hang or a blow-up
fails this test instead of the CI run; every case must end in exit 0, or in
exit 2 with one ``path:line: reason`` line, and never in a traceback.
"""

from __future__ import annotations

import json
import os
import random
import re
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
DATA = HERE / "data"
CASES_PER_SEED = int(os.environ.get("GPUSKIN_FUZZ_CASES", "48"))
#: Per child process (all the cases of one seed).
TIMEOUT_S = 60
MEMORY_CAP = 2 << 30

NASTY_NUMBERS = [b"1e308", b"-1e308", b"1e309", b"nan", b"inf", b"-inf", b"1e-320",
                 b"9" * 30, b"-9223372036854775809", b"18446744073709551616", b"9" * 5000,
                 b"0", b"-0", b"3.1+e2", b"0x10", b"1_000", b"+", b"."]
TOKEN = re.compile(rb"\S+")
NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _bvh_prefix(path: Path, frames: int) -> bytes:
    """A real BVH cut to its first ``frames`` frames (the header says so)."""
    lines = path.read_bytes().split(b"\n")
    at = next(i for i, line in enumerate(lines) if line.strip().lower().startswith(b"frames:"))
    head = lines[:at] + [b"Frames: %d" % frames, lines[at + 1]]
    return b"\n".join(head + lines[at + 2 : at + 2 + frames]) + b"\n"


def _seeds(tmp: Path) -> dict[str, tuple[Path, bytes]]:
    """name -> (folder the cases go into, seed bytes). OBJ seeds sit beside a copy
    of their MTL and textures, so the material path runs too."""
    out: dict[str, tuple[Path, bytes]] = {}
    for folder in ("spider", "cornell_box"):
        dest = tmp / folder
        shutil.copytree(DATA / "obj" / folder, dest)
        for f in dest.iterdir():
            if f.suffix in (".obj", ".mtl"):
                out[f.name] = (dest, f.read_bytes())
    bvh = tmp / "bvh"
    bvh.mkdir()
    out["cmu_01_01.bvh"] = (bvh, _bvh_prefix(DATA / "bvh" / "cmu_01_01.bvh", 12))
    out["mixamo_freebvh.bvh"] = (bvh, _bvh_prefix(DATA / "bvh" / "mixamo_freebvh.bvh", 8))
    (bvh / "walk.bvh").write_bytes(out["cmu_01_01.bvh"][1])
    shutil.copytree(DATA / "obj" / "spider", bvh / "spider")
    out["scene.toml"] = (bvh, (
        b'[camera]\neye = [0.0, 6.5, 17.0]\ntarget = [0.0, 1.0, 0.0]\nfov = 45.0\n'
        b'[models]\nspider = "spider/spider.obj"\n[motions]\nwalk = "walk.bvh"\n'
        b'[[instance]]\nmodel = "spider"\nmotions = ["walk"]\nposition = [1.0, 0.0, 0.0]\n'
        b'rotation = [0.0, 90.0, 0.0]\nscale = 2.0\nunit_scale = 0.01\nspeed = 1.5\n'
        b'mode = "pingpong"\n[instance.mapping]\n"leg1" = "LeftUpLeg"\n'
        b'[[static]]\nmodel = "spider"\nposition = [0.0, 0.0, 0.0]\n'))
    # glTF with an external buffer and an image URI: the mutations reach the paths
    # (confined to the folder), the buffer and image reading and the error lines.
    gl = tmp / "gltf"
    gl.mkdir()
    shutil.copy(DATA / "gltf" / "RiggedSimple0.bin", gl)
    doc = json.loads((DATA / "gltf" / "RiggedSimple.gltf").read_text())
    doc.setdefault("images", []).append({"uri": "skin.png"})
    doc.setdefault("textures", []).append({"source": len(doc["images"]) - 1})
    for m in doc.get("materials", []):
        m.setdefault("pbrMetallicRoughness", {})["baseColorTexture"] = {
            "index": len(doc["textures"]) - 1}
    shutil.copy(DATA / "accepted" / "red.png", gl / "skin.png")
    out["RiggedSimple.gltf"] = (gl, json.dumps(doc, indent=1).encode())
    return out


def mutate(data: bytes, rng: random.Random, others: list[bytes]) -> bytes:
    buf = bytearray(data)
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        op = rng.choice(["flip", "flip", "delete", "duplicate", "number", "number",
                         "truncate", "splice"])
        if not buf:
            buf = bytearray(rng.choice(others)[:200])
        toks = list(TOKEN.finditer(buf))
        if op == "flip":
            for _ in range(rng.choice([1, 1, 2])):
                buf[rng.randrange(len(buf))] = rng.choice(
                    [rng.randrange(256), 0x1A, 0x00, 0xE9, ord("\\"), ord("#"), ord("/"),
                     ord("{"), ord("}"), ord("["), ord("\n"), ord("-")])
        elif op in ("delete", "duplicate") and toks:
            t = rng.choice(toks)
            span = bytes(buf[t.start() : t.end()])
            if op == "delete":
                del buf[t.start() : t.end()]
            else:
                times = rng.choice([1, 2, 50, 5000])
                buf[t.start() : t.end()] = b" ".join([span] * (times + 1))
        elif op == "number":
            nums = [t for t in toks if NUMBER.fullmatch(t.group())] or toks
            if nums:
                t = rng.choice(nums)
                buf[t.start() : t.end()] = rng.choice(NASTY_NUMBERS)
        elif op == "truncate":
            del buf[rng.randrange(len(buf) + 1) :]
        else:  # splice a piece of another seed in
            other = rng.choice(others)
            a = rng.randrange(len(other) + 1)
            piece = other[a : a + rng.randint(1, 400)]
            at = rng.randrange(len(buf) + 1)
            buf[at:at] = piece
    return bytes(buf)


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


SEED_NAMES = ["spider.obj", "spider.mtl", "cornell_box.obj", "cornell_box.mtl",
              "cmu_01_01.bvh", "mixamo_freebvh.bvh", "scene.toml", "RiggedSimple.gltf"]


@pytest.mark.parametrize("seed_name", SEED_NAMES)
def test_mutated_real_files_end_in_a_result_or_one_error_line(tmp_path, seed_name):
    seeds = _seeds(tmp_path)
    folder, seed = seeds[seed_name]
    others = [data for name, (_, data) in seeds.items() if name != seed_name]
    rng = random.Random(f"{seed_name}:{CASES_PER_SEED}")
    stem, ext = os.path.splitext(seed_name)
    paths = []
    for k in range(CASES_PER_SEED):
        path = folder / f"{stem}_fuzz{k:03d}{ext}"
        path.write_bytes(mutate(seed, rng, others))
        paths.append(str(path))
    run_cases(paths, tmp_path)


def run_cases(paths: list[str], tmp_path: Path, place: str = r":\d+: ") -> list[dict]:
    """Run ``paths`` through fuzz_worker.py (``gpuskin info``) in one child process
    with the timeout and the memory cap; every case must end in exit 0, or exit 2
    with one ``path<place>reason`` line (``place`` ``": "`` for a binary format,
    which has no lines), never in a traceback. The results, one per case."""
    listing = tmp_path / "cases.txt"
    listing.write_text("\n".join(paths) + "\n", encoding="utf-8")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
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
            assert lines and re.fullmatch(re.escape(path) + place + r"\S.*", lines[-1]), (
                f"{path}: {r['stderr']!r}")
            lines = lines[:-1]
        assert all(line.startswith("warning: ") for line in lines), f"{path}: {lines}"
        # A message quotes at most a short token of the file (and two paths).
        assert all(len(line) <= 2 * len(path) + 400 for line in lines), f"{path}: {lines}"
    return results
