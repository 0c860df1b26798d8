"""Mutated glTF documents: a ParseError or a result, never another exception."""

from __future__ import annotations

import json
import random
import warnings

import pytest
from test_gltf import broken, two_bone_doc

from engine.formats.errors import ParseError
from engine.formats.gltf import parse_gltf

ODD = [None, -1, 0, 1, 2**40, 1.5, "x", "", [], [1, 2], {}, {"a": 1}, True, float("nan")]


def paths(value, here=()):
    yield here
    if isinstance(value, dict):
        for k, v in value.items():
            yield from paths(v, here + (k,))
    elif isinstance(value, list) and len(value) < 40:
        for i, v in enumerate(value):
            yield from paths(v, here + (i,))


def mutate(doc: dict, rng: random.Random, aim: tuple[str, ...] | None = None,
           values: list | None = None) -> None:
    """One to three edits of ``doc`` in place: a key dropped or a value replaced by
    one of ``values`` (:data:`ODD`), anywhere but the buffers, or only on paths
    through one of the keys ``aim``."""
    all_paths = [p for p in paths(doc) if p and p[0] != "buffers"
                 and (aim is None or any(k in p for k in aim))]
    values = ODD if values is None else values
    for _ in range(rng.randint(1, 3)):
        path = rng.choice(all_paths)
        parent = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            if rng.random() < 0.3 and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = rng.choice(values)
        except (KeyError, IndexError, TypeError):
            pass


@pytest.mark.parametrize("seed", range(12))
def test_mutated_documents_fail_cleanly(tmp_path, seed):
    doc, blob, _ = two_bone_doc(tmp_path)
    rng = random.Random(seed)
    for _ in range(40):
        data = broken(doc, blob, lambda d: mutate(d, rng))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                asset = parse_gltf(data, source="fuzz.gltf")
                for clip in asset.clips:
                    asset.skin_matrices(clip, clip.start + 0.3)
        except ParseError as exc:
            assert str(exc).startswith("fuzz.gltf:")
        json.loads(data)  # the mutation kept valid JSON


def test_truncated_glb_bytes_fail_cleanly(tmp_path):
    from test_gltf import write

    doc, blob, _ = two_bone_doc(tmp_path)
    data = write(doc, blob, tmp_path / "t.glb", "glb").read_bytes()
    rng = random.Random(3)
    for _ in range(60):
        cut = bytearray(data[: rng.randint(0, len(data))])
        if cut and rng.random() < 0.5:
            cut[rng.randrange(len(cut))] ^= 0xFF
        try:
            parse_gltf(bytes(cut), source="t.glb")
        except ParseError:
            pass
