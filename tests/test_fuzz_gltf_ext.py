"""Mutated glTF documents with morph targets and extensions (the reader paths for
KHR_texture_transform, KHR_materials_emissive_strength, targets, default weights and
weights animation): a ParseError with the file's name, or a result, never another
exception."""

from __future__ import annotations

import json
import random
import warnings

import pytest
from test_fuzz_gltf import ODD, mutate
from test_gltf import broken
from test_gltf_ext import morph_doc

from engine.formats.errors import ParseError
from engine.formats.gltf import gltf_to_asset, parse_gltf

#: Where the new paths live: mutations are aimed there.
NEW = ("targets", "weights", "extensions", "extras", "texCoord", "extensionsRequired",
       "asset", "animations")


@pytest.mark.parametrize("seed", range(10))
def test_mutated_morph_and_extension_documents_fail_cleanly(tmp_path, seed) -> None:
    doc, blob = morph_doc(tmp_path)
    rng = random.Random(1000 + seed)
    for _ in range(40):
        data = broken(doc, blob, lambda d: mutate(d, rng, NEW, ODD + [[0.5, 0.5], 7, -3.0, [[1]]]))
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
