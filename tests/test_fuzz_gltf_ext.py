"""Mutated glTF documents with morph targets and extensions (the reader paths for
KHR_texture_transform, KHR_materials_emissive_strength, targets, default weights and
weights animation): a ParseError with the file's name, or a result, never another
exception."""

from __future__ import annotations

import json
import random
import warnings

import pytest
from test_fuzz_gltf import ODD, paths
from test_gltf import broken
from test_gltf_ext import morph_doc

from engine.formats.errors import ParseError
from engine.formats.gltf import gltf_to_asset, parse_gltf

#: Where the new paths live: mutations are aimed there.
NEW = ("targets", "weights", "extensions", "extras", "texCoord", "extensionsRequired",
       "asset", "animations")


def mutate(doc: dict, rng: random.Random) -> None:
    aimed = [p for p in paths(doc) if p and p[0] != "buffers"
             and any(k in p for k in NEW)]
    for _ in range(rng.randint(1, 3)):
        path = rng.choice(aimed)
        parent = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            if rng.random() < 0.3 and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = rng.choice(ODD + [[0.5, 0.5], 7, -3.0, [[1]]])
        except (KeyError, IndexError, TypeError):
            pass


@pytest.mark.parametrize("seed", range(10))
def test_mutated_morph_and_extension_documents_fail_cleanly(tmp_path, seed) -> None:
    doc, blob = morph_doc(tmp_path)
    rng = random.Random(1000 + seed)
    for _ in range(40):
        data = broken(doc, blob, lambda d: mutate(d, rng))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                asset = parse_gltf(data, source="fuzz.gltf")
                for clip in asset.clips:
                    asset.skin_matrices(clip, clip.start + 0.3)
                    asset.morph_weights(clip, clip.start + 0.3)
                gltf_to_asset(asset)
        except ParseError as exc:
            assert str(exc).startswith("fuzz.gltf:")
        json.loads(data)
